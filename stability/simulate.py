"""Event-driven simulation of a hybrid system: discovers the mode sequence.

Each mode is integrated by the Dormand-Prince 8(5,3) method (``method="DOP853"``, the
default: :mod:`stability.dop853`, SciPy's DOP853 with each step one CasADi call; or one of
SciPy's own solvers, ``"scipy-DOP853"``, ``"RK45"``, ...) on the system's numeric CasADi
functions; every guard is sampled on each step's dense output and located by Brent's method,
and of several crossings in one step the earliest fires, so simultaneous and nearly
simultaneous crossings are ordered by time.  At the very start of a mode:

* the guard that just fired (a self-loop such as the apex) and the guard a
  simulation starts on are *disarmed* until their value has left a small
  band around zero, so they do not fire again at once;
* any other guard that is already zero and moving in its firing direction
  fires immediately, as a zero-duration segment, and the event is marked
  ``simultaneous`` (this is where a Poincaré map is only piecewise smooth).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import DOP853, LSODA, RK45, BDF, Radau
from scipy.optimize import brentq, minimize_scalar

from .dop853 import DOP853Functions, DOP853Solver
from .system import FALLING, RISING, HybridSystem, ModeSequence, OutcomeUndefined, Transition, as_vector, numeric

#: The integrators of the simulation. "DOP853" (default) takes SciPy's DOP853 steps (its tableau,
#: error norm, step-size control and dense output), each step and its guard samples one CasADi
#: call (stability.dop853; about 3x faster on the robot); the others are SciPy's own solvers.
METHODS = {"DOP853": DOP853Solver, "scipy-DOP853": DOP853, "RK45": RK45, "LSODA": LSODA, "BDF": BDF,
           "Radau": Radau}


class SimulationError(RuntimeError):
    """A simulation that could not produce what was asked of it. Raised by :func:`simulate`
    it carries the run so far as ``trajectory`` (its events and completed segments, status
    "failure", reason the message)."""


class GuardNotReached(SimulationError):
    pass


class TooManyEvents(SimulationError):
    pass


class FailureEvent(SimulationError):
    """A failure guard or an event condition stopped the simulation."""


ZERO_BAND = 1e-9      #: |g| below this at the start of a mode counts as "on the guard"
ARMING_BAND = 1e-8    #: a disarmed guard is re-armed once |g| exceeds this
SIMULTANEOUS_TIME = 1e-9  #: events closer than this (s) are reported as simultaneous
SUBSAMPLES = 4            #: guard samples per solver step (catches a zero crossed twice in one step)
DEFAULT_MAX_STEP = 0.05   #: s, integrated modes; with SUBSAMPLES, guards sampled at least every 12.5 ms
CLOSED_FORM_STEP = 0.04   #: s, closed-form modes (steps cost no integration) ...
CLOSED_FORM_SAMPLES = 16  #: ... with this many guard samples per step: guards every 2.5 ms
EPS_TIME = 1e-15          #: s, the event time resolution asked of Brent's method
#: Solver steps one mode may take before the run stops as stalled. Measured (Dec 2026, DOP853):
#: the robot's longest mode took 1944 steps on the stiff compliant ground, 116 pinned, 386 on
#: the rigid Coulomb ground's first hop; a rigid
#: Coulomb robot run sat for 10 minutes in one slip mode without advancing (its dynamics near
#: singular), which this turns into a named failure instead of a hang.
MAX_STEPS_PER_MODE = 200_000


@dataclass
class Segment:
    mode: str
    t: np.ndarray          # (n,) times, s
    x: np.ndarray          # (n, nx) states


@dataclass
class Event:
    time: float
    mode: str
    guard: str
    next_mode: str | None
    state_before: np.ndarray
    state_after: np.ndarray
    simultaneous: bool = False


@dataclass
class Trajectory:
    system: HybridSystem
    parameters: np.ndarray
    segments: list[Segment] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    status: str = "running"   # "stopped" (stop_at reached), "time_limit", "failure"
    reason: str = ""

    @property
    def t(self) -> np.ndarray:
        return np.concatenate([s.t for s in self.segments])

    @property
    def x(self) -> np.ndarray:
        return np.concatenate([s.x for s in self.segments])

    @property
    def modes(self) -> list[str]:
        return [s.mode for s in self.segments for _ in s.t]

    @property
    def final_state(self) -> np.ndarray:
        return self.events[-1].state_after if self.status == "stopped" else self.segments[-1].x[-1]

    def sequence(self) -> ModeSequence:
        return ModeSequence(tuple(Transition(e.mode, e.guard) for e in self.events))

    def durations(self, t0: float = 0.0) -> np.ndarray:
        times = np.array([t0] + [e.time for e in self.events])
        return np.diff(times)


def _fires(direction: int, rate: float) -> bool:
    return (direction == 0 and rate != 0.0) or direction * rate > 0.0


def simulate(system: HybridSystem, x0, parameters, mode: str, *, t_max: float,
             stop_at: tuple[str, str] | None = None, stop_count: int = 1,
             max_events: int = 200, start_guard: str | None = None,
             rtol: float = 1e-10, atol: float = 1e-12, method: str = "DOP853",
             max_step: float = DEFAULT_MAX_STEP, dense_points: int = 0) -> Trajectory:
    """Simulate from ``x0`` in ``mode`` for at most ``t_max`` seconds.

    Stops after the guard ``stop_at = (mode, guard)`` has fired ``stop_count``
    times (status "stopped"), at ``t_max`` (status "time_limit"), or at a
    failure guard or failed event condition (status "failure", ``reason``
    names it).  ``start_guard`` names a guard of the initial mode that the
    start lies on (e.g. the section) so that it is not fired at once.
    More than ``max_events`` events raise :class:`TooManyEvents`.
    ``dense_points`` > 0 samples each segment on that many points instead of
    the solver's steps (for plots).  Guards are sampled ``SUBSAMPLES`` times
    per step of at most ``max_step`` seconds (closed-form modes:
    ``CLOSED_FORM_SAMPLES`` times per step of at most min(max_step,
    ``CLOSED_FORM_STEP``)): a guard that crosses zero and back between two
    samples can be missed (say so if a model needs finer sampling, by passing
    a smaller ``max_step``).
    """
    if mode not in system.modes:
        raise KeyError(f"unknown mode {mode!r}; modes are {list(system.modes)}")
    if not (t_max > 0 and np.isfinite(t_max)):
        raise ValueError(f"t_max must be a positive finite time, got {t_max!r}")
    num = numeric(system)
    p = as_vector(parameters, system.np, "parameters")
    x = as_vector(x0, system.nx, "initial state")
    traj = Trajectory(system, p)
    t = 0.0
    disarmed = {start_guard} if start_guard else set()
    hits = 0
    try:
        while True:
            m = system.modes[mode]
            f = num.vector_fields[mode]
            rate_of = {}
            immediate = None
            start_values = num.mode_guards[mode](x, p)   # every guard of the mode, in its order
            for g, value in zip(m.guards, start_values):
                key = (mode, g.name)
                if abs(value) <= ZERO_BAND:
                    rate = float(num.guard_gradients[key](x, p) @ f(x, p))
                    rate_of[g.name] = rate
                    if g.name in disarmed:
                        continue
                    if _fires(g.direction, rate) and immediate is None:
                        immediate = g
            disarmed = {n for n in disarmed if n in rate_of}
            if immediate is not None:
                simultaneous = bool(traj.events) and t - traj.events[-1].time <= SIMULTANEOUS_TIME
                traj.segments.append(Segment(mode, np.array([t]), x[None, :].copy()))
                g_hit, x_event = immediate, x.copy()
                if traj.events and simultaneous:
                    traj.events[-1].simultaneous = True
                t_event = t
            else:
                g_hit, t_event, x_event, seg = _integrate_mode(
                    num, mode, m, x, p, t, t_max, disarmed, rate_of, rtol, atol, method, max_step, dense_points)
                traj.segments.append(seg)
                if g_hit is None:
                    traj.status, traj.reason = "time_limit", f"t_max = {t_max} s reached in mode {mode!r}"
                    break
                simultaneous = False
            fired = g_hit.name   # the guard of the mode that fired (a chosen guard's branch differs)
            if g_hit.chosen:
                try:
                    g_hit = m.guard(g_hit.choose(x_event, p))
                except OutcomeUndefined as exc:
                    traj.events.append(Event(t_event, mode, g_hit.name, None, x_event, x_event.copy(), simultaneous))
                    traj.status, traj.reason = "failure", f"event {mode}.{g_hit.name}: {exc}"
                    break
            key = (mode, g_hit.name)
            x_after = np.asarray(num.resets[key](x_event, p)).reshape(-1)
            event = Event(t_event, mode, g_hit.name, g_hit.next_mode, x_event, x_after, simultaneous)
            traj.events.append(event)
            if len(traj.events) > max_events:
                raise TooManyEvents(f"more than max_events = {max_events} events by t = {t_event:.6g} s "
                                    f"(last: {mode}.{g_hit.name}); a Zeno execution or a too small cap")
            failed = next((name for name, c in num.conditions[key] if float(c(x_event, p)) < 0.0), None)
            if g_hit.failure or failed:
                traj.status = "failure"
                traj.reason = g_hit.failure or f"event {mode}.{g_hit.name}: condition '{failed}' violated"
                break
            if stop_at in ((mode, g_hit.name), (mode, fired)):
                hits += 1
                if hits >= stop_count:
                    traj.status = "stopped"
                    break
            disarmed = {fired} if g_hit.next_mode == mode else set()
            mode, x, t = g_hit.next_mode, x_after, t_event
    except SimulationError as exc:
        # the run so far goes with the error (the events and the completed segments), so a
        # caller can still report the hops before a stall or a Zeno execution
        exc.trajectory = traj
        traj.status, traj.reason = "failure", str(exc)
        raise
    return traj


class _ClosedFormSolver:
    """Steps a mode's closed-form flow like a SciPy OdeSolver (no integration error). Each step is
    one call of ``samples`` (:attr:`NumericSystem.flow_samples` at CLOSED_FORM_SAMPLES points),
    which gives the step's end and every guard at its sub-samples (``guard_samples()``)."""

    def __init__(self, flow, samples, at, p, t0, y0, t_bound, max_step):
        self.flow, self.samples, self.at, self.p = flow, samples, at, p
        self.t0, self.y0 = t0, np.array(y0, dtype=float)
        self.t, self.t_old, self.y, self.t_bound = t0, t0, self.y0.copy(), t_bound
        self.max_step = max_step if np.isfinite(max_step) else (t_bound - t0) / 100
        self.status = "running"
        self.fractions, self._guards, self._tau = _CLOSED_FORM_FRACTIONS, None, np.zeros(1)

    def step(self):
        self.t_old = self.t
        self.t = min(self.t + self.max_step, self.t_bound)
        taus = (self.t_old - self.t0) + (self.t - self.t_old) * self.fractions[1:]
        taus[-1] = self.t - self.t0
        states, guards = self.samples(self.y0, taus, self.p)
        self.y, self._guards = states[:, -1].copy(), guards.T.copy()
        if self.t >= self.t_bound:
            self.status = "finished"
        return None

    def guard_samples(self) -> np.ndarray:
        """(CLOSED_FORM_SAMPLES, n_guards): every guard at the step's sub-samples, the last at its end."""
        return self._guards

    def guards_at(self, t: float) -> np.ndarray:
        """Every guard at time t (``at``: the flow samples at one point; a view: copy to keep)."""
        self._tau[0] = t - self.t0
        return self.at(self.y0, self._tau, self.p)[1][:, 0]

    def dense_output(self):
        def sol(tt):
            if np.ndim(tt) == 0:
                return self.flow(self.y0, float(tt) - self.t0, self.p)
            return np.array([self.flow(self.y0, float(ti) - self.t0, self.p) for ti in tt]).T
        return sol


