"""Touchdown impact over a candidate set of toes: plastic, one-sided, Coulomb-frictional.

Units and signs
---------------
Impulses P [N s] are those of the ground ON the robot, in world axes: normal = world +z,
tangential = world (x, y). Velocities [m/s] (generalised velocity v in Pinocchio's convention,
free-flyer part in the trunk frame). Per toe i of the candidate set C (the landing toe and every
toe already down, all at gap g_i = 0): normal row J_n,i (1 x nv), tangential rows J_t,i
(2 x nv), friction coefficient mu_i (0 = frictionless, np.inf = no slip). The post-impact
velocity is v+ = v- + M^-1 (J_n^T P_n + J_t^T P_t).

Impact law (stated, since rigid frictional impact laws are not unique)
----------------------------------------------------------------------
Per toe i in C, exactly one of three labels holds:

* ``leave``: P_i = 0 and J_n,i v+ >= 0.
* ``stick``: J_n,i v+ = 0, J_t,i v+ = 0, with P_n,i >= 0 and |P_t,i| <= mu_i P_n,i (the sticking
  impulse lies inside the cone).
* ``slide``: J_n,i v+ = 0, P_n,i >= 0, P_t,i = -mu_i P_n,i s_i with a unit slip direction s_i,
  and the toe does not reverse: s_i . (J_t,i v+) >= 0.

So the normal part is plastic and one-sided, 0 <= P_n,i  _|_  J_n,i v+ >= 0 (a toe that stays
ends with zero normal speed; a toe that leaves takes no impulse).

Slip-direction rule. s_i is the unit PRE-impact tangential velocity of the toe,
s_i = J_t,i v- / |J_t,i v-|. Why: an impact is instantaneous, and the pre-impact state is the
only one known before the impulse; with a time-resolved (Routh/Stronge) analysis the slip
direction of a multi-body contact can rotate during the impact and the result depends on the
model of that process, so the rigid law must fix one (Stronge, "Impact Mechanics", 2000, ch. 5;
Routh 1891). This is NOT Pinocchio's NCP (De Saxce), which takes the slip direction opposite to
the POST-impact tangential velocity; both agree whenever the toe sticks or leaves, and when the
post-impact slip is parallel to the pre-impact slip (e.g. a point mass). If |J_t,i v-| <=
``slip_speed_tol`` (zero pre-impact tangential velocity) the pre-impact direction does not exist:
then the toe may slide only if its sticking impulse (same labels for the other toes, every such
toe sticking) lies outside the cone, and it slides along that sticking impulse, i.e.
s_i = -P_t,stick,i / |P_t,stick,i| (the friction saturates in the direction it was pushing).
The no-reversal condition makes the law dissipative: KE+ - KE- = sum_slide(-mu P_n s . J_t v+)
- 1/2 (v+ - v-)^T M (v+ - v-) <= 0 (stick and leave toes do no work at v+).

Measured limitation of the pre-impact rule, and the alternative ``slip_rule="post"``. On the
three-legged Minitaur the landing toe is light (a shin) with a strongly anisotropic tangential
Delassus block; at mu = 0.5 about one touchdown in three (random states of
tests/contact/contact_states.py) has NO labelling consistent with the pre-impact rule: the
sticking impulse is outside the cone and mu P_n along the pre-impact direction reverses the slip.
``slip_rule="post"`` takes s_i = J_t,i v+ / |J_t,i v+| (Coulomb's maximal dissipation on the
post-impact velocity; dissipative since -mu P_n s . J_t v+ = -mu P_n |J_t v+| <= 0), the law of
Pinocchio's NCP; the slip angles are solved by scipy's root finder per labelling from a few
starts. It found a consistent v+ in every tested state, equal to Pinocchio's to ~1e-11 m/s.

Solution and uniqueness rule
----------------------------
All 3^|C| labellings (|C| <= 4: at most 81 small linear solves) are enumerated; every labelling
whose solve satisfies its conditions (to ``tol``, relative) is kept. Uniqueness is judged on the
POST-IMPACT VELOCITY (energy norm), not on the impulses: with redundant rows (e.g. two toes with
identical lateral constraints) the impulses are not unique; they are then the minimum-norm
least-squares solution of the labelled system (reduced unknowns), shifted inside the null space
only where needed to satisfy a sign or cone condition (see :mod:`robots.contact._core`).
Labellings giving the same v+ are grouped (``equivalent_labels``, e.g. a toe with zero impulse
that could be "leave" or "stick"); the reported labels are the group's member with the most
``leave`` toes, then the most ``stick`` toes. If more than one distinct v+ is consistent, ALL
are reported (``solutions``, ``kind = "multiple"``) and the one with the least post-impact
kinetic energy is chosen (maximal dissipation). If none is consistent, ``kind = "none"`` and
``v_plus`` is None. Without friction (all mu = 0) this is the KKT system of the Gauss-Moreau
QP  min 1/2 (v+ - v-)^T M (v+ - v-)  s.t.  J_n v+ >= 0, whose v+ is unique.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np
import scipy.optimize as so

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
)

SELECTION_RULE = "maximal dissipation (least post-impact kinetic energy) among distinct consistent v+"


@dataclass
class ImpactSolution:
    """One consistent post-impact velocity and the impulses of its representative labelling."""

    labels: tuple[str, ...]
    v_plus: np.ndarray
    P_n: np.ndarray  # (k,) [N s]
    P_t: np.ndarray  # (k, 2) [N s], world x, y
    slip_directions: np.ndarray  # (k, 2): s_i of sliding toes, NaN otherwise
    kinetic_energy: float  # after the impact [J]
    equivalent_labels: list = field(default_factory=list)
    redundant: bool = False  # impulses not unique (velocity is)
    continuum: bool = False  # the labelling admits a continuum of v+


@dataclass
class ImpactResult:
    """The chosen impact (fields from the chosen solution) and all consistent ones."""

    kind: str  # "unique", "multiple" (all in ``solutions``, one chosen by SELECTION_RULE) or "none"
    v_plus: np.ndarray | None
    P_n: np.ndarray | None
    P_t: np.ndarray | None
    labels: tuple[str, ...] | None
    residuals: dict
    kinetic_energy_before: float
    kinetic_energy_after: float | None
    solutions: list
    selection_rule: str = SELECTION_RULE

    @property
    def unique(self) -> bool:
        return self.kind == "unique"


def _label_options(mu_i: float) -> tuple[str, ...]:
    if mu_i == 0.0:
        return (LEAVE, SLIDE)  # frictionless: "slide" = stays with P_t = 0
    if np.isinf(mu_i):
        return (LEAVE, STICK)
    return (LEAVE, STICK, SLIDE)


def touchdown_impact(
    M: np.ndarray,
    J_n: np.ndarray,
    J_t: np.ndarray,
    v_minus: np.ndarray,
    mu,
    *,
    slip_speed_tol: float = 1e-9,
    tol: float = 1e-9,
    slip_rule: str = "pre",
) -> ImpactResult:
    """The impact of the module docstring.

    ``M`` (nv x nv) mass matrix, ``J_n`` (k x nv), ``J_t`` (2k x nv, rows x_i, y_i per toe),
    ``v_minus`` (nv) pre-impact velocity, ``mu`` scalar or (k,). ``slip_speed_tol`` [m/s]: a
    tangential speed at or below it counts as zero (see the slip-direction rule). ``tol``:
    relative tolerance of the sign, cone and equation checks. ``slip_rule``: "pre" (the
    slip-direction rule of the module docstring), "post" (Coulomb's maximal dissipation on
    the post-impact velocity, s_i = J_t,i v+ / |J_t,i v+|: the law of Pinocchio's NCP) or
    "mixed": per sliding toe either direction of "pre" (its pre-impact velocity, or at zero
    speed its sticking impulse), or along its sticking impulse even when it moves (every
    combination enumerated; a toe may take the second only if its sticking impulse is outside
    the cone). "mixed" is the fallback of the rigid Coulomb robot (robots.minitaur.coulomb)
    where no labelling is consistent with "pre": unlike "post" its directions are explicit
    functions of the state, so the reset it gives is smooth and differentiable.
    """
    if slip_rule not in ("pre", "post", "mixed"):
        raise ValueError(f"slip_rule = {slip_rule!r}; expected 'pre', 'post' or 'mixed'")
    v_minus = np.asarray(v_minus, dtype=float).ravel()
    J = stack_rows(J_n, J_t)
    k = J.shape[0] // 3
    mu = friction_array(mu, k)
    problem = DelassusProblem(M, J, J @ v_minus, mu)
    u = problem.c.reshape(k, 3)
    speed = np.linalg.norm(u[:, 1:], axis=1)
    u_scale = max(np.max(np.abs(u)) if u.size else 0.0, 1e-300)
    g_norm = max(np.linalg.norm(problem.G, 2), 1e-300)
    ke_minus = 0.5 * float(v_minus @ problem.M @ v_minus)

    kept: list[LabelledSolve] = []
    for labels in itertools.product(*[_label_options(m) for m in mu]):
        if slip_rule == "post":
            kept += _solve_labelling_post(problem, labels, u_scale, g_norm, tol)
            continue
        if slip_rule == "mixed":
            moving = [i for i, lab in enumerate(labels) if lab == SLIDE and mu[i] > 0 and speed[i] > slip_speed_tol]
            for along_stick in itertools.product((False, True), repeat=len(moving)):
                speed_rule = speed.copy()
                speed_rule[[i for i, a in zip(moving, along_stick) if a]] = 0.0   # the zero-speed rule
                sol = _solve_labelling(problem, labels, speed_rule, slip_speed_tol, u_scale, g_norm, tol)
                if sol is not None:
                    kept.append(sol)
            continue
        sol = _solve_labelling(problem, labels, speed, slip_speed_tol, u_scale, g_norm, tol)
        if sol is not None:
            kept.append(sol)

    solutions = _group(problem, kept, v_minus)
    if not solutions:
        return ImpactResult("none", None, None, None, None, {}, ke_minus, None, [])
    chosen = min(solutions, key=lambda s: s.kinetic_energy)
    kind = "unique" if len(solutions) == 1 and not chosen.continuum else "multiple"
    residuals = impact_residuals(problem.M, J_n, J_t, v_minus, chosen.v_plus, chosen.P_n, chosen.P_t, mu, chosen.labels, chosen.slip_directions)
    return ImpactResult(kind, chosen.v_plus, chosen.P_n, chosen.P_t, chosen.labels, residuals, ke_minus, chosen.kinetic_energy, solutions)


def _solve_labelling_post(problem, labels, u_scale, g_norm, tol):
    """Labelling with slip directions s_i = J_t,i v+ / |J_t,i v+| (post-impact rule): the angles
    of the sliding toes' s_i solve  s_i x (J_t,i v+) = 0, s_i . J_t,i v+ > 0  (scipy root from
    a few starts: pre-impact direction, sticking-impulse direction, four joint rotations)."""
    k, mu = problem.k, problem.mu
    slides = [i for i, lab in enumerate(labels) if lab == SLIDE and mu[i] > 0]

    def dirs_of(phi):
        d = [None] * k
        for j, i in enumerate(slides):
            d[i] = np.array([np.cos(phi[j]), np.sin(phi[j])])
        return d

    if not slides:
        sol = problem.solve(labels, [None] * k)
        return [sol] if sol.equation_residual <= tol and _admissible(sol, problem, u_scale, g_norm, tol) else []

    def residual(phi):
        sol = problem.solve(labels, dirs_of(phi))
        out = []
        for j, i in enumerate(slides):
            st = sol.sigma[i, 1:]
            out.append((np.cos(phi[j]) * st[1] - np.sin(phi[j]) * st[0]) / u_scale)
        return np.array(out)

    u = problem.c.reshape(k, 3)
    stick = problem.solve(tuple(STICK if lab == SLIDE else lab for lab in labels), [None] * k)
    free = problem.solve(labels, [np.zeros(2) if lab == SLIDE else None for lab in labels])  # no friction
    per_toe = [
        [np.arctan2(u[i, 2], u[i, 1]), np.arctan2(-stick.lam[i, 2], -stick.lam[i, 1]), np.arctan2(free.sigma[i, 2], free.sigma[i, 1])]
        for i in slides
    ]
    starts = [np.array(c) for c in itertools.islice(itertools.product(*per_toe), 27)]
    starts += [starts[0] + off for off in (0.5 * np.pi, np.pi, 1.5 * np.pi)]
    # a ring of joint rotations: hybr from the starts above missed a root at one robot state
    # (found with scipy 1.17; the residual is 2 pi periodic in each angle)
    starts += [starts[0] + off for off in np.linspace(0.0, 2.0 * np.pi, 13)[1:-1] if not np.isclose(off % (0.5 * np.pi), 0.0)]
    found = []

    def ncp_start():
        # last resort: the slip directions of Pinocchio's own NCP solution (ADMM), then checked
        # by this labelling's equations like any start (measured: hybr missed an all-sliding root
        # at one robot state from every other start)
        from robots.contact.pinocchio_terms import pinocchio_ncp
        if getattr(problem, "_ncp_sigma", None) is None:   # one NCP solve per impact problem
            problem._ncp_sigma = np.asarray(pinocchio_ncp(problem.G, problem.c, problem.mu).sigma).reshape(k, 3)
        sig = problem._ncp_sigma
        return np.array([np.arctan2(sig[i, 2], sig[i, 1]) for i in slides])

    starts = list(starts)
    tried_ncp = False
    while starts:
        phi0 = starts.pop(0)
        if not starts and not found and not tried_ncp:
            tried_ncp = True
            starts.append(ncp_start())
        root = so.root(residual, phi0, method="hybr", tol=1e-14)
        if np.max(np.abs(residual(root.x))) > 1e-11:
            root = so.root(residual, root.x, method="lm", tol=1e-15)
        if np.max(np.abs(residual(root.x))) > 1e-11:
            continue
        sol = problem.solve(labels, dirs_of(root.x))
        if sol.equation_residual > tol or not _admissible(sol, problem, u_scale, g_norm, tol):
            continue
        ok = all(float(np.dot(sol.directions[i], sol.sigma[i, 1:])) > tol * u_scale for i in slides)
        if ok and not any(np.allclose(sol.dv, f.dv, rtol=1e-8, atol=1e-10 * u_scale) for f in found):
            found.append(sol)
    return found


def _solve_labelling(problem, labels, speed, slip_speed_tol, u_scale, g_norm, tol):
    k, mu = problem.k, problem.mu
    directions: list = [None] * k
    zero_speed_slides = [i for i, lab in enumerate(labels) if lab == SLIDE and mu[i] > 0 and speed[i] <= slip_speed_tol]
    for i, lab in enumerate(labels):
        if lab == SLIDE and mu[i] > 0 and speed[i] > slip_speed_tol:
            directions[i] = problem.c[3 * i + 1 : 3 * i + 3] / speed[i]
    if zero_speed_slides:
        # Sticking impulse of those toes (all of them sticking, the others as labelled).
        stick_labels = tuple(STICK if i in zero_speed_slides else lab for i, lab in enumerate(labels))
        stick_dirs = [d if labels[i] != SLIDE or i not in zero_speed_slides else None for i, d in enumerate(directions)]
        stick = problem.solve(stick_labels, stick_dirs)
        if stick.continuum or stick.equation_residual > tol:
            return None
        p_scale = _impulse_scale(stick.lam, u_scale, g_norm)
        for i in zero_speed_slides:
            p_t = stick.lam[i, 1:]
            norm_t = np.linalg.norm(p_t)
            if norm_t <= mu[i] * stick.lam[i, 0] + tol * p_scale or norm_t <= tol * p_scale:
                return None  # inside the cone: the toe sticks, it does not slide
            directions[i] = -p_t / norm_t
    sol = problem.solve(labels, directions)
    if sol.equation_residual > tol:
        return None  # the labelled equations are inconsistent (redundant rows, incompatible data)
    if _admissible(sol, problem, u_scale, g_norm, tol):
        return sol
    if sol.redundant:
        p_scale = _impulse_scale(sol.lam, u_scale, g_norm)
        shifted = problem.shift_in_null_space(sol, lambda lam: _margins(lam, sol.labels, mu, p_scale), p_scale)
        if shifted is not None and _admissible(shifted, problem, u_scale, g_norm, tol):
            return shifted
    return None


def _impulse_scale(lam, u_scale, g_norm):
    return max(float(np.max(np.abs(lam))) if lam.size else 0.0, u_scale / g_norm, 1e-300)


def _margins(lam, labels, mu, p_scale):
    """Sign and cone margins of the non-leaving toes (>= 0 when admissible)."""
    out = []
    cone = smooth_cone_margin(lam, mu, p_scale)
    for i, lab in enumerate(labels):
        if lab == STICK:
            out += [lam[i, 0], cone[i]]
        elif lab == SLIDE:
            out.append(lam[i, 0])
    return np.array(out) if out else np.zeros(1)


def _admissible(sol, problem, u_scale, g_norm, tol) -> bool:
    mu = problem.mu
    p_scale = _impulse_scale(sol.lam, u_scale, g_norm)
    tol_p, tol_u = tol * p_scale, tol * max(u_scale, g_norm * p_scale)
    if not labels_hold(sol.labels, sol.lam, sol.sigma, mu, tol_p, tol_u):
        return False
    # the friction impulse would reverse the slip
    return all(not (lab == SLIDE and mu[i] > 0 and float(np.dot(sol.directions[i], sol.sigma[i][1:])) < -tol_u)
               for i, lab in enumerate(sol.labels))


def _group(problem, kept, v_minus) -> list[ImpactSolution]:
    scale = max(float(np.sqrt(max(v_minus @ problem.M @ v_minus, 0.0))), 1e-300)
    out = []
    for rep, grp in group_equivalent(problem.M, kept, scale):
        v_plus = v_minus + rep.dv
        dirs = direction_array(problem.k, rep.directions)
        out.append(
            ImpactSolution(
                labels=rep.labels,
                v_plus=v_plus,
                P_n=rep.lam[:, 0].copy(),
                P_t=rep.lam[:, 1:].copy(),
                slip_directions=dirs,
                kinetic_energy=0.5 * float(v_plus @ problem.M @ v_plus),
                equivalent_labels=[s.labels for s in grp],
                redundant=any(s.redundant for s in grp),
                continuum=any(s.continuum for s in grp),
            )
        )
    return out


def impact_residuals(M, J_n, J_t, v_minus, v_plus, P_n, P_t, mu, labels, slip_directions) -> dict:
    """Residuals of the impact law at a solution (all 0 for an exact one).

    ``normal_complementarity`` max |P_n,i J_n,i v+| [N s m/s]; ``negative_impulse`` max(-P_n, 0)
    [N s]; ``penetration`` max(-J_n v+, 0) [m/s]; ``cone`` max(|P_t,i| - mu_i P_n,i, 0) [N s];
    ``stick_slip`` max |J_t,i v+| over sticking toes [m/s]; ``slide_direction``
    max |P_t,i + mu_i P_n,i s_i| over sliding toes [N s]; ``reversal`` max(-s_i . J_t,i v+, 0)
    [m/s]; ``momentum`` |M (v+ - v-) - J^T P| [N s]; ``energy_gain`` max(KE+ - KE-, 0) [J].
    """
    J_n, J_t = np.atleast_2d(J_n), np.atleast_2d(J_t)
    k = J_n.shape[0]
    mu = friction_array(mu, k)
    un = J_n @ v_plus
    ut = (J_t @ v_plus).reshape(k, 2)
    P_t = np.asarray(P_t).reshape(k, 2)
    out = {
        "normal_complementarity": float(np.max(np.abs(P_n * un))),
        "negative_impulse": float(max(np.max(-P_n), 0.0)) + 0.0,
        "penetration": float(max(np.max(-un), 0.0)) + 0.0,
        "cone": 0.0,
        "stick_slip": 0.0,
        "slide_direction": 0.0,
        "reversal": 0.0,
        "momentum": float(np.linalg.norm(M @ (v_plus - v_minus) - J_n.T @ P_n - J_t.T @ P_t.ravel())),
        "energy_gain": float(max(0.5 * (v_plus @ M @ v_plus - v_minus @ M @ v_minus), 0.0)),
    }
    for i, lab in enumerate(labels):
        if np.isfinite(mu[i]):
            out["cone"] = max(out["cone"], float(np.linalg.norm(P_t[i]) - mu[i] * P_n[i]))
        if lab == STICK:
            out["stick_slip"] = max(out["stick_slip"], float(np.linalg.norm(ut[i])))
        if lab == SLIDE and mu[i] > 0:
            s = slip_directions[i]
            out["slide_direction"] = max(out["slide_direction"], float(np.linalg.norm(P_t[i] + mu[i] * P_n[i] * s)))
            out["reversal"] = max(out["reversal"], float(-np.dot(s, ut[i])))
        if lab == SLIDE and mu[i] == 0:
            out["slide_direction"] = max(out["slide_direction"], float(np.linalg.norm(P_t[i])))
    out["cone"] = max(out["cone"], 0.0)
    out["reversal"] = max(out["reversal"], 0.0)
    return out
