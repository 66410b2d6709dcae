"""The rigid Coulomb contact functions of robots.minitaur.casadi_dynamics against Pinocchio and NumPy.

``coulomb_dynamics_function(model, stick_legs, slip_legs)`` and
``coulomb_impulse_function(model, stick_legs, slide_legs)`` solve ONE labelling (every active toe
sticks, slips or flies): they do not choose the labels. So the checks here are algebraic, at random
states of the three-legged robot (``build_robot().pin_model``, legs LF, LB, RB; trunk anywhere in
any orientation, legs inside their reach; the toes need not be at the ground), for all 26
labellings with at least one contact toe, unless a test says otherwise:

* the defining equations with Pinocchio's own algorithms (pin.crba, pin.nle, pin.getFrameJacobian
  and pin.getFrameClassicalAcceleration / getFrameVelocity, LOCAL_WORLD_ALIGNED at the toe frames):
  Newton-Euler, the stick / slip constraints, the regularised friction law;
* the labelled solution against two NumPy solves: an independent full KKT solve written here, and
  the labelled Delassus solve of robots.contact (``DelassusProblem.solve``, shared by
  ``touchdown_impact`` and ``contact_forces``); and the public NumPy laws themselves
  (``touchdown_impact(slip_rule="pre")``, ``contact_forces``) at standing states where their chosen
  labelling is one these functions can express (no zero-speed slide);
* stick-only labellings against contact_dynamics_function / impulse_dynamics_function.

Legs are passed to the builders in REVERSE model order: outputs must still come in model order.

Tolerances. Residuals of the defining equations are round-off whatever the conditioning (the
solves are backward stable), relative to the size of the terms: TOL = 1e-10. Comparisons of the
solution itself with another solve can agree only to ~eps cond(D), D = A M^-1 W^T the reduced
(non-symmetric) Delassus matrix of the labelling: TOL where cond(D) <= 1e5, 1e-15 cond(D) beyond
(as tests/minitaur/test_dynamics.py).
"""
from __future__ import annotations

import functools
import importlib.util
import itertools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from robots.contact import LEAVE, SLIDE, STICK, contact_forces, touchdown_impact
from robots.contact._core import DelassusProblem, stack_rows, stack_vector
from robots.contact.pinocchio_terms import contact_terms
from robots.minitaur import casadi_dynamics as cd
from robots.minitaur import pinocchio_model as mm
from robots.minitaur.robot import build_robot

MODEL = build_robot().pin_model
LEGS = mm.active_legs(MODEL)
FRAMES = mm.toe_frame_ids(MODEL, LEGS)
NV = MODEL.nv
LWA = pin.LOCAL_WORLD_ALIGNED
TOL = 1e-10
ETA = 1e-3  # [m/s] default regularisation of the slip direction in these tests
FLY, STK, SLP = "fly", "stick", "slip"
LABELLINGS = [lab for lab in itertools.product((FLY, STK, SLP), repeat=len(LEGS)) if set(lab) != {FLY}]
N_STATES = 6  # per labelling

# The standing states of the NumPy contact-law tests (toes at z = 0, chosen toe velocities).
_spec = importlib.util.spec_from_file_location("_contact_states", Path(__file__).parents[1] / "contact" / "contact_states.py")
contact_states = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(contact_states)


# ----------------------------------------------------------------------------------------------
# Helpers


def rel_err(ours, ref) -> float:
    ours, ref = np.asarray(ours, dtype=float).ravel(), np.asarray(ref, dtype=float).ravel()
    return float(np.max(np.abs(ours - ref)) / max(np.max(np.abs(ref)), 1e-300))


def inf_norm(*arrays) -> float:
    return max(float(np.max(np.abs(np.asarray(a)))) if np.size(a) else 0.0 for a in arrays)


def random_state(rng):
    """Any trunk pose and velocity (uniformly random orientation); legs inside their reach."""
    q = pin.neutral(MODEL)
    q[:3] = rng.normal(0.0, 0.5, 3)
    quat = rng.normal(size=4)
    q[3:7] = quat / np.linalg.norm(quat)
    for leg in LEGS:
        idx = mm.leg_indices(MODEL, leg)
        q[idx.q_angle] = rng.uniform(-0.6, 0.6)
        q[idx.q_extension] = rng.uniform(0.12, 0.28)
    return q, rng.normal(0.0, 1.0, NV), rng.normal(0.0, 2.0, NV)


def states(seed, n=N_STATES):
    rng = np.random.default_rng(seed)
    return [random_state(rng) for _ in range(n)]


def split(lab):
    """(stick legs, slip legs, contact legs) of a labelling, each in model order."""
    return (
        tuple(leg for leg, x in zip(LEGS, lab) if x == STK),
        tuple(leg for leg, x in zip(LEGS, lab) if x == SLP),
        tuple(leg for leg, x in zip(LEGS, lab) if x != FLY),
    )


def name(lab) -> str:
    return " ".join(f"{leg}:{x}" for leg, x in zip(LEGS, lab))


@functools.lru_cache(maxsize=None)
def dynamics_fn(stick, slip, solver="auto"):
    return cd.coulomb_dynamics_function(MODEL, list(reversed(stick)), list(reversed(slip)), solver=solver)


@functools.lru_cache(maxsize=None)
def impulse_fn(stick, slide, solver="auto"):
    return cd.coulomb_impulse_function(MODEL, list(reversed(stick)), list(reversed(slide)), solver=solver)


