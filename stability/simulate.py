"""Event-driven simulation of a hybrid system: discovers the mode sequence.

Each mode is integrated with SciPy's ``solve_ivp`` on the system's numeric
CasADi functions; its guards are terminal events with their direction.
Simultaneous crossings within one step are ordered by their root times
(SciPy sorts them); crossings at the very start of a mode are handled here:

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
from scipy.integrate import solve_ivp

from .system import HybridSystem, ModeSequence, Transition, as_vector, numeric


class SimulationError(RuntimeError):
    """A simulation that could not produce what was asked of it."""


class GuardNotReached(SimulationError):
    pass


class TooManyEvents(SimulationError):
    pass


class FailureEvent(SimulationError):
    """A failure guard or an event condition stopped the simulation."""


ZERO_BAND = 1e-9      #: |g| below this at the start of a mode counts as "on the guard"
ARMING_BAND = 1e-8    #: a disarmed guard is re-armed once |g| exceeds this
SIMULTANEOUS_TIME = 1e-9  #: events closer than this (s) are reported as simultaneous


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
             max_step: float = np.inf, dense_points: int = 0) -> Trajectory:
    """Simulate from ``x0`` in ``mode`` for at most ``t_max`` seconds.

    Stops after the guard ``stop_at = (mode, guard)`` has fired ``stop_count``
    times (status "stopped"), at ``t_max`` (status "time_limit"), or at a
    failure guard or failed event condition (status "failure", ``reason``
    names it).  ``start_guard`` names a guard of the initial mode that the
    start lies on (e.g. the section) so that it is not fired at once.
    More than ``max_events`` events raise :class:`TooManyEvents`.
    ``dense_points`` > 0 samples each segment on that many points instead of
    the solver's steps (for plots).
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
    while True:
        m = system.modes[mode]
        f = num.vector_fields[mode]
        rate_of = {}
        immediate = None
        for g in m.guards:
            key = (mode, g.name)
            value = float(num.guards[key](x, p))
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
        if stop_at == (mode, g_hit.name):
            hits += 1
            if hits >= stop_count:
                traj.status = "stopped"
                break
        disarmed = {g_hit.name} if g_hit.next_mode == mode else set()
        mode, x, t = g_hit.next_mode, x_after, t_event
    return traj


def _integrate_mode(num, mode_name, mode, x, p, t, t_max, disarmed, rate_of,
                    rtol, atol, method, max_step, dense_points):
    """Integrate one mode until an armed guard fires; re-arm disarmed guards on the way."""
    f = num.vector_fields[mode_name]
    ts, xs = [np.array([t])], [x[None, :].copy()]

    def rhs(_t, y):
        return np.asarray(f(y, p)).reshape(-1)

    while True:
        events, owners = [], []
        for g in mode.guards:
            gf = num.guards[(mode_name, g.name)]
            if g.name in disarmed:
                band = ARMING_BAND * np.sign(rate_of.get(g.name, 1.0) or 1.0)
                ev = (lambda _t, y, gf=gf, band=band: float(gf(y, p)) - band)
                ev.direction = 0
                owners.append(("arm", g))
            else:
                ev = (lambda _t, y, gf=gf: float(gf(y, p)))
                ev.direction = g.direction
                owners.append(("fire", g))
            ev.terminal = True
            events.append(ev)
        sol = solve_ivp(rhs, (t, t_max), x, method=method, rtol=rtol, atol=atol, events=events,
                        max_step=max_step, dense_output=dense_points > 0)
        if sol.status == -1:
            raise SimulationError(f"integration failed in mode {mode_name!r} at t = {sol.t[-1]:.6g} s: {sol.message}")
        if dense_points > 0:
            tt = np.linspace(t, sol.t[-1], max(dense_points, 2))
            ts.append(tt[1:])
            xs.append(sol.sol(tt[1:]).T)
        else:
            ts.append(sol.t[1:])
            xs.append(sol.y[:, 1:].T)
        if sol.status == 0:
            return None, sol.t[-1], sol.y[:, -1], Segment(mode_name, np.concatenate(ts), np.concatenate(xs))
        # the earliest terminal event ends this run
        fired = [(te[0], i) for i, te in enumerate(sol.t_events) if len(te)]
        t_ev, i = min(fired)
        x_ev = sol.y_events[i][0]
        kind, g = owners[i]
        if kind == "fire":
            seg = Segment(mode_name, np.concatenate(ts), np.concatenate(xs))
            return g, t_ev, x_ev, seg
        disarmed = disarmed - {g.name}
        t, x = t_ev, x_ev
