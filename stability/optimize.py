"""Gait optimisation: the best orbit, over its section state and some parameters, whose Poincaré
map has spectral radius <= rho_max.

The decision variables are y = (z, p_f): the orbit's section coordinates z and the free
parameters p_f (every other parameter held at its starting value). The nonlinear program, solved
by IPOPT through CasADi's ``nlpsol``:

    minimise    objective(z, p)
    subject to  P(z, p) - z = 0                  z is a fixed point of the map (a periodic orbit)
                S_k(J(z, p) / rho_max) >= 0      Jury's conditions (nz <= 2): spectral radius of J <= rho_max
                or  s^2 X - A^T X A = m^2 I, ...     Stein's (any nz), A = J / rho_max: spectral radius < rho_max
                T_i(z, p) >= 0                   no segment of the mode sequence shrinks away
                s_i dg_i/dt (x_i^-) >= 0         no event grazes its guard
                s_ih h(x_i^-) >= 0               no other guard h of segment i's mode has fired
                lo <= p_f <= hi

**The spectral-radius constraint** (J = dP/dz, the exact map Jacobian). The eigenvalues' moduli
are not smooth where two multipliers meet (a real pair becoming complex), so the constraint is
put on the coefficients of J's characteristic polynomial instead, by Jury's (Schur-Cohn)
conditions, which are polynomials in the entries of J. With t = tr J / rho_max and
d = det J / rho_max^2:

* nz = 1: 1 - (J / rho_max)^2 >= 0;
* nz = 2: 1 - d >= 0, 1 - t + d >= 0, 1 + t + d >= 0 (the stability triangle).

Each set is *exactly* {J : spectral radius <= rho_max} (an iff, boundary included: the closed
triangle is where both roots of z^2 - t z + d lie in the closed unit disk), so the optimum is not
made conservative, and the condition that binds names what reaches the circle: a real multiplier
at +rho_max or -rho_max, or (nz = 2, 1 - d) a complex pair. Jury's conditions grow quickly
with the degree, so above 2 coordinates (the robot's map has 20) the constraint is Stein's.

**Stein's formulation** (the discrete Lyapunov theorem): rho(A) < 1 iff there is X = X^T > 0
with X - A^T X A > 0. With A = J / rho_max the NLP carries extra variables: a lower-triangular
L (nz (nz + 1) / 2 entries, X = L L^T), a scale m and the certified radius s (in units of
rho_max), with the constraints

    s^2 X - A^T X A - m^2 I = 0  (its lower triangle),   tr X - nz = 0,   1 - s >= 0,   m >= eps

(:data:`STEIN_EPS`; diag L >= 0 only picks one of L's 2^nz sign patterns). At s = 1, m > 0 makes
X - A^T X A = m^2 I > 0, and then X > 0 (X u = 0 would give m^2 |u|^2 = -|L^T A u|^2): the
constraint is **strict**, rho(J) < rho_max, and smooth (polynomials in J, L, m, s; no
eigenvalues). X is *unique* given J (X = m^2 S, S = sum_k (A^T)^k A^k the Stein solution, m^2 =
nz / tr S): a free right-hand side M M^T left a manifold of certificates along which IPOPT
drifted to degenerate ones. So the constraint says tr S(J / rho_max) <= nz / eps^2.

*How conservative eps makes it*: tr S >= sum_k rho(A)^(2k) = 1 / (1 - rho(A)^2), so the optimum
has rho <= rho_max sqrt(1 - eps^2 / nz) (strict); and for a diagonalisable J (eigenvector matrix
V, condition number kappa) tr S <= nz kappa^2 / (1 - rho(A)^2), so every J with rho <= rho_max
sqrt(1 - eps^2 kappa^2) is admitted: the cut is at most rho_max (1 - sqrt(1 - eps^2 kappa^2))
~ rho_max eps^2 kappa^2 / 2, 5e-9 rho_max kappa^2 at eps = 1e-4. For nz = 1 it is exact: the
optimum sits at rho = rho_max sqrt(1 - eps^2); for a normal J, sum_i 1 / (1 - |lambda_i /
rho_max|^2) = nz / eps^2. IPOPT meets 1 - s >= 0 to its constraint tolerance (s - 1 ~ 1e-9
at the hopper's optimum), which eps's margin (eps^2 / 2 = 5e-9 relative) covers: the ordinary
multipliers stay below rho_max.

*Why s*: where the start violates the constraint (rho(J_0) > rho_max) there is no X for A; with
s the start is feasible (:func:`stein_start`: s = 1.01 rho(J_0) / rho_max, X from SciPy's
``solve_discrete_lyapunov`` for J_0 / (s rho_max), scaled to trace nz, m from it) and only
1 - s >= 0 is violated; IPOPT moves s to 1 while X follows J. An infeasible start made the
iterates shrink X onto an invariant subspace (a certificate for part of the spectrum). Where the
start already meets the constraint, s = 1 (raised in 1 % steps if m would start below 2 eps).

Stein's constraint has no per-eigenvalue parts, so what binds (1 - s >= 0, with m at eps) is
named from the eigenvalues of J at the optimum (:func:`nearest_the_circle`): the multiplier(s)
within 1e-6 (relative) of its spectral radius. Whatever the formulation, :func:`verify_optimum`
recomputes the multipliers the ordinary way. ``spectral_constraint="auto"`` takes Jury's for
nz <= 2 and Stein's above. Stein's adds nz (nz + 1) / 2 + 2 variables and nz (nz + 1) / 2 + 2
constraints (212 each for the robot's 20 coordinates).

**Derivatives.** The map is the CVODES route of :mod:`stability.poincare`, a CasADi graph through
CVODES and the event rootfinders, so J is its exact Jacobian; the gradient of S_k (or of Stein's
residuals) needs dJ/d(z, p),
the map's second derivatives, and CasADi differentiates the graph once more (the sensitivities'
own sensitivities, the rootfinders' implicit derivatives again): exact, not finite differences.
:func:`constraint_gradient_check` compares them with central differences of the exact
Jacobians of the *other* route (the variational equations, :mod:`stability.variational`). IPOPT
uses its limited-memory (L-BFGS) approximation of the Lagrangian's Hessian, so no third
derivatives are needed. That is ``second_derivatives="exact"``; with ``"fd"`` (what ``"auto"``
takes above :data:`EXACT_MAX_STATES` states: the robot, whose twice-differentiated CVODES graph
cannot be built) the map, J and dP/dp come from the variational route (exact), and only dJ and
the durations' and event states' derivatives are central differences of exact values and
Jacobians (:class:`_NumericOrbitMap`); the gradient check then uses the CVODES route's Jacobians.

**The mode sequence is held** at the starting orbit's: the map is evaluated along it, and the
duration and transversality constraints keep it what the flow does; when one of them binds, the
optimum sits where the sequence would change and the result names that constraint. A guard
*outside* the sequence that would fire first is seen by the **unfired** constraints
(:func:`other_guards`): every other guard h of segment i's mode that is on its unfired side at
the start's segment end stays there, s_ih h(x_i^-) / |h_0| >= 0 (s_ih = +1 for a falling guard,
-1 for a rising one); when one binds, the sequence would change there by h firing first (a toe
lifting off by extension instead of force, a trunk touching the ground), and the result names it
``unfired[mode[guard]: h]``. Checked at the segment's end only: a guard that crosses and comes
back within the segment is not seen, and :func:`verify_optimum` finds it by simulating from the
optimum. ``unfired_constraints=False`` leaves them out.

**Scaling.** IPOPT sees y in units of each variable's starting magnitude: z = z0 + s_z u,
p_f = p0_f + s_p v, s = |start value| (1 in the variable's own unit where the start is 0); the
fixed-point residual is scaled by s_z, the durations, guard rates and unfired guards by their
starting values, the objective by its starting gradient's largest entry in y (1 where that is 0).

The objective is any scalar CasADi expression of (z, p) (:class:`Objective`); this module
offers :func:`distance_objective`, the nearest orbit to the start in the scaled norm above.
Nothing here knows what a parameter means; the study names them (``studies.jobs.optimize``).
"""
from __future__ import annotations

