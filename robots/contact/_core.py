"""Shared linear algebra of the contact laws: one labelled (leave/stick/slide) Delassus solve.

Both the touchdown impact (:mod:`robots.contact.impact`) and the force-level contact set
(:mod:`robots.contact.force`) have the same structure once a label is fixed for every candidate
toe. Per toe i the unknown is a 3-vector lambda_i = (n, t_x, t_y) (impulse [N s] or force [N] of
the ground ON the robot, world axes), and the toe's resulting contact "velocity"

    sigma = G lambda + c,     G = J M^-1 J^T  (Delassus matrix),

where J stacks the per-toe rows (J_n,i; J_t,i) (world z; world x, y) and c is the contact
velocity before the impulse (impact: c = J v-) or the contact acceleration without contact force
(force level: c = J M^-1 (tau - h) + Jdot v). Labels impose

* ``leave``: lambda_i = 0                              (3 equations)
* ``stick``: sigma_i = 0                               (3 equations)
* ``slide`` with a unit direction s_i (2-vector): lambda_t,i = -mu_i lambda_n,i s_i and
  sigma_n,i = 0                                        (3 equations)

The unknowns are reduced (lambda = B x, x = the free components) and the square system
(E G B) x = -E c is solved by SVD. Redundant contact rows (e.g. two toes with identical lateral
constraints) make it singular: then x is the MINIMUM-NORM least-squares solution (in the reduced
unknowns), the equation residual says whether the labelled system is consistent, and the null
space is classified: if it does not change the velocity (M^-1 J^T B N = 0, always the case
without sliding toes) the forces are merely non-unique ("redundant"); if it does, the label
admits a continuum of motions ("continuum", reported, never hidden).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.optimize as so

LEAVE, STICK, SLIDE = "leave", "stick", "slide"
LABELS = (LEAVE, STICK, SLIDE)

_RCOND = 1e-10  # singular values below _RCOND * s_max count as redundant directions
#: a null direction moves the motion by more than this (relative) for a continuum. A direction
#: cut at singular value s moves it by ~sqrt(s / s_max) (the motion's energy is s), so the
#: test is sqrt(_RCOND), consistent with the cut (measured: the quadrupedal gait's front toes
#: 0.22 um apart in the sagittal projection, s = 1.2e-13 of 18, moved it by ~1e-7, which the
#: earlier 1e-8 called a continuum of motions)
_CONTINUUM = _RCOND ** 0.5


def stack_rows(J_n: np.ndarray, J_t: np.ndarray) -> np.ndarray:
    """Per-toe blocks (J_n,i; J_t,i x; J_t,i y) stacked as a (3k x nv) matrix.

    ``J_n`` is (k x nv) (one world-z row per toe), ``J_t`` (2k x nv) with rows (x_i, y_i) per
    toe in toe order.
    """
    J_n = np.atleast_2d(np.asarray(J_n, dtype=float))
    J_t = np.atleast_2d(np.asarray(J_t, dtype=float))
    k, nv = J_n.shape
    if J_t.shape != (2 * k, nv):
        raise ValueError(f"J_t has shape {J_t.shape}; expected (2k, nv) = {(2 * k, nv)} for J_n of shape {J_n.shape}")
    J = np.empty((3 * k, nv))
    J[0::3], J[1::3], J[2::3] = J_n, J_t[0::2], J_t[1::2]
    return J


def stack_vector(c_n: np.ndarray, c_t: np.ndarray) -> np.ndarray:
    """Per-toe (n, t_x, t_y) stacking of a normal (k) and a tangential (2k) vector."""
    c_n = np.asarray(c_n, dtype=float).ravel()
    c_t = np.asarray(c_t, dtype=float).ravel()
    k = c_n.size
    if c_t.size != 2 * k:
        raise ValueError(f"tangential vector of size {c_t.size}; expected 2k = {2 * k}")
    out = np.empty(3 * k)
    out[0::3], out[1::3], out[2::3] = c_n, c_t[0::2], c_t[1::2]
    return out


def friction_array(mu, k: int) -> np.ndarray:
    mu = np.broadcast_to(np.asarray(mu, dtype=float), (k,)).copy()
    if np.any(np.isnan(mu)) or np.any(mu < 0):
        raise ValueError(f"friction coefficients {mu!r} must be >= 0 (np.inf allowed: no slip)")
    return mu


def symmetric(M: np.ndarray) -> np.ndarray:
    M = np.asarray(M, dtype=float)
    return 0.5 * (M + M.T)


@dataclass
class LabelledSolve:
    """lambda and sigma (both (k, 3), columns n, t_x, t_y) of one labelling."""

    labels: tuple[str, ...]
    directions: tuple  # per toe: unit 2-vector s_i for slide, else None
    lam: np.ndarray
    sigma: np.ndarray
    dv: np.ndarray  # M^-1 J^T lambda (nv): the velocity jump (impact) or acceleration change
    equation_residual: float  # relative residual of the labelled equations
    null_basis: np.ndarray  # (m x d) null space of the reduced system (reduced unknowns)
    reduction: np.ndarray  # B (3k x m)
    continuum: bool  # the null space changes the motion
    redundant: bool  # the null space changes only the forces


class DelassusProblem:
    """G, c and W = M^-1 J^T of one candidate set, and the labelled solves on it."""

    def __init__(self, M: np.ndarray, J: np.ndarray, c: np.ndarray, mu: np.ndarray):
        self.M = symmetric(M)
        self.J = np.asarray(J, dtype=float)
        self.k = self.J.shape[0] // 3
        self.c = np.asarray(c, dtype=float).ravel()
        self.mu = mu
        self.factor = sla.cho_factor(self.M)
        self.W = sla.cho_solve(self.factor, self.J.T)
        self.G = symmetric(self.J @ self.W)

    def solve(self, labels, directions) -> LabelledSolve:
        k, G, c = self.k, self.G, self.c
        cols, rows = [], []
        for i, (label, s) in enumerate(zip(labels, directions)):
            if label == STICK:
                for d in range(3):
                    col = np.zeros(3 * k)
                    col[3 * i + d] = 1.0
                    cols.append(col)
                rows += [3 * i, 3 * i + 1, 3 * i + 2]
            elif label == SLIDE:
                col = np.zeros(3 * k)
                col[3 * i] = 1.0
                if self.mu[i] > 0:
                    col[3 * i + 1 : 3 * i + 3] = -self.mu[i] * np.asarray(s, dtype=float)
                cols.append(col)
                rows.append(3 * i)
            elif label != LEAVE:
                raise ValueError(f"unknown label {label!r}")
        m = len(cols)
        B = np.array(cols).T if m else np.zeros((3 * k, 0))
        if m:
            A = G[rows] @ B
            b = -c[rows]
            U, S, Vt = np.linalg.svd(A)
            # the cut is relative to the size of the problem's own rows, not to A's largest
            # singular value: a labelling whose A is zero up to rounding (Painleve's critical
            # friction, in any unit of mass) is rank deficient, not of full rank 1e-19
            size = np.linalg.norm(G[rows], 2) * np.linalg.norm(B, 2)
            rank = int(np.sum(S > _RCOND * size)) if size > 0 else 0
            x = Vt[:rank].T @ ((U[:, :rank].T @ b) / S[:rank])
            null = Vt[rank:].T
            scale = max(np.linalg.norm(b), np.linalg.norm(A, 2) * np.linalg.norm(x), 1e-300)
            residual = float(np.linalg.norm(A @ x - b) / scale)
        else:
            x, null, residual = np.zeros(0), np.zeros((0, 0)), 0.0
        lam = B @ x
        continuum = redundant = False
        if null.size:
            motion = self.W @ B @ null
            wb = max(np.linalg.norm(self.W @ B, 2), 1e-300)
            continuum = bool(np.linalg.norm(motion, 2) > _CONTINUUM * wb)
            redundant = not continuum
        return LabelledSolve(
            labels=tuple(labels),
            directions=tuple(directions),
            lam=lam.reshape(k, 3),
            sigma=(G @ lam + c).reshape(k, 3),
            dv=self.W @ lam,
            equation_residual=residual,
            null_basis=null,
            reduction=B,
            continuum=continuum,
            redundant=redundant,
        )

    def shift_in_null_space(self, sol: LabelledSolve, margins, scale: float, bound: float = 1e3) -> LabelledSolve | None:
        """Move lambda inside the force-only null space to satisfy ``margins(lam) >= 0``.

        Used when the minimum-norm forces of a redundant labelling violate a sign or cone
        condition that another, equally valid force distribution satisfies (the squeeze between
        two toes with identical lateral rows is free). Maximises the smallest margin by SLSQP;
        returns the shifted solve, or None if no shift makes every margin >= 0.

        ``scale``: the size of the forces (or impulses), in their unit; ``margins`` are in that
        unit too. SLSQP works on the shift and the margins divided by it (its tolerances are
        absolute), and each shift coordinate is bounded by ``bound * scale``.
        """
        if not sol.redundant:
            return None
        BN = sol.reduction @ sol.null_basis
        lam0 = sol.lam.ravel()
        d = BN.shape[1]

        def cons(u):
            return margins((lam0 + scale * (BN @ u[:d])).reshape(self.k, 3)) / scale - u[d]

        u0 = np.zeros(d + 1)
        u0[d] = float(np.min(margins(sol.lam))) / scale
        res = so.minimize(
            lambda u: -u[d],
            u0,
            method="SLSQP",
            constraints=[{"type": "ineq", "fun": cons}],
            bounds=[(-bound, bound)] * d + [(None, bound)],
            options={"ftol": 1e-14, "maxiter": 200},
        )
        lam = (lam0 + scale * (BN @ res.x[:d])).reshape(self.k, 3)
        if np.min(margins(lam)) < 0:
            return None
        return LabelledSolve(
            labels=sol.labels,
            directions=sol.directions,
            lam=lam,
            sigma=(self.G @ lam.ravel() + self.c).reshape(self.k, 3),
            dv=self.W @ lam.ravel(),
            equation_residual=sol.equation_residual,
            null_basis=sol.null_basis,
            reduction=sol.reduction,
            continuum=False,
            redundant=True,
        )


def smooth_cone_margin(lam: np.ndarray, mu: np.ndarray, scale: float) -> np.ndarray:
    """mu lambda_n - sqrt(|lambda_t|^2 + eps^2) + eps per toe (a differentiable cone margin)."""
    eps = 1e-9 * scale
    finite = np.where(np.isfinite(mu), mu, 0.0)
    margin = finite * lam[:, 0] - np.sqrt(np.sum(lam[:, 1:] ** 2, axis=1) + eps**2) + eps
    return np.where(np.isfinite(mu), margin, lam[:, 0])


def labels_hold(labels, lam: np.ndarray, sigma: np.ndarray, mu: np.ndarray, tol_value: float, tol_rate: float) -> bool:
    """The sign and cone conditions every labelling must meet, at force or impulse level.

    Per toe i with value lam[i] = (normal, t1, t2) (force [N] or impulse [N s]) and contact rate
    sigma[i] (acceleration [m/s^2] or velocity [m/s], normal first): a LEAVE toe must not
    penetrate (sigma_n >= -tol_rate); a STICK or SLIDE toe must be pushed, not pulled
    (lam_n >= -tol_value); a STICK toe's tangential part must lie in the cone
    |lam_t| <= mu lam_n + tol_value (with mu = inf: no tangential part without a normal one).
    The level-specific conditions (slip onset direction, slip reversal) are the caller's.
    """
    for i, lab in enumerate(labels):
        f, s = lam[i], sigma[i]
        if lab == LEAVE and s[0] < -tol_rate:
            return False
        if lab in (STICK, SLIDE) and f[0] < -tol_value:
            return False
        if lab == STICK and np.isfinite(mu[i]) and np.linalg.norm(f[1:]) > mu[i] * f[0] + tol_value:
            return False
        if lab == STICK and np.isinf(mu[i]) and f[0] <= tol_value and np.linalg.norm(f[1:]) > tol_value:
            return False  # mu = inf still transmits no friction without a normal value
    return True


def group_equivalent(M: np.ndarray, kept, scale: float, rtol: float = 1e-7):
    """Labellings whose velocity (or acceleration) change dv agree in the energy norm of M to
    ``rtol * scale``, grouped: a list of (representative, group). The representative is the
    group's labelling with the most LEAVE, then STICK labels (the least sliding)."""
    norm_m = lambda x: float(np.sqrt(max(x @ M @ x, 0.0)))  # noqa: E731
    groups: list[list] = []
    for sol in kept:
        for grp in groups:
            if norm_m(sol.dv - grp[0].dv) <= rtol * scale:
                grp.append(sol)
                break
        else:
            groups.append([sol])
    return [(max(grp, key=lambda s: (s.labels.count(LEAVE), s.labels.count(STICK))), grp) for grp in groups]


