"""A periodic orbit as a value, and the simulations that visit a section.

:class:`FixedPoint` is what :func:`stability.fixed_points.fixed_point` returns;
:func:`first_return` simulates from a section point back to the section, and
:func:`section_points` visits it many times (the settling of a gait, the decay
of a perturbation).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .floquet import Multiplier, is_stable, max_modulus
from .simulate import FailureEvent, GuardNotReached, Trajectory, simulate
from .system import HybridSystem, ModeSequence, Section, numeric_section

def section_returns(sequence: ModeSequence, section: Section) -> int:
    """Returns to ``section`` that ``sequence`` spans: its transitions through the section's guard
    (1 for a fixed point of P, k for one of P^k; the last transition is always one). ValueError
    where the sequence does not end on the section."""
    transitions = tuple(sequence)
    if not transitions or (transitions[-1].mode, transitions[-1].guard) != (section.mode, section.guard):
        raise ValueError(f"sequence {sequence} does not end on the section {section.mode}[{section.guard}]")
    return sum((t.mode, t.guard) == (section.mode, section.guard) for t in transitions)


class NoFixedPoint(RuntimeError):
    """Newton did not converge (the message carries the last residual)."""

    def __init__(self, message: str, residual: float = float("nan")):
        super().__init__(message)
        self.residual = residual
        self.z_last = None   # Newton's last iterate, where known


class SequenceChanged(NoFixedPoint):
    """The converged point's orbit takes a different mode sequence."""


@dataclass
class FixedPoint:
    system: HybridSystem
    section: Section
    parameters: np.ndarray
    z: np.ndarray
    sequence: ModeSequence
    durations: np.ndarray            # s, per segment
    jacobian: np.ndarray
    multipliers: list[Multiplier]
    residual: float
    iterations: int
    checks: dict = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    orbit: Trajectory | None = None
    #: seconds: ``seed_simulation``, ``newton`` and ``map_jacobian_evaluations`` (one per evaluation)
    timings: dict = field(default_factory=dict)
    #: returns to the section per period: 1 for a fixed point of P, k for one of P^k (a
    #: period-k orbit; its multipliers are those of P^k, its ``period`` spans the k returns)
    returns: int = 1

    @property
    def period(self) -> float:
        return float(np.sum(self.durations))

    @property
    def max_abs_multiplier(self) -> float:
        return max_modulus(self.multipliers)

    @property
    def stable(self) -> bool:
        return is_stable(self.multipliers)

    @property
    def section_dict(self) -> dict[str, float]:
        return dict(zip(self.section.coordinate_names, map(float, self.z)))


def first_return(system: HybridSystem, section: Section, z, p, *, t_max: float = 10.0,
                 max_events: int = 200, returns: int = 1, **sim_options) -> Trajectory:
    """Simulate from the section point ``z`` until the section's guard fires again (``returns``
    times: then ``t_max`` and ``max_events`` are per return).

    Raises a :class:`SimulationError` (guard not reached, too many events, a
    failure event) with a message that names what happened.
    """
    if returns < 1:
        raise ValueError(f"returns must be >= 1, got {returns!r}")
    t_max, max_events = t_max * returns, max_events * returns
    x0 = numeric_section(system, section).lift(z, p)
    if not np.all(np.isfinite(x0)):
        raise FailureEvent(f"{dict(zip(section.coordinate_names, np.asarray(z, float).tolist()))} is outside the "
                           f"section's domain: its lift gives the state {x0.tolist()}")
    traj = simulate(system, x0, p, section.mode, t_max=t_max, stop_at=(section.mode, section.guard),
                    stop_count=returns, start_guard=section.guard, max_events=max_events, **sim_options)
    if traj.status == "failure":
        raise FailureEvent(f"from {section.coordinate_names} = {np.round(z, 12).tolist()}: {traj.reason}")
    if traj.status != "stopped":
        raise GuardNotReached(f"section {section.mode}[{section.guard}] not reached again within "
                              f"t_max = {t_max} s from {np.round(z, 12).tolist()} ({traj.reason})")
    return traj


def simulated_map(system, section, z, p, **options) -> tuple[np.ndarray, Trajectory]:
    """The return map by simulation: (z_next, trajectory)."""
    traj = first_return(system, section, z, p, **options)
    return numeric_section(system, section).project(traj.final_state, p), traj


def section_points(system: HybridSystem, section: Section, z0, p, count: int, *, t_max_per_return: float = 10.0,
                   rtol: float = 1e-10, events_per_return: int = 20) -> tuple[np.ndarray, Trajectory]:
    """Section coordinates at ``count`` successive returns of a simulation from ``z0``, and the
    trajectory (which may have stopped early: its ``status`` and ``reason`` say why)."""
    p = np.asarray(p, dtype=float)
    sec = numeric_section(system, section)
    traj = simulate(system, sec.lift(z0, p), p, section.mode, t_max=t_max_per_return * count,
                    stop_at=(section.mode, section.guard), stop_count=count, start_guard=section.guard,
                    rtol=rtol, max_events=events_per_return * count + events_per_return)
    returns = [e for e in traj.events if (e.mode, e.guard) == (section.mode, section.guard)]
    zs = np.array([sec.project(e.state_after, p) for e in returns]).reshape(len(returns), section.nz)
    return zs, traj
