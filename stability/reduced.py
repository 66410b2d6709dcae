"""Gait optimisation in the reduced space: over the free parameters only, each trial point's
orbit solved by Newton along the held mode sequence.

The full NLP of :mod:`stability.optimize` carries the section state z (and Stein's certificate)
as variables: 233 of them for the Minitaur's 20 section coordinates and one free gain, whose map
Jacobian has rank 8. There IPOPT moved the gain by about 2e-4 an iteration and did not converge
in 300 (Dec 24 2026). Here the variables are the free parameters q alone (scaled as there,
q = q0 + s v), and every function value is one of an exact orbit:

    minimise    objective(z(q), q)
    subject to  1 - rho(J(z(q), q)) / rho_max >= 0     the spectral radius, of the ordinary eigenvalues
                T_i(z(q), q) / T_i0 >= 0               no segment of the held sequence shrinks away
                s_i dg_i/dt (x_i^-) / |rate_i0| >= 0   no event grazes its guard
                s_ih h(x_i^-) / |h_0| >= 0             no other guard has fired (stability.optimize.other_guards)
                c_k(z(q), q) >= 0 (or == 0)            the caller's numeric constraints (stability.optimize.NumericConstraint)

With ``edge_margin`` m in [0, 1) the three sequence-edge rows (durations, transversality, unfired
guards) are held at m instead of 0: each keeps at least the fraction m of its value at the start,
so an optimum cannot sit on an edge (a grazing orbit, where the map's Jacobian jumps); their
reported values are then the excess over m.
                lo <= q <= hi

z(q) solves P(z, q) = z by Newton with the exact Jacobian of the variational route (a cached
neighbour's orbit, moved by the implicit-function predictor dz/dq = (I - J)^-1 dP/dq, as its
start; where the map's event solves fail from the neighbour's segment durations, once more
from the durations of a simulation from the predicted point, if the flow takes the held
sequence there), to :data:`NEWTON_TOL` in section units (or, where Newton stalls at the map's
own accuracy, to :data:`NEWTON_FLOOR`; the orbit records its residual). A held sequence spanning k returns to the section
is a period-k orbit: P is then the k-th return map P^k, and rho the spectral radius of its
Jacobian (per k returns). A point where Newton fails or the held
sequence's map fails (an event missed) has no value: IPOPT gets NaN there and cuts its step back.

**Derivatives.** The orbit's own derivative dz/dq is exact (the implicit function theorem, exact
J and dP/dq). The constraints' and the objective's gradients are central differences along each
q_k of those exact orbits' values (step :data:`FD_STEP` of q_k's scale): the map's second
derivatives are never formed, and the spectral radius is differentiated as the number it is.
:func:`reduced_gradient_check` compares them with differences at ten times the step, and dz/dq
with the implicit function theorem's. The spectral radius is not smooth where two multipliers of
the largest modulus meet (a real pair becoming complex, or two real ones crossing): the optimum
records the gap between the largest two moduli (a complex pair counted once), and a gap near 0
says the gradient there is one side's.

IPOPT approximates the Hessian by L-BFGS, as in the full NLP. An IPOPT iteration costs about
1 + 2 n_free Newton solves of one to three map Jacobians each, whatever the state dimension.
"""
from __future__ import annotations

import dataclasses
import math
import time
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .fixed_points import fixed_point
from .floquet import floquet_multipliers, max_modulus
from .map_value import MapError
from .numeric_function import NumericFunction
from .orbit import NoFixedPoint, first_return, section_returns
from .optimize import (
    NumericConstraint,
    Objective,
    Optimum,
    _cost,
    _guard_rate,
    _guard_value,
    _IterationLog,
    _quiet_casadi_but,
    bound_records_of,
    check_bounds,
    checked_start,
    constraint_records,
    iteration_line,
    nearest_the_circle,
    other_guards,
    variable_scale,
)
from .poincare import poincare_map
from .simulate import SimulationError
from .system import HybridSystem, ModeSequence, Section

