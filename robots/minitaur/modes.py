"""The Minitaur's modes, guards and resets, and the :class:`stability.system.HybridSystem` they make.

Contact models (the robot's ``contact``): ``pinned`` (below), ``compliant`` (at the end of this
docstring) and ``coulomb`` (its own module, :mod:`robots.minitaur.coulomb`, which reuses the
failure guards and the touchdown clearance here).

Pinned. Modes = which toes are in contact: every subset of the active legs, all built at once (8 for
three legs, 16 for four), named ``"flight"`` or by their legs in model order joined by ``+``
(``"LF"``, ``"LF+RB"``, ``"LF+LB+RB"``). In a mode the stance toes are pinned (no slip, bilateral:
the contact force may turn negative, the diagnostics report it) and the rest fly.

Guards of a mode (names are what the event record shows):

* ``touchdown_<leg>`` (each swing leg): toe height (see TOUCHDOWN_LOOKAHEAD), FALLING -> the mode with that leg added;
  reset = plastic impact of the *new* contact set (casadi_dynamics.impulse_dynamics_function:
  every toe of the new set ends with zero velocity) and the controller switch (the controller is
  a function of the mode, so switching needs no state).
* ``liftoff_force_<leg>`` (each stance leg): the ground's normal force on the toe, FALLING.
* ``liftoff_extension_<leg>`` (each stance leg): r - rho_j, RISING (the leg is back at its rest
  length while extending). Both lead to the mode without the leg (identity reset); whichever
  fires first ends the leg's stance, and the guard's name records which.
* failures: ``trunk_ground`` (lowest corner of the trunk box, exact for the box of the parameter
  file), ``knee_ground`` (lowest of the 5-bar knees of the active legs, computed exactly from
  theta and the opening m(r) of geometry.py: the serial-chain model has no knee body, so this is
  a kinematic check, not a contact), ``roll_limit`` / ``pitch_limit`` (|roll| or |pitch| of the
  trunk, ZYX angles, beyond ``tip_over_limit``, default 60 deg), ``leg_range`` (an extension
  leaving the 5-bar's reach [l2 - l1, l2 + l1]: the kinematics end there).
* ``apex`` (flight only): whole-robot CoM vertical velocity, FALLING -> flight (identity).

Simultaneous touchdowns (a symmetric drop, or the three-legged pose, whose toes are coplanar by
construction) are resolved one toe at a time, in the order the engine finds them: the first toe
fires, the others are then on their guard moving down and fire at once as zero-duration
segments, and the engine marks the event ``simultaneous``. Each reset is the plastic impact of
the whole new contact set, so the sets are nested, and plastic impacts of nested sets at one
configuration compose to the impact of the largest set whatever the order (projections onto
nested subspaces; tests/baselines/test_scipy_robot.py checks it to 1e-14). The map is still only
piecewise smooth there: :func:`robots.minitaur.diagnostics.diagnostics` counts such events so
that a Poincaré map through them is not differentiated blindly.

Compliant (:func:`compliant_hybrid_system`). A mode is a pair: the toes on the ground (the
compliant ground of :mod:`robots.minitaur.ground` acts on them) and the legs whose controller is
in stance; every pair of subsets is a mode (64 for three legs), named
``"<ground toes>/<stance legs>"`` with ``air`` and ``swing`` for empty sets (``"LF+RB/LF"``,
``"LF/swing"``, ``"air/LB"``), and ``"flight"`` when both are empty. Guards:

* ``touchdown_<leg>``: toe height, FALLING -> the toe on the ground; identity reset (the ground
  force starts at 0: no impact).
* ``liftoff_<leg>``: the penetration delta (ground.separation), FALLING -> the toe in the air;
  identity reset. The normal force has reached zero by then (ground.py clips the Hunt-Crossley
  force at 0 for a toe rising faster than 1/alpha), so a toe is never left below the ground in
  the air. Liftoff is a contact event only, never a controller rule.
* ``stance_<leg>`` (controller): compression rho - r minus ``stance_compression``, RISING -> the
  leg's controller in stance. ``swing_<leg>``: r - rho, RISING (back at rest length while
  extending) -> the controller in flight. The hysteresis (enter at 3 mm, leave at 0) is what a
  controller that senses its legs' deflection does; it never reads the contact flag.
* the failures of the pinned model, and ``apex`` in ``flight`` only.

The functions here take the robot, ``h``: a :class:`robots.minitaur.robot.MinitaurRobot` (not
imported: the robot reads mode names with :func:`mode_legs`, so importing it back would be a
cycle), whose vector field, contact forces, toe states and failure geometry the guards use.
"""
from __future__ import annotations