import math
import os
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .checks import decay_rate
from .fixed_points import fixed_point
from .floquet import floquet_multipliers, max_modulus
from .numeric_function import NumericFunction
from .orbit import NoFixedPoint, section_points, section_returns
from .poincare import poincare_map, quiet_casadi
from .simulate import SimulationError
from .system import FALLING, RISING, HybridSystem, ModeSequence, Section, as_vector

__all__ = ["SPECTRAL_CONSTRAINTS", "STEIN_EPS", "NumericConstraint", "Objective", "Optimum", "OrbitNLP", "constraint_gradient_check",
           "distance_objective", "jury_conditions", "nearest_the_circle", "optimize_orbit", "other_guards",
           "spectral_formulation",
           "stein_residuals", "stein_start", "variable_scale", "verify_optimum"]

#: A scaled inequality below this counts as active at the optimum (or, negative, as violated); so
#: does one whose multiplier exceeds its value (optimize_orbit).
ACTIVE_TOL = 1e-6
#: A scaled inequality below this (but not active) is reported as near its limit: where the held
#: sequence is about to change, IPOPT stalls short of the grazing point (the event time's
#: derivative grows without bound there), so "near" is what names that constraint.
NEAR_TOL = 0.05
#: Relative excess of the verified spectral radius over rho_max still accepted: IPOPT meets its
#: constraints to its tolerance (about 1e-9 in Jury's scaled conditions), not exactly.
RHO_SLACK = 1e-7
#: The largest scaled fixed-point residual |P(z) - z| / s_z of a feasible optimum.
FEASIBILITY_TOL = 1e-8
#: A guard value within this of zero at the start's segment end says nothing about the guard's
#: side, so it gets no "unfired" constraint (:func:`other_guards`).
UNFIRED_MIN = 1e-12


@dataclass(frozen=True)
class Objective:
    """What the optimiser minimises: ``expression(z, p)``, a scalar CasADi expression of the
    section coordinates z and the *full* parameter vector p (both MX), differentiable by CasADi
    (it may call the map: ``OrbitNLP`` passes the same z and p the constraints use); or, for the
    reduced NLP only (:mod:`stability.reduced`), ``numeric(z, p) -> float`` of an orbit's section
    point and parameters (NumPy; e.g. a power averaged over a simulated period), differentiated
    there by central differences like the constraints. Give one of the two."""

    name: str
    description: str
    expression: Callable[[ca.MX, ca.MX], ca.MX] | None = None
    numeric: Callable[[np.ndarray, np.ndarray], float] | None = field(default=None, compare=False)

    def __post_init__(self):
        if (self.expression is None) == (self.numeric is None):
            raise ValueError(f"objective {self.name!r}: give an expression or a numeric function, not both or neither")


@dataclass(frozen=True)
class NumericConstraint:
    """A constraint of the reduced NLP (:mod:`stability.reduced`) beyond its own: ``value(z, p)``
    of an orbit's section point and its full parameter vector (NumPy, e.g. the least normal
    force of a simulated period), feasible where it is >= 0 (``equality``: == 0). The value is
    what IPOPT sees, so give it in a stated scale of order 1 (``description`` says which);
    differentiated by central differences of exact orbits, like the reduced NLP's own. A NaN
    value means no value there (IPOPT cuts its step back)."""

    name: str
    description: str
    value: Callable[[np.ndarray, np.ndarray], float] = field(compare=False)
    equality: bool = False

    def __post_init__(self):
        if not (isinstance(self.name, str) and self.name.strip()):
            raise ValueError(f"a numeric constraint needs a name, got {self.name!r}")
        if not callable(self.value):
            raise ValueError(f"constraint {self.name!r}: value must be callable, got {self.value!r}")


def variable_scale(values) -> np.ndarray:
    """|v| per entry, 1 (in the entry's own unit) where v = 0: the unit of a relative change."""
    v = np.abs(np.asarray(values, dtype=float).reshape(-1))
    return np.where(v > 0, v, 1.0)


def distance_objective(z0, p0, free: Sequence[int], *, state_weight: float = 1.0) -> Objective:
    """Half the squared scaled distance to the start: 0.5 * (sum_k ((p_k - p0_k) / s_k)^2 over the
    free parameters + state_weight * sum_j ((z_j - z0_j) / s_j)^2), s = |start value| (1 where it
    is 0): relative changes, so parameters of different units are compared fairly."""
    if not (math.isfinite(state_weight) and state_weight >= 0):
        raise ValueError(f"state_weight must be a finite number >= 0, got {state_weight!r}")
    z0 = np.asarray(z0, dtype=float).reshape(-1)
    p0 = np.asarray(p0, dtype=float).reshape(-1)
    free = list(free)
    sz, sp = variable_scale(z0), variable_scale(p0[free])

    def expression(z, p):
        dp = (ca.vertcat(*[p[i] for i in free]) - p0[free]) / sp
        dz = (z - z0) / sz
        return 0.5 * (ca.sumsqr(dp) + state_weight * ca.sumsqr(dz))

    return Objective("distance", f"0.5 * (sum over the free parameters of ((p - p_start) / |p_start|)^2 + "
                                 f"{state_weight:g} * sum over the section coordinates of ((z - z_start) / "
                                 f"|z_start|)^2) (relative changes; a start value of 0 is scaled by 1 in its "
                                 f"unit)", expression)


def jury_conditions(J, rho_max: float):
    """Jury's conditions on J / rho_max (module docstring): all >= 0 iff the spectral radius of
    J is <= rho_max. ``J`` a NumPy array (returns a list of floats) or a CasADi matrix (returns
    a column); nz = 1 or 2."""
    n = J.shape[0]
    if n == 1:
        lam = J[0, 0] / rho_max
        out = [1 - lam * lam]
    elif n == 2:
        t = (J[0, 0] + J[1, 1]) / rho_max
        d = (J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]) / rho_max**2
        out = [1 - d, 1 - t + d, 1 + t + d]
    else:
        raise ValueError(f"Jury's conditions cover section dimensions 1 and 2; this section has {n} "
                         f"coordinates (Stein's formulation covers any: spectral_constraint='stein')")
    return ca.vertcat(*out) if isinstance(J, (ca.MX, ca.SX, ca.DM)) else [float(v) for v in out]


def jury_names(nz: int) -> list[str]:
    """What each of :func:`jury_conditions` says when it binds."""
    if nz == 1:
        return ["spectral_radius[the multiplier at +-rho_max]"]   # the sign is the optimum's (optimize_orbit)
    return ["spectral_radius[a complex pair (or the product of the multipliers) at |lambda| = rho_max]",
            "spectral_radius[a real multiplier at +rho_max]",
            "spectral_radius[a real multiplier at -rho_max]"]


def spectral_radius_from_jury(values, rho_max: float) -> float:
    """The spectral radius whose Jury values (:func:`jury_conditions`) are ``values``."""
    v = np.asarray(values, dtype=float).reshape(-1)
    if v.size == 1:
        return rho_max * math.sqrt(max(0.0, 1.0 - v[0]))
    d, t = 1.0 - v[0], 0.5 * (v[2] - v[1])
    return rho_max * float(np.abs(np.roots([1.0, -t, d])).max())


