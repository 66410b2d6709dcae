"""Fixed points of a Poincaré map by Newton, and all of them over a range.

A fixed point search starts from an event-driven simulation (which tells
the mode sequence and seeds every event time), then runs Newton on the
section coordinates with the exact CasADi Jacobian.  The converged point is
simulated once more: if the flow from it takes another mode sequence than
the one Newton used, :class:`SequenceChanged` is raised - a fixed point of a
different sequence is never returned silently.
"""
from __future__ import annotations

import time
from itertools import product

import numpy as np

from .checks import cross_checks, match_multipliers
from .floquet import floquet_multipliers
from .orbit import FixedPoint, NoFixedPoint, SequenceChanged, first_return, section_points, simulated_map
from .poincare import MapError, PoincareMap, poincare_map
from .simulate import SimulationError
from .system import HybridSystem, Section, as_vector

__all__ = ["FixedPoint", "NoFixedPoint", "SequenceChanged", "cross_checks", "first_return", "fixed_point",
           "fixed_points", "match_multipliers", "newton", "section_points", "simulated_map"]


#: Relative tolerance of the simulations that only seed Newton (sequence and event-time guesses).
SEED_RTOL = 1e-8
#: An "orbit" shorter than this fraction of the seed's period is a degenerate fixed point
#: (a ball come to rest on the ground: every event at once), not a periodic orbit.
MIN_PERIOD_FRACTION = 1e-6


def newton(pmap: PoincareMap, z0, p, durations, *, tol: float = 1e-11, max_iter: int = 40,
           max_step: float | None = None, evaluation_times: list | None = None):
    """Newton on F(z) = P(z) - z with backtracking; returns (z, durations, value, iterations).

    ``evaluation_times``, if given, receives the wall time [s] of every map + Jacobian evaluation.
    """
    z = np.asarray(z0, dtype=float).copy()
    n = z.size

    def with_jacobian(zz, dd):
        t0 = time.perf_counter()
        try:
            return pmap.with_jacobian(zz, p, dd)
        finally:
            if evaluation_times is not None:
                evaluation_times.append(time.perf_counter() - t0)
    value = with_jacobian(z, durations)
    res = value.z_next - z
    for it in range(1, max_iter + 1):
        norm = float(np.abs(res).max())
        if norm <= tol * max(1.0, float(np.abs(z).max())):
            return z, value.durations, value, it - 1
        A = value.jacobian - np.eye(n)
        try:
            dz = -np.linalg.solve(A, res)
        except np.linalg.LinAlgError:
            dz = -np.linalg.lstsq(A, res, rcond=None)[0]
        if max_step is not None:
            big = float(np.abs(dz).max())
            if big > max_step:
                dz *= max_step / big
        lam, accepted = 1.0, False
        while lam >= 1.0 / 64:
            try:
                trial = with_jacobian(z + lam * dz, value.durations)
            except MapError:
                lam /= 2
                continue
            tres = trial.z_next - (z + lam * dz)
            if float(np.abs(tres).max()) < (1 - 1e-4 * lam) * norm or lam <= 1.0 / 64:
                accepted = True
                break
            lam /= 2
        if not accepted:
            err = NoFixedPoint(f"Newton line search failed at z = {z.tolist()} (|P(z)-z| = {norm:.3e})", norm)
            err.z_last = z
            raise err
        z, value, res = z + lam * dz, trial, tres
    norm = float(np.abs(res).max())
    if norm <= tol * max(1.0, float(np.abs(z).max())) * 10:
        return z, value.durations, value, max_iter
    err = NoFixedPoint(f"Newton did not converge in {max_iter} iterations: |P(z)-z| = {norm:.3e} "
                       f"at z = {z.tolist()}", norm)
    err.z_last = z
    raise err