def evaluate(function, *args):
    return [np.array(x, dtype=float).ravel() for x in function(*args)]


def blocks(vector, k):
    return np.asarray(vector).reshape(k, 3)


@dataclass
class Terms:
    """Pinocchio's M (symmetric), nle, and per active toe (model order, world axes): the linear
    Jacobian J (3 x nv), the drift Jdot v (classical acceleration at a = 0) and the velocity."""

    M: np.ndarray
    h: np.ndarray
    J: np.ndarray  # (k, 3, nv)
    drift: np.ndarray  # (k, 3)
    vel: np.ndarray  # (k, 3)


def pin_terms(data, q, v) -> Terms:
    mass = pin.crba(MODEL, data, q, pin.Convention.WORLD).copy()
    mass = np.triu(mass) + np.triu(mass, 1).T
    h = pin.nle(MODEL, data, q, v).copy()
    pin.computeJointJacobians(MODEL, data, q)
    pin.forwardKinematics(MODEL, data, q, v, np.zeros(NV))
    pin.updateFramePlacements(MODEL, data)
    jac = np.array([pin.getFrameJacobian(MODEL, data, f, LWA)[:3] for f in FRAMES])
    drift = np.array([pin.getFrameClassicalAcceleration(MODEL, data, f, LWA).linear for f in FRAMES])
    vel = np.array([pin.getFrameVelocity(MODEL, data, f, LWA).linear for f in FRAMES])
    return Terms(mass, h, jac, drift, vel)


def pin_toe_acc(data, q, v, a):
    """Every toe's classical acceleration (world axes) at (q, v, a), by Pinocchio."""
    pin.forwardKinematics(MODEL, data, q, v, a)
    pin.updateFramePlacements(MODEL, data)
    return np.array([pin.getFrameClassicalAcceleration(MODEL, data, f, LWA).linear for f in FRAMES])


def pin_toe_vel(data, q, v):
    pin.forwardKinematics(MODEL, data, q, v)
    pin.updateFramePlacements(MODEL, data)
    return np.array([pin.getFrameVelocity(MODEL, data, f, LWA).linear for f in FRAMES])


def slip_direction(vel_xy, eta):
    return vel_xy / np.sqrt(vel_xy @ vel_xy + eta**2)


def labelled_rows(terms, lab, mu, eta):
    """The labelling's constraint rows A, force rows W (J_c^T lambda = W^T x), drift d, written
    here from the docstring; s from the toe's world (x, y) velocity in ``terms``."""
    A, W, d = [], [], []
    for i, x in enumerate(lab):
        jac = terms.J[i]
        if x == STK:
            A.append(jac)
            W.append(jac)
            d.append(terms.drift[i])
        elif x == SLP:
            s = slip_direction(terms.vel[i, :2], eta)
            A.append(jac[2:3])
            W.append(jac[2:3] - mu * (s[0] * jac[0:1] + s[1] * jac[1:2]))
            d.append(terms.drift[i, 2:3])
    return np.vstack(A), np.vstack(W), np.concatenate(d)


def expand(reduced, terms, lab, mu, eta):
    """Reduced unknowns -> 3 per contact toe (x, y, z world), model order."""
    out, j = [], 0
    for i, x in enumerate(lab):
        if x == STK:
            out.append(reduced[j : j + 3])
            j += 3
        elif x == SLP:
            s = slip_direction(terms.vel[i, :2], eta)
            out.append(np.array([-mu * s[0] * reduced[j], -mu * s[1] * reduced[j], reduced[j]]))
            j += 1
    return np.concatenate(out)


def reduced_cond(terms, lab, mu, eta):
    A, W, _ = labelled_rows(terms, lab, mu, eta)
    return float(np.linalg.cond(A @ np.linalg.solve(terms.M, W.T)))


def cond_tol(cond):
    return max(TOL, 1e-15 * cond)


def kkt_dynamics(terms, lab, mu, eta, tau):
    """Independent route: the full (nv + m) KKT system [M -W^T; A 0] (a, x) = (tau - h, -d)."""
    A, W, d = labelled_rows(terms, lab, mu, eta)
    m = A.shape[0]
    kkt = np.block([[terms.M, -W.T], [A, np.zeros((m, m))]])
    sol = np.linalg.solve(kkt, np.concatenate([tau - terms.h, -d]))
    return sol[:NV], expand(sol[NV:], terms, lab, mu, eta)


def kkt_impulse(terms, lab, mu, eta, v_minus):
    """[M -W^T; A 0] (v+, x) = (M v-, 0), s from the PRE-impact toe velocity (terms at v-)."""
    A, W, _ = labelled_rows(terms, lab, mu, eta)
    m = A.shape[0]
    kkt = np.block([[terms.M, -W.T], [A, np.zeros((m, m))]])
    sol = np.linalg.solve(kkt, np.concatenate([terms.M @ v_minus, np.zeros(m)]))
    return sol[:NV], expand(sol[NV:], terms, lab, mu, eta)


def delassus_problem(terms, c_xyz, mu):
    """robots.contact's labelled solve on all active toes ((n, t_x, t_y) per toe)."""
    jac = stack_rows(terms.J[:, 2, :], terms.J[:, 0:2, :].reshape(-1, NV))
    c = stack_vector(c_xyz[:, 2], c_xyz[:, 0:2].ravel())
    return DelassusProblem(terms.M, jac, c, np.full(len(LEGS), mu))


CONTACT_LABEL = {FLY: LEAVE, STK: STICK, SLP: SLIDE}