#: The formulations of the spectral-radius constraint (``spectral_constraint``).
SPECTRAL_CONSTRAINTS = ("jury", "stein", "auto")
#: Stein's lower bound on m (dimensionless: X has trace nz and A = J / rho_max), s^2 X - A^T X A
#: = m^2 I: strict, and conservative by at most rho_max eps^2 kappa^2 / 2 (module docstring)
STEIN_EPS = 1e-4
#: Stein's certified radius starts this much above the start's spectral radius (where that is
#: above rho_max): s = START_MARGIN rho(J_0) / rho_max.
START_MARGIN = 1.01
#: Multipliers whose modulus is within this (relative) of the spectral radius are named as
#: nearest the circle.
NEAREST_REL = 1e-6


def spectral_formulation(choice: str, nz: int) -> str:
    """``"jury"`` or ``"stein"`` for ``choice`` (jury, stein or auto: Jury's for nz <= 2, Stein's
    above); ValueError naming a bad choice, or Jury's asked for above 2 coordinates."""
    if choice not in SPECTRAL_CONSTRAINTS:
        raise ValueError(f"spectral_constraint must be one of {', '.join(SPECTRAL_CONSTRAINTS)}, got {choice!r}")
    if choice == "auto":
        return "jury" if nz <= 2 else "stein"
    if choice == "jury" and nz > 2:
        raise ValueError(f"spectral_constraint 'jury' covers section dimensions 1 and 2; this section has {nz} "
                         f"coordinates (use 'stein' or 'auto')")
    return choice


def _lower(n: int) -> list[tuple[int, int]]:
    """The lower triangle's (row, column) pairs, row by row: the order of L's and M's entries."""
    return [(i, j) for i in range(n) for j in range(i + 1)]


def lower_triangular(entries, n: int):
    """The n x n lower-triangular matrix of ``entries`` (:func:`_lower`'s order): a CasADi vector
    gives a CasADi matrix, anything else a NumPy array."""
    if isinstance(entries, (ca.MX, ca.SX, ca.DM)):
        out = type(entries).zeros(n, n)
        for k, (i, j) in enumerate(_lower(n)):
            out[i, j] = entries[k]
        return out
    out = np.zeros((n, n))
    for k, (i, j) in enumerate(_lower(n)):
        out[i, j] = np.asarray(entries, dtype=float).reshape(-1)[k]
    return out


def lower_entries(T) -> np.ndarray:
    """The entries of a lower-triangular NumPy matrix in :func:`_lower`'s order."""
    return np.array([T[i, j] for i, j in _lower(T.shape[0])], dtype=float)


def stein_residuals(J, L, m, s, rho_max: float):
    """Stein's equalities (module docstring): the lower triangle of s^2 X - A^T X A - m^2 I,
    X = L L^T, A = J / rho_max, then tr X - nz. NumPy arrays (a float array) or CasADi matrices
    (a column); ``s`` the certified radius in units of rho_max."""
    n = J.shape[0]
    A = J / rho_max
    if isinstance(J, (ca.MX, ca.SX, ca.DM)):
        X = ca.mtimes(L, L.T)
        R = s**2 * X - ca.mtimes([A.T, X, A]) - m**2 * ca.DM.eye(n)
        return ca.vertcat(*[R[i, j] for i, j in _lower(n)], ca.trace(X) - n)
    X = L @ L.T
    R = s**2 * X - A.T @ X @ A - m**2 * np.eye(n)
    return np.array([R[i, j] for i, j in _lower(n)] + [np.trace(X) - n])


def stein_start(J, rho_max: float, eps: float = STEIN_EPS) -> tuple[np.ndarray, float, float]:
    """(L, m, s) at the start (module docstring, *Start*), where Stein's equalities hold exactly:
    s = max(1, 1.01 rho(J) / rho_max), raised by 1 % steps while m < 2 eps; X = c S, S solving
    S - B^T S B = I for B = J / (s rho_max) (SciPy's ``solve_discrete_lyapunov``), c = nz / tr S,
    so that s^2 X - A^T X A = s^2 c I: m = s sqrt(c)."""
    from scipy.linalg import solve_discrete_lyapunov

    J = np.asarray(J, dtype=float)
    n = J.shape[0]
    s = max(1.0, START_MARGIN * max_modulus(floquet_multipliers(J)) / rho_max)
    while True:
        S = solve_discrete_lyapunov((J / (s * rho_max)).T, np.eye(n))        # B^T S B - S + I = 0
        c = n / np.trace(S)
        if s * math.sqrt(c) >= 2 * eps:
            break
        s *= START_MARGIN
    X = c * 0.5 * (S + S.T)
    return np.linalg.cholesky(X), s * math.sqrt(c), s


def nearest_the_circle(J, rel: float = NEAREST_REL) -> str:
    """The multiplier(s) of J whose modulus is within ``rel`` of its spectral radius, in words: what
    reaches the circle rho_max when Stein's constraint binds (it has no per-eigenvalue parts)."""
    lam = np.linalg.eigvals(np.asarray(J, dtype=float))
    rho = float(np.abs(lam).max())
    parts = []
    for v in sorted(lam[np.abs(lam) >= rho * (1 - rel)], key=lambda c: (-c.real, -c.imag)):
        if abs(v.imag) <= 1e-12 * max(rho, 1e-300):
            parts.append(f"a real multiplier at {'+' if v.real >= 0 else '-'}rho_max (lambda = {v.real:.9g})")
        elif v.imag > 0:
            parts.append(f"a complex pair at |lambda| = rho_max (lambda = {v.real:.6g} +- {v.imag:.6g}i)")
    return " and ".join(parts)


def _unfired_side(guard, value: float) -> float:
    """+1 or -1: the sign of ``guard``'s values on its unfired side (before a crossing in its
    direction: positive for a falling guard, negative for a rising one, the sign it has for one
    that fires either way), or 0 where ``value`` does not tell (on the fired side, or within
    :data:`UNFIRED_MIN` of zero)."""
    if abs(value) <= UNFIRED_MIN:
        return 0.0
    side = {FALLING: 1.0, RISING: -1.0}.get(guard.direction, math.copysign(1.0, value))
    return side if side * value > 0 else 0.0


def other_guards(system: HybridSystem, sequence: ModeSequence, x_events, p) -> list[tuple[int, str, float, float]]:
    """The guards that must stay unfired for the sequence to be what the flow does: for segment i
    (mode m, ended by guard g), every other guard h of m that is on its unfired side at the
    segment's end (``x_events[:, i]``) at parameters p. Returns (i, h's name, its side, its value
    there); a guard on its fired side there (crossed before the segment began and not re-armed,
    like the apex guard after the apex) or within UNFIRED_MIN of zero is left out."""
    X = np.asarray(x_events, float)
    out = []
    for i, tr in enumerate(sequence):
        mode = system.modes[tr.mode]
        for h in mode.guards:
            if tr.guard == h.name or tr.guard.startswith(h.name + " "):
                continue
            value = float(_guard_value(system, tr.mode, h.name)(X[:, i], p))
            side = _unfired_side(h, value)
            if side:
                out.append((i, h.name, side, value))
    return out


def _guard_value(system: HybridSystem, mode: str, guard: str) -> ca.Function:
    """g(x, p), the value of one guard of a mode."""
    x, p = system.symbols()
    return ca.Function("h", [x, p], [system.modes[mode].guard(guard).function(x, p)])