def fixed_point(system: HybridSystem, section: Section, parameters, z_guess, *,
                tol: float = 1e-11, max_iter: int = 40, t_max: float = 10.0, max_events: int = 200,
                integrator: str = "cvodes", integrator_options: dict | None = None,
                check: bool = True, fd_step: float = 1e-5, max_step: float | None = None,
                decay_hops: int = 0, decay_perturbation: float = 1e-3, events_per_return: int = 20,
                returns: int = 1) -> FixedPoint:
    """The fixed point of the return map to ``section`` near ``z_guess``; with ``returns`` = k > 1,
    of its k-th iterate P^k (a period-k orbit: the map's mode sequence spans k returns, t_max and
    max_events are per return, the decay check counts iterates of P^k).

    ``check`` adds :func:`stability.checks.cross_checks` to ``FixedPoint.checks`` (residual,
    exact Jacobian vs central finite differences and vs the saltation product, the map's value
    vs an event-driven simulation from the fixed point; with ``decay_hops`` > 0 also the
    slowest multiplier vs the decay of a perturbation of ``decay_perturbation``).
    ``FixedPoint.timings`` has the seconds of the seed simulation, Newton, and every map +
    Jacobian evaluation.
    """
    p = as_vector(parameters, system.np, "parameters")
    z = as_vector(z_guess, section.nz, "initial guess")
    notes: list[str] = []
    timings: dict = {"map_jacobian_evaluations": []}
    t0 = time.perf_counter()
    try:
        traj = first_return(system, section, z, p, t_max=t_max, max_events=max_events, rtol=SEED_RTOL,
                            returns=returns)
    except SimulationError as exc:
        raise NoFixedPoint(f"cannot seed Newton: {exc}") from None
    timings["seed_simulation"] = time.perf_counter() - t0
    sequence = traj.sequence()
    durations = traj.durations()
    seed_period = float(np.sum(durations))
    for attempt in range(4):
        pmap = poincare_map(system, section, sequence, integrator, integrator_options)
        try:
            t0 = time.perf_counter()
            z_star, durations, value, iterations = newton(
                pmap, z, p, durations, tol=tol, max_iter=max_iter, max_step=max_step,
                evaluation_times=timings["map_jacobian_evaluations"])
            timings["newton"] = timings.get("newton", 0.0) + time.perf_counter() - t0
        except (MapError, NoFixedPoint) as exc:
            # The rootfinders may have failed because the flow changed its mode sequence on
            # the way: re-simulate from Newton's last iterate and, if so, go on with the new one.
            z_last = z if getattr(exc, "z_last", None) is None else exc.z_last
            try:
                traj = first_return(system, section, z_last, p, t_max=t_max, max_events=max_events,
                                    rtol=SEED_RTOL, returns=returns)
            except SimulationError:
                raise NoFixedPoint(str(exc), getattr(exc, "residual", float("nan"))) from None
            if traj.sequence() == sequence:
                raise NoFixedPoint(str(exc), getattr(exc, "residual", float("nan"))) from None
            notes.append(f"mode sequence changed during Newton: {sequence} -> {traj.sequence()}")
            z, sequence, durations = np.asarray(z_last, dtype=float), traj.sequence(), traj.durations()
            continue
        try:
            # the orbit re-simulated: its mode sequence must be Newton's; with checks it is
            # also the independent value of the map, so then it runs at full accuracy
            orbit = first_return(system, section, z_star, p, t_max=t_max, max_events=max_events,
                                 rtol=1e-10 if check else SEED_RTOL, returns=returns)
        except SimulationError as exc:
            raise SequenceChanged(f"Newton converged along {sequence} to {z_star.tolist()}, but the flow "
                                  f"from there does not return: {exc}", 0.0) from None
        if orbit.sequence() != sequence:
            # Newton's point is a fixed point of the seeded sequence's map only; the flow takes
            # another sequence there.  Say so, and solve again along the sequence the flow takes.
            notes.append(f"mode sequence changed during Newton: {sequence} -> {orbit.sequence()} "
                         f"(at {np.round(z_star, 9).tolist()})")
            z, sequence, durations = z_star, orbit.sequence(), orbit.durations()
            continue
        if float(np.sum(durations)) <= MIN_PERIOD_FRACTION * seed_period:
            raise NoFixedPoint(f"Newton converged to a degenerate orbit of period {float(np.sum(durations)):.3g} s "
                               f"at {z_star.tolist()} (every event at once): not a periodic orbit", 0.0)
        residual = float(np.abs(value.z_next - z_star).max())
        fp = FixedPoint(system, section, p, z_star, sequence, durations, value.jacobian,
                        floquet_multipliers(value.jacobian), residual, iterations, notes=notes, orbit=orbit,
                        timings=timings, returns=returns)
        if check:
            fp.checks = cross_checks(pmap, fp, fd_step=fd_step, decay_hops=decay_hops,
                                     decay_perturbation=decay_perturbation, t_max=t_max, timings=timings,
                                     events_per_return=events_per_return)
        return fp
    raise SequenceChanged(f"the mode sequence kept changing during Newton: {'; '.join(notes)}")


def fixed_points(system: HybridSystem, section: Section, parameters, ranges, *, samples: int = 40,
                 t_max: float = 10.0, tol: float = 1e-11, dedupe: float = 1e-7, **options) -> list[FixedPoint]:
    """All fixed points whose section coordinates lie in ``ranges`` [(lo, hi), ...].

    One-dimensional sections: the simulated return map is scanned on
    ``samples`` points for sign changes of P(z) - z, and Newton starts in
    each bracket.  Higher dimensions: Newton from every point of a grid of
    ``samples`` per coordinate (so keep it small), duplicates merged.
    Points where the scan's simulation fails (no touchdown, a failure event)
    are skipped, so brackets never straddle them.
    """
    p = as_vector(parameters, system.np, "parameters")
    ranges = [tuple(map(float, r)) for r in ranges]
    if len(ranges) != section.nz:
        raise ValueError(f"ranges: expected {section.nz} (lo, hi) pairs, got {len(ranges)}")
    seeds: list[np.ndarray] = []
    if section.nz == 1:
        grid = np.linspace(ranges[0][0], ranges[0][1], samples)
        F = np.full(grid.size, np.nan)
        for i, zi in enumerate(grid):
            try:
                F[i] = simulated_map(system, section, [zi], p, t_max=t_max)[0][0] - zi
            except SimulationError:
                pass
        for i in range(grid.size - 1):
            if np.isfinite(F[i]) and np.isfinite(F[i + 1]) and F[i] * F[i + 1] <= 0:
                w = F[i] / (F[i] - F[i + 1]) if F[i] != F[i + 1] else 0.5
                seeds.append(np.array([grid[i] + w * (grid[i + 1] - grid[i])]))
    else:
        axes = [np.linspace(lo, hi, samples) for lo, hi in ranges]
        seeds = [np.array(pt) for pt in product(*axes)]
    found: list[FixedPoint] = []
    for seed in seeds:
        try:
            fp = fixed_point(system, section, p, seed, t_max=t_max, tol=tol, **options)
        except (NoFixedPoint, SimulationError, MapError):
            continue
        inside = all(lo - 1e-9 <= zi <= hi + 1e-9 for zi, (lo, hi) in zip(fp.z, ranges))
        if inside and not any(np.abs(fp.z - g.z).max() < dedupe * max(1.0, np.abs(g.z).max()) for g in found):
            found.append(fp)
    found.sort(key=lambda fp: tuple(fp.z))
    return found