def nxy_to_xyz(lam_k3):
    return np.asarray(lam_k3)[:, [1, 2, 0]]


# ----------------------------------------------------------------------------------------------
# 1. Stick-only sets are the pinned contact functions; no contact is flight


@pytest.mark.parametrize("legs", [s for k in range(1, 4) for s in itertools.combinations(LEGS, k)], ids="".join)
def test_stick_only_sets_equal_contact_and_impulse_dynamics(legs):
    """Stick-only labellings must reproduce contact_dynamics_function / impulse_dynamics_function
    (a, lambda; v+, impulse) for any mu and eta. Catches: mu or the slip direction leaking into
    sticking rows, a different drift / Jacobian in the new code, forces stacked in the order the
    legs were given (they are given reversed here) instead of model order."""
    reference_dyn, reference_imp = cd.contact_dynamics_function(MODEL, legs), cd.impulse_dynamics_function(MODEL, legs)
    ours_dyn, ours_imp = dynamics_fn(legs, ()), impulse_fn(legs, ())
    worst = np.zeros(4)
    for n, (q, v, tau) in enumerate(states(10 + len(legs))):
        mu, eta = 0.2 + 0.5 * n, 10.0 ** -(n + 1)
        a_ref, lam_ref = evaluate(reference_dyn, q, v, tau)
        v_plus_ref, impulse_ref = evaluate(reference_imp, q, v)
        a, lam, _ = evaluate(ours_dyn, q, v, tau, mu, eta)
        v_plus, impulse, _ = evaluate(ours_imp, q, v, mu, eta)
        worst = np.maximum(worst, [rel_err(a, a_ref), rel_err(lam, lam_ref), rel_err(v_plus, v_plus_ref), rel_err(impulse, impulse_ref)])
    print(f"\n{''.join(legs)}: max rel err (a, lambda, v+, impulse) {worst}")
    assert np.all(worst < 1e-12), worst


def test_no_contact_is_flight_dynamics():
    """stick = slip = []: a = ABA (pin.aba), no forces, toe_acc = Pinocchio's classical toe
    accelerations. Catches: a contact solve on an empty set, or toe_acc missing the drift term."""
    data = MODEL.createData()
    function = dynamics_fn((), ())
    for q, v, tau in states(20):
        a, lam, toe_acc = evaluate(function, q, v, tau, 0.7, ETA)
        a_pin = pin.aba(MODEL, data, q, v, tau).copy()
        assert rel_err(a, a_pin) < TOL and lam.size == 0
        assert rel_err(blocks(toe_acc, 3), pin_toe_acc(data, q, v, a_pin)) < TOL


# ----------------------------------------------------------------------------------------------
# 2-4. Force level: Newton-Euler, constraints, friction law


@pytest.mark.parametrize("lab", LABELLINGS, ids=name)
def test_force_level_equations_with_pinocchio(lab):
    """At random states and mu in [0.2, 1.2], with Pinocchio's M, nle, J, drift and toe velocity:

    * Newton-Euler M a + nle = tau + sum_i J_i^T lambda_i (catches a wrong mass matrix or bias,
      a force applied through the wrong toe's Jacobian, a slip force built with the wrong sign
      or from a different s than the one returned);
    * toe_acc = Pinocchio's classical toe acceleration at (q, v, a), for every toe, flying ones
      included (catches a missing drift, body instead of world axes, wrong toe order);
    * sticking toes: zero classical acceleration; slipping toes: zero normal (z) acceleration
      (catches a dropped / misplaced constraint row, the normal taken as the trunk's z);
    * slipping toes: lambda_t = -mu lambda_n v_t / sqrt(|v_t|^2 + eta^2), v_t = the toe's world
      (x, y) velocity (catches s from the trunk-frame or the toe's z velocity, eta not squared,
      friction pushing along the slip).
    """
    stick, slip, contact = split(lab)
    function = dynamics_fn(stick, slip)
    data = MODEL.createData()
    rng = np.random.default_rng(2000 + LABELLINGS.index(lab))
    worst = {}

    def record(key, value):
        worst[key] = max(worst.get(key, 0.0), value)

    for q, v, tau in states(30 + LABELLINGS.index(lab)):
        mu = rng.uniform(0.2, 1.2)
        a, lam, toe_acc = evaluate(function, q, v, tau, mu, ETA)
        t = pin_terms(data, q, v)
        lam = blocks(lam, len(contact))
        generalised = sum(t.J[LEGS.index(leg)].T @ lam[j] for j, leg in enumerate(contact))
        residual = t.M @ a + t.h - tau - generalised
        record("Newton-Euler", inf_norm(residual) / inf_norm(t.M @ a, t.h, tau, generalised))
        acc_pin = pin_toe_acc(data, q, v, a)
        a_free = np.linalg.solve(t.M, tau - t.h)
        scale = inf_norm(t.J @ a_free, t.J @ (a - a_free), t.drift)
        record("toe_acc vs pinocchio", inf_norm(blocks(toe_acc, 3) - acc_pin) / scale)
        for j, leg in enumerate(contact):
            i = LEGS.index(leg)
            if leg in stick:
                record("stick: toe acceleration", inf_norm(acc_pin[i]) / scale)
            else:
                record("slip: normal acceleration", abs(acc_pin[i, 2]) / scale)
                expected = -mu * lam[j, 2] * slip_direction(t.vel[i, :2], ETA)
                record("slip: friction law", inf_norm(lam[j, :2] - expected) / max(mu * abs(lam[j, 2]), 1e-300))
    print(f"\n{name(lab)}: " + ", ".join(f"{k} {w:.1e}" for k, w in worst.items()))
    for key, value in worst.items():
        assert value < TOL, (key, value)