def direction_array(k: int, directions) -> np.ndarray:
    """The slip directions of k toes as a (k, 2) array, NaN rows where a toe has none."""
    out = np.full((k, 2), np.nan)
    for i, d in enumerate(directions):
        if d is not None:
            out[i] = d
    return out


def stick_preferred(solutions) -> int | None:
    """The index of the solution the *stick preference* picks among several distinct consistent
    ones (impact or force level), or None when it picks none.

    It picks a solution only if every solution keeps the same toes in contact, none is a
    continuum, and its sticking toes include every other solution's: the solutions differ only
    in whether toes at rest stay at rest, and this one keeps at rest every toe that Coulomb's
    law lets stay. At an impact that is the stated law itself (a toe sticks if its sticking
    impulse is in the cone, slides otherwise); at the force level it is the limit of a stiff
    tangential compliance (a toe at rest loads its tangential spring and slides only once that
    force reaches the cone, so a consistent stick persists). Solutions that differ in which toes
    leave, or whose sticking sets are not nested, stay undecided.
    """
    if len(solutions) < 2 or any(getattr(s, "continuum", False) for s in solutions):
        return None
    contact = {frozenset(i for i, lab in enumerate(s.labels) if lab != LEAVE) for s in solutions}
    if len(contact) != 1:
        return None
    sticks = [frozenset(i for i, lab in enumerate(s.labels) if lab == STICK) for s in solutions]
    best = [j for j, st in enumerate(sticks) if all(st >= other for other in sticks)]
    return best[0] if len(best) == 1 else None
