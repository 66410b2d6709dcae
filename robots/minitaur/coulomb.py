"""Rigid one-sided Coulomb contact (``contact = "coulomb"``): modes, guards, resets and the rule
that picks, at every contact event, which toes stick, slip or leave.

The physics (design notes: ../shared/CONTACT.md; the NumPy laws: :mod:`robots.contact`)
--------------------------------------------------------------------------------------
Rigid point toes on a flat ground, one-sided, with Coulomb friction mu (parameter ``friction``):

* a toe in contact *sticks* (3 constraint rows, |lambda_t| <= mu lambda_n) or *slips* (its
  normal row only; the ground pushes lambda_n (e_z - mu s), s the unit slip direction: along
  its tangential velocity, label ``slip``, or, for a toe that started to slide from rest and is
  still slower than ONSET_SPEED, label ``slip0``, by the slip-from-rest law below);
* *touchdown*: a plastic, frictional impact over the landing toe and every toe already down,
  solved by :func:`robots.contact.impact.touchdown_impact` (stated law: a toe sticks if its
  sticking impulse is in the cone, otherwise slides along its pre-impact tangential velocity, or,
  at rest before the impact, along its sticking impulse (label ``slide0`` in the branch name); a
  toe whose impulse would pull leaves; uniqueness judged on the post-impact velocity). Where no
  labelling is consistent with the pre-impact direction (about one touchdown in three of the
  light landing toe, measured in robots.contact.impact), a sliding toe may slide along its
  sticking impulse instead (``slide0``; touchdown_impact's ``slip_rule="mixed"``); and where
  that fails too, Coulomb's maximal dissipation on the post-impact slip (``slip_rule="post"``,
  Pinocchio's NCP law; ``post:<angle>`` in the branch name: the slip angle at the event, from
  which the reset takes POST_NEWTON_STEPS Newton steps, so it stays an explicit, differentiable
  function of the state);
* after every event the force level picks the consistent contact set, 0 <= lambda_n _|_ a_n >= 0
  with Coulomb's law, by :func:`robots.contact.force.contact_forces` (all labellings enumerated;
  no solution (Painleve) or several distinct accelerations that the stick preference below does
  not decide: the event's outcome is undefined and the simulation stops with that failure);
* *liftoff* only when a normal force reaches zero; *stick -> slip* when the sticking force
  reaches the cone, mu^2 lambda_n^2 - |lambda_t|^2 = 0; *slip -> stick* by the rule below.

Guards of a mode (each a :class:`stability.system.Guard` whose outcome is chosen at the event:
``choose`` runs the impact and force-level solves above, ``branch`` builds the outcome's smooth
reset, so the Poincare map differentiates it exactly; the saltation matrices and finite
differences check it like every other event):

* ``touchdown_<leg>`` (toe in the air): toe height with the lift-off margin of
  :mod:`robots.minitaur.modes`, FALLING; reset = the impact of the chosen labelling;
* ``liftoff_<leg>`` (toe in contact): its normal force lambda_n, FALLING; no reset;
* ``slip_<leg>`` (sticking toe): mu^2 lambda_n^2 - |lambda_t|^2 [N^2], FALLING; no reset (the
  toe slides from rest, ``slip0``; at the event the force level may not let it stick again);
* ``stick_<leg>`` (slipping toe): |u_t|^2 - STICK_SPEED^2 [m^2/s^2], FALLING; reset = the
  capture impulse below;
* ``slid_<leg>`` (``slip0`` toe): |u_t|^2 - ONSET_SPEED^2, RISING; no reset (the toe takes the
  plain slip law); ``reverse_<leg>`` (``slip0`` toe): |u_t + ONSET_BLEND sigma|^2 -
  (ONSET_BLEND / 2)^2 [m^2/s^2], FALLING (the toe turned back against the direction it started
  along, towards the law's singular point); reset = the capture;
* ``stance_<leg>`` / ``swing_<leg>`` (the controller, sensed leg compression with hysteresis,
  as for the compliant ground: it never reads the contact state); the forces jump with the
  torques, so the force level is solved again there too;
* the failure guards of the other models, and ``apex`` in ``flight``.

Rules where rigid Coulomb friction is silent (stated, since the law is not unique there)
--------------------------------------------------------------------------------------------
* **Slip onset (stick -> slip, or a resting toe that must slide after a reset): the
  slip-from-rest law, no impulse.** At zero slip speed the friction direction is that of the
  tangential acceleration, undefined in the slip mode's vector field (its s = u_t / |u_t|). The
  onset rule of :mod:`robots.contact.force` gives the direction: the toe slides along
  sigma = -lambda_t,stick / |lambda_t,stick|, its sticking force's direction with every toe that
  starts to slide with it held (at the cone boundary the friction saturates in the direction it
  was pushing; Coulomb's exact onset direction, which maximises dissipation, was measured within
  1-4 degrees of it, at the same cost). The onset is admissible only if the toe then accelerates
  along sigma (force.py checks it). In mode ``slip0`` the friction direction is
  s = (u_t + ONSET_BLEND sigma(x)) / |u_t + ONSET_BLEND sigma(x)|, with sigma(x) recomputed at
  every state from the sticking solve: exactly sigma at rest, the toe's own velocity direction to
  within ONSET_BLEND / |u_t| (0.1 rad at ONSET_SPEED) once it moves, a smooth function of the
  state throughout. At |u_t| = ONSET_SPEED (2 mm/s) the toe takes the plain law (``slid_<leg>``:
  a guarded switch with saltation; the friction turns by at most 0.1 rad there); should it turn
  back against sigma, so that u_t + ONSET_BLEND sigma, the law's singular point, comes within
  ONSET_BLEND / 2 of zero, it is captured (``reverse_<leg>``), and the force level decides again. At the other toes' events (touchdowns excepted: their impact
  decides anew) a slip0 toe is moving, however slowly, so the force level lets it slide on along
  the direction its law gives at the event, or leave, but not stick (``_Event._continuing``). No impulse is involved: until Dec 22 2026 the onset was an impulsive
  "kick" to 2 mm/s along sigma, which through the two rear toes' nearly redundant sideways rows
  (Delassus singular value 2.45e-4, an effective mass of ~1750 kg) put 3-10 mJ into the robot and
  stopped the default run at its 6th hop; a toe sliding from rest now starts with zero slip
  speed and the friction's full value.
* **Return to stick (slip -> stick).** The slip speed reaching zero is two conditions in 3-D
  and the direction is undefined there. The rule: the toe is captured when its slip speed falls
  to STICK_SPEED (1 mm/s), by a plastic tangential impulse that stops it while every other toe
  keeps its constraint (the same impact law, this toe sticking; energy lost ~ 1/2 m_eff
  STICK_SPEED^2 ~ 1e-8 J, the impulse ~ m_eff STICK_SPEED ~ 1e-4 N s). Then the force level
  decides: stick if the sticking force is inside the cone, otherwise it slides on from rest by
  the onset rule. The guard |u_t|^2 - STICK_SPEED^2 is smooth and so is the capture impulse:
  the map through it is differentiable and its Jacobian is checked by finite differences.
  The same threshold holds after every event: a contact toe slower than STICK_SPEED is at rest
  for the force level, and the outcome's reset stops it exactly (a plastic impulse over the
  outcome's labelling: zero for toes already at rest; it only dissipates), whether it then
  sticks or slides from rest.
* **Several consistent outcomes: the stick preference** (:func:`robots.contact._core.stick_preferred`).
  Rigid Coulomb friction with several toes is not always unique (Painleve): after an event
  both "LB sticks" and "LB slides" can satisfy every condition, each with its own acceleration
  (or post-impact velocity). When the outcomes keep the same toes in contact and one keeps at
  rest every toe that any other keeps at rest, that one is taken: at an impact this is the
  stated law (stick if the sticking impulse is in the cone); at the force level it is the limit
  of a stiff tangential compliance (a resting toe loads its tangential spring and slides only
  once that force reaches the cone, so a consistent stick persists; the compliant ground and
  MuJoCo's soft friction both behave so). The branch name ends in ``stick-preferred``, and
  the reports count such events (``contact.stick_preferred_events``). Outcomes that differ in
  which toes leave, or whose sticking sets are not nested, remain undefined.
* **Slip direction while sliding**: s = u_t / sqrt(|u_t|^2 + SLIP_REGULARISATION^2), exact
  Coulomb to (1e-7 / 1e-4)^2 = 1e-6 relative above the onset speed; the regularisation only
  keeps the vector field finite should a slip speed pass through zero.

* **Every outcome's reset state is a state after a reset** (``_Event._settle``). The reset stops
  the toes at rest (slower than STICK_SPEED, but not exactly) whether they stick or slide from
  rest; the impulse moves the slipping toes' tangential velocities and the controller's torques,
  so the force level picks the consistent set again at the reset state, over the same toes. The outcome is the fixed point of "reset, then force level": a slipping toe left at
  rest is captured or slides on from rest, a sticking toe pushed out of its cone slides (a
  coupled onset: every onset toe along its sticking force with all of them sticking, the rule
  of robots.contact.force, which also covers several toes found sliding from rest at once), a
  toe that would be pulled leaves. Measured before this rule (Dec 22 2026, with the onset kick
  of that time): a slipping toe a kick left below STICK_SPEED could never be captured (its guard |u_t|^2 - STICK_SPEED^2 starts
  on its firing side) and slowed into the slip direction's regularisation, a viscous law of time
  constant ~1e-10 s (stalls of 200000 steps of 2e-10 s at mu = 1.0, 1.5 and on the pushed mu = 3
  orbit), and sticking toes a kick pushed to 1.003-1.035 of their cones stopped the runs at mu =
  0.8 and 1.5. A cycle of outcomes, no fixed point in a few passes, or a reset that would change
  the kinetic energy by more than SETTLE_ENERGY_MAX (nearly redundant contact rows: two toes at
  almost the same place in the sagittal projection, whose sideways rows the trunk ties together)
  is a named failure.
* **A toe at the ground rising slower than GRAZING_SPEED** (10 um/s) is still at the ground: it
  is a force-level candidate after an impact and joins the impact of a toe landing with it.

What is not covered: impacts or force levels with no consistent outcome or several that the
stick preference does not decide, and the named failures of the settlement above; they stop the
simulation with a named failure (OutcomeUndefined) rather than guess.

Mode names: ``"<contact toes>/<stance legs>"``, a contact toe written ``LEG:stick`` or
``LEG:slip`` (``"LF:stick+RB:slip/LF+RB"``), ``air`` / ``swing`` for empty sets and ``flight``
when both are empty. :func:`robots.minitaur.modes.mode_sets` reads them.
"""
from __future__ import annotations