__all__ = ["FD_STEP", "NEWTON_FLOOR", "NEWTON_TOL", "SEQUENCE_EDGES", "OrbitPoint", "ReducedOrbitNLP", "optimize_following_sequences",
           "StartNotEvaluable", "optimize_reduced", "reduced_gradient_check", "spectral_gap"]

#: Newton's stopping test on the held sequence: max |P(z) - z| below this, in section units
#: relative to max(1, |z|).
NEWTON_TOL = 1e-11
#: Newton's iteration budget per orbit (a warm start converges in 1 to 3).
NEWTON_MAX = 12
#: The map's own accuracy floor: a Newton step that no longer halves max |P(z) - z| has met the
#: map's event and integration tolerances, and is accepted there if below this (relative to
#: max(1, |z|), as NEWTON_TOL). Measured on the robot's period-2 coulomb orbit (57 events per
#: period, Dec 24 2026): Newton stalled at 1.2e-10 from the difference points 1e-5 away.
NEWTON_FLOOR = 1e-9
#: Central-difference step of the reduced gradients, relative to each free parameter's scale.
FD_STEP = 1e-5
#: Orbits kept per problem (trial points, their difference neighbours).
CACHE_SIZE = 256
#: The simulation that restarts a failed Newton (:meth:`ReducedOrbitNLP.orbit`): its time and
#: event budgets per return (s, count), as ``stability.first_return``'s defaults.
FALLBACK_T_MAX_S = 10.0
FALLBACK_EVENTS_PER_RETURN = 200


@dataclass
class OrbitPoint:
    """One exact orbit along the held sequence at free-parameter values ``q``."""

    q: np.ndarray
    parameters: np.ndarray
    z: np.ndarray
    durations: np.ndarray
    x_events: np.ndarray
    jacobian: np.ndarray
    dz_dq: np.ndarray          #: (nz, n_free), the implicit function theorem's
    residual: float            #: max |P(z) - z| at z
    newton_iterations: int
    spectral_radius: float


class StartNotEvaluable(ValueError):
    """The start's objective, gradient or a constraint has no finite value: IPOPT cannot start there."""


def spectral_gap(J) -> float:
    """The largest modulus minus the next distinct one (a complex pair counted once): near 0 where
    the spectral radius is not differentiable."""
    lam = np.linalg.eigvals(np.asarray(J, float))
    keep = [v for v in lam if v.imag >= -1e-12 * max(1.0, abs(v))]   # one of each conjugate pair
    mods = sorted((abs(v) for v in keep), reverse=True)
    return float(mods[0] - mods[1]) if len(mods) > 1 else math.inf


