"""The compliant ground (``--contact compliant``): one-sided Hunt-Crossley normal force and
regularised Coulomb friction at each toe, as CasADi SX.

Why a compliant ground. The ``pinned`` model holds each stance toe rigidly (bilateral, no slip):
the ground may pull and the toes may carry any sideways force, so its orbits need friction
coefficients of 23-80 (issue 11). A rigid one-sided Coulomb contact with stick/slip events is the
target of that issue and is not built yet; this law is the physical ground available now. It is
one-sided by construction, its friction never exceeds mu F_n, and the Minitaur's toes are rubber
balls on a 5-bar that flexes sideways, so a stiff compliant contact is a defensible model of them.
MuJoCo (the cross-check) is compliant too.

Per toe at world position p (the toe frame, z = 0 on the ground) and world velocity u:

* penetration delta = -p_z [m] and its rate delta' = -u_z [m/s] (only while the toe is in
  contact, i.e. in a mode that lists it);
* normal force (Hunt & Crossley 1975, J. Appl. Mech. 42: 440-445), never pulling:

      F_n = k delta^(3/2) max(1 + alpha delta', 0)     [N],

  k = ``ground_stiffness`` [N/m^1.5], alpha = ``ground_damping`` [s/m]. F_n is 0 at touchdown
  (delta = 0): the force is continuous, no impact. A toe that rises faster than 1/alpha feels
  no force (the surface recovers more slowly than the toe leaves: F_n reaches zero there) and
  leaves contact when it is back at the ground's level, delta = 0 (:func:`separation`). A
  contact toe therefore never sits below the ground in the air (which would let it sink through
  unseen: a touchdown guard cannot cross zero downwards from below). The max(., 0) is a kink
  of the vector field inside the mode, met only on fast separations.
* friction: regularised Coulomb,

      F_t = -mu F_n u_t / sqrt(|u_t|^2 + v_s^2)     [N],

  u_t = (u_x, u_y) the toe's tangential velocity, v_s = ``slip_speed`` [m/s]. |F_t| < mu F_n
  always (the cone holds strictly); a toe "sticks" by creeping at |u_t| ~ v_s |F_t| / (mu F_n)
  and "slides" (friction at the cone within 1 % (1.005 %: 1 - 7/sqrt(50))) when |u_t| > 7 v_s. v_s -> 0 is rigid Coulomb;
  the reports give the creep so its size can be judged.

Defaults (:data:`GROUND_DEFAULTS`) and why: k = 6e5 N/m^1.5 gives 1 mm of static penetration under
19 N, a third of the robot's weight; alpha = 5 s/m makes a 0.5 m/s touchdown nearly plastic (the
coefficient of restitution ~ 1 - alpha v / 1.5 < 0 for Hunt-Crossley: no rebound); v_s = 5 mm/s
keeps the creep of a sticking toe below ~1 mm per stance while the tangential time constant
(m v_s / (mu F_n) ~ 1e-4 s) stays within reach of CVODES' BDF. Sensitivity to each is a study.
"""
from __future__ import annotations

import casadi as ca

#: name -> (default, unit, description) of the compliant ground's parameters.
GROUND_DEFAULTS = {
    "ground_stiffness": (6.0e5, "N/m^1.5", "Hunt-Crossley stiffness k of F_n = k delta^1.5 max(1 + alpha delta', 0)"),
    "ground_damping": (5.0, "s/m", "Hunt-Crossley damping alpha of F_n = k delta^1.5 max(1 + alpha delta', 0)"),
    "slip_speed": (5.0e-3, "m/s", "regularisation speed v_s of Coulomb friction "
                                  "F_t = -mu F_n u_t / sqrt(|u_t|^2 + v_s^2)"),
}

#: m; below it sqrt(delta) is held at sqrt(DELTA_FLOOR) (a force below 1e-23 N: nothing)
DELTA_FLOOR = 1e-30

#: A toe counts as sliding when |u_t| > SLIDING_RATIO v_s: its friction is then within 1 % of mu F_n.
SLIDING_RATIO = 7.0


def normal_force(position, velocity, stiffness, damping):
    """F_n [N] of one toe (Hunt-Crossley, clipped at 0) from its world position and velocity
    (3-vectors, SX).

    Only meaningful in contact (delta >= 0); the penetration is clipped at 0 so that the
    expression is real on either side of the touchdown guard."""
    delta = ca.fmax(-position[2], 0.0)
    # delta^1.5 = delta_+ sqrt(max(delta, DELTA_FLOOR)): its first AND second derivatives are
    # finite everywhere (0 off the ground). CVODES' Newton iteration on the sensitivity equations
    # differentiates the vector field twice; delta * sqrt(delta) is 0/0 at delta = 0 and
    # power(delta, 1.5) has an infinite / NaN second derivative at and below 0, either of which
    # stops the map's Jacobian (CV_CONV_FAILURE, CV_TOO_MUCH_WORK).
    root = ca.sqrt(ca.fmax(-position[2], DELTA_FLOOR))
    return stiffness * delta * root * ca.fmax(1.0 + damping * (-velocity[2]), 0.0)


def separation(position):
    """The liftoff guard: the penetration delta = -p_z [m], crossing zero downwards where the toe
    is back at the ground's level (the force has reached zero by then, see the module docstring)."""
    return -position[2]


def toe_force(position, velocity, friction, stiffness, damping, slip_speed):
    """The ground's force on one toe [N], world axes (3-vector SX): (F_t, F_n)."""
    fn = normal_force(position, velocity, stiffness, damping)
    ut = velocity[0:2]
    scale = friction * fn / ca.sqrt(ca.sumsqr(ut) + slip_speed**2)
    return ca.vertcat(-scale * ut[0], -scale * ut[1], fn)