import itertools
import re
from typing import Mapping, Sequence

import casadi as ca
import numpy as np

from robots.contact._core import stick_preferred
from robots.contact.force import contact_forces
from robots.contact.impact import touchdown_impact
from robots.minitaur import casadi_dynamics as cd
from robots.minitaur.pinocchio_model import leg_indices, toe_frame_ids
from stability.system import FALLING, RISING, Guard, HybridSystem, Mode, OutcomeUndefined, Variable

STICK, SLIP, SLIP0 = "stick", "slip", "slip0"
STICK_SPEED = 1.0e-3          #: m/s, a slipping toe this slow is captured; slower toes are at rest
ONSET_SPEED = 2.0e-3          #: m/s, a toe sliding from rest (slip0) takes the plain slip law this fast
ONSET_BLEND = 2.0e-4          #: m/s, epsilon of the slip-from-rest direction (u_t + epsilon sigma) / |.|
SLIP_REGULARISATION = 1.0e-7  #: m/s, eta of the slip direction u_t / sqrt(|u_t|^2 + eta^2)
IMPACT_REST_SPEED = 1.0e-5    #: m/s, a toe sliding into an impact slower than this: outcome undefined
#: m/s, a toe at the ground leaving slower than this is a force-level candidate, and one this slow
#: at the ground lands with the toe that touches down (measured: 1e-8 let two sliding toes at
#: z = 0 rising at 0.3 and 0.6 um/s, their free acceleration downwards, re-fire their touchdowns
#: in turn, 800 identity events at t = 1.0963 s, mu = 1.0)
GRAZING_SPEED = 1e-5
TOGETHER_GAP = 1e-9           #: m, an air toe this close to the ground lands with the one that touches down
SOLVE_TOL = 1e-9              #: relative tolerance of the impact and force-level consistency checks
#: J, the largest kinetic-energy change of an outcome's stop impulses (they stop toes slower than
#: STICK_SPEED; plastic, so they only dissipate, ~1e-8 J nominally). Set when the onset was still a
#: kick (0.5-10 mJ through the rear toes' nearly redundant sideways rows, 4.9 J on the tripedal
#: fore-aft gait); it now names a stop that would take out more than a trace of the motion.
SETTLE_ENERGY_MAX = 1e-2
#: Marks a branch whose outcome the stick preference chose among several consistent ones.
PREFERRED = "stick-preferred"