class ReducedOrbitNLP:
    """The reduced problem of the module docstring, at the start (``p0``, its orbit ``z0`` with
    segment durations ``durations0`` along ``sequence``). Builds nothing symbolic but the
    objective; every value is a Newton solve (cached)."""

    second_derivatives = "fd"      #: how the study reports the constraints' derivatives (as OrbitNLP's)

    def __init__(self, system: HybridSystem, section: Section, sequence: ModeSequence, p0, z0, durations0,
                 free: Sequence[int], *, rho_max: float, objective: Objective,
                 bounds: Sequence[tuple[float, float]] | None = None, variational_options: dict | None = None,
                 fd_step: float = FD_STEP, unfired_constraints: bool = True,
                 constraints: Sequence[NumericConstraint] = (), edge_margin: float = 0.0):
        self.system, self.section, self.sequence = system, section, sequence
        self.p0, self.z0, self.durations0, self.free, self.rho_max = checked_start(
            system, section, sequence, p0, z0, durations0, free, rho_max)
        if not (isinstance(fd_step, (int, float)) and math.isfinite(fd_step) and fd_step > 0):
            raise ValueError(f"fd_step must be a finite number > 0, got {fd_step!r}")
        self.objective, self.fd_step = objective, float(fd_step)
        #: returns to the section per period of the held sequence (k: a fixed point of P^k)
        self.returns = section_returns(sequence, section)
        self.bounds = check_bounds(system.parameter_names, self.free, self.p0, bounds)
        self.q0 = self.p0[self.free].copy()
        self.p_scale = variable_scale(self.q0)
        self.variational_options, self.unfired_constraints = variational_options, bool(unfired_constraints)
        self.constraints = tuple(constraints)
        if not (isinstance(edge_margin, (int, float)) and 0 <= edge_margin < 1):
            raise ValueError(f"edge_margin must be a number in [0, 1), got {edge_margin!r}")
        self.edge_margin = float(edge_margin)
        for c in self.constraints:
            if not isinstance(c, NumericConstraint):
                raise ValueError(f"constraints: expected NumericConstraint items, got {c!r}")
        self.pmap = poincare_map(system, section, sequence, "variational", variational_options)
        zs, ps = ca.MX.sym("z", section.nz), ca.MX.sym("p", system.np)
        if objective.expression is not None:
            fn = ca.Function("objective", [zs, ps], [objective.expression(zs, ps)])
            self._objective = lambda z, p: float(fn(z, p))
        else:
            self._objective = lambda z, p: float(objective.numeric(np.array(z, float), np.array(p, float)))
        self._rates = [_guard_rate(system, tr.mode, tr.guard) for tr in sequence]
        self._cache: OrderedDict = OrderedDict()
        self.newton_solves = 0
        #: Newton solves restarted from a simulation's durations (see :meth:`orbit`)
        self.simulated_restarts = 0
        start = self.orbit(self.q0, guess=self.z0)
        self.unfired = other_guards(system, sequence, start.x_events, self.p0) if unfired_constraints else []
        self._unfired_fns = [_guard_value(system, sequence.transitions[i].mode, h) for i, h, _, _ in self.unfired]
        self.duration_scale = np.where(start.durations > 0, start.durations, 1.0)
        rate0 = self._rate_values(start)
        self.rate_scale = np.where(rate0 != 0, rate0, 1.0)
        self.constraint_names = (["spectral_radius[1 - rho(J) / rho_max]"]
                                 + [f"positive_duration[{tr.mode}[{tr.guard}]]" for tr in sequence.transitions]
                                 + [f"transversal[{tr.mode}[{tr.guard}]]" for tr in sequence.transitions]
                                 + [f"unfired[{sequence.transitions[i].mode}[{sequence.transitions[i].guard}]: {h}]"
                                    for i, h, _, _ in self.unfired]
                                 + [c.name for c in self.constraints])
        self.objective_scale = 1.0
        f0 = self._objective(start.z, start.parameters)
        if not math.isfinite(f0):
            raise StartNotEvaluable(f"objective {objective.name!r} is {f0} at the start ({self._named(self.q0)})")
        grad0 = np.abs(self.jacobian(np.zeros(len(self.free)))[0]).max()
        if not math.isfinite(grad0):
            raise StartNotEvaluable(f"objective {objective.name!r}: its gradient at the start is not finite (the "
                             f"difference points {self.fd_step:g} of each scale away have no value)")
        self.objective_scale = float(grad0) if grad0 > 1e-8 else 1.0
        n_own = len(self.constraint_names) - len(self.constraints)
        self.equality = np.concatenate([np.zeros(n_own, bool), [c.equality for c in self.constraints]]).astype(bool)
        self.lbg = np.zeros(len(self.constraint_names))
        self.ubg = np.where(self.equality, 0.0, np.inf)
        for c in self.constraints:
            c0 = float(c.value(start.z, start.parameters))
            if not math.isfinite(c0):
                raise StartNotEvaluable(f"constraint {c.name!r} is {c0} at the start ({self._named(self.q0)})")

    # -- orbits ---------------------------------------------------------------------------------
    def decode(self, v) -> np.ndarray:
        """The free parameters' values of the scaled variables ``v``."""
        return self.q0 + self.p_scale * np.asarray(v, float).reshape(-1)

    def parameters(self, q) -> np.ndarray:
        p = self.p0.copy()
        p[self.free] = q
        return p

    def _nearest(self, q):
        best = None
        for point in self._cache.values():
            d = float(np.abs((point.q - q) / self.p_scale).max())
            if best is None or d < best[0]:
                best = (d, point)
        return None if best is None else best[1]

    def orbit(self, q, guess=None) -> OrbitPoint:
        """The orbit at free values ``q`` along the held sequence (MapError where Newton fails)."""
        q = np.asarray(q, float).reshape(-1)
        key = q.tobytes()
        if key in self._cache:
            self._cache.move_to_end(key)
            return self._cache[key]
        near = self._nearest(q)
        if guess is not None:
            z, T = np.asarray(guess, float).copy(), self.durations0
        elif near is not None:
            z, T = near.z + near.dz_dq @ (q - near.q), near.durations
        else:
            z, T = self.z0.copy(), self.durations0
        p = self.parameters(q)
        nz = self.section.nz
        self.newton_solves += 1
        try:
            z, value, X, k, residual = self._newton(q, p, z, T)
        except MapError as first:
            # The map's event solves start from the segment durations given; the neighbour's can
            # miss an event that is nearly tangential (the robot's stick/slip captures on the
            # coulomb ground, Dec 24 2026: |g| ~ 1e-12 unconverged, where a simulation's durations
            # converge). So once more from the durations of a simulation of the held number of
            # returns from the predicted point, if the flow takes the held sequence there.
            try:
                traj = first_return(self.system, self.section, z, p, returns=self.returns, rtol=1e-10,
                                    max_events=FALLBACK_EVENTS_PER_RETURN, t_max=FALLBACK_T_MAX_S)
            except SimulationError:
                raise first from None
            if traj.sequence() != self.sequence:
                raise first from None
            self.simulated_restarts += 1
            z, value, X, k, residual = self._newton(q, p, z, traj.durations())
        J = value.jacobian
        dz_dq = np.linalg.solve(np.eye(nz) - J, value.parameter_jacobian[:, self.free])
        point = OrbitPoint(q, p, z, value.durations, X, J, dz_dq, residual, k,
                           max_modulus(floquet_multipliers(J)))
        self._cache[key] = point
        if len(self._cache) > CACHE_SIZE:
            self._cache.popitem(last=False)
        return point

    def _newton(self, q, p, z, T):
        """Newton on P(z) = z along the held sequence from (z, durations T): (z, value, events,
        iterations, residual); MapError where it fails."""
        nz = self.section.nz
        previous = math.inf
        for k in range(NEWTON_MAX + 1):
            value, X = self.pmap.with_events(z, p, T, "all")
            r = value.z_next - z
            residual = float(np.abs(r).max())
            size = max(1.0, float(np.abs(z).max()))
            if residual <= NEWTON_TOL * size:
                return z, value, X, k, residual
            if residual <= NEWTON_FLOOR * size and residual > 0.5 * previous:
                return z, value, X, k, residual   # stalled at the map's accuracy (NEWTON_FLOOR)
            previous = residual
            if k == NEWTON_MAX:
                raise MapError(f"Newton on {self.sequence} at {self._named(q)}: residual {residual:.3g} after "
                               f"{NEWTON_MAX} iterations")
            z = z - np.linalg.solve(value.jacobian - np.eye(nz), r)
            T = value.durations

    def _named(self, q) -> str:
        return ", ".join(f"{self.system.parameter_names[i]} = {v:.10g}" for i, v in zip(self.free, q))

    # -- values ---------------------------------------------------------------------------------
    def _rate_values(self, point: OrbitPoint) -> np.ndarray:
        return np.array([float(fn(point.x_events[:, i], point.parameters)) for i, fn in enumerate(self._rates)])

    def values_of(self, point: OrbitPoint) -> tuple[float, np.ndarray]:
        """(objective, unscaled by objective_scale; the scaled constraints) at an orbit."""
        f = self._objective(point.z, point.parameters)
        unfired = [side * float(fn(point.x_events[:, i], point.parameters)) / abs(h0)
                   for fn, (i, _, side, h0) in zip(self._unfired_fns, self.unfired)]
        extra = [float(c.value(point.z, point.parameters)) for c in self.constraints]
        edges = np.concatenate([point.durations / self.duration_scale, self._rate_values(point) / self.rate_scale,
                                unfired]) - self.edge_margin
        g = np.concatenate([[1 - point.spectral_radius / self.rho_max], edges, extra])
        return f, g

    def values(self, v) -> np.ndarray:
        """(f / objective_scale, g) at the scaled variables v; NaN where there is no orbit."""
        try:
            f, g = self.values_of(self.orbit(self.decode(v)))
        except (MapError, SimulationError, NoFixedPoint):   # no orbit, or a numeric objective's simulation fails
            return np.full(1 + len(self.constraint_names), np.nan)
        return np.concatenate([[f / self.objective_scale], g])

    def jacobian(self, v, step: float | None = None) -> np.ndarray:
        """d (f / objective_scale, g) / dv: central differences, step ``step`` (default fd_step) in v."""
        v = np.asarray(v, float).reshape(-1)
        h = self.fd_step if step is None else step
        columns = []
        for k in range(v.size):
            e = np.zeros(v.size)
            e[k] = h
            columns.append((self.values(v + e) - self.values(v - e)) / (2 * h))
        return np.array(columns).T

    @property
    def y0(self) -> np.ndarray:
        return np.zeros(len(self.free))

    def y_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo = np.array([(b[0] - self.p0[i]) / s for b, i, s in zip(self.bounds, self.free, self.p_scale)])
        hi = np.array([(b[1] - self.p0[i]) / s for b, i, s in zip(self.bounds, self.free, self.p_scale)])
        return lo, hi