import itertools
from typing import Sequence

import casadi as ca

from robots.minitaur import casadi_spatial as sp
from robots.minitaur import ground
from robots.minitaur.pinocchio_model import leg_indices
from stability.system import FALLING, RISING, Guard, HybridSystem, Mode, Variable

#: The touchdown guard is the toe's height z plus a lift-off margin
#:     1/2 LOOKAHEAD^2 s(z'') clip(1 + z'/LANDING_SPEED, 0, 1),   s(a) = (a + sqrt(a^2 + A^2)) / 2,
#: s a smooth max(a, 0) of width A = LIFTOFF_ACCELERATION_WIDTH.
#: A toe that has just lifted off sits at z = 0 with zero velocity (to round-off) and accelerates
#: upward; a guard of the height alone would fire again at once on the sign of a round-off
#: velocity (the engine fires a guard that is on zero and moving its way), chattering
#: liftoff/touchdown at one instant. The margin (~5e-9 m per m/s^2 of z'') keeps the guard clear
#: of zero there, and is 0 whenever the toe moves down faster than LANDING_SPEED, i.e. at every
#: real landing: touchdown is located at z = 0 exactly, and toes that land together (coplanar
#: toes) are found simultaneous. A toe that leaves with zero acceleration (its normal force and
#: its free acceleration both zero: two toes of a symmetric pair whose forces vanish together,
#: measured on the quadrupedal fore-aft gait, z'' = -4e-12 m/s^2) rises by its jerk alone; there
#: a plain max(z'', 0) has zero slope, the guard's rate is the round-off of z', and two such toes
#: fired their zero-impulse touchdowns in turn for ever at one instant (t = 0.18415 s, mu = 0.8).
#: With s, the guard's rate there is 1/2 LOOKAHEAD^2 s'(0) z''' > 0: the toe is seen leaving. The
#: margin left on a slow toe accelerating downward is at most 1/4 LOOKAHEAD^2 A = 2.5e-11 m (at
#: z'' = 0) and A^2 LOOKAHEAD^2 / (8 |z''|) beyond (1.25e-13 m at z'' = -1 m/s^2).
TOUCHDOWN_LOOKAHEAD = 1e-4   #: s
LANDING_SPEED = 1e-3         #: m/s
LIFTOFF_ACCELERATION_WIDTH = 1e-2   #: m/s^2, A of the margin's smooth max(z'', 0)


def smooth_positive(a, width: float = LIFTOFF_ACCELERATION_WIDTH):
    """(a + sqrt(a^2 + width^2)) / 2: a smooth max(a, 0) (CasADi expression or float)."""
    return 0.5 * (a + (a * a + width * width) ** 0.5)


def mode_name(stance: Sequence[str]) -> str:
    return "+".join(stance) if stance else "flight"


def mode_legs(name: str) -> tuple[str, ...]:
    """The stance legs of a pinned mode name."""
    return () if name == "flight" else tuple(name.split("+"))


def compliant_mode_name(contact: Sequence[str], stance: Sequence[str]) -> str:
    if not contact and not stance:
        return "flight"
    return f"{'+'.join(contact) or 'air'}/{'+'.join(stance) or 'swing'}"