def _guard_rate(system: HybridSystem, mode: str, guard: str) -> ca.Function:
    """dg/dt = grad g(x) . f(x, p) just before the event, for one transition."""
    x, p = system.symbols()
    g = system.modes[mode].guard(guard).function(x, p)
    f = system.modes[mode].vector_field(x, p)
    return ca.Function("guard_rate", [x, p], [ca.jtimes(g, x, f)])


#: How the spectral constraint's gradient gets the map's second derivatives: "exact" (CasADi
#: differentiates the CVODES map twice), "fd" (central differences of the variational route's
#: exact Jacobians) or "auto" (exact up to :data:`EXACT_MAX_STATES` states, fd above).
SECOND_DERIVATIVES = ("exact", "fd", "auto")
#: The largest state dimension "auto" gives the exact second derivatives. Above it CasADi's graph
#: of the CVODES map differentiated twice grows too large to build: for the Minitaur (25 states,
#: 20 section coordinates and a free gain) it took more than 19 GB of memory in 7 minutes before
#: the first IPOPT iteration (Dec 24 2026), and compiled vector fields carry derivatives to second
#: order only (the third that the second derivatives of CVODES' sensitivities need is missing).
EXACT_MAX_STATES = 8
#: Central-difference step of the "fd" second derivatives, relative to each variable's scale
#: (:func:`variable_scale`); the constraint gradient check of the exact route uses the same step.
FD_SECOND_STEP = 1e-5


def resolve_second_derivatives(choice: str, nx: int) -> str:
    """"exact" or "fd" for ``choice`` ("auto": exact for at most EXACT_MAX_STATES states)."""
    if choice not in SECOND_DERIVATIVES:
        raise ValueError(f"second_derivatives = {choice!r}; expected one of {SECOND_DERIVATIVES}")
    if choice == "auto":
        return "exact" if nx <= EXACT_MAX_STATES else "fd"
    return choice


class _NumericOrbitMap(NumericFunction):
    """w = (z, p_f) -> o = (z_next, T, vec X, vec J) from a numeric route (the variational
    equations, :class:`stability.variational.VariationalMap`): exact values and exact Jacobian J,
    with the other parameters held at ``p0``. Its own Jacobian (:meth:`jacobian`) is exact in the
    z_next rows (J and the parameter Jacobian) and central differences of exact values and
    Jacobians in the others (T, X and J: the map's second derivatives), with steps
    ``step * w_scale``. ``vec`` is column-major, as CasADi's reshape."""

    def __init__(self, vmap, nz: int, nx: int, nseg: int, p0, free, durations0, w_scale, step: float):
        self.vmap, self.nz, self.nx, self.nseg = vmap, nz, nx, nseg
        self.p0, self.free = np.array(p0, float), list(free)
        self.durations0 = np.array(durations0, float)
        self.w_scale, self.step = np.asarray(w_scale, float), float(step)
        self.nw, self.no = nz + len(self.free), nz + nseg + nx * nseg + nz * nz
        self.evaluations = {"values": 0, "jacobians": 0}
        super().__init__("numeric_orbit_map", self.nw, self.no, self.value, self.jacobian)

    def outputs(self, w, derivatives: str = "state"):
        """(o, the MapValue) at w. The duration guesses stay the start's, as in the exact route's
        graph: guesses carried from one trial point to the next let the event search land on
        another crossing, a different map (seen on the hopper: IPOPT then "converged" to kt = 4.79
        with a spectral radius of 0.54 that the orbit does not have)."""
        w = np.asarray(w, float).reshape(-1)
        p = self.p0.copy()
        p[self.free] = w[self.nz:]
        value, X = self.vmap.with_events(w[:self.nz], p, self.durations0, derivatives)
        o = np.concatenate([value.z_next, value.durations, X.reshape(-1, order="F"),
                            value.jacobian.reshape(-1, order="F")])
        return o, value

    def value(self, w) -> np.ndarray:
        o, _ = self.outputs(w)
        self.evaluations["values"] += 1
        return o

    def jacobian(self, w) -> np.ndarray:
        w = np.asarray(w, float).reshape(-1)
        jac = np.empty((self.no, self.nw))
        for j in range(self.nw):
            h = self.step * self.w_scale[j]
            e = np.zeros(self.nw)
            e[j] = h
            plus, _ = self.outputs(w + e)
            minus, _ = self.outputs(w - e)
            jac[:, j] = (plus - minus) / (2 * h)
        _, value = self.outputs(w, "all")
        jac[:self.nz, :self.nz] = value.jacobian
        jac[:self.nz, self.nz:] = value.parameter_jacobian[:, self.free]
        self.evaluations["jacobians"] += 1
        return jac


def checked_start(system: HybridSystem, section: Section, sequence: ModeSequence, p0, z0, durations0, free,
                  rho_max) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[int], float]:
    """(p0, z0, durations0, free, rho_max) of an orbit NLP's start, checked and copied: the vectors'
    sizes, distinct free parameter indices in range, rho_max a finite number > 0."""
    if not (isinstance(rho_max, (int, float)) and math.isfinite(rho_max) and rho_max > 0):
        raise ValueError(f"rho_max must be a finite number > 0, got {rho_max!r}")
    p0 = as_vector(p0, system.np, "parameters").copy()
    z0 = as_vector(z0, section.nz, "starting section point").copy()
    durations0 = as_vector(durations0, len(sequence), "starting durations").copy()
    free = [int(i) for i in free]
    if not free or len(set(free)) != len(free) or not all(0 <= i < system.np for i in free):
        raise ValueError(f"free parameter indices must be distinct and in 0..{system.np - 1}, got {free}")
    return p0, z0, durations0, free, float(rho_max)


def check_bounds(parameter_names, free, p0, bounds) -> list[tuple[float, float]]:
    """The free parameters' (lo, hi) bounds, checked: one pair per free parameter (None: none),
    lo <= hi, and the start value p0 inside. Errors name the parameter and the values."""
    names = [parameter_names[i] for i in free]
    if bounds is None:
        bounds = [(-np.inf, np.inf)] * len(free)
    if len(bounds) != len(free):
        raise ValueError(f"bounds: expected {len(free)} (lo, hi) pairs, got {len(bounds)}")
    out = []
    for name, i, (lo, hi) in zip(names, free, bounds):
        lo, hi = float(lo), float(hi)
        if math.isnan(lo) or math.isnan(hi) or lo > hi:
            raise ValueError(f"bounds of {name}: expected lo <= hi, got ({lo}, {hi})")
        if not lo <= p0[i] <= hi:
            raise ValueError(f"bounds of {name}: the start value {p0[i]:g} is outside [{lo:g}, {hi:g}]")
        out.append((lo, hi))
    return out