# ----------------------------------------------------------------------------------------------
# Mode names


def mode_name(labels: Mapping[str, str], stance: Sequence[str], legs: Sequence[str]) -> str:
    """The mode of contact ``labels`` (leg -> stick/slip; absent legs fly) and controller
    ``stance`` legs, both written in model leg order."""
    contact = "+".join(f"{leg}:{labels[leg]}" for leg in legs if leg in labels)
    stance = "+".join(leg for leg in legs if leg in stance)
    if not contact and not stance:
        return "flight"
    return f"{contact or 'air'}/{stance or 'swing'}"


def mode_labels(name: str) -> tuple[dict[str, str], tuple[str, ...]]:
    """(leg -> stick/slip of the toes in contact, controller stance legs) of a mode name."""
    if name == "flight":
        return {}, ()
    contact, stance = name.split("/")
    labels = {} if contact == "air" else dict(tok.split(":") for tok in contact.split("+"))
    return labels, (() if stance == "swing" else tuple(stance.split("+")))


# ----------------------------------------------------------------------------------------------
# Symbolic pieces (the robot h: a MinitaurRobot)


def _split(labels):
    """(sticking toes, sliding toes: slip and slip0)."""
    return (tuple(l for l, s in labels.items() if s == STICK),
            tuple(l for l, s in labels.items() if s in (SLIP, SLIP0)))


def _from_rest(labels):
    return tuple(l for l, s in labels.items() if s == SLIP0)


def _coulomb_function(h, stick, slip, biased=()):
    key = ("coulomb", tuple(sorted(stick)), tuple(sorted(slip))) + ((tuple(sorted(biased)),) if biased else ())
    return h._cached(key, lambda: cd.coulomb_dynamics_function(h.pin_model, stick, slip, solver=_solver(h, stick),
                                                               biased_legs=biased))


def onset_directions(h, x, p, labels: Mapping[str, str], stance, ctrl=None):
    """{leg: sigma} of the toes sliding from rest (``slip0``): sigma = -lambda_t,stick / |lambda_t,stick|,
    the unit direction against each one's sticking force in the labelling where all of them stick
    (the coupled onset rule of robots.contact.force), the other toes as labelled."""
    q, v = h.split(x)
    ctrl = ctrl if ctrl is not None else h.controller(q, v, stance, p)
    rest = _from_rest(labels)
    held = {l: (STICK if l in rest else s) for l, s in labels.items()}
    stick, slip = _split(held)
    _, lam, _ = _coulomb_function(h, stick, slip)(q, v, ctrl.tau, h.parameter(p, "friction"), SLIP_REGULARISATION)
    contact = _contact_legs(h, held)
    out = {}
    for leg in rest:
        j = contact.index(leg)
        lt = lam[3 * j:3 * j + 2]
        out[leg] = -lt / ca.sqrt(ca.sumsqr(lt))
    return out


def dynamics(h, x, p, labels: Mapping[str, str], stance):
    """(a, lambda (3 per contact toe, model order, world), controller output) of a labelling."""
    q, v = h.split(x)
    ctrl = h.controller(q, v, stance, p)
    stick, slip = _split(labels)
    rest = [l for l in h.legs if labels.get(l) == SLIP0]
    args = [q, v, ctrl.tau, h.parameter(p, "friction"), SLIP_REGULARISATION]
    if rest:
        sigma = onset_directions(h, x, p, labels, stance, ctrl)
        args.append(ca.vertcat(*[ONSET_BLEND * sigma[l] for l in rest]))
    a, lam, _ = _coulomb_function(h, stick, slip, tuple(rest))(*args)
    return a, lam, ctrl


def _solver(h, stick):
    return h.contact_solver(stick) if stick else "auto"


def vector_field(h, x, p, labels, stance):
    q, v = h.split(x)
    return ca.vertcat(h.configuration_rate(q, v), dynamics(h, x, p, labels, stance)[0])


def vector_field_jacobians(h, x, p, labels, stance):
    """(df/dx, df/dp) of :func:`vector_field` by implicit differentiation of the equations of
    motion (:mod:`robots.minitaur.derivatives`)."""
    from robots.minitaur import derivatives
    a, lam, ctrl = dynamics(h, x, p, labels, stance)
    stick, slip = _split(labels)
    return derivatives.vector_field_jacobians(h, x, p, a, lam, ctrl.tau, stick=stick, slip=slip,
                                              eta=SLIP_REGULARISATION)


def _contact_legs(h, labels):
    return [leg for leg in h.legs if leg in labels]


POST_NEWTON_STEPS = 4  #: unrolled Newton steps of the post-impact slip angles (from the event's root)


def _post_functions(h, stick, slide, slide0, post):
    """(x, p, phi) -> (residual, its phi-Jacobian, v+) of the post-impact rule: the slip angles
    phi of the ``post`` toes solve s(phi) x u_t+(phi) = 0 (s along the toe's post-impact slip)."""
    def build():
        xs, ps = ca.SX.sym("x", h.nq + h.nv), ca.SX.sym("p", len(h.parameters))
        phi = ca.SX.sym("phi", len(post))
        fixed = {leg: ca.vertcat(ca.cos(phi[j]), ca.sin(phi[j])) for j, leg in enumerate(post)}
        v_plus, imp = _impact_solve(h, xs, ps, stick, slide, slide0, fixed=fixed)
        q = xs[:h.nq]
        _, u = h.toe_state(q, v_plus, list(post))
        res = ca.vertcat(*[ca.cos(phi[j]) * u[1, j] - ca.sin(phi[j]) * u[0, j] for j in range(len(post))])
        return ca.Function("post_rule", [xs, ps, phi], [res, ca.jacobian(res, phi), v_plus, imp])
    return h._cached(("coulomb_post", stick, slide, slide0, post), build)


def _impact(h, x, p, stick, slide, slide0=(), post=None):
    """x with the post-impact velocity of the labelling: toes of ``stick`` end at rest, toes of
    ``slide`` and ``slide0`` end with zero normal speed and take -mu P_n s: s the regularised
    pre-impact tangential velocity (``slide``) or, for toes at rest before the impact
    (``slide0``), s = -P_t,stick / |P_t,stick| of the same labelling with those toes sticking
    (the rules of robots.contact.impact, slip_rule="pre")."""
    return ca.vertcat(h.split(x)[0], _impact_solve(h, x, p, stick, slide, slide0, post=post)[0])