#: The sub-sample points of a step as fractions of it: 0, 1/SUBSAMPLES, ..., 1.
_FRACTIONS = np.linspace(0.0, 1.0, SUBSAMPLES + 1)
_CLOSED_FORM_FRACTIONS = np.linspace(0.0, 1.0, CLOSED_FORM_SAMPLES + 1)


def _crossed(direction: int, a: float, b: float) -> bool:
    """Did a guard go from value a to value b through zero in its firing direction?"""
    if direction == RISING:
        return a < 0.0 <= b
    if direction == FALLING:
        return a > 0.0 >= b
    return (a < 0.0 <= b) or (a > 0.0 >= b)


def _no_crossing(direction: int, values: list[float]) -> bool:
    """True when a guard's samples cannot hold a crossing in its firing direction (a quick
    test before :func:`_crossed` on each pair): falling needs a later sample <= 0, rising a
    later sample >= 0, either both signs. A NaN sample makes it False (then every pair is tried;
    so do +inf and -inf together, whose sum is NaN)."""
    total = sum(values)
    if total != total:
        return False
    if direction == FALLING:
        return min(values[1:]) > 0.0
    if direction == RISING:
        return max(values[1:]) < 0.0
    return min(values) > 0.0 or max(values) < 0.0


def _leaving(watched, values, rate_of) -> tuple[int, ...]:
    """The armed guards that start on zero (|g| <= ZERO_BAND) moving away from their firing side
    (rate * direction < 0): e.g. a toe an impact has just sent up off the ground. Such a guard
    has crossed to its non-firing side at the start, whatever the sign of its rounding, so a
    later sample on the firing side is a crossing (the toe falling back), even when the whole
    excursion lies inside the first sub-interval (measured: a toe of the rigid Coulomb robot
    left at 1.4 mm/s and re-landed 4 us later, 1.4 nm up; its height started at +2.8e-16 with
    SciPy's stepper, which found the re-landing, and at -2.8e-17 with the compiled one, which
    missed it, and the toe went through the ground). A guard starting on zero with zero rate
    is not covered: where it goes is the model's question (a contact law's force level)."""
    out = []
    for k, (g, direction, _, kind) in enumerate(watched):
        rate = rate_of.get(g.name, 0.0)
        if kind == "fire" and direction != 0 and abs(values[k]) <= ZERO_BAND and direction * rate < 0.0:
            out.append(k)
    return tuple(out)