def _reduced_values(problem: ReducedOrbitNLP) -> NumericFunction:
    """v -> (f / objective_scale, g) of a :class:`ReducedOrbitNLP`, with its difference Jacobian."""
    return NumericFunction("reduced_values", len(problem.free), 1 + len(problem.constraint_names),
                           problem.values, problem.jacobian)


def optimize_reduced(problem: ReducedOrbitNLP, *, max_iter: int = 100, tol: float = 1e-8,
                     log: Callable[[str], None] | None = None, ipopt_options: dict | None = None) -> Optimum:
    """Solve the reduced problem with IPOPT from the start; ``log`` gets one line per iteration.
    The result is a :class:`stability.optimize.Optimum` (formulation "reduced"; its ``y`` the
    scaled free parameters), its ``certificate`` the spectral gap at the optimum."""
    names = [problem.system.parameter_names[i] for i in problem.free]
    history: list[dict] = []

    def on_iteration(v, f, g):
        q = problem.decode(v)
        try:
            point = problem.orbit(q)
            rho, res = point.spectral_radius, point.residual
        except MapError:
            rho = res = math.nan
        rec = {"iteration": len(history), "objective": f * problem.objective_scale, "fixed_point_residual": res,
               "spectral_radius": rho, "free": dict(zip(names, q.tolist()))}
        history.append(rec)
        if on_iteration.log is not None:
            on_iteration.log(iteration_line(rec, problem.rho_max, digits=10))

    on_iteration.log = log
    values = _reduced_values(problem)
    v = ca.MX.sym("v", len(problem.free))
    out = values(v)
    nlp = {"x": v, "f": out[0], "g": out[1:]}
    callback = _IterationLog(len(problem.free), len(problem.constraint_names), on_iteration)
    opts = {"ipopt.hessian_approximation": "limited-memory", "ipopt.print_level": 0, "ipopt.sb": "yes",
            "ipopt.tol": tol, "ipopt.max_iter": int(max_iter), "print_time": False, "error_on_fail": False,
            "iteration_callback": callback, **{f"ipopt.{k}": x for k, x in (ipopt_options or {}).items()}}
    solver = ca.nlpsol("reduced_orbit_nlp", "ipopt", nlp, opts)
    lbx, ubx = problem.y_bounds()
    start = problem.orbit(problem.q0)
    t0 = time.perf_counter()
    problem.pmap.with_events(start.z, start.parameters, start.durations, "none")
    map_seconds = time.perf_counter() - t0
    solves0 = problem.newton_solves
    t0 = time.perf_counter()
    with _quiet_casadi_but(log) as speak:
        on_iteration.log = speak
        sol = solver(x0=problem.y0, lbx=lbx, ubx=ubx, lbg=problem.lbg, ubg=problem.ubg)
    wall = time.perf_counter() - t0
    stats = solver.stats()
    y = np.array(sol["x"]).reshape(-1)
    lam_g, lam_x = np.array(sol["lam_g"]).reshape(-1), np.array(sol["lam_x"]).reshape(-1)
    point = problem.orbit(problem.decode(y))
    f, g = problem.values_of(point)
    f0, _ = problem.values_of(start)
    kkt = bool(stats.get("success", False))
    names_g = list(problem.constraint_names)
    names_g[0] = f"spectral_radius[rho(J) <= rho_max; nearest the circle: {nearest_the_circle(point.jacobian)}]"
    constraints, violated, active, near = constraint_records(names_g, problem.equality, g, lam_g,
                                                             problem.objective_scale, kkt)
    bounds, bound_active = bound_records_of(names, point.q, problem.bounds, problem.p_scale, lam_x,
                                            problem.objective_scale)
    active += bound_active
    feasible = not violated
    cost = {**_cost(stats, wall, map_seconds, len(history)), "newton_solves": problem.newton_solves - solves0}
    certificate = {"spectral_gap": spectral_gap(point.jacobian), "newton_iterations": point.newton_iterations}
    return Optimum(str(stats.get("return_status", "")), feasible, point.z, point.parameters, list(problem.free),
                   point.durations, point.jacobian, point.spectral_radius, point.residual, f, f0,
                   start.spectral_radius, constraints, bounds, active if feasible else violated + active, near,
                   history, cost, "reduced", certificate, y)


