"""How large a perturbation an orbit survives: the extent of its basin along a direction.

A trial starts the flow at ``z* + s d`` on the section (``d`` a direction in section
coordinates, ``s`` its size) and lets it return ``returns`` times. It *survives* when every
return is reached (no failure guard, stall or event cap) and the last return lies within ``tol``
of the orbit in the checked coordinates (default: the perturbed ones, those where d != 0).
:func:`basin_extent` finds by bisection the largest size that survives, up to ``max_size``.

Bisection assumes that survival along the ray is monotone (every size below a surviving one
survives): true inside a star-shaped basin, not in general. The trials are kept, so what was
tried is on record, and :func:`basin_extent` checks a few sizes below the answer
(``confirm``) and says if one of them fails.

Nothing here knows what the coordinates mean; a study turns named perturbations (an apex
height, a pitch, an impulse) into directions.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .orbit import section_points
from .simulate import SimulationError
from .system import HybridSystem, Section, as_vector

__all__ = ["Trial", "Extent", "trial", "basin_extent"]


@dataclass(frozen=True)
class Trial:
    size: float                 #: s, in the units of the direction's coordinates
    survived: bool
    returns: int                #: returns to the section reached
    deviation: float            #: max |z_N - z*| over the checked coordinates after the last return (inf: none)
    reason: str = ""            #: why it did not survive ("" if it did)

    def as_dict(self) -> dict:
        return {"size": self.size, "survived": self.survived, "returns": self.returns,
                "deviation": self.deviation if np.isfinite(self.deviation) else None, "reason": self.reason}


@dataclass
class Extent:
    direction: np.ndarray
    largest_surviving: float    #: the largest size found to survive (0.0: none of the tried sizes did)
    smallest_failing: float | None   #: the smallest size found to fail (None: max_size survived)
    trials: list[Trial] = field(default_factory=list)
    monotone: bool = True       #: False if a size below largest_surviving failed (the basin is not star-shaped there)

    def as_dict(self) -> dict:
        return {"direction": [float(v) for v in self.direction], "largest_surviving": self.largest_surviving,
                "smallest_failing": self.smallest_failing, "monotone": self.monotone,
                "trials": [t.as_dict() for t in self.trials]}


def trial(system: HybridSystem, section: Section, p, z_star, direction, size: float, *, returns: int = 30,
          tol: float = 1e-3, check=None, t_max_per_return: float = 10.0, rtol: float = 1e-10,
          events_per_return: int = 20) -> Trial:
    """One trial from ``z_star + size * direction`` (see the module docstring). ``check``: the
    indices of the coordinates the survival test reads (default: where ``direction`` != 0)."""
    z_star = as_vector(z_star, section.nz, "orbit point z_star")
    d = as_vector(direction, section.nz, "direction")
    if returns < 1:
        raise ValueError(f"returns must be >= 1, got {returns!r}")
    if not tol > 0:
        raise ValueError(f"tol must be > 0, got {tol!r}")
    idx = np.flatnonzero(d) if check is None else np.asarray(check, dtype=int)
    if idx.size == 0:
        raise ValueError("direction is zero and no coordinates to check were given")
    try:
        zs, traj = section_points(system, section, z_star + float(size) * d, p, returns,
                                  t_max_per_return=t_max_per_return, rtol=rtol, events_per_return=events_per_return)
    except SimulationError as exc:
        got = getattr(exc, "trajectory", None)
        reached = 0 if got is None else sum(1 for e in got.events if (e.mode, e.guard) == (section.mode, section.guard))
        return Trial(float(size), False, reached, float("inf"), f"{type(exc).__name__}: {exc}")
    if len(zs) < returns:
        return Trial(float(size), False, len(zs), float("inf"),
                     traj.reason or f"{traj.status} after {len(zs)} of {returns} returns")
    deviation = float(np.abs(zs[-1, idx] - z_star[idx]).max())
    ok = bool(deviation <= tol)
    return Trial(float(size), ok, returns, deviation,
                 "" if ok else f"after {returns} returns still {deviation:.3g} from the orbit (tol {tol:g})")


def basin_extent(system: HybridSystem, section: Section, p, z_star, direction, *, max_size: float,
                 bisections: int = 8, confirm: int = 2, **trial_options) -> Extent:
    """The largest size s in (0, max_size] for which the flow from z_star + s d survives
    (:func:`trial`), by bisection after a first trial at ``max_size``; the answer is bracketed
    to max_size / 2^bisections. ``confirm`` more trials at evenly spaced sizes below the answer
    test the monotonicity the bisection assumes (``Extent.monotone``)."""
    if not max_size > 0:
        raise ValueError(f"max_size must be > 0, got {max_size!r}")
    if bisections < 0 or confirm < 0:
        raise ValueError(f"bisections and confirm must be >= 0, got {bisections}, {confirm}")
    d = as_vector(direction, section.nz, "direction")
    trials: list[Trial] = []

    def run(size):
        t = trial(system, section, p, z_star, d, size, **trial_options)
        trials.append(t)
        return t.survived

    if run(max_size):
        lo, hi = float(max_size), None
    else:
        lo, hi = 0.0, float(max_size)
        for _ in range(bisections):
            mid = 0.5 * (lo + hi)
            if run(mid):
                lo = mid
            else:
                hi = mid
    monotone = True
    if lo > 0:
        for k in range(1, confirm + 1):
            size = lo * k / (confirm + 1)
            if not run(size):
                monotone = False
    return Extent(d, lo, hi, sorted(trials, key=lambda t: t.size), monotone)