def _earlier_excursion(hit, watched, table, grid, guards_at, shift, crossing):
    """``hit`` (time, guard index), or an earlier crossing of another guard within the same
    sub-interval that the samples did not see: a guard whose excursion onto its firing side lies
    between two samples and includes the event time (e.g. a height guard grazed at an apex that
    is itself an event: the height is largest exactly there). One guard call at the event."""
    t_ev, k_ev = hit
    j = min(max(int(np.searchsorted(grid, t_ev, side="right")) - 1, 0), len(grid) - 2)
    at_event = guards_at(t_ev) - shift
    for k, (_, direction, _, _) in enumerate(watched):
        if k == k_ev or not _crossed(direction, table[j, k], at_event[k]):
            continue
        if _crossed(direction, table[j, k], table[j + 1, k]):
            continue   # seen by the samples: the loop above has its root already
        root = crossing(k, table[j, k], grid[j], t_ev)
        if root < hit[0]:
            hit = (root, k)
    return hit


def _peak(fn, direction: int, a: float, b: float) -> float:
    """Where fn is furthest on its non-firing side in [a, b] (the excursion of a guard that
    started on zero moving away; bounded Brent search, the start included). The search runs in
    the time since a: bounded Brent's tolerance is relative to its variable (sqrt(eps) |t|), so
    in absolute time it could not resolve an excursion shorter than 1.5e-8 t (measured: a toe
    of the rigid Coulomb robot sent up at 44 um/s re-lands 0.20 us later; at t = 14.95 s the
    peak was not found, the guard fired at its start, an identity impact, and two such toes
    fired in turn for ever at one instant; at t = 0 the same state found the re-landing)."""
    res = minimize_scalar(lambda s: direction * fn(a + s), bounds=(0.0, b - a), method="bounded",
                          options={"xatol": 4 * EPS_TIME + 1e-12 * (b - a)})
    peak = a + float(res.x)
    return peak if direction * fn(peak) < direction * fn(a) else a