def reduced_gradient_check(problem: ReducedOrbitNLP, v) -> dict:
    """The reduced gradients at ``v`` against central differences at ten times the step (max
    relative difference over max(1, |entries|)), and the orbit's dz/dq by the implicit function
    theorem against central differences of the Newton orbits."""
    v = np.asarray(v, float).reshape(-1)
    used = problem.jacobian(v)
    wide = problem.jacobian(v, 10 * problem.fd_step)
    point = problem.orbit(problem.decode(v))
    fd = np.empty_like(point.dz_dq)
    for k in range(v.size):
        h = problem.fd_step * problem.p_scale[k]
        e = np.zeros(v.size)
        e[k] = h
        fd[:, k] = (problem.orbit(point.q + e).z - problem.orbit(point.q - e).z) / (2 * h)
    return {"step": problem.fd_step, "route": "reduced: differences at 10x the step",
            "max_rel_err": float(np.abs(used - wide).max() / max(1.0, np.abs(wide).max())),
            "dz_dq_max_rel_err": float(np.abs(point.dz_dq - fd).max() / max(1e-300, np.abs(fd).max()))}


#: The constraints whose binding means the held sequence would change there.
SEQUENCE_EDGES = ("unfired", "transversal", "positive_duration")
#: How far past a sequence edge the next sequence's start is taken: the edge constraint's scaled
#: value there (a fraction of its value at the start of the solve that met it).
PAST_EDGE = 0.02