@pytest.mark.parametrize("lab", [(STK, SLP, STK), (SLP, SLP, FLY), (SLP, STK, SLP), (SLP, SLP, SLP)], ids=name)
def test_friction_saturates_as_eta_vanishes_and_is_exact_for_large_eta(lab):
    """eta = 1e-12: |lambda_t| = mu |lambda_n| to 1e-9 and lambda_t antiparallel (for lambda_n > 0)
    to the toe's world tangential velocity; eta = 0.5 (comparable to the toe speeds): the
    regularised law exactly; mu = 0: no friction. Catches: eta entering other than as
    sqrt(|v_t|^2 + eta^2) (e.g. |v_t| + eta), a non-unit direction at eta -> 0, a sign error."""
    stick, slip, contact = split(lab)
    function = dynamics_fn(stick, slip)
    data = MODEL.createData()
    worst_cone = worst_dir = worst_law = worst_mu0 = 0.0
    for n, (q, v, tau) in enumerate(states(40)):
        t = pin_terms(data, q, v)
        mu = 0.3 + 0.2 * n
        for eta in (1e-12, 0.5):
            lam = blocks(evaluate(function, q, v, tau, mu, eta)[1], len(contact))
            for j, leg in enumerate(contact):
                if leg in slip:
                    i = LEGS.index(leg)
                    vt = t.vel[i, :2]
                    if eta < 1e-6:
                        worst_cone = max(worst_cone, abs(np.linalg.norm(lam[j, :2]) - mu * abs(lam[j, 2])) / (mu * abs(lam[j, 2])))
                        direction = -np.sign(lam[j, 2]) * lam[j, :2] / np.linalg.norm(lam[j, :2])
                        worst_dir = max(worst_dir, inf_norm(direction - vt / np.linalg.norm(vt)))
                    else:
                        expected = -mu * lam[j, 2] * vt / np.sqrt(vt @ vt + eta**2)
                        worst_law = max(worst_law, inf_norm(lam[j, :2] - expected) / (mu * abs(lam[j, 2])))
        lam0 = blocks(evaluate(function, q, v, tau, 0.0, ETA)[1], len(contact))
        for j, leg in enumerate(contact):
            if leg in slip:
                worst_mu0 = max(worst_mu0, inf_norm(lam0[j, :2]) / max(abs(lam0[j, 2]), 1e-300))
    print(f"\n{name(lab)}: ||lam_t|-mu|lam_n|| {worst_cone:.1e}, direction {worst_dir:.1e}, eta=0.5 law {worst_law:.1e}, mu=0 {worst_mu0:.1e}")
    assert worst_cone < 1e-9 and worst_dir < 1e-9 and worst_law < TOL and worst_mu0 == 0.0


def test_slip_from_rest_takes_no_friction_and_stays_finite():
    """A slipping toe with zero world tangential velocity (v projected so) has s = 0: lambda_t = 0,
    everything finite, the normal constraint still held. Catches v_t / |v_t| without the
    regularisation (NaN at rest)."""
    lab = (STK, SLP, SLP)
    stick, slip, contact = split(lab)
    function = dynamics_fn(stick, slip)
    data = MODEL.createData()
    for q, v, tau in states(50, 4):
        t = pin_terms(data, q, v)
        rows = np.vstack([t.J[1, :2], t.J[2, :2]])
        v = v - np.linalg.lstsq(rows, rows @ v, rcond=None)[0]
        t = pin_terms(data, q, v)
        assert inf_norm(t.vel[1:, :2]) < 1e-12
        a, lam, _ = evaluate(function, q, v, tau, 0.8, 1e-6)
        lam = blocks(lam, 3)
        assert np.all(np.isfinite(a)) and np.all(np.isfinite(lam))
        assert inf_norm(lam[1:, :2]) <= 1e-5 * inf_norm(lam[1:, 2])  # |lambda_t| <= mu |lambda_n| |v_t| / eta
        acc = pin_toe_acc(data, q, v, a)
        assert inf_norm(acc[1:, 2], acc[0]) < TOL * inf_norm(t.drift, t.J @ a)


# ----------------------------------------------------------------------------------------------
# 5. Impulse level