def _integrate_mode(num, mode_name, mode, x, p, t, t_max, disarmed, rate_of,
                    rtol, atol, method, max_step, dense_points):
    """Integrate one mode until an armed guard fires; re-arm disarmed guards on the way.

    Steps SciPy's solver by hand and samples every guard on ``SUBSAMPLES``
    points of each step's dense output, so a guard that crosses zero and back
    within one step (a ball rising through a level and falling back) is not
    missed; the crossing is then located by Brent's method on the dense
    output.  Of several guards crossing in one step the earliest fires.
    """
    f = num.vector_fields[mode_name]
    solver_cls = METHODS.get(method)
    if solver_cls is None:
        raise ValueError(f"method must be one of {sorted(METHODS)}, got {method!r}")

    def rhs(_t, y):
        return f(y, p)

    all_guards = num.mode_guards[mode_name]   # every guard of the mode in one call

    watched = []   # (guard, direction, offset, kind): fires when the guard - offset crosses 0
    for g in mode.guards:
        if g.name in disarmed:
            sign = np.sign(rate_of.get(g.name, 1.0) or 1.0)
            watched.append((g, 0, ARMING_BAND * sign, "arm"))
        else:
            watched.append((g, g.direction, 0.0, "fire"))
    flow = num.flows.get(mode_name)
    stepper = _dop853_functions(num, mode_name, f, all_guards) if solver_cls is DOP853Solver and flow is None else None
    samples = num.flow_samples[(mode_name, CLOSED_FORM_SAMPLES)] if flow is not None else None
    at = num.flow_samples[(mode_name, 1)] if flow is not None else None
    sampled = stepper is not None or flow is not None   # the solver gives the guards on the sub-grid

    def new_solver(t0, y0):
        if flow is not None:   # closed-form flow (e.g. ballistic flight): sample it, no integration
            return _ClosedFormSolver(flow, samples, at, p, t0, y0, t_max, min(max_step, CLOSED_FORM_STEP))
        if stepper is not None:
            return DOP853Solver(stepper, f, p, t0, y0, t_max, rtol=rtol, atol=atol, max_step=max_step)
        return solver_cls(rhs, t0, y0, t_max, rtol=rtol, atol=atol, max_step=max_step)

    def offsets():
        return np.array([off for (_, _, off, _) in watched])

    solver = new_solver(t, x)
    ts, xs = [np.array([t])], [x[None, :].copy()]
    dense_t, dense_x = [], []
    values = all_guards(x, p) - offsets()
    leaving = _leaving(watched, values, rate_of)
    for k in leaving:   # its start counts as on its non-firing side (see _leaving)
        values[k] = -watched[k][1] * np.inf
    steps, t_entry = 0, t
    while True:
        message = solver.step()
        if solver.status == "failed":
            raise SimulationError(f"integration failed in mode {mode_name!r} at t = {solver.t:.6g} s: {message}")
        steps += 1
        if steps > MAX_STEPS_PER_MODE:
            raise SimulationError(f"integration stalled in mode {mode_name!r}: {steps - 1} solver steps from "
                                  f"t = {t_entry:.6g} s reached only t = {solver.t:.6g} s (mean step "
                                  f"{(solver.t - t_entry) / (steps - 1):.3g} s): the dynamics are stiff or "
                                  f"singular there")
        t0, t1 = solver.t_old, solver.t
        sol = solver.dense_output()
        fractions = getattr(solver, "fractions", _FRACTIONS)
        grid = t0 + (t1 - t0) * fractions
        grid[-1] = t1
        shift = offsets()
        if sampled:   # the guards on the sub-grid came with the step (its dense output, or the flow)
            on_grid = solver.guard_samples()
            table = np.empty((on_grid.shape[0] + 1, on_grid.shape[1]))
            table[0] = values
            np.subtract(on_grid, shift, out=table[1:])
        else:
            states = sol(grid).T
            table = np.vstack([values] + [all_guards(y, p) - shift for y in states[1:]])   # (SUBSAMPLES+1, n)
        hit = None   # (time, index)
        new_values = table[-1]

        if sampled:   # every guard at a time of the step, in one call
            guards_at = solver.guards_at
        else:
            def guards_at(tt, sol=sol):
                return all_guards(sol(tt), p)

        def crossing(k, start, a, b):
            """The root of guard k in [a, b], where it crossed from value ``start`` at a."""
            g, direction, off_k, kind = watched[k]
            fn = (lambda tt, o=off_k: float(guards_at(tt)[k]) - o)
            if np.isinf(start):   # a leaving guard: search from its excursion's peak
                a = _peak(fn, direction, a, b)
                if direction * fn(a) >= 0.0:
                    return a
            return brentq(fn, a, b, xtol=4 * EPS_TIME, rtol=4 * np.finfo(float).eps)

        for k, (vals, (g, direction, off_k, kind)) in enumerate(zip(table.T.tolist(), watched)):
            if _no_crossing(direction, vals):
                continue
            for j in range(len(grid) - 1):
                if _crossed(direction, vals[j], vals[j + 1]):
                    root = crossing(k, vals[j], grid[j], grid[j + 1])
                    if hit is None or root < hit[0]:
                        hit = (root, k)
                    break
        if hit is not None:
            hit = _earlier_excursion(hit, watched, table, grid, guards_at, shift, crossing)
        if hit is None:
            values = new_values
            _record(ts, xs, dense_t, dense_x, sol, t0, t1, solver.y, dense_points)
            if solver.status == "finished":
                return None, t1, solver.y, _segment(mode_name, ts, xs, dense_t, dense_x, dense_points, t)
            continue
        t_ev, k = hit
        x_ev = sol(t_ev)
        _record(ts, xs, dense_t, dense_x, sol, t0, t_ev, x_ev, dense_points)
        g, _, _, kind = watched[k]
        if kind == "fire":
            return g, t_ev, x_ev, _segment(mode_name, ts, xs, dense_t, dense_x, dense_points, t)
        # a disarmed guard left its band around zero: watch it for real from here on
        watched[k] = (g, g.direction, 0.0, "fire")
        solver = new_solver(t_ev, x_ev)
        values = all_guards(x_ev, p) - offsets()