#: IPOPT's statuses of a solve that ended at a solution (any other ended where it could not go on)
SOLVED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


def _blocking_edge(problem: ReducedOrbitNLP, opt: Optimum) -> int | None:
    """The index of the sequence-edge constraint that stops ``opt``: active, or violated, with the
    largest multiplier among them; or, where IPOPT stopped without a solution (e.g.
    ``Invalid_Number_Detected``: its trial steps crossed a graze, where the held sequence has no
    orbit), the edge constraint nearest its limit among those near it. None if none is."""
    best = None
    for k, c in enumerate(opt.constraints):
        if c["name"].startswith(SEQUENCE_EDGES) and (c["active"] or c["violated"]):
            if best is None or abs(c["multiplier"]) > abs(opt.constraints[best]["multiplier"]):
                best = k
    if best is None and opt.status not in SOLVED:
        near = [k for k, c in enumerate(opt.constraints) if c["name"].startswith(SEQUENCE_EDGES) and c["near"]]
        best = min(near, key=lambda k: opt.constraints[k]["value"]) if near else None
    return best


def _edge_gradient(problem: ReducedOrbitNLP, v, k: int) -> np.ndarray:
    """d g_k / dv at v: central differences, or one-sided ones along a direction whose far point
    has no value (the edge lies within a difference step: beyond a graze the held sequence has
    no orbit)."""
    v = np.asarray(v, float).reshape(-1)
    h, row, g0 = problem.fd_step, 1 + k, None
    out = np.empty(v.size)
    for j in range(v.size):
        e = np.zeros(v.size)
        e[j] = h
        up, down = problem.values(v + e)[row], problem.values(v - e)[row]
        if np.isfinite(up) and np.isfinite(down):
            out[j] = (up - down) / (2 * h)
            continue
        g0 = problem.values(v)[row] if g0 is None else g0
        out[j] = (up - g0) / h if np.isfinite(up) else (g0 - down) / h
    return out