class OrbitNLP:
    """The nonlinear program of the module docstring, built once: CasADi functions of the scaled
    variables y (``decode`` turns y into (z, p)), with every constraint named.

    ``spectral_constraint``: "jury", "stein" or "auto" (Jury's for nz <= 2, Stein's above; module
    docstring); ``formulation`` is the one used. With Stein's, y = (z, p_f, L, M) ends with L's
    and M's lower triangles (``aux``: their slice), started at :func:`stein_start`'s; ``stein_eps``
    is the bound on diag M."""

    def __init__(self, system: HybridSystem, section: Section, sequence: ModeSequence, p0, z0, durations0,
                 free: Sequence[int], *, rho_max: float, objective: Objective,
                 bounds: Sequence[tuple[float, float]] | None = None, integrator_options: dict | None = None,
                 spectral_constraint: str = "auto", stein_eps: float = STEIN_EPS,
                 second_derivatives: str = "auto", variational_options: dict | None = None,
                 fd_step: float = FD_SECOND_STEP, unfired_constraints: bool = True):
        self.system, self.section, self.sequence = system, section, sequence
        self.p0, self.z0, self.durations0, self.free, self.rho_max = checked_start(
            system, section, sequence, p0, z0, durations0, free, rho_max)
        self.objective = objective
        nz = section.nz
        # a bad choice, or Jury's above 2 coordinates: ValueError before anything is built
        self.formulation = spectral_formulation(spectral_constraint, nz)
        if not (isinstance(stein_eps, (int, float)) and 0 < stein_eps < 1):
            raise ValueError(f"stein_eps must be a number in (0, 1), got {stein_eps!r}")
        self.stein_eps = float(stein_eps)
        self.n_aux = len(_lower(nz)) + 2 if self.formulation == "stein" else 0
        self.bounds = check_bounds(system.parameter_names, self.free, self.p0, bounds)
        self.z_scale, self.p_scale = variable_scale(self.z0), variable_scale(self.p0[self.free])
        self.second_derivatives = resolve_second_derivatives(second_derivatives, system.nx)
        if not (isinstance(fd_step, (int, float)) and math.isfinite(fd_step) and fd_step > 0):
            raise ValueError(f"fd_step must be a finite number > 0, got {fd_step!r}")
        self.fd_step = float(fd_step)
        self.unfired_constraints = bool(unfired_constraints)
        if self.second_derivatives == "exact":
            self.pmap = poincare_map(system, section, sequence, "cvodes", integrator_options)
            self.numeric_map = None
        else:
            self.pmap = poincare_map(system, section, sequence, "variational", variational_options)
            self.numeric_map = _NumericOrbitMap(self.pmap, section.nz, system.nx, len(sequence), self.p0,
                                                self.free, self.durations0,
                                                np.concatenate([self.z_scale, self.p_scale]), self.fd_step)

        self._build(objective)
        self.aux0 = np.zeros(0)
        if self.formulation == "stein":
            L0, m0, s0 = stein_start(np.array(self.map_jacobian(self.z0, self.p0)[3]), self.rho_max, self.stein_eps)
            self.aux0 = np.concatenate([lower_entries(L0), [m0, s0]])

    def _build(self, objective: Objective):
        """The CasADi graph: the map and its exact Jacobian of the decoded y, the scaled constraints
        (fixed point, spectral, durations, guard rates, unfired guards) and the scaled objective."""
        system, section, sequence = self.system, self.section, self.sequence
        nz = section.nz
        ny = nz + len(self.free) + self.n_aux
        zs, ps = ca.MX.sym("z", nz), ca.MX.sym("p", system.np)
        if self.numeric_map is None:
            z_next, T, X = self.pmap.symbolic(zs, ps, self.durations0)
            J = ca.jacobian(z_next, zs)
        else:
            nseg, nx = len(sequence), system.nx
            o = self.numeric_map(ca.vertcat(zs, ps[self.free]))
            z_next, T = o[:nz], o[nz:nz + nseg]
            X = ca.reshape(o[nz + nseg:nz + nseg + nx * nseg], nx, nseg)
            J = ca.reshape(o[nz + nseg + nx * nseg:], nz, nz)
        self.map_jacobian = ca.Function("orbit_map", [zs, ps], [z_next, T, X, J],
                                        ["z", "p"], ["z_next", "T", "x_events", "J"])
        y = ca.MX.sym("y", ny)
        z, p = self._decode_symbolic(y)
        z_next, T, X, J = self.map_jacobian(z, p)
        rates = ca.vertcat(*[_guard_rate(system, tr.mode, tr.guard)(X[:, i], p)
                             for i, tr in enumerate(sequence)])
        T0, rate0, X0 = (np.array(v) for v in ca.Function("raw", [y], [T, rates, X])(np.zeros(ny)))
        T0, rate0 = T0.reshape(-1), rate0.reshape(-1)
        self.duration_scale = np.where(T0 > 0, T0, 1.0)
        self.rate_scale = np.where(rate0 != 0, rate0, 1.0)   # signed: each scaled rate starts at +1
        # every other guard of each segment's mode stays on its unfired side at the segment's end,
        # scaled by its start value (so each starts at +1)
        self.unfired = other_guards(system, sequence, X0, self.p0) if self.unfired_constraints else []
        unfired = [_guard_value(system, sequence.transitions[i].mode, h)(X[:, i], p) * (side / abs(h0))
                   for i, h, side, h0 in self.unfired]
        Js = ca.MX.sym("J", nz, nz)
        spectral = self._spectral_expression(Js, y)
        self.spectral_of_jacobian = ca.Function("spectral", [Js, y], [spectral])   # J of any route
        spectral = self.spectral_of_jacobian(J, y)
        g = ca.vertcat((z_next - z) / self.z_scale, spectral, T / self.duration_scale, rates / self.rate_scale,
                       *unfired)
        if objective.expression is None:
            raise ValueError(f"objective {objective.name!r} is numeric (no CasADi expression): the full NLP needs "
                             f"an expression; use the reduced NLP (stability.reduced)")
        f = objective.expression(z, p)
        # IPOPT minimises objective / objective_scale, the starting gradient's largest entry in y (1
        # where it is 0, as for the distance at its own start): a slope of 0.02 m per unit of y must
        # not make every step tiny against the constraints
        grad0 = np.abs(np.array(ca.Function("grad_f", [y], [ca.gradient(f, y)])(np.zeros(ny)))).max()
        self.objective_scale = float(grad0) if grad0 > 1e-8 else 1.0
        self.nlp = {"x": y, "f": f / self.objective_scale, "g": g}
        self.n_spectral = spectral.shape[0]
        stein = self.formulation == "stein"
        spectral_names = (["spectral_radius[Stein: the certified radius s rho_max <= rho_max]"]
                          + [f"stein[s^2 X - A^T X A - m^2 I][{i},{j}]" for i, j in _lower(nz)] + ["stein[tr X = nz]"]
                          if stein else jury_names(nz))
        self.constraint_names = ([f"fixed_point[{n}]" for n in section.coordinate_names] + spectral_names
                                 + [f"positive_duration[{tr.mode}[{tr.guard}]]" for tr in sequence.transitions]
                                 + [f"transversal[{tr.mode}[{tr.guard}]]" for tr in sequence.transitions]
                                 + [f"unfired[{sequence.transitions[i].mode}[{sequence.transitions[i].guard}]: {h}]"
                                    for i, h, _, _ in self.unfired])
        #: per constraint: an equality (= 0) or an inequality (>= 0)
        self.equality = np.concatenate([np.ones(nz, bool), [False], np.full(self.n_spectral - 1, stein),
                                        np.zeros(g.shape[0] - nz - self.n_spectral, bool)])
        self.lbg = np.zeros(g.shape[0])
        self.ubg = np.where(self.equality, 0.0, np.inf)
        self.spectral_function = ca.Function("spectral_of_y", [y], [spectral, ca.jacobian(spectral, y)])
        self.evaluate = ca.Function("evaluate", [y], [z, p, z_next, T, J, g, f])

    def _spectral_expression(self, J, y):
        """The spectral-radius constraint's values for the Jacobian J (a symbol) and the variables y."""
        if self.formulation == "jury":
            return jury_conditions(J, self.rho_max)
        L, m, s = self.stein_factors(y)
        return ca.vertcat(1 - s, stein_residuals(J, L, m, s, self.rho_max))

    @property
    def aux(self) -> slice:
        """Where L's and M's entries sit in y (empty for Jury's)."""
        start = self.section.nz + len(self.free)
        return slice(start, start + self.n_aux)

    def stein_factors(self, y):
        """(L, m, s) of the variables ``y`` (CasADi or NumPy, as y is): X = L L^T, m the scale of
        s^2 X - A^T X A = m^2 I, s the certified radius in units of rho_max."""
        nz, k = self.section.nz, len(_lower(self.section.nz))
        aux = y[self.aux.start:self.aux.stop]
        return lower_triangular(aux[:k], nz), aux[k], aux[k + 1]

    @property
    def y0(self) -> np.ndarray:
        """The start in the scaled variables: (z0, p0_f) at 0, Stein's L and M at :func:`stein_start`'s."""
        return np.concatenate([np.zeros(self.section.nz + len(self.free)), self.aux0])

    def _decode_symbolic(self, y):
        nz = self.section.nz
        z = self.z0 + self.z_scale * y[:nz]
        entries = [ca.MX(float(v)) for v in self.p0]
        for k, i in enumerate(self.free):
            entries[i] = self.p0[i] + self.p_scale[k] * y[nz + k]
        return z, ca.vertcat(*entries)

    def decode(self, y) -> tuple[np.ndarray, np.ndarray]:
        """(z, full p) of the scaled variables ``y``."""
        y = np.asarray(y, dtype=float).reshape(-1)
        nz, nf = self.section.nz, len(self.free)
        p = self.p0.copy()
        p[self.free] = self.p0[self.free] + self.p_scale * y[nz:nz + nf]
        return self.z0 + self.z_scale * y[:nz], p

    def encode(self, z, p_free, aux=None) -> np.ndarray:
        """The scaled variables of (z, p_f) and Stein's L and M entries ``aux`` (default: the start's)."""
        return np.concatenate([(np.asarray(z, float) - self.z0) / self.z_scale,
                               (np.asarray(p_free, float) - self.p0[self.free]) / self.p_scale,
                               self.aux0 if aux is None else np.asarray(aux, float).reshape(-1)])

    def y_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of y: the free parameters' box; Stein's diag L >= 0, m >= eps, s >= 0."""
        nz = self.section.nz
        lo = np.concatenate([np.full(nz, -np.inf), [(b[0] - self.p0[i]) / s for b, i, s in
                                                    zip(self.bounds, self.free, self.p_scale)]])
        hi = np.concatenate([np.full(nz, np.inf), [(b[1] - self.p0[i]) / s for b, i, s in
                                                   zip(self.bounds, self.free, self.p_scale)]])
        if self.n_aux:
            diag = np.array([i == j for i, j in _lower(nz)])
            lo = np.concatenate([lo, np.where(diag, 0.0, -np.inf), [self.stein_eps, 0.0]])
            hi = np.concatenate([hi, np.full(self.n_aux, np.inf)])
        return lo, hi


@dataclass
class Optimum:
    """What :func:`optimize_orbit` found (``feasible`` False: the best IPOPT reached, and
    ``binding`` names the constraints it could not satisfy)."""

    status: str                     #: IPOPT's return status
    feasible: bool
    z: np.ndarray                   #: section coordinates at the optimum
    parameters: np.ndarray          #: the full parameter vector at the optimum
    free: list[int]
    durations: np.ndarray           #: s, per segment of the held sequence
    jacobian: np.ndarray
    spectral_radius: float
    residual: float                 #: max |P(z) - z|, section units
    objective: float
    objective_start: float
    spectral_radius_start: float
    #: name, kind, value (scaled), multiplier (d objective / d scaled constraint, in the objective's
    #: units: > 0 where relaxing the constraint would lower the objective), active / near / violated
    constraints: list[dict]
    bounds: list[dict]              #: per free parameter: lo, hi, active ("lower", "upper", "")
    binding: list[str]              #: the active constraints and bounds, after the violated ones if infeasible
    near_active: list[str] = field(default_factory=list)   #: inequalities within NEAR_TOL of their limit
    iterations: list[dict] = field(default_factory=list)
    cost: dict = field(default_factory=dict)
    formulation: str = "jury"       #: the spectral-radius constraint used: "jury" or "stein"
    #: Stein's certificate at the optimum (X = L L^T, M, its residuals, X's smallest eigenvalue,
    #: eps, the margin rho_max - rho); {} for Jury's
    certificate: dict = field(default_factory=dict)
    y: np.ndarray | None = None     #: the scaled variables at the optimum (OrbitNLP.decode)

    @property
    def multipliers(self):
        return floquet_multipliers(self.jacobian)

    def as_dict(self) -> dict:
        return {"status": self.status, "feasible": self.feasible, "z": self.z, "parameters": self.parameters,
                "durations_s": self.durations, "spectral_radius": self.spectral_radius,
                "spectral_radius_start": self.spectral_radius_start, "residual": self.residual,
                "objective": self.objective, "objective_start": self.objective_start,
                "multipliers": [m.as_dict() for m in self.multipliers], "constraints": self.constraints,
                "bounds": self.bounds, "binding": self.binding, "near_active": self.near_active,
                "iterations": self.iterations, "cost": self.cost, "formulation": self.formulation,
                "certificate": self.certificate}


class _IterationLog(ca.Callback):
    """IPOPT's per-iteration hook (CasADi's ``iteration_callback``): calls ``on_iteration`` with
    the iterate's x, f and g."""

    def __init__(self, nx: int, ng: int, on_iteration):
        ca.Callback.__init__(self)
        self.nx, self.ng, self.on_iteration = nx, ng, on_iteration
        self.construct("iteration_log", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.dense(1)
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        out = dict(zip([ca.nlpsol_out(i) for i in range(ca.nlpsol_n_out())], arg))
        self.on_iteration(np.array(out["x"]).reshape(-1), float(out["f"]), np.array(out["g"]).reshape(-1))
        return [0]


@contextmanager
def _quiet_casadi_but(log):
    """CasADi's C++ dumps of the trial points IPOPT steps back from (a rootfinder that finds no
    event there) are silenced (:func:`stability.poincare.quiet_casadi`), while ``log`` still
    writes to the process's stderr: yields ``log`` so wrapped (None stays None)."""
    try:
        saved = os.dup(sys.stderr.fileno())
    except (AttributeError, ValueError, OSError):     # no file descriptor (a captured stream)
        yield log
        return
    writer = os.fdopen(saved, "w")

    def speak(line):
        real, sys.stderr = sys.stderr, writer
        try:
            log(line)
        finally:
            sys.stderr = real
            writer.flush()

    try:
        with quiet_casadi():
            yield None if log is None else speak
    finally:
        writer.close()


def _map_seconds(nlp: OrbitNLP, repeat: int = 5) -> float:
    """Median wall time [s] of one map value at the start (the unit of map-evaluation equivalents)."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        nlp.pmap(nlp.z0, nlp.p0, nlp.durations0)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def optimize_orbit(nlp: OrbitNLP, *, max_iter: int = 200, tol: float = 1e-10,
                   log: Callable[[str], None] | None = None, ipopt_options: dict | None = None) -> Optimum:
    """Solve ``nlp`` with IPOPT from the start (``nlp.y0``); ``log`` receives one line per iteration
    (objective, fixed-point residual, spectral radius, free parameters). With Stein's constraint
    the iterate's spectral radius is that of its Jacobian (one more map Jacobian per iteration:
    Stein's values do not give it, Jury's do)."""
    nz, names = nlp.section.nz, [nlp.system.parameter_names[i] for i in nlp.free]
    history: list[dict] = []
    spectral = slice(nz, nz + nlp.n_spectral)
    stein = nlp.formulation == "stein"

    def iterate_rho(y, g):
        if not stein:
            return spectral_radius_from_jury(g[spectral], nlp.rho_max)
        return max_modulus(floquet_multipliers(np.array(nlp.evaluate(y)[4])))

    def on_iteration(y, f, g):
        z, p = nlp.decode(y)
        f *= nlp.objective_scale
        rec = {"iteration": len(history), "objective": f,
               "fixed_point_residual": float(np.abs(g[:nz] * nlp.z_scale).max()),
               "spectral_radius": iterate_rho(y, g),
               "z": z.tolist(), "free": dict(zip(names, p[nlp.free].tolist()))}
        history.append(rec)
        if on_iteration.log is not None:
            on_iteration.log(iteration_line(rec, nlp.rho_max, digits=8))

    on_iteration.log = log
    callback = _IterationLog(nlp.y0.size, nlp.lbg.size, on_iteration)
    opts = {"ipopt.hessian_approximation": "limited-memory", "ipopt.print_level": 0, "ipopt.sb": "yes",
            "ipopt.tol": tol, "ipopt.constr_viol_tol": FEASIBILITY_TOL / 10, "ipopt.max_iter": int(max_iter),
            "print_time": False, "error_on_fail": False, "iteration_callback": callback,
            **{f"ipopt.{k}": v for k, v in (ipopt_options or {}).items()}}
    solver = ca.nlpsol("orbit_nlp", "ipopt", nlp.nlp, opts)
    lbx, ubx = nlp.y_bounds()
    map_seconds = _map_seconds(nlp)
    t0 = time.perf_counter()
    with _quiet_casadi_but(log) as speak:
        on_iteration.log = speak
        sol = solver(x0=np.clip(nlp.y0, lbx, ubx), lbx=lbx, ubx=ubx, lbg=nlp.lbg, ubg=nlp.ubg)
    wall = time.perf_counter() - t0
    stats = solver.stats()
    y = np.array(sol["x"]).reshape(-1)
    lam_g, lam_x = np.array(sol["lam_g"]).reshape(-1), np.array(sol["lam_x"]).reshape(-1)
    values = nlp.evaluate(y)
    z, p, z_next, T, g = (np.array(values[i]).reshape(-1) for i in (0, 1, 2, 3, 5))
    J, f = np.array(values[4]), float(values[6])
    f_start = float(nlp.evaluate(nlp.y0)[6])
    J0 = np.array(nlp.map_jacobian(nlp.z0, nlp.p0)[3])
    names_g = list(nlp.constraint_names)
    if stein:   # Stein's constraint has no per-eigenvalue parts: name what J has nearest the circle
        names_g[nz] = (f"spectral_radius[Stein: the certified radius <= rho_max; nearest the circle: "
                       f"{nearest_the_circle(J.reshape(nz, nz))}]")
    elif nz == 1:   # one multiplier: say which side of the circle it is on
        names_g[nz] = f"spectral_radius[the multiplier at {'+' if J.reshape(-1)[0] >= 0 else '-'}rho_max]"
    kkt = bool(stats.get("success", False))   # multipliers mean something only at IPOPT's solution
    constraints, violated, active, near = constraint_records(names_g, nlp.equality, g, lam_g, nlp.objective_scale, kkt)
    certificate = {}
    if stein:
        record, certificate = _stein_record(nlp, y, J, lam_x, kkt)
        constraints.append(record)
    bound_records, bound_active = bound_records_of(names, [p[i] for i in nlp.free], nlp.bounds, nlp.p_scale,
                                                   lam_x[nz:nz + len(nlp.free)], nlp.objective_scale)
    active += bound_active
    feasible = not violated
    cost = _cost(stats, wall, map_seconds, len(history))
    return Optimum(str(stats.get("return_status", "")), feasible, z, p, list(nlp.free),
                   T, J.reshape(nz, nz), max_modulus(floquet_multipliers(J.reshape(nz, nz))),
                   float(np.abs(z_next - z).max()), f, f_start,
                   max_modulus(floquet_multipliers(J0)), constraints, bound_records,
                   active if feasible else violated + active,
                   near, history, cost, nlp.formulation, certificate, y)


def iteration_line(rec: dict, rho_max: float, digits: int) -> str:
    """One progress line of an IPOPT iteration's record (objective, fixed-point residual, spectral
    radius, the free parameters to ``digits`` significant digits)."""
    return (f"iter {rec['iteration']:3d}  objective {rec['objective']:.6e}  |P(z)-z| {rec['fixed_point_residual']:.2e}  "
            f"rho {rec['spectral_radius']:.6f} (<= {rho_max:g})  "
            + "  ".join(f"{n} = {v:.{digits}g}" for n, v in rec["free"].items()))


def constraint_records(names: Sequence[str], equality, g, lam_g, objective_scale: float,
                       kkt: bool) -> tuple[list[dict], list[str], list[str], list[str]]:
    """Per constraint at IPOPT's last point (scaled values ``g``, multipliers ``lam_g``): a record
    (name, kind, value, multiplier in the objective's units, active / near / violated), and the
    names of the violated, active and near ones. ``kkt``: the point is IPOPT's solution, where
    the multipliers mean something."""
    constraints, violated, active, near = [], [], [], []
    for k, name in enumerate(names):
        eq = bool(equality[k])
        bad = abs(g[k]) > FEASIBILITY_TOL if eq else g[k] < -ACTIVE_TOL
        # active: at its limit, or (at a solution) with a multiplier above its slack: IPOPT's
        # complementarity lam g ~ mu leaves an active constraint a slack of mu / lam, 1e-6 when
        # the objective is flat
        on = (not eq) and not bad and (g[k] <= ACTIVE_TOL or (kkt and abs(lam_g[k]) > g[k]))
        close = (not eq) and not bad and not on and g[k] <= NEAR_TOL
        constraints.append({"name": name, "kind": "equality" if eq else "inequality >= 0",
                            "value": float(g[k]), "multiplier": float(-lam_g[k] * objective_scale), "active": bool(on),
                            "violated": bool(bad), "near": bool(close)})
        (violated if bad else active if on else near if close else []).append(name)
    return constraints, violated, active, near


def bound_records_of(names: Sequence[str], values, bounds, scales, lam_x, objective_scale: float
                     ) -> tuple[list[dict], list[str]]:
    """Per free parameter: its bounds, value, which bound is active (within ACTIVE_TOL of its
    scale) and its multiplier; and the active bounds' names."""
    records, active = [], []
    for k, (name, (lo, hi)) in enumerate(zip(names, bounds)):
        v = float(values[k])
        side = ("lower" if math.isfinite(lo) and v - lo <= ACTIVE_TOL * scales[k] else
                "upper" if math.isfinite(hi) and hi - v <= ACTIVE_TOL * scales[k] else "")
        records.append({"name": name, "lo": lo, "hi": hi, "value": v, "active": side,
                        "multiplier": float(abs(lam_x[k]) * objective_scale)})
        if side:
            active.append(f"bound[{name} {'>=' if side == 'lower' else '<='} {lo if side == 'lower' else hi:g}]")
    return records, active


def _cost(stats: dict, wall: float, map_seconds: float, iterations: int) -> dict:
    return {"wall_s": wall, "map_seconds": map_seconds, "map_evaluation_equivalents": wall / map_seconds,
            "iterations": int(stats.get("iter_count", iterations)),
            "evaluations": {k[len("n_call_"):]: int(v) for k, v in stats.items() if k.startswith("n_call_nlp")}}


def _stein_record(nlp: OrbitNLP, y, J, lam_x, kkt: bool) -> tuple[dict, dict]:
    """Stein's bound m >= eps at the optimum as a record (its multiplier in the objective's units;
    reported, not listed as binding: the certified radius is what binds), and the certificate
    (X, m, s, the residuals, X's smallest eigenvalue, the margin rho_max - rho, the multiplier(s)
    nearest the circle)."""
    L, m, s = nlp.stein_factors(y)
    X = L @ L.T
    value = float(m - nlp.stein_eps)
    multiplier = float(abs(lam_x[nlp.aux.stop - 2]) * nlp.objective_scale)
    on = value <= ACTIVE_TOL or (kkt and multiplier > value)
    rho = max_modulus(floquet_multipliers(J))
    residuals = stein_residuals(J, L, m, s, nlp.rho_max)
    certificate = {"eps": nlp.stein_eps, "X": X, "m": float(m), "certified_radius": float(s) * nlp.rho_max,
                   "X_min_eigenvalue": float(np.linalg.eigvalsh(X).min()),
                   "X_condition_number": float(np.linalg.cond(X)),
                   "stein_residual_max_abs": float(np.abs(residuals).max()),
                   "margin_rho_max_minus_rho": nlp.rho_max - rho,
                   "nearest_the_circle": nearest_the_circle(J)}
    record = {"name": "stein[m >= eps]", "kind": "bound (m - eps >= 0)", "value": value,
              "multiplier": multiplier, "active": bool(on), "violated": bool(value < -ACTIVE_TOL),
              "near": bool(not on and value <= NEAR_TOL)}
    return record, certificate


def constraint_gradient_check(nlp: OrbitNLP, y, *, step: float = 1e-5, integrator: str | None = None,
                              integrator_options: dict | None = None) -> dict:
    """The NLP's gradient of the spectral-radius constraint (Jury's conditions or Stein's
    residuals) against central differences, step ``step`` in the scaled variables, of the same
    constraint of the exact Jacobians of another route (``integrator``): max |NLP - FD| / max(1,
    max |FD|). The other route is by default the one the NLP does not use: the variational
    equations for the exact second derivatives (CasADi's, through CVODES), CVODES' sensitivities
    for the "fd" ones (themselves central differences of the variational route's Jacobians)."""
    y = np.asarray(y, dtype=float).reshape(-1)
    if integrator is None:
        integrator = "variational" if nlp.second_derivatives == "exact" else "cvodes"
    exact = np.array(nlp.spectral_function(y)[1])
    other = poincare_map(nlp.system, nlp.section, nlp.sequence, integrator, integrator_options)
    durations = np.array(nlp.evaluate(y)[3]).reshape(-1)

    n_map = nlp.section.nz + len(nlp.free)
    jacobians: dict = {}

    def jury_at(yy):
        # the map's Jacobian depends on (z, p_f) only: Stein's entries move the expression, not J
        key = yy[:n_map].tobytes()
        if key not in jacobians:
            z, p = nlp.decode(yy)
            jacobians[key] = other.with_jacobian(z, p, durations).jacobian
        return np.array(nlp.spectral_of_jacobian(jacobians[key], yy)).reshape(-1)

    fd = np.empty_like(exact)
    for j in range(y.size):
        e = np.zeros(y.size)
        e[j] = step
        fd[:, j] = (jury_at(y + e) - jury_at(y - e)) / (2 * step)
    return {"step": step, "route": integrator, "exact": exact, "finite_difference": fd,
            "max_rel_err": float(np.abs(exact - fd).max() / max(1.0, np.abs(fd).max()))}


def verify_optimum(system: HybridSystem, section: Section, optimum: Optimum, sequence: ModeSequence, z_start, *,
                   rho_max: float, returns: int = 60, converge_tol: float = 1e-6, t_max: float = 10.0,
                   integrator: str = "variational", integrator_options: dict | None = None,
                   events_per_return: int = 20) -> dict:
    """The optimum checked without the NLP: the orbit found again by Newton at the optimum's
    parameters along the model's own route (``integrator``) with the engine's cross-checks, its
    multipliers by :func:`stability.floquet.floquet_multipliers` against rho_max and the NLP's,
    and returns simulated from ``z_start`` at those parameters: does the flow converge to the
    orbit (last deviation <= ``converge_tol``, section units)? At least ``returns`` of them, more
    where the start's deviation d0 needs them at the orbit's own rate (d0 rho^N <= converge_tol,
    plus 10), at most 10 x ``returns``. A ``sequence`` spanning k returns (a period-k orbit, a
    fixed point of P^k): Newton on P^k, rho per k returns, the simulated returns a multiple of k,
    and the deviation read at every k-th return (the orbit's own phase)."""
    out: dict = {"route": integrator}
    k = section_returns(sequence, section)
    try:
        fp = fixed_point(system, section, optimum.parameters, optimum.z, t_max=t_max, integrator=integrator,
                         integrator_options=integrator_options, check=True, returns=k)
    except (NoFixedPoint, SimulationError) as exc:
        out.update(newton_ok=False, reason=f"{type(exc).__name__}: {exc}", verified=False)
        return out
    rho = fp.max_abs_multiplier
    out.update(newton_ok=True, z=fp.z, z_vs_nlp_max_abs=float(np.abs(fp.z - optimum.z).max()),
               residual=fp.residual, multipliers=[m.as_dict() for m in fp.multipliers], spectral_radius=rho,
               spectral_radius_vs_nlp_abs=abs(rho - optimum.spectral_radius),
               within_rho_max=bool(rho <= rho_max * (1 + RHO_SLACK)), sequence_held=fp.sequence == sequence,
               sequence=str(fp.sequence), checks=fp.checks)
    d0 = float(np.abs(np.asarray(z_start, float) - fp.z).max())
    periods = math.ceil(returns / k)
    if 0 < rho < 1 and d0 > converge_tol:   # enough periods for d0 rho^N to reach converge_tol, and 10 more
        periods = min(max(periods, math.ceil(math.log(converge_tol / d0) / math.log(rho)) + 10), 10 * periods)
    returns = k * periods
    every, traj = section_points(system, section, z_start, optimum.parameters, returns, t_max_per_return=t_max,
                                 events_per_return=events_per_return)
    zs = every[k - 1::k]       # the orbit's own phase: every k-th return
    deviation = np.abs(zs - fp.z).max(axis=1) if len(zs) else np.array([np.inf])
    converged = bool(len(zs) == periods and deviation[-1] <= converge_tol)
    out["simulation"] = {"from": np.asarray(z_start, float), "returns": returns, "reached": len(every),
                         "returns_per_period": k,
                         "stopped": traj.reason if len(zs) < periods else "", "first_deviation": float(deviation[0]),
                         "last_deviation": float(deviation[-1]), "converge_tol": converge_tol, "converged": converged,
                         "fitted_rate_per_period": (rate := decay_rate(deviation, skip=max(3, periods // 2))),
                         "fitted_rate_per_return": rate ** (1.0 / k) if rate > 0 else rate}
    # an orbit with rho >= 1 (a rho_max >= 1 asked for) repels: its simulation is reported, not required to converge
    out["simulation"]["convergence_expected"] = bool(rho < 1)
    out["verified"] = bool(out["within_rho_max"] and out["sequence_held"] and (converged or rho >= 1))
    return out