def _impact_solve(h, x, p, stick, slide, slide0=(), fixed=None, post=None):
    """(v+, impulses (3 per impacting toe, model order, world)) of :func:`_impact`. ``fixed``:
    leg -> given slip direction; ``post``: leg -> the slip angle [rad] of the post-impact rule
    at the event (Pinocchio's NCP law): the angles are then POST_NEWTON_STEPS Newton steps from
    it on s x u_t+ = 0, an explicit function of the state whose value and derivatives converge
    quadratically to those of the implicit rule (the implicit-function derivative) nearby."""
    if post:
        legs_post = tuple(l for l in h.legs if l in post)
        fn = _post_functions(h, tuple(stick), tuple(slide), tuple(slide0), legs_post)
        phi = ca.DM([post[l] for l in legs_post])
        for _ in range(POST_NEWTON_STEPS):
            res, jac, _, _ = fn(x, p, phi)
            phi = phi - ca.solve(jac, res)
        _, _, v_plus, imp = fn(x, p, phi)
        return v_plus, imp
    fixed = fixed or {}
    q, v = h.split(x)
    tree = cd.joint_tree(h.pin_model)
    kin = cd.point_kinematics_sx(tree, cd._point_frames(h.pin_model, toe_frame_ids(h.pin_model, list(h.legs))), q, v)
    mass = cd.crba_sx(tree, q)
    mu = h.parameter(p, "friction")
    dirs = {}
    if slide0:
        _, aux = _impact_solve(h, x, p, tuple(stick) + tuple(slide0), slide)
        legs_aux = [l for l in h.legs if l in stick or l in slide or l in slide0]
        for leg in slide0:
            j = legs_aux.index(leg)
            pt = aux[3 * j:3 * j + 2]
            dirs[leg] = -pt / ca.sqrt(ca.sumsqr(pt))
    legs = [l for l in h.legs if l in stick or l in slide or l in slide0 or l in fixed]
    dirs.update(fixed)
    rows_c, rows_f = [], []
    for leg in legs:
        _, vel, jac, _ = kin[h.legs.index(leg)]
        if leg in stick:
            rows_c.append(jac); rows_f.append(jac)
            continue
        if leg in slide:
            dirs[leg] = cd._slip_direction(vel[0:2], SLIP_REGULARISATION)
        sd = dirs[leg]
        rows_c.append(jac[2, :])
        rows_f.append(jac[2, :] - mu * (sd[0] * jac[0, :] + sd[1] * jac[1, :]))
    A, W = ca.vertcat(*rows_c), ca.vertcat(*rows_f)
    minv_wt = cd.sp.ldl_solve(mass, W.T)
    stick_only = len(legs) == len(stick)
    if stick and _solver(h, tuple(stick)) == "proximal":   # redundant sticking rows: min-norm
        reduced = cd._delassus_solve(A @ minv_wt, -(A @ v), True, 1e-10, 16)
    elif stick_only:
        reduced = cd.sp.ldl_solve(A @ minv_wt, -(A @ v))
    else:
        reduced = ca.solve(A @ minv_wt, -(A @ v))
    impulses, i = [], 0
    for leg in legs:
        if leg in stick:
            impulses.append(reduced[i:i + 3]); i += 3
        else:
            sd = dirs[leg]
            impulses.append(ca.vertcat(-mu * sd[0] * reduced[i], -mu * sd[1] * reduced[i], reduced[i])); i += 1
    return v + minv_wt @ reduced, ca.vertcat(*impulses)


def _capture(h, x, p, labels, leg):
    """The slip -> stick capture impulse of ``leg`` (plastic: the toe stops, sticking toes stay,
    slipping toes keep zero normal speed and take friction along their slip)."""
    stick, slip = _split(labels)
    return _impact(h, x, p, tuple(stick) + (leg,), tuple(l for l in slip if l != leg))


# ----------------------------------------------------------------------------------------------
# The numeric choice at an event


def _terms(h, stance):
    """Numeric (x, p) -> (M, b, tau, J (3n x nv, all toes, world), drift (3n), toe positions
    (3n), toe velocities (3n)) under the controller in ``stance``."""
    def build():
        model = h.pin_model
        tree = cd.joint_tree(model)
        x, p = ca.SX.sym("x", h.nq + h.nv), ca.SX.sym("p", len(h.parameters))
        q, v = h.split(x)
        ctrl = h.controller(q, v, stance, p)
        kin = cd.point_kinematics_sx(tree, cd._point_frames(model, toe_frame_ids(model, list(h.legs))), q, v)
        return ca.Function("coulomb_terms", [x, p], [
            cd.crba_sx(tree, q), cd.rnea_sx(tree, q, v, ca.SX.zeros(h.nv, 1)), ctrl.tau,
            ca.vertcat(*[k[2] for k in kin]), ca.vertcat(*[k[3] for k in kin]),
            ca.vertcat(*[k[0] for k in kin]), ca.vertcat(*[k[1] for k in kin])])
    fn = h._cached(("coulomb_terms", tuple(stance)), build)

    def call(x, p):
        return [np.asarray(o, dtype=float) for o in fn(x, p)]
    return call


def _rows(J, legs_all, legs, axis):
    return np.vstack([J[3 * legs_all.index(l) + axis] for l in legs]) if legs else np.zeros((0, J.shape[1]))


def _tangential(J, legs_all, legs):
    return np.vstack([J[3 * legs_all.index(l) + k] for l in legs for k in (0, 1)]) if legs else np.zeros((0, J.shape[1]))