def _dop853_functions(num, mode_name: str, f, all_guards) -> DOP853Functions:
    """A mode's DOP853 step functions around its numeric vector field and guards (built once)."""
    key = ("dop853", mode_name, num.compile)
    cache = num.system.derived
    if key not in cache:
        cache[key] = DOP853Functions(f.fn, all_guards.fn, SUBSAMPLES, compile=num.compile)
    return cache[key]


def _record(ts, xs, dense_t, dense_x, sol, t0, t1, y1, dense_points):
    ts.append(np.array([t1]))
    xs.append(np.asarray(y1)[None, :].copy())
    if dense_points > 0:
        dense_t.append((t0, t1, sol))


def _segment(mode_name, ts, xs, dense_t, dense_x, dense_points, t_start) -> Segment:
    t_all, x_all = np.concatenate(ts), np.concatenate(xs)
    if dense_points > 0 and t_all[-1] > t_start:
        grid = np.linspace(t_start, t_all[-1], max(dense_points, 2))
        out = np.empty((grid.size, x_all.shape[1]))
        for i, tt in enumerate(grid):
            for (a, b, sol) in dense_t:
                if a <= tt <= b + 1e-15:
                    out[i] = sol(min(tt, b))
                    break
            else:
                out[i] = x_all[-1]
        return Segment(mode_name, grid, out)
    return Segment(mode_name, t_all, x_all)
