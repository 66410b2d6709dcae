"""Force-level contact set: which toes carry force, stick or slide (after a reset, at a start).

Units and signs
---------------
Forces lambda [N] are those of the ground ON the robot, world axes (normal world +z, tangential
world x, y); accelerations a in Pinocchio's tangent space (free flyer in the trunk frame), toe
accelerations [m/s^2], toe velocities [m/s]. All candidate toes are at gap g_i = 0 with zero
normal speed J_n,i v = 0. The dynamics are

    M a + h = tau + J_n^T lambda_n + J_t^T lambda_t,    i.e.  a = M^-1 (tau - h + J^T lambda),

with h the bias (Coriolis, centrifugal, gravity; Pinocchio's ``nle``) and per toe i the drift
Jdot_n,i v, Jdot_t,i v (the toe point's classical acceleration at a = 0).

Contact law
-----------
Per toe i exactly one label holds:

* ``leave``: lambda_i = 0 and J_n,i a + Jdot_n,i v >= 0 (the toe lifts off or grazes);
* ``stick`` (only a toe with zero tangential velocity): J_n,i a + Jdot_n,i v = 0,
  J_t,i a + Jdot_t,i v = 0, lambda_n,i >= 0, |lambda_t,i| <= mu_i lambda_n,i;
* ``slide``: J_n,i a + Jdot_n,i v = 0, lambda_n,i >= 0, lambda_t,i = -mu_i lambda_n,i s_i.
  For a toe that is sliding (|J_t,i v| > ``slip_speed_tol``) s_i = J_t,i v / |J_t,i v| (Coulomb:
  friction opposes the sliding velocity); such a toe cannot stick at the force level.

Slip-direction rule at zero tangential velocity (slip onset). Coulomb's law there asks the
friction to oppose the tangential ACCELERATION, a nonlinear condition on its direction. The rule
here is the one of the hybrid system's stick -> slip guard: a toe at rest may slide only if its
sticking force (same labels for the others, every such toe sticking) lies outside the cone, and it
slides along that force, s_i = -lambda_t,stick,i / |lambda_t,stick,i| (at the guard
mu^2 lambda_n^2 = |lambda_t|^2 both coincide); the onset is admissible only if the toe then
accelerates along s_i, s_i . (J_t,i a + Jdot_t,i v) >= 0. Pinocchio's NCP solves the exact
onset direction instead (see tests/contact/test_contact_pinocchio.py for the comparison).

Uniqueness (Painleve)
---------------------
All labellings are enumerated (at most 3^k). Uniqueness is judged on the ACCELERATION a (energy
norm), not on the forces: with redundant rows (two toes with identical lateral constraints) the
forces are the minimum-norm least-squares solution of the labelled system, shifted inside the
force-only null space only if a sign or cone condition needs it. Frictionless or all sticking,
the problem is a convex QP with a unique a. With sliding toes rigid Coulomb friction can have no
solution (Painleve inconsistency) or several (indeterminacy); the result then has
``kind = "inconsistent"`` or ``"non_unique"`` (all consistent solutions listed, ``a`` is None):
nothing is picked silently.

Guards (for the hybrid system): per toe, ``liftoff_guard`` = lambda_n,i [N] (crosses zero
downwards at liftoff) and ``stick_slip_guard`` = mu_i^2 lambda_n,i^2 - |lambda_t,i|^2 [N^2] for
sticking toes (NaN for the others; crossing zero downwards = stick -> slip).
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from robots.contact._core import (
    LEAVE,
    SLIDE,
    STICK,
    DelassusProblem,
    direction_array,
    group_equivalent,
    labels_hold,
    LabelledSolve,
    friction_array,
    smooth_cone_margin,
    stack_rows,
    stack_vector,
    symmetric,
)


@dataclass
class ForceSolution:
    """One consistent contact state."""

    labels: tuple[str, ...]
    a: np.ndarray
    lam_n: np.ndarray  # (k,) [N]
    lam_t: np.ndarray  # (k, 2) [N], world x, y
    slip_directions: np.ndarray  # (k, 2) s_i of sliding toes, NaN otherwise
    equivalent_labels: list = field(default_factory=list)
    redundant: bool = False  # forces not unique (a is)
    continuum: bool = False  # the labelling admits a continuum of a
    mu: np.ndarray | None = None  # (k,) friction coefficients

    @property
    def liftoff_guard(self) -> np.ndarray:
        return self.lam_n.copy()

    @property
    def stick_slip_guard(self) -> np.ndarray:
        return stick_slip_guard(self.lam_n, self.lam_t, self.mu, self.labels)


@dataclass
class ForceResult:
    """``kind``: "unique" (``a``, ``lam_n``, ``lam_t``, ``labels`` set), "non_unique" (several
    distinct a, or a continuum, all in ``solutions``; the chosen fields are None) or
    "inconsistent" (no labelling is consistent: Painleve)."""

    kind: str
    a: np.ndarray | None
    lam_n: np.ndarray | None
    lam_t: np.ndarray | None
    labels: tuple[str, ...] | None
    liftoff_guard: np.ndarray | None
    stick_slip_guard: np.ndarray | None
    residuals: dict
    solutions: list


def stick_slip_guard(lam_n, lam_t, mu, labels) -> np.ndarray:
    """mu^2 lambda_n^2 - |lambda_t|^2 [N^2] per sticking toe (NaN for others; +inf for mu = inf)."""
    lam_t = np.asarray(lam_t).reshape(-1, 2)
    out = np.full(len(labels), np.nan)
    for i, lab in enumerate(labels):
        if lab == STICK:
            out[i] = np.inf if np.isinf(mu[i]) else mu[i] ** 2 * lam_n[i] ** 2 - float(lam_t[i] @ lam_t[i])
    return out


def contact_forces(
    M: np.ndarray,
    h: np.ndarray,
    tau: np.ndarray,
    J_n: np.ndarray,
    J_t: np.ndarray,
    drift_n: np.ndarray,
    drift_t: np.ndarray,
    v: np.ndarray,
    mu,
    *,
    slip_speed_tol: float = 1e-9,
    tol: float = 1e-9,
    slide_only=(),
    slide_directions=None,
) -> ForceResult:
    """The force-level contact set of the module docstring.

    ``slide_only``: indices of toes at rest that may not stick: the stick -> slip guard of each
    fired (its sticking force reached the cone and is leaving it). At the guard the sticking force
    lies on the cone, so "stick" holds to the tolerance and the onset test "outside the cone" does
    not; the guard's crossing decides instead. Such a toe slides along its sticking force (the
    onset rule, admissible if it then accelerates along it, to the tolerance) or leaves.

    ``slide_directions``: {index: unit 2-vector} of toes that are sliding by a law of their own
    whatever their speed (a toe that started to slide from rest, robots.minitaur.coulomb's slip0):
    each slides along the given direction (friction against it) or leaves, as a sliding toe.

    ``M`` (nv x nv), ``h`` (nv) bias, ``tau`` (nv) generalised torques (zeros on the free
    flyer), ``J_n`` (k x nv), ``J_t`` (2k x nv, rows x_i, y_i per toe), ``drift_n`` (k) and
    ``drift_t`` (2k) the toes' Jdot v, ``v`` (nv), ``mu`` scalar or (k,) (np.inf: no slip; a
    sliding toe then raises). ``tol`` relative tolerance of the checks.
    """
    v = np.asarray(v, dtype=float).ravel()
    M = symmetric(M)
    J = stack_rows(J_n, J_t)
    k = J.shape[0] // 3
    mu = friction_array(mu, k)
    a_free = sla.cho_solve(sla.cho_factor(M), np.asarray(tau, dtype=float) - np.asarray(h, dtype=float))
    c = J @ a_free + stack_vector(drift_n, drift_t)
    problem = DelassusProblem(M, J, c, mu)
    u = (J @ v).reshape(k, 3)
    speed = np.linalg.norm(u[:, 1:], axis=1)
    sliding = speed > slip_speed_tol
    given = {int(i): np.asarray(d, dtype=float) / np.linalg.norm(d) for i, d in (slide_directions or {}).items()}
    sliding[list(given)] = True
    if np.any(sliding & np.isinf(mu)):
        raise ValueError(f"toes {np.flatnonzero(sliding & np.isinf(mu)).tolist()} slide (|J_t v| = {speed[sliding]}) with mu = inf")
    c_scale = max(float(np.max(np.abs(c))), 1e-300)
    g_norm = max(np.linalg.norm(problem.G, 2), 1e-300)

    options = []
    for i in range(k):
        if mu[i] == 0.0 or i in slide_only:
            options.append((LEAVE, SLIDE))
        elif sliding[i]:
            options.append((LEAVE, SLIDE))
        elif np.isinf(mu[i]):
            options.append((LEAVE, STICK))
        else:
            options.append((LEAVE, STICK, SLIDE))
    kept = []
    for labels in itertools.product(*options):
        sol = _solve_labelling(problem, labels, u, sliding, c_scale, g_norm, tol, slide_only, given)
        if sol is not None:
            kept.append(sol)
    solutions = _group(problem, kept, a_free, mu)
    if not solutions:
        return ForceResult("inconsistent", None, None, None, None, None, None, {}, [])
    if len(solutions) > 1 or solutions[0].continuum:
        return ForceResult("non_unique", None, None, None, None, None, None, {}, solutions)
    s = solutions[0]
    residuals = force_residuals(problem, s, c)
    return ForceResult("unique", s.a, s.lam_n, s.lam_t, s.labels, s.liftoff_guard, s.stick_slip_guard, residuals, solutions)


def _force_scale(lam, c_scale, g_norm):
    return max(float(np.max(np.abs(lam))) if lam.size else 0.0, c_scale / g_norm, 1e-300)


def _solve_labelling(problem, labels, u, sliding, c_scale, g_norm, tol, slide_only=(), given=None):
    k, mu = problem.k, problem.mu
    directions: list = [None] * k
    onset = [i for i, lab in enumerate(labels) if lab == SLIDE and mu[i] > 0 and not sliding[i]]
    for i, lab in enumerate(labels):
        if lab == SLIDE and mu[i] > 0 and sliding[i]:
            directions[i] = given[i] if given and i in given else u[i, 1:] / np.linalg.norm(u[i, 1:])
    if onset:
        stick_labels = tuple(STICK if i in onset else lab for i, lab in enumerate(labels))
        stick = problem.solve(stick_labels, directions)
        if stick.continuum or stick.equation_residual > tol:
            return None
        f_scale = _force_scale(stick.lam, c_scale, g_norm)
        for i in onset:
            f_t = stick.lam[i, 1:]
            norm_t = np.linalg.norm(f_t)
            if norm_t <= tol * f_scale or (i not in slide_only and norm_t <= mu[i] * stick.lam[i, 0] + tol * f_scale):
                return None  # inside the cone: the toe sticks
            directions[i] = -f_t / norm_t
    sol = problem.solve(labels, directions)
    if sol.equation_residual > tol:
        return None
    if _admissible(sol, problem, onset, c_scale, g_norm, tol):
        return sol
    if sol.redundant:
        f_scale = _force_scale(sol.lam, c_scale, g_norm)

        def margins(lam):
            cone = smooth_cone_margin(lam, mu, f_scale)
            out = [lam[i, 0] for i, lab in enumerate(labels) if lab != LEAVE]
            out += [cone[i] for i, lab in enumerate(labels) if lab == STICK]
            return np.array(out) if out else np.zeros(1)

        shifted = problem.shift_in_null_space(sol, margins, f_scale)
        if shifted is not None and _admissible(shifted, problem, onset, c_scale, g_norm, tol):
            return shifted
    return None


def _admissible(sol: LabelledSolve, problem, onset, c_scale, g_norm, tol) -> bool:
    f_scale = _force_scale(sol.lam, c_scale, g_norm)
    tol_f, tol_a = tol * f_scale, tol * max(c_scale, g_norm * f_scale)
    if not labels_hold(sol.labels, sol.lam, sol.sigma, problem.mu, tol_f, tol_a):
        return False
    # the toe would accelerate against its slip direction
    return all(float(np.dot(sol.directions[i], sol.sigma[i][1:])) >= -tol_a for i in onset)


def _group(problem, kept, a_free, mu) -> list[ForceSolution]:
    norm_m = lambda x: float(np.sqrt(max(x @ problem.M @ x, 0.0)))  # noqa: E731
    scale = max(norm_m(a_free), max((norm_m(s.dv) for s in kept), default=0.0), 1e-300)
    out = []
    for rep, grp in group_equivalent(problem.M, kept, scale):
        dirs = direction_array(problem.k, rep.directions)
        sol = ForceSolution(
            labels=rep.labels,
            a=a_free + rep.dv,
            lam_n=rep.lam[:, 0].copy(),
            lam_t=rep.lam[:, 1:].copy(),
            slip_directions=dirs,
            equivalent_labels=[s.labels for s in grp],
            redundant=any(s.redundant for s in grp),
            continuum=any(s.continuum for s in grp),
            mu=mu,
        )
        out.append(sol)
    return out


def force_residuals(problem: DelassusProblem, sol: ForceSolution, c: np.ndarray) -> dict:
    """Residuals of the contact law (0 for an exact solution): ``normal_complementarity``
    max |lambda_n,i sigma_n,i| [N m/s^2], ``negative_force`` [N], ``penetration`` max(-sigma_n, 0)
    [m/s^2], ``cone`` max(|lambda_t| - mu lambda_n, 0) [N], ``stick_slip`` max |sigma_t| of
    sticking toes [m/s^2], ``slide_direction`` max |lambda_t + mu lambda_n s| [N]."""
    k, mu = problem.k, problem.mu
    lam = np.column_stack([sol.lam_n, sol.lam_t])
    sigma = (problem.G @ lam.ravel() + c).reshape(k, 3)
    out = {
        "normal_complementarity": float(np.max(np.abs(lam[:, 0] * sigma[:, 0]))),
        "negative_force": float(max(np.max(-lam[:, 0]), 0.0)) + 0.0,
        "penetration": float(max(np.max(-sigma[:, 0]), 0.0)) + 0.0,
        "cone": 0.0,
        "stick_slip": 0.0,
        "slide_direction": 0.0,
    }
    for i, lab in enumerate(sol.labels):
        if np.isfinite(mu[i]):
            out["cone"] = max(out["cone"], float(np.linalg.norm(lam[i, 1:]) - mu[i] * lam[i, 0]))
        if lab == STICK:
            out["stick_slip"] = max(out["stick_slip"], float(np.linalg.norm(sigma[i, 1:])))
        if lab == SLIDE:
            s = sol.slip_directions[i] if mu[i] > 0 else np.zeros(2)
            out["slide_direction"] = max(out["slide_direction"], float(np.linalg.norm(lam[i, 1:] + mu[i] * lam[i, 0] * s)))
    return out