def force_level(h, x, p, candidates, stance, where: str, slide_only=(), directions=None) -> tuple[dict[str, str], bool]:
    """(labels, preferred): the consistent contact set at state x among the toes ``candidates``
    (on the ground with zero normal speed), leg -> stick/slip for the toes that stay (the others
    leave); ``preferred`` when several distinct accelerations were consistent and the stick
    preference (:func:`robots.contact._core.stick_preferred`) picked one. Toes of ``slide_only``
    (their stick -> slip guard fired) may slide or leave, not stick; toes of ``directions``
    ({leg: unit 2-vector}, toes sliding from rest) slide along theirs or leave, whatever their
    speed. Raises OutcomeUndefined (Painleve: none, or several that the preference does not decide)."""
    if not candidates:
        return {}, False
    M, b, tau, J, drift, _, vel = _terms(h, stance)(x, p)
    legs = list(h.legs)
    cand = [l for l in legs if l in candidates]
    v = np.asarray(x[h.nq:], dtype=float)
    d = drift.reshape(-1)
    res = contact_forces(M, b.reshape(-1), tau.reshape(-1), _rows(J, legs, cand, 2), _tangential(J, legs, cand),
                         np.array([d[3 * legs.index(l) + 2] for l in cand]),
                         np.array([d[3 * legs.index(l) + k] for l in cand for k in (0, 1)]),
                         v, float(h.parameter(p, "friction")), slip_speed_tol=STICK_SPEED, tol=SOLVE_TOL,
                         slide_only=tuple(cand.index(l) for l in slide_only if l in cand),
                         slide_directions={cand.index(l): d for l, d in (directions or {}).items() if l in cand})
    labels, preferred = res.labels, False
    if res.kind == "non_unique" and (j := stick_preferred(res.solutions)) is not None:
        labels, preferred = res.solutions[j].labels, True
    elif res.kind != "unique":
        detail = ("no labelling is consistent (Painleve inconsistency)" if res.kind == "inconsistent" else
                  f"{len(res.solutions)} distinct consistent accelerations "
                  f"({[s.labels for s in res.solutions]}) that the stick preference does not decide")
        raise OutcomeUndefined(f"force level after {where} over {cand}: {detail}")
    return {leg: (STICK if lab == "stick" else SLIP) for leg, lab in zip(cand, labels) if lab != "leave"}, preferred


def _resting_slides(h, x, p, labels, stance):
    """Toes labelled slip whose tangential speed is at rest (they start to slide from rest)."""
    vel = _terms(h, stance)(x, p)[6].reshape(-1)
    legs = list(h.legs)
    return tuple(l for l in legs if labels.get(l) == SLIP
                 and np.hypot(vel[3 * legs.index(l)], vel[3 * legs.index(l) + 1]) <= STICK_SPEED)


def _numeric_reset(h, key, build):
    def make():
        x, p = ca.SX.sym("x", h.nq + h.nv), ca.SX.sym("p", len(h.parameters))
        return ca.Function("coulomb_reset", [x, p], [build(x, p)])
    fn = h._cached(("coulomb_reset", key), make)
    return lambda x, p: np.asarray(fn(x, p), dtype=float).reshape(-1)


def _slip_directions(h, x, p, labels, stance, legs):
    """{leg: the unit slip direction s} of sliding toes ``legs`` in the mode (``labels``,
    ``stance``) at x, read from the mode's friction force lambda_t = -mu lambda_n s."""
    lam = _numeric_forces(h, labels, stance)(x, p)
    contact = _contact_legs(h, labels)
    return {l: -lam[contact.index(l), :2] / np.hypot(*lam[contact.index(l), :2]) for l in legs}


def _numeric_forces(h, labels, stance):
    """Numeric (x, p) -> the contact forces [N] of the mode (``labels``, ``stance``), one row
    (x, y, z; world; on the robot) per contact toe in model leg order."""
    def make():
        xs, ps = ca.SX.sym("x", h.nq + h.nv), ca.SX.sym("p", len(h.parameters))
        return ca.Function("coulomb_forces", [xs, ps], [dynamics(h, xs, ps, labels, stance)[1]])
    fn = h._cached(("coulomb_forces", mode_name(labels, stance, h.legs)), make)
    return lambda x, p: np.asarray(fn(x, p), dtype=float).reshape(-1, 3)


def _violations(h, x, p, labels, stance) -> list[tuple[str, str, float]]:
    """(leg, "pulled" | "outside", value) of each contact toe whose force in the mode (``labels``,
    ``stance``) at state x breaks its label, to SOLVE_TOL of the weight: a normal force [N] below
    zero, or a sticking toe outside its cone (value |F_t| / (mu F_n)); model leg order."""
    lam = _numeric_forces(h, labels, stance)(x, p)
    mu = float(h.parameter(p, "friction"))
    tol = SOLVE_TOL * h.params.total_mass_kg * h.params.gravity_m_s2
    out = []
    for j, leg in enumerate(_contact_legs(h, labels)):
        if lam[j, 2] < -tol:
            out.append((leg, "pulled", float(lam[j, 2])))
        elif labels[leg] == STICK and np.hypot(lam[j, 0], lam[j, 1]) > mu * lam[j, 2] + tol:
            out.append((leg, "outside", float(np.hypot(lam[j, 0], lam[j, 1]) / (mu * lam[j, 2]))))
    return out


def _impact_code(labels_by_leg):
    return ",".join(f"{leg}={lab}" for leg, lab in labels_by_leg)


def _parse_branch(name):
    """(parent, impact labels or None, next mode, onset legs) of a branch name
    ``"<parent> [LF=stick,RB=slide] -> <mode> onset LB+RB"`` (bracket and onset optional)."""
    m = re.fullmatch(r"(\S+)(?: \[([^\]]*)\])? -> (\S+)(?: onset (\S+))?(?: " + PREFERRED + ")?", name)
    if m is None:
        raise KeyError(f"not a coulomb branch name: {name!r}")
    impact = None if m.group(2) is None else [tuple(t.split("=")) for t in m.group(2).split(",") if t]
    return m.group(1), impact, m.group(3), (tuple(m.group(4).split("+")) if m.group(4) else ())