@pytest.mark.parametrize("lab", LABELLINGS, ids=name)
def test_impulse_equations_with_pinocchio(lab):
    """At random states (v- random: toes approaching, leaving and sliding) and mu in [0.2, 1.2]:

    * M (v+ - v-) = sum_i J_i^T P_i with Pinocchio's M and J (catches a wrong mass matrix, an
      impulse applied at the wrong toe, flying toes taking an impulse);
    * toe_v = Pinocchio's toe velocity at v+ for every toe (catches toe_v at v- or in body axes);
    * sticking toes end at rest, sliding toes with zero normal velocity;
    * sliding: P_t = -mu P_n s with s = sqrt-regularised direction of the PRE-impact world
      tangential velocity (catches the post-impact direction being used; the test asserts that
      the two directions differ at these states, so it can tell).
    """
    stick, slide, contact = split(lab)
    function = impulse_fn(stick, slide)
    data = MODEL.createData()
    rng = np.random.default_rng(1000 + LABELLINGS.index(lab))
    worst, pre_post_angle = {}, 0.0

    def record(key, value):
        worst[key] = max(worst.get(key, 0.0), value)

    for q, v_minus, _ in states(60 + LABELLINGS.index(lab)):
        mu = rng.uniform(0.2, 1.2)
        v_plus, impulse, toe_v = evaluate(function, q, v_minus, mu, ETA)
        t = pin_terms(data, q, v_minus)
        impulse = blocks(impulse, len(contact))
        generalised = sum(t.J[LEGS.index(leg)].T @ impulse[j] for j, leg in enumerate(contact))
        momentum = t.M @ (v_plus - v_minus)
        record("momentum", inf_norm(momentum - generalised) / inf_norm(momentum, generalised))
        vel_after = pin_toe_vel(data, q, v_plus)
        scale = inf_norm(t.vel, t.J @ (v_plus - v_minus))
        record("toe_v vs pinocchio", inf_norm(blocks(toe_v, 3) - vel_after) / scale)
        for j, leg in enumerate(contact):
            i = LEGS.index(leg)
            if leg in stick:
                record("stick: toe velocity", inf_norm(vel_after[i]) / scale)
            else:
                record("slide: normal velocity", abs(vel_after[i, 2]) / scale)
                s_pre = slip_direction(t.vel[i, :2], ETA)
                expected = -mu * impulse[j, 2] * s_pre
                record("slide: P_t = -mu P_n s(v-)", inf_norm(impulse[j, :2] - expected) / max(mu * abs(impulse[j, 2]), 1e-300))
                post = vel_after[i, :2]
                cos = s_pre @ post / (np.linalg.norm(s_pre) * np.linalg.norm(post))
                pre_post_angle = max(pre_post_angle, float(np.arccos(np.clip(cos, -1.0, 1.0))))
    print(f"\n{name(lab)}: " + ", ".join(f"{k} {w:.1e}" for k, w in worst.items()))
    for key, value in worst.items():
        assert value < TOL, (key, value)
    if slide:
        assert pre_post_angle > 0.1  # pre- and post-impact slip directions differ here: the check discriminates


def test_impulse_friction_saturates_as_eta_vanishes():
    """eta = 1e-12: |P_t| = mu |P_n| to 1e-9 for every sliding toe. Catches a friction impulse
    built from a non-unit (or unnormalised) pre-impact velocity."""
    worst = 0.0
    for lab in [(SLP, STK, SLP), (SLP, SLP, SLP), (FLY, SLP, STK)]:
        stick, slide, contact = split(lab)
        function = impulse_fn(stick, slide)
        for q, v_minus, _ in states(70):
            impulse = blocks(evaluate(function, q, v_minus, 0.6, 1e-12)[1], len(contact))
            for j, leg in enumerate(contact):
                if leg in slide:
                    worst = max(worst, abs(np.linalg.norm(impulse[j, :2]) - 0.6 * abs(impulse[j, 2])) / (0.6 * abs(impulse[j, 2])))
    assert worst < 1e-9, worst


# ----------------------------------------------------------------------------------------------
# 6. Cross-checks with NumPy solves of the same labelled law


def test_labelled_solves_match_independent_numpy_kkt_and_robots_contact_delassus_solve():
    """For every labelling, (a, lambda) and (v+, impulse) against

    * an independent NumPy route written in this test: the full KKT system
      [M -W^T; A 0] (a, x) = (tau - nle, -Jdot v) (and (M v-, 0) for the impulse) from
      Pinocchio's M, nle, J, drift, solved by LU -- not the CasADi Schur complement;
    * robots.contact's labelled Delassus solve (DelassusProblem.solve, the core of
      touchdown_impact and contact_forces; labels stick/slide/leave, directions = the
      regularised s, c = J M^-1 (tau - h) + Jdot v or J v-).

    Catches errors in the reduced system (e.g. A M^-1 W^T transposed to W M^-1 A^T, i.e. the
    friction put in the constraint instead of the force), in the expansion of the reduced unknowns
    into lambda, and any disagreement with the NumPy law's conventions (axis order, signs).
    Tolerance: TOL where cond(D) <= 1e5, 1e-15 cond(D) beyond.
    """
    data = MODEL.createData()
    worst, max_cond, compared = np.zeros(8), 0.0, 0
    for k, lab in enumerate(LABELLINGS):
        stick, slip, contact = split(lab)
        dyn, imp = dynamics_fn(stick, slip), impulse_fn(stick, slip)
        labels = tuple(CONTACT_LABEL[x] for x in lab)
        for n, (q, v, tau) in enumerate(states(80 + k, 3)):
            mu, eta = 0.4 + 0.3 * n, [1e-3, 0.2, 1e-9][n]
            t = pin_terms(data, q, v)
            dirs = [slip_direction(t.vel[i, :2], eta) if x == SLP else None for i, x in enumerate(lab)]
            cond = reduced_cond(t, lab, mu, eta)
            max_cond = max(max_cond, cond)
            a, lam, _ = evaluate(dyn, q, v, tau, mu, eta)
            v_plus, impulse, _ = evaluate(imp, q, v, mu, eta)
            a_kkt, lam_kkt = kkt_dynamics(t, lab, mu, eta, tau)
            v_plus_kkt, impulse_kkt = kkt_impulse(t, lab, mu, eta, v)
            a_free = np.linalg.solve(t.M, tau - t.h)
            force = delassus_problem(t, t.J @ a_free + t.drift, mu).solve(labels, dirs)
            jump = delassus_problem(t, t.J @ v, mu).solve(labels, dirs)
            rows = [LEGS.index(leg) for leg in contact]
            errors = np.array([
                rel_err(a, a_kkt), rel_err(lam, lam_kkt), rel_err(v_plus, v_plus_kkt), rel_err(impulse, impulse_kkt),
                rel_err(a, a_free + force.dv), rel_err(lam, nxy_to_xyz(force.lam)[rows]),
                rel_err(v_plus, v + jump.dv), rel_err(impulse, nxy_to_xyz(jump.lam)[rows]),
            ])
            assert np.all(errors < cond_tol(cond)), (name(lab), n, cond, errors)
            worst = np.maximum(worst, errors / (cond_tol(cond) / TOL))
            compared += 1
    print(f"\n{compared} solves, max cond(D) {max_cond:.1e}; max rel err (scaled to cond <= 1e5):"
          f"\n  KKT: a {worst[0]:.1e} lambda {worst[1]:.1e} v+ {worst[2]:.1e} impulse {worst[3]:.1e}"
          f"\n  DelassusProblem: a {worst[4]:.1e} lambda {worst[5]:.1e} v+ {worst[6]:.1e} impulse {worst[7]:.1e}")