def optimize_following_sequences(problem: ReducedOrbitNLP, *, max_switches: int = 3, past: float = PAST_EDGE,
                                 max_iter: int = 100, tol: float = 1e-8, log: Callable[[str], None] | None = None,
                                 ipopt_options: dict | None = None, t_max: float = 10.0,
                                 integrator: str = "variational", integrator_options: dict | None = None,
                                 events_per_return: int = 20,
                                 refuse_sequence: Callable[[ModeSequence], str | None] | None = None
                                 ) -> tuple[Optimum, list[dict], ReducedOrbitNLP]:
    """:func:`optimize_reduced`, and where a sequence edge (an unfired guard about to fire, an
    event about to graze, a segment about to vanish) stops the solve, on across it: the free
    parameters are moved past the edge along its constraint's gradient (to a scaled value of
    ``-past``), the orbit there is found by simulation and Newton (:func:`stability.fixed_points.fixed_point`,
    so the flow picks the next sequence; a period-k problem's as a fixed point of P^k), and the solve
    starts again on that sequence, with the same objective and bounds; at most ``max_switches`` times. The map is not smooth at the edge,
    so nothing is differentiated across it: each switch is an event, recorded with both sides'
    sequences, parameters, spectral radii and multipliers (the held side's at the edge, the new
    side's at the point past it). An edge stops the solve when its constraint is active or violated
there, or, where IPOPT ended without a solution (trial steps across a graze have no value), when
it is the edge constraint nearest its limit. Stops without switching where the point past the edge has the
    same sequence, or no orbit, or a sequence that ``refuse_sequence`` refuses (it returns the
    reason, e.g. a toe sliding where slip is not allowed; None to accept): the record says why.

    Crossing an edge does not promise a better optimum: the spectral radius may jump up across it
    (the robot's LF liftoff, by force or by extension), so a solve past the edge can end worse
    than the held side's optimum at the edge. The result is the best feasible solve's (the least
    objective; the last solve's where none is feasible), and each switch record carries the held
    side's objective and feasibility, so the report shows both.

    Returns (the kept solve's optimum, with the first start's objective and spectral radius and
    every solve's iterations and cost; its ``cost["kept_solve"]`` the kept solve's index, 0 the
    first, and ``cost["solve_objectives"]`` each solve's; the switches; the kept solve's problem)."""
    if not (isinstance(max_switches, int) and max_switches >= 0):
        raise ValueError(f"max_switches must be an integer >= 0, got {max_switches!r}")
    if not (isinstance(past, (int, float)) and 0 < past < 1):
        raise ValueError(f"past must be a number in (0, 1), got {past!r}")
    first, switches, iterations, costs, solves = None, [], [], [], []
    names = [problem.system.parameter_names[i] for i in problem.free]
    while True:
        opt = optimize_reduced(problem, max_iter=max_iter, tol=tol, log=log, ipopt_options=ipopt_options)
        first = first or opt
        iterations += opt.iterations
        costs.append(opt.cost)
        solves.append((opt, problem))
        k = _blocking_edge(problem, opt) if len(switches) < max_switches else None
        if k is None:
            break
        edge = opt.constraints[k]["name"]
        row = _edge_gradient(problem, opt.y, k)
        record = {"constraint": edge, "from": str(problem.sequence),
                  "at": dict(zip(names, map(float, opt.parameters[problem.free]))),
                  "spectral_radius_before": opt.spectral_radius,
                  "objective_before": opt.objective, "feasible_before": bool(opt.feasible),
                  "multipliers_before": [m.as_dict() for m in opt.multipliers]}
        switches.append(record)
        if not np.all(np.isfinite(row)) or not np.any(row):
            record.update(switched=False, reason=f"the gradient of {edge} is {row.tolist()} there")
            break
        lo, hi = problem.y_bounds()
        # past the edge itself (value -past of the start's), not past the margin kept before it
        v = np.clip(opt.y - (opt.constraints[k]["value"] + problem.edge_margin + past) * row / float(row @ row), lo, hi)
        q = problem.decode(v)
        p = problem.parameters(q)
        record["past"] = dict(zip(names, map(float, q)))
        try:
            fp = fixed_point(problem.system, problem.section, p, opt.z, t_max=t_max, integrator=integrator,
                             integrator_options=integrator_options, events_per_return=events_per_return, check=False,
                             returns=problem.returns)
        except (NoFixedPoint, SimulationError, MapError) as exc:
            record.update(switched=False, reason=f"no orbit past the edge: {type(exc).__name__}: {exc}")
            break
        if fp.sequence == problem.sequence:
            record.update(switched=False, reason="the point past the edge has the same sequence")
            break
        refused = refuse_sequence(fp.sequence) if refuse_sequence is not None else None
        if refused:
            record.update(switched=False, to=str(fp.sequence), spectral_radius_after=fp.max_abs_multiplier,
                          reason=f"the sequence past the edge is refused: {refused}")
            break
        record.update(switched=True, to=str(fp.sequence), spectral_radius_after=fp.max_abs_multiplier,
                      multipliers_after=[m.as_dict() for m in fp.multipliers])
        if log is not None:
            log(f"sequence switch at {edge}: from [{record['from']}] to [{record['to']}] "
                f"(rho {opt.spectral_radius:.6f} on the held side, {fp.max_abs_multiplier:.6f} past the edge)")
        problem = ReducedOrbitNLP(problem.system, problem.section, fp.sequence, p, fp.z, fp.durations, problem.free,
                                  rho_max=problem.rho_max, objective=problem.objective, bounds=problem.bounds,
                                  variational_options=problem.variational_options, fd_step=problem.fd_step,
                                  unfired_constraints=problem.unfired_constraints, constraints=problem.constraints,
                                  edge_margin=problem.edge_margin)
    total = {"wall_s": sum(c["wall_s"] for c in costs), "map_seconds": costs[0]["map_seconds"],
             "iterations": sum(c["iterations"] for c in costs), "newton_solves": sum(c["newton_solves"] for c in costs),
             "solves": len(costs), "evaluations": {}}
    for c in costs:
        for k, n in c["evaluations"].items():
            total["evaluations"][k] = total["evaluations"].get(k, 0) + n
    total["map_evaluation_equivalents"] = total["wall_s"] / total["map_seconds"]
    feasible = [k for k, (o, _) in enumerate(solves) if o.feasible]
    kept = min(feasible, key=lambda k: solves[k][0].objective) if feasible else len(solves) - 1
    total["kept_solve"] = kept
    total["solve_objectives"] = [o.objective for o, _ in solves]
    opt, problem = solves[kept]
    if log is not None and kept != len(solves) - 1:
        log(f"kept solve {kept + 1} of {len(solves)}: its objective {opt.objective:.10g} is the least of the feasible "
            f"solves' ({', '.join(f'{o.objective:.10g}' for o, _ in solves)}); the sequence past its edge led to a worse one")
    opt = dataclasses.replace(opt, objective_start=first.objective_start, spectral_radius_start=first.spectral_radius_start,
                              iterations=iterations, cost=total)
    return opt, switches, problem