class _Event:
    """One contact guard of a mode: its function, its base reset and the numeric choice."""

    def __init__(self, h, name, labels, stance, kind, leg, function, direction):
        self.h, self.name, self.labels, self.stance = h, name, dict(labels), tuple(stance)
        self.kind, self.leg, self.function, self.direction = kind, leg, function, direction
        self.mode = mode_name(labels, stance, h.legs)

    def next_stance(self):
        if self.kind == "stance":
            return tuple(l for l in self.h.legs if l in self.stance or l == self.leg)
        if self.kind == "swing":
            return tuple(l for l in self.stance if l != self.leg)
        return self.stance

    def base_reset(self, impact):
        """The symbolic reset of the event itself (the impact, the capture), for the impact labelling ``impact``."""
        h, labels, leg = self.h, self.labels, self.leg
        if self.kind == "touchdown":
            stick = tuple(l for l, lab in impact if lab == "stick")
            slide = tuple(l for l, lab in impact if lab == "slide")
            slide0 = tuple(l for l, lab in impact if lab == "slide0")
            post = {l: float(lab.split(":")[1]) for l, lab in impact if lab.startswith("post:")}
            if not stick and not slide and not slide0 and not post:
                return lambda x, p: x
            return lambda x, p: _impact(h, x, p, stick, slide, slide0, post)
        if self.kind in ("stick", "reverse"):
            return lambda x, p: _capture(h, x, p, labels, leg)
        return lambda x, p: x

    def base_labels(self, impact):
        """The contact labels right after the base reset (the onset toe slips, the captured toe
        sticks, the leaving toe flies); for a touchdown, the impact's stick/slide toes. The force
        level decides from them; :meth:`_refined` writes its slides as slip or slip0."""
        labels = dict(self.labels)
        if self.kind == "touchdown":
            return {l: (STICK if lab == "stick" else SLIP) for l, lab in impact if lab != "leave"}
        if self.kind == "liftoff":
            labels.pop(self.leg)
        elif self.kind in ("slip", "slid"):
            labels[self.leg] = SLIP
        elif self.kind in ("stick", "reverse"):
            labels[self.leg] = STICK
        return labels

    def _slide_only(self):
        """The toe whose stick -> slip guard fired may not stick again at the event (the guard's
        crossing, not the force level at the cone boundary, decides)."""
        return (self.leg,) if self.kind == "slip" else ()

    def _continuing(self, x, p):
        """{leg: slip direction} of the toes sliding from rest (slip0) that this event leaves
        sliding by their law: at every event but a touchdown (whose impact decides anew) and
        except the event's own toe, a slip0 toe is moving, however slowly, so it cannot stick
        without an impulse (its capture and reverse guards give that); it slides on along the
        direction its law gives at the event in the mode before it (read from that mode's
        friction force), or leaves. Treating such a toe as at rest instead (slower than
        STICK_SPEED) stopped it at the neighbour's event and started it again from rest (measured
        Dec 22 2026: the two rear toes took turns, 713 stick-preferred events in 0.3 s at mu = 1.0,
        and Painleve inconsistencies at mu 0.6 and 3.0)."""
        if self.kind == "touchdown":
            return {}
        legs = [l for l in _contact_legs(self.h, self.labels) if self.labels[l] == SLIP0
                and not (l == self.leg and self.kind in ("slid", "reverse", "stick", "liftoff"))]
        if not legs:
            return {}
        return _slip_directions(self.h, x, p, self.labels, self.stance, legs)

    def _outcome_directions(self, x, p, labels, stance, directions):
        """The continuing slip0 toes' ``directions`` as the outcome mode (``labels``, ``stance``)
        gives them at x, or None if it gives the same (their sigma comes from the sticking solve of
        the outcome's own labelling, which may differ from the mode before the event; measured:
        judged with the old directions, a sticking toe ended 3 % outside its cone); the force
        level then judges the outcome again with the new ones."""
        legs = [l for l in directions if labels.get(l) in (SLIP, SLIP0)]   # slip: an impulse sped it up
        if not legs:
            return None
        new = {**directions, **_slip_directions(self.h, x, p, labels, stance, legs)}
        return new if any(np.abs(new[l] - directions[l]).max() > 1e-12 for l in legs) else None

    def _refined(self, x, p, labels, stance, continuing):
        """(labels with slip0, onset toes) from the force level's stick/slip ``labels`` at x: a
        sliding toe at rest (slower than STICK_SPEED) starts to slide from rest (an onset: the reset
        stops it, then it slides by the slip0 law); one that slid from rest before the event and is
        still slower than ONSET_SPEED goes on by it (the toe of a ``slid`` event leaves it);
        every other sliding toe slips."""
        onsets = tuple(l for l in _resting_slides(self.h, x, p, labels, stance) if l not in continuing)
        vel = _terms(self.h, stance)(x, p)[6].reshape(-1)
        legs = list(self.h.legs)
        out = {}
        for leg, lab in labels.items():
            slow = np.hypot(vel[3 * legs.index(leg)], vel[3 * legs.index(leg) + 1]) < ONSET_SPEED
            if lab == SLIP and (leg in onsets or (slow and (leg in continuing or (
                    self.labels.get(leg) == SLIP0 and not (self.kind == "slid" and leg == self.leg))))):
                lab = SLIP0
            out[leg] = lab
        return out, onsets

    def choose(self, x, p) -> str:
        h = self.h
        impact, impact_preferred = None, False
        if self.kind == "touchdown":
            impact, impact_preferred = self._solve_impact(x, p)
        base_key = (self.mode, self.name, None if impact is None else tuple(impact))
        x1 = _numeric_reset(h, ("base",) + base_key, self.base_reset(impact))(x, p)
        candidates = tuple(self.base_labels(impact))
        if impact is not None:
            # a toe the impact leaves at zero normal speed (it landed grazing, or took no impulse)
            # is still at the ground: the force level decides whether it stays (else the
            # touchdown fires again at once, and again: a Zeno chatter, measured)
            vel = _terms(h, self.stance)(x1, p)[6].reshape(-1)
            candidates += tuple(l for l, lab in impact if lab == "leave"
                                and abs(vel[3 * h.legs.index(l) + 2]) <= GRAZING_SPEED)
        where = f"{self.mode}.{self.name}"
        stance = self.next_stance()
        directions = self._continuing(x, p)
        labels, preferred = force_level(h, x1, p, candidates, stance, where, self._slide_only(), directions)
        preferred = preferred or impact_preferred
        # toes that start to slide from rest (one or several: force.py's onset rule couples them,
        # each sliding along its sticking force with every onset toe sticking, as the slip0 law does)
        labels, onsets = self._refined(x1, p, labels, stance, directions)
        def branch_name(labels, onsets, preferred):
            name = self.name + ("" if impact is None else f" [{_impact_code(impact)}]")
            name += f" -> {mode_name(labels, stance, h.legs)}"
            name += f" onset {'+'.join(onsets)}" if onsets else ""
            return name + (f" {PREFERRED}" if preferred else "")

        if not labels:
            return branch_name(labels, onsets, preferred)
        return self._settle(x, x1, p, labels, onsets, stance, branch_name, preferred, directions)

    def _settle(self, x, x1, p, labels, onsets, stance, branch_name, preferred, directions):
        """The branch name whose reset state the force level confirms. The reset stops the toes
        at rest (exactly, a plastic impulse: zero for toes already at rest), whether they stick or
        start to slide from rest; the impulse moves the velocity of the slipping toes (it keeps only
        their normal rows) and the controller's torques through its damping terms (measured:
        stopping RB at 0.3 mm/s after an impact left LF sliding at 0.73 mm/s). So the reset state
        is itself a state after a reset, and the force level picks its consistent contact set
        again (the module's rule, over the same toes: a slipping toe left at rest is captured or
        slides on from rest, a sticking toe pushed out of its cone slides, a toe that would be
        pulled leaves; the set is solved, not patched a toe at a time). The outcome is the fixed
        point of "reset, then force level": where the force level at the reset state returns the
        labels it was reset with and the same toes sliding from rest. A cycle between outcomes,
        or no fixed point in a few passes, is named; so is a reset that would change the kinetic
        energy by more than SETTLE_ENERGY_MAX (its impulses stop toes slower than 1 mm/s, ~1e-8 J;
        when the onset was a kick, through nearly redundant rows it reached 1.4 J on the tripedal
        fore-aft gait at mu = 3)."""
        h = self.h
        M = _terms(h, stance)(x1, p)[0]      # the resets change velocities only: one mass matrix
        energy = lambda xx: 0.5 * float(xx[h.nq:] @ M @ xx[h.nq:])
        e1 = energy(x1)
        where = f"{self.mode}.{self.name}"
        reset = lambda name: _numeric_reset(h, ("branch", self.mode, name), self.branch(name).reset)(x, p)
        name = branch_name(labels, onsets, preferred)
        seen = [name]
        for _ in range(3 * len(h.legs)):
            after = reset(name)
            if abs(energy(after) - e1) > SETTLE_ENERGY_MAX:
                raise OutcomeUndefined(f"{where}: the reset of {name!r} would change the kinetic energy by "
                                       f"{energy(after) - e1:.3g} J (its stop impulses should be ~1e-8 J; "
                                       f"nearly redundant contact rows)")
            new, again = force_level(h, after, p, tuple(labels), stance, f"the reset of {where}",
                                     self._slide_only(), directions)
            new, rest = self._refined(after, p, new, stance, directions)
            turned = self._outcome_directions(after, p, new, stance, directions)
            if turned is not None:
                directions = turned
            if new == labels and rest == onsets:
                if turned is None:
                    return name
                continue     # the same outcome, judged again with its own slip0 directions
            onsets = rest
            labels, preferred = new, preferred or again
            name = branch_name(labels, onsets, preferred)
            if name in seen:
                raise OutcomeUndefined(f"{where}: the outcomes {seen[seen.index(name):]} follow each other "
                                       f"at the reset state (reset, force level, reset...): none is consistent")
            seen.append(name)
        raise OutcomeUndefined(f"{where}: no outcome whose reset state the force level confirms after "
                               f"{len(seen)} passes ({seen[-3:]})")

    def _solve_impact(self, x, p):
        h = self.h
        M, _, _, J, _, pos, vel = _terms(h, self.stance)(x, p)
        legs = list(h.legs)
        z, vz = pos.reshape(-1)[2::3], vel.reshape(-1)[2::3]
        # toes landing at the same instant (coplanar toes dropped together) impact together:
        # a frictional impact of a set is not the composition of its toes' impacts
        cand = [l for i, l in enumerate(legs) if l in self.labels or l == self.leg
                or (abs(z[i]) <= TOGETHER_GAP and vz[i] <= GRAZING_SPEED)]
        v = np.asarray(x[h.nq:], dtype=float)
        res = touchdown_impact(M, _rows(J, legs, cand, 2), _tangential(J, legs, cand), v,
                               float(h.parameter(p, "friction")), slip_speed_tol=IMPACT_REST_SPEED,
                               tol=SOLVE_TOL, slip_rule="pre")
        where = f"{self.mode}.{self.name}"
        along_stick = False
        if res.kind == "none":
            # no labelling consistent with the pre-impact slip direction (measured: about one
            # touchdown in three of the light landing toe, robots.contact.impact): every sliding
            # toe slides along its sticking impulse (the zero-speed rule for all toes)
            res = touchdown_impact(M, _rows(J, legs, cand, 2), _tangential(J, legs, cand), v,
                                   float(h.parameter(p, "friction")), slip_speed_tol=IMPACT_REST_SPEED,
                                   tol=SOLVE_TOL, slip_rule="mixed")
            along_stick = True
        if res.kind == "none":
            # last: Coulomb's maximal dissipation on the post-impact slip (Pinocchio's NCP law)
            res = touchdown_impact(M, _rows(J, legs, cand, 2), _tangential(J, legs, cand), v,
                                   float(h.parameter(p, "friction")), slip_speed_tol=IMPACT_REST_SPEED,
                                   tol=SOLVE_TOL, slip_rule="post")
            if res.kind == "multiple":
                raise OutcomeUndefined(f"{where}: {len(res.solutions)} distinct post-impact velocities over {cand} "
                                       f"under the post-impact slip rule ({[s.labels for s in res.solutions]})")
            if res.kind == "unique":
                dirs = res.solutions[0].slip_directions
                return [(l, f"post:{float(np.arctan2(dirs[i][1], dirs[i][0])):.17g}" if lab == "slide" else lab)
                        for i, (l, lab) in enumerate(zip(cand, res.labels))], False
        if res.kind == "none":
            raise OutcomeUndefined(f"{where}: no impact over {cand} is consistent with the stated law "
                                   f"(sliding along the pre-impact velocity, along the sticking impulse, "
                                   f"or against the post-impact slip)")
        chosen, preferred = (res.solutions[0] if res.kind == "unique" else None), False
        if res.kind != "unique" and (j := stick_preferred(res.solutions)) is not None:
            chosen, preferred = res.solutions[j], True
        if chosen is None:
            raise OutcomeUndefined(f"{where}: {len(res.solutions)} distinct post-impact velocities over {cand} "
                                   f"({[s.labels for s in res.solutions]}) that the stick preference does not decide")
        u = vel.reshape(-1)
        out = []
        for i, (l, lab) in enumerate(zip(cand, chosen.labels)):
            j = legs.index(l)
            ut = u[3 * j:3 * j + 2]
            speed = float(np.hypot(*ut))
            if lab == "slide" and (speed <= IMPACT_REST_SPEED or (
                    along_stick and float(chosen.slip_directions[i] @ ut) < (1 - 1e-9) * speed)):
                lab = "slide0"   # slides along its sticking impulse (at rest before, or the fallback)
            out.append((l, lab))
        return out, preferred

    def branch(self, name) -> Guard:
        parent, impact, next_mode, onsets = _parse_branch(name)
        if parent != self.name:
            raise KeyError(f"branch {name!r} is not an outcome of {self.name!r}")
        h = self.h
        base = self.base_reset(impact)
        labels, _ = mode_labels(next_mode)
        pre = {l: (STICK if l in onsets else lab) for l, lab in labels.items()}
        stick, slip = _split(pre)

        def settle(x, p):
            # toes at rest (slower than STICK_SPEED) that stick, and those that start to slide
            # from rest, are stopped exactly (a plastic impulse: it only dissipates); the onset
            # toes then slide by the slip0 law (the module docstring's rules)
            x = base(x, p)
            if stick or slip:
                x = _impact(h, x, p, stick, slip)
            return x
        return Guard(name, self.function, self.direction, next_mode=next_mode, reset=settle)

    def guard(self) -> Guard:
        return Guard(self.name, self.function, self.direction, choose=self.choose, branch=self.branch)