def mode_sets(name: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(toes on the ground, legs whose controller is in stance) of a mode name of either model
    (pinned: both the mode's legs)."""
    if "/" not in name:
        legs = mode_legs(name)
        return legs, legs
    contact, stance = name.split("/")   # a coulomb toe is written LEG:stick or LEG:slip
    return (() if contact == "air" else tuple(tok.split(":")[0] for tok in contact.split("+")),
            () if stance == "swing" else tuple(stance.split("+")))


def _guards(h, stance: tuple[str, ...]) -> tuple[Guard, ...]:
    legs = h.legs
    swing = [leg for leg in legs if leg not in stance]
    guards = []
    for leg in swing:
        new = tuple(l for l in legs if l in stance or l == leg)
        guards.append(Guard(
            f"touchdown_{leg}", (lambda leg: lambda x, p: _touchdown_clearance(h, x, p, stance, leg))(leg),
            FALLING, next_mode=mode_name(new), reset=(lambda new: lambda x, p: _impact(h, x, new))(new)))
    for j, leg in enumerate(stance):
        rest = tuple(l for l in stance if l != leg)
        guards.append(Guard(
            f"liftoff_force_{leg}",
            (lambda j: lambda x, p: h.dynamics(x, p, stance)[1][3 * j + 2])(j),
            FALLING, next_mode=mode_name(rest)))
        idx = leg_indices(h.pin_model, leg)
        at = h.parameter_names.index(f"rest_length_{leg}")
        guards.append(Guard(
            f"liftoff_extension_{leg}",
            (lambda idx, at: lambda x, p: x[idx.q_extension] - p[at])(idx, at),
            RISING, next_mode=mode_name(rest)))
    guards += _failure_guards(h)
    if not stance:
        guards.append(Guard("apex", lambda x, p: h.com_velocity(*h.split(x))[2], FALLING, next_mode="flight"))
    return tuple(guards)


def _failure_guards(h) -> list[Guard]:
    """Trunk or knee on the ground, tip-over, a leg out of the 5-bar's reach (both models)."""
    legs = h.legs
    tip = h.parameter_names.index("tip_over_limit")
    lo, hi = h.params.min_extension_m, h.params.max_extension_m

    def extension_margin(x, p):
        margins = []
        for leg in legs:
            r = x[leg_indices(h.pin_model, leg).q_extension]
            margins += [r - lo, hi - r]
        return _fmin(margins)

    def rotation(x):
        return sp.quaternion_to_rotation(x[3:7])

    return [
        Guard("trunk_ground", lambda x, p: h.trunk_lowest_corner(x[: h.nq]), FALLING,
              failure="the trunk touched the ground (lowest corner of the trunk box at z = 0)"),
        Guard("knee_ground", lambda x, p: _fmin(h.knee_heights(x[: h.nq])), FALLING,
              failure="a 5-bar knee touched the ground (lowest knee at z = 0)"),
        Guard("roll_limit",
              lambda x, p: rotation(x)[2, 2] / ca.sqrt(rotation(x)[2, 1] ** 2 + rotation(x)[2, 2] ** 2) - ca.cos(p[tip]),
              FALLING, failure="tip-over: |roll| exceeded tip_over_limit"),
        Guard("pitch_limit", lambda x, p: ca.sin(p[tip]) ** 2 - rotation(x)[2, 0] ** 2, FALLING,
              failure="tip-over: |pitch| exceeded tip_over_limit"),
        Guard("leg_range", extension_margin, FALLING,
              failure="a leg extension left the 5-bar's reach [l2 - l1, l2 + l1]"),
    ]


def _touchdown_clearance(h, x, p, stance, leg):
    """Toe height + the lift-off margin of TOUCHDOWN_LOOKAHEAD (z'' under the current mode)."""
    return touchdown_clearance(h, x, p, leg, h.vector_field(x, p, stance))


def touchdown_clearance(h, x, p, leg, f):
    """Toe height + the lift-off margin of TOUCHDOWN_LOOKAHEAD, z'' along the vector field f."""
    position, velocity = h.toe_state(*h.split(x), [leg])
    z_ddot = ca.jtimes(velocity[2], x, f)
    rising = ca.fmin(ca.fmax(1.0 + velocity[2] / LANDING_SPEED, 0.0), 1.0)
    return position[2] + 0.5 * TOUCHDOWN_LOOKAHEAD**2 * smooth_positive(z_ddot) * rising


def _fmin(values):
    out = values[0]
    for v in values[1:]:
        out = ca.fmin(out, v)
    return out


def _impact(h, x, new_stance):
    q, v = h.split(x)
    v_plus, _ = h.impulse_function(new_stance)(q, v)
    return ca.vertcat(q, v_plus)


def state_variables(h) -> tuple[Variable, ...]:
    out = [Variable("x", "m", "trunk position x (world)"), Variable("y", "m", "trunk position y (world)"),
           Variable("z", "m", "trunk position z (world; hip line)")]
    out += [Variable(f"quat_{c}", "1", f"trunk quaternion {c}") for c in "xyzw"]
    for leg in h.legs:
        out += [Variable(f"theta_{leg}", "rad", f"leg angle of {leg} (about -y, + = toe forward)"),
                Variable(f"r_{leg}", "m", f"extension of {leg} (hip-to-toe length)")]
    out += [Variable(f"v_{c}", "m/s", f"trunk linear velocity {c} (trunk frame)") for c in "xyz"]
    out += [Variable(f"w_{c}", "rad/s", f"trunk angular velocity {c} (trunk frame)") for c in "xyz"]
    for leg in h.legs:
        out += [Variable(f"theta_dot_{leg}", "rad/s", f"leg angle rate of {leg}"),
                Variable(f"r_dot_{leg}", "m/s", f"extension rate of {leg}")]
    return tuple(out)


def hybrid_system(h) -> HybridSystem:
    """The robot's :class:`HybridSystem` ("minitaur"): every contact set of ``h.legs`` a mode
    (its Jacobians by implicit differentiation, :mod:`robots.minitaur.derivatives`)."""
    from robots.minitaur import derivatives
    legs = h.legs
    modes = {}
    for k in range(len(legs) + 1):
        for stance in itertools.combinations(legs, k):
            name = mode_name(stance)
            jacobian = ((lambda s: lambda x, p: h.vector_field_jacobians(x, p, s))(stance)
                        if derivatives.covered(h, stance) else None)
            modes[name] = Mode(name, (lambda s: lambda x, p: h.vector_field(x, p, s))(stance), _guards(h, stance),
                               jacobian=jacobian)
    return HybridSystem(
        "minitaur", states=state_variables(h),
        parameters=tuple(Variable(p.name, p.unit, p.description) for p in h.parameters), modes=modes,
        fingerprint=h.fingerprint())


def _compliant_guards(h, contact: tuple[str, ...], stance: tuple[str, ...]) -> tuple[Guard, ...]:
    legs = h.legs
    on = h.parameter_names.index("stance_compression")

    def toe(x, leg):
        position, velocity = h.toe_state(*h.split(x), [leg])
        return position, velocity

    def ordered(members):
        return tuple(l for l in legs if l in members)

    guards = []
    for leg in legs:
        idx = leg_indices(h.pin_model, leg)
        rest = h.parameter_names.index(f"rest_length_{leg}")
        if leg in contact:
            guards.append(Guard(
                f"liftoff_{leg}",
                (lambda leg: lambda x, p: ground.separation(toe(x, leg)[0]))(leg),
                FALLING, next_mode=compliant_mode_name(ordered(set(contact) - {leg}), stance)))
        else:
            guards.append(Guard(
                f"touchdown_{leg}", (lambda leg: lambda x, p: toe(x, leg)[0][2])(leg),
                FALLING, next_mode=compliant_mode_name(ordered(set(contact) | {leg}), stance)))
        if leg in stance:
            guards.append(Guard(
                f"swing_{leg}", (lambda idx, rest: lambda x, p: x[idx.q_extension] - p[rest])(idx, rest),
                RISING, next_mode=compliant_mode_name(contact, ordered(set(stance) - {leg}))))
        else:
            guards.append(Guard(
                f"stance_{leg}",
                (lambda idx, rest: lambda x, p: p[rest] - x[idx.q_extension] - p[on])(idx, rest),
                RISING, next_mode=compliant_mode_name(contact, ordered(set(stance) | {leg}))))
    guards += _failure_guards(h)
    if not contact and not stance:
        guards.append(Guard("apex", lambda x, p: h.com_velocity(*h.split(x))[2], FALLING, next_mode="flight"))
    return tuple(guards)


def compliant_hybrid_system(h) -> HybridSystem:
    """The robot's :class:`HybridSystem` on the compliant ground: every (ground toes, controller
    stance legs) pair of subsets of ``h.legs`` a mode."""
    legs = h.legs
    subsets = [c for k in range(len(legs) + 1) for c in itertools.combinations(legs, k)]
    modes = {}
    for contact in subsets:
        for stance in subsets:
            name = compliant_mode_name(contact, stance)
            modes[name] = Mode(name, (lambda c, s: lambda x, p: h.compliant_vector_field(x, p, c, s))(contact, stance),
                               _compliant_guards(h, contact, stance))
    return HybridSystem(
        "minitaur", states=state_variables(h),
        parameters=tuple(Variable(p.name, p.unit, p.description) for p in h.parameters), modes=modes,
        fingerprint=h.fingerprint())