def _labels_expressible(labels, speed, tol=1e-9):
    """The NumPy law's labelling is one of these functions' (a slide at zero speed takes its
    direction from the sticking impulse/force there; these functions take s = 0)."""
    return any(lab != LEAVE for lab in labels) and all(not (lab == SLIDE and speed[i] <= tol) for i, lab in enumerate(labels))


def _legs_of(labels, which):
    return tuple(leg for leg, lab in zip(LEGS, labels) if lab == which)


def test_touchdown_impact_pre_rule_is_reproduced():
    """robots.contact.impact.touchdown_impact(slip_rule="pre") at standing states (every toe at
    z = 0; LF landing at 1 m/s, LB / RB approaching at 0.3 m/s or at rest, toes' tangential
    velocities zero or random): where its unique solution's labelling has no zero-speed slide,
    coulomb_impulse_function with that labelling (eta = 1e-13, i.e. unit s) gives the same v+ and
    impulses. Catches a slip-direction rule other than the pre-impact one and sign / axis
    conventions differing from the NumPy impact law."""
    data = MODEL.createData()
    rng = np.random.default_rng(90)
    worst, seen = np.zeros(2), set()
    for n in range(24):
        q = contact_states.standing_configuration(MODEL, FRAMES, rng)
        targets = {(0, 2): -1.0, (1, 2): -0.3 * (n % 2), (2, 2): -0.3 * ((n // 2) % 2)}
        for i in range(3):
            for axis in (0, 1):
                targets[(i, axis)] = rng.normal(0.0, 0.5) if (n + i) % 3 else 0.0
        v = contact_states.impose_toe_velocities(MODEL, FRAMES, q, rng.normal(0.0, 0.5, NV), targets)
        terms = contact_terms(MODEL, data, q, v, FRAMES)
        mu = [0.6, 0.3, 1.0][n % 3]
        result = touchdown_impact(terms.M, terms.J_n, terms.J_t, v, mu, slip_rule="pre")
        speed = np.linalg.norm((terms.J_t @ v).reshape(-1, 2), axis=1)
        if result.kind != "unique" or not _labels_expressible(result.labels, speed):
            continue
        stick, slide = _legs_of(result.labels, STICK), _legs_of(result.labels, SLIDE)
        v_plus, impulse, _ = evaluate(impulse_fn(stick, slide), q, v, mu, 1e-13)
        rows = [i for i, lab in enumerate(result.labels) if lab != LEAVE]
        reference = np.column_stack([result.P_t, result.P_n])[rows]
        worst = np.maximum(worst, [rel_err(v_plus, result.v_plus), rel_err(impulse, reference)])
        seen.add(result.labels)
    print(f"\ntouchdown_impact (pre) labellings reproduced: {sorted(seen)}; max rel err v+ {worst[0]:.1e}, P {worst[1]:.1e}")
    assert any(SLIDE in labels for labels in seen) and any(STICK in labels for labels in seen), seen
    assert any(labels.count(LEAVE) == 0 for labels in seen) and any(STICK in labels and SLIDE in labels for labels in seen), seen
    assert np.all(worst < 1e-9), worst


def test_contact_forces_labelling_is_reproduced():
    """robots.contact.force.contact_forces at standing states (toes at z = 0 with zero normal
    speed, some sliding, legs pushing down): where its unique labelling has no slip onset (a slide
    at zero speed), coulomb_dynamics_function with that labelling (eta = 1e-13) gives the same a
    and forces, and its toe_acc the same toe accelerations. Catches Coulomb friction on the wrong
    velocity or with the wrong sign relative to the NumPy force law."""
    data = MODEL.createData()
    rng = np.random.default_rng(91)
    worst, seen = np.zeros(3), set()
    for n in range(24):
        q = contact_states.standing_configuration(MODEL, FRAMES, rng)
        targets = {(i, 2): 0.0 for i in range(3)}
        for i in range(3):
            for axis in (0, 1):
                targets[(i, axis)] = rng.normal(0.0, 0.3) if (n + i) % 3 else 0.0
        v = contact_states.impose_toe_velocities(MODEL, FRAMES, q, rng.normal(0.0, 0.5, NV), targets)
        tau = contact_states.random_torques(MODEL, rng)
        terms = contact_terms(MODEL, data, q, v, FRAMES)
        mu = [0.6, 0.3, 1.0][n % 3]
        result = contact_forces(terms.M, terms.h, tau, terms.J_n, terms.J_t, terms.drift_n, terms.drift_t, v, mu)
        speed = np.linalg.norm((terms.J_t @ v).reshape(-1, 2), axis=1)
        if result.kind != "unique" or not _labels_expressible(result.labels, speed):
            continue
        stick, slip = _legs_of(result.labels, STICK), _legs_of(result.labels, SLIDE)
        a, lam, toe_acc = evaluate(dynamics_fn(stick, slip), q, v, tau, mu, 1e-13)
        rows = [i for i, lab in enumerate(result.labels) if lab != LEAVE]
        reference = np.column_stack([result.lam_t, result.lam_n])[rows]
        worst = np.maximum(worst, [rel_err(a, result.a), rel_err(lam, reference), rel_err(toe_acc, pin_toe_acc(data, q, v, result.a))])
        seen.add(result.labels)
    print(f"\ncontact_forces labellings reproduced: {sorted(seen)}; max rel err a {worst[0]:.1e}, lambda {worst[1]:.1e}, toe_acc {worst[2]:.1e}")
    assert any(SLIDE in labels for labels in seen) and any(STICK in labels for labels in seen), seen
    assert np.all(worst < 1e-9), worst


def test_slides_from_rest_are_reproduced_with_the_onset_bias():
    """The slip-from-rest law (robots.minitaur.coulomb, label slip0): a toe at rest slides along
    (u_t + bias) / |u_t + bias| with bias = ONSET_BLEND sigma. At standing states where
    contact_forces' unique labelling has a slide at zero speed (an onset: s = sigma, minus the
    sticking force's direction), coulomb_dynamics_function with those toes biased by eps times
    contact_forces' own slip direction gives its a and forces, and the toe accelerates along
    sigma. Catches the bias added with the wrong sign, to the wrong toe, or not at all (s = 0:
    no friction), and the bias input misordered between toes."""
    from robots.minitaur.coulomb import ONSET_BLEND
    data = MODEL.createData()
    rng = np.random.default_rng(92)
    worst, seen = np.zeros(2), 0
    for n in range(60):
        q = contact_states.standing_configuration(MODEL, FRAMES, rng)
        targets = {(i, 2): 0.0 for i in range(3)}
        for i in range(3):
            for axis in (0, 1):
                targets[(i, axis)] = rng.normal(0.0, 0.3) if (n + i) % 3 == 1 else 0.0
        v = contact_states.impose_toe_velocities(MODEL, FRAMES, q, rng.normal(0.0, 0.5, NV), targets)
        tau = contact_states.random_torques(MODEL, rng) * 3.0
        terms = contact_terms(MODEL, data, q, v, FRAMES)
        mu = [0.2, 0.1, 0.4][n % 3]
        result = contact_forces(terms.M, terms.h, tau, terms.J_n, terms.J_t, terms.drift_n, terms.drift_t, v, mu)
        speed = np.linalg.norm((terms.J_t @ v).reshape(-1, 2), axis=1)
        if result.kind != "unique":
            continue
        onset = [i for i, lab in enumerate(result.labels) if lab == SLIDE and speed[i] <= 1e-9]
        if not onset:
            continue
        seen += 1
        stick, slip = _legs_of(result.labels, STICK), _legs_of(result.labels, SLIDE)
        biased = [LEGS[i] for i in onset]
        fn = cd.coulomb_dynamics_function(MODEL, list(stick), list(reversed(slip)), biased_legs=list(reversed(biased)))
        bias = np.concatenate([ONSET_BLEND * result.solutions[0].slip_directions[i] for i in onset])
        a, lam, toe_acc = evaluate(fn, q, v, tau, mu, 1e-13, bias)
        rows = [i for i, lab in enumerate(result.labels) if lab != LEAVE]
        reference = np.column_stack([result.lam_t, result.lam_n])[rows]
        worst = np.maximum(worst, [rel_err(a, result.a), rel_err(lam, reference)])
        acc = toe_acc.reshape(-1, 3)
        for i in onset:
            assert float(result.solutions[0].slip_directions[i] @ acc[i, :2]) >= -1e-9
    print(f"\nslides from rest reproduced at {seen} states; max rel err a {worst[0]:.1e}, lambda {worst[1]:.1e}")
    assert seen >= 5, seen
    assert np.all(worst < 1e-9), worst


def test_the_onset_bias_must_be_a_slipping_toe():
    with pytest.raises(ValueError, match="biased_legs"):
        cd.coulomb_dynamics_function(MODEL, ["LF"], ["LB"], biased_legs=["LF"])
    with pytest.raises(ValueError, match="biased_legs"):
        cd.coulomb_dynamics_function(MODEL, ["LF"], ["LB"], biased_legs=["RB"])


# ----------------------------------------------------------------------------------------------
# 7. Bad input, and the leg-set and solver options


def test_a_leg_both_sticking_and_slipping_is_refused():
    """A leg in both sets (in either naming) raises ValueError naming the leg; the impulse
    function refuses an empty set. Catches the overlap being resolved silently (e.g. stick wins)."""
    for builder in (cd.coulomb_dynamics_function, cd.coulomb_impulse_function):
        with pytest.raises(ValueError, match="LB"):
            builder(MODEL, ["LF", "LB"], ["LB"])
        with pytest.raises(ValueError, match="LB"):
            builder(MODEL, ["LB"], ["BL"])
    with pytest.raises(ValueError, match="at least one"):
        cd.coulomb_impulse_function(MODEL, [], [])


BUILDERS = [cd.coulomb_dynamics_function, cd.coulomb_impulse_function]


def _arguments(builder, q, v, tau, mu, eta):
    return (q, v, tau, mu, eta) if builder is cd.coulomb_dynamics_function else (q, v, mu, eta)


@pytest.mark.parametrize("builder", BUILDERS, ids=lambda b: b.__name__)
def test_leg_names_are_accepted_in_either_naming_and_case(builder):
    """The other contact functions take 'FL' / 'lf' for LF (pinocchio_model.leg_name), and
    _ordered_legs normalises the names for its overlap check; so stick ['FL'], slip ['BL'] (or
    ['lf'], ['lb']) must be stick ['LF'], slip ['LB']. Catches a raw-name membership test after
    normalisation (an aliased sticking leg silently treated as slipping)."""
    q, v, tau = states(100, 1)[0]
    args = _arguments(builder, q, v, tau, 0.6, ETA)
    canonical = evaluate(builder(MODEL, ["LF"], ["LB"]), *args)
    for stick, slip in ((["FL"], ["BL"]), (["lf"], ["lb"])):
        aliased = evaluate(builder(MODEL, stick, slip), *args)
        for out, ours, ref in zip(("a/v_plus", "lambda/impulse", "toe_acc/toe_v"), aliased, canonical):
            assert rel_err(ours, ref) < 1e-14, (stick, slip, out, ours, ref)


@pytest.mark.parametrize("builder", BUILDERS, ids=lambda b: b.__name__)
def test_the_missing_leg_is_refused(builder):
    """The three-legged model has no RF joints; contact_dynamics_function refuses RF
    (MinitaurModelError from pinocchio_model.toe_frame_ids: "it never makes contact"), and so must
    these rather than silently solving without it. Catches a requested contact toe dropped
    without a word (stick ['RF', 'LF'] solved as stick ['LF'])."""
    with pytest.raises(mm.MinitaurModelError, match="RF"):
        cd.contact_dynamics_function(MODEL, ["RF"])
    with pytest.raises(mm.MinitaurModelError, match="RF"):
        builder(MODEL, ["RF", "LF"], ["LB"])
    with pytest.raises(mm.MinitaurModelError, match="RF"):
        builder(MODEL, ["LF"], ["RF"])


@pytest.mark.parametrize("lab", [(STK, SLP, STK), (SLP, STK, SLP), (STK, SLP, FLY)], ids=name)
def test_proximal_solver_agrees_with_direct_on_mixed_sets(lab):
    """``solver`` is "as for contact_dynamics_function", whose proximal solve equals the direct
    one on regular sets (tests/minitaur/test_dynamics.py). With slipping toes and mu > 0 the
    reduced Delassus matrix D = A M^-1 W^T is NOT symmetric, so the proximal iteration (written
    for symmetric G: LDL^T of G^2 + mu I, which reads only the lower triangle, and the step
    G (rhs - G lambda)) must still converge to D^-1 rhs. Control: at mu = 0 (D symmetric) the two
    must agree too. At well-conditioned states (cond(D) <= 1e4) a and v+ to 1e-8, and the
    sticking toes' acceleration / velocity of the proximal answer zero to 1e-8 of the scale.
    Catches a proximal path that assumes a symmetric D."""
    stick, slip, _ = split(lab)
    direct = [cd.coulomb_dynamics_function(MODEL, stick, slip, solver="direct"), cd.coulomb_impulse_function(MODEL, stick, slip, solver="direct")]
    proximal = [cd.coulomb_dynamics_function(MODEL, stick, slip, solver="proximal"), cd.coulomb_impulse_function(MODEL, stick, slip, solver="proximal")]
    data = MODEL.createData()
    worst = {}
    for n, (q, v, tau) in enumerate(states(110, 4)):
        for mu in (0.0, 0.6):
            if reduced_cond(pin_terms(data, q, v), lab, mu, ETA) > 1e4:
                continue
            a_d, _, acc_d = evaluate(direct[0], q, v, tau, mu, ETA)
            a_p, _, acc_p = evaluate(proximal[0], q, v, tau, mu, ETA)
            vp_d, _, vel_d = evaluate(direct[1], q, v, mu, ETA)
            vp_p, _, vel_p = evaluate(proximal[1], q, v, mu, ETA)
            sticking = [LEGS.index(leg) for leg in stick]
            errors = [
                rel_err(a_p, a_d),
                rel_err(vp_p, vp_d),
                inf_norm(blocks(acc_p, 3)[sticking]) / inf_norm(acc_d),
                inf_norm(blocks(vel_p, 3)[sticking]) / inf_norm(vel_d, v),
            ]
            key = f"mu={mu}"
            worst[key] = np.maximum(worst.get(key, np.zeros(4)), errors)
    print(f"\n{name(lab)}: proximal vs direct, max (rel err a, rel err v+, stick toe acc, stick toe v+): "
          + ", ".join(f"{k}: " + " ".join(f"{e:.1e}" for e in w) for k, w in worst.items()))
    assert np.all(worst["mu=0.0"] < 1e-8), ("control, symmetric D", worst["mu=0.0"])
    assert np.all(worst["mu=0.6"] < 1e-8), ("non-symmetric D", worst["mu=0.6"])