def _guards(h, labels, stance):
    from robots.minitaur.modes import _failure_guards, touchdown_clearance
    legs = h.legs
    contact = _contact_legs(h, labels)
    on = h.parameter_names.index("stance_compression")
    events = []

    def lam(x, p):
        return dynamics(h, x, p, labels, stance)[1]

    for leg in legs:
        idx = leg_indices(h.pin_model, leg)
        rest = h.parameter_names.index(f"rest_length_{leg}")
        if leg in labels:
            j = contact.index(leg)
            events.append(_Event(h, f"liftoff_{leg}", labels, stance, "liftoff", leg,
                                 (lambda j: lambda x, p: lam(x, p)[3 * j + 2])(j), FALLING))
            if labels[leg] == STICK:
                def cone(x, p, j=j):
                    f = lam(x, p)
                    mu = h.parameter(p, "friction")
                    return mu**2 * f[3 * j + 2]**2 - f[3 * j]**2 - f[3 * j + 1]**2
                events.append(_Event(h, f"slip_{leg}", labels, stance, "slip", leg, cone, FALLING))
            else:
                def slow(x, p, leg=leg):
                    _, vel = h.toe_state(*h.split(x), [leg])
                    return vel[0]**2 + vel[1]**2 - STICK_SPEED**2
                events.append(_Event(h, f"stick_{leg}", labels, stance, "stick", leg, slow, FALLING))
            if labels[leg] == SLIP0:
                def fast(x, p, leg=leg):
                    _, vel = h.toe_state(*h.split(x), [leg])
                    return vel[0]**2 + vel[1]**2 - ONSET_SPEED**2
                def back(x, p, leg=leg):
                    _, vel = h.toe_state(*h.split(x), [leg])
                    sigma = onset_directions(h, x, p, labels, stance)[leg]
                    biased = vel[0:2] + ONSET_BLEND * sigma
                    return biased[0]**2 + biased[1]**2 - (0.5 * ONSET_BLEND)**2
                events.append(_Event(h, f"slid_{leg}", labels, stance, "slid", leg, fast, RISING))
                events.append(_Event(h, f"reverse_{leg}", labels, stance, "reverse", leg, back, FALLING))
        else:
            events.append(_Event(h, f"touchdown_{leg}", labels, stance, "touchdown", leg,
                                 (lambda leg: lambda x, p: touchdown_clearance(
                                     h, x, p, leg, vector_field(h, x, p, labels, stance)))(leg), FALLING))
        if leg in stance:
            events.append(_Event(h, f"swing_{leg}", labels, stance, "swing", leg,
                                 (lambda idx, rest: lambda x, p: x[idx.q_extension] - p[rest])(idx, rest), RISING))
        else:
            events.append(_Event(h, f"stance_{leg}", labels, stance, "stance", leg,
                                 (lambda idx, rest: lambda x, p: p[rest] - x[idx.q_extension] - p[on])(idx, rest),
                                 RISING))
    guards = [e.guard() for e in events] + _failure_guards(h)
    if not labels and not stance:
        guards.append(Guard("apex", lambda x, p: h.com_velocity(*h.split(x))[2], FALLING, next_mode="flight"))
    return tuple(guards)


def coulomb_hybrid_system(h) -> HybridSystem:
    """The robot's :class:`HybridSystem` on the rigid Coulomb ground: every (contact labelling,
    controller stance set) a mode (4^n 2^n: 512 for three legs; their functions are built when
    first visited). Modes with a toe sliding from rest keep CasADi's Jacobian of the vector field
    (its slip direction comes from a second contact solve, which the implicit route does not cover)."""
    from robots.minitaur import derivatives
    from robots.minitaur.modes import state_variables
    legs = h.legs
    subsets = [c for k in range(len(legs) + 1) for c in itertools.combinations(legs, k)]
    labellings = [dict(zip(legs, combo)) for combo in itertools.product((None, STICK, SLIP, SLIP0), repeat=len(legs))]
    modes = {}
    for raw in labellings:
        labels = {l: s for l, s in raw.items() if s is not None}
        for stance in subsets:
            name = mode_name(labels, stance, legs)
            jacobian = ((lambda lb, st: lambda x, p: vector_field_jacobians(h, x, p, lb, st))(labels, stance)
                        if derivatives.covered(h, _split(labels)[0]) and not _from_rest(labels) else None)
            modes[name] = Mode(name, (lambda lb, st: lambda x, p: vector_field(h, x, p, lb, st))(labels, stance),
                               _guards(h, labels, stance), jacobian=jacobian)
    return HybridSystem("minitaur", states=state_variables(h),
                        parameters=tuple(Variable(p.name, p.unit, p.description) for p in h.parameters), modes=modes,
                        fingerprint=h.fingerprint())


def event_impulses(h, event, p) -> list[tuple[str, np.ndarray]]:
    """(leg, impulse [N s], world) of each toe in a touchdown event's impact (empty otherwise)."""
    if not event.guard.startswith("touchdown_") or " [" not in event.guard:
        return []
    _, impact, _, _ = _parse_branch(event.guard)
    sets = {lab: tuple(l for l, b in impact if b == lab) for lab in ("stick", "slide", "slide0")}
    post = {l: float(b.split(":")[1]) for l, b in impact if b.startswith("post:")}
    if not any(sets.values()) and not post:
        return []
    def make():
        x, ps = ca.SX.sym("x", h.nq + h.nv), ca.SX.sym("p", len(h.parameters))
        return ca.Function("coulomb_impulses", [x, ps], [_impact_solve(h, x, ps, *sets.values(), post=post)[1]])
    fn = h.stored(("coulomb_impulses", tuple(impact)), make)
    imp = np.asarray(fn(event.state_before, p), dtype=float).reshape(-1, 3)
    return list(zip([l for l in h.legs if any(l in v for v in sets.values()) or l in post], imp))
