"""Fixed points of a Poincaré map by Newton, and all of them over a range.

A fixed point search starts from an event-driven simulation (which tells
the mode sequence and seeds every event time), then runs Newton on the
section coordinates with the exact CasADi Jacobian.  The converged point is
simulated once more: if the flow from it takes another mode sequence than
the one Newton used, :class:`SequenceChanged` is raised - a fixed point of a
different sequence is never returned silently.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from itertools import product

import casadi as ca
import numpy as np

from .floquet import (Multiplier, finite_difference_jacobian, floquet_multipliers, is_stable, max_modulus,
                      relative_error, saltation_jacobian)
from .poincare import MapError, PoincareMap, poincare_map
from .simulate import SimulationError, Trajectory, simulate
from .system import HybridSystem, ModeSequence, Section, as_vector


#: Relative tolerance of the simulations that only seed Newton (sequence and event-time guesses).
SEED_RTOL = 1e-8
#: An "orbit" shorter than this fraction of the seed's period is a degenerate fixed point
#: (a ball come to rest on the ground: every event at once), not a periodic orbit.
MIN_PERIOD_FRACTION = 1e-6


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


def _lift(section: Section, system: HybridSystem):
    zs, ps = ca.SX.sym("z", section.nz), ca.SX.sym("p", system.np)
    return ca.Function("lift", [zs, ps], [section.lift(zs, ps)])


def first_return(system: HybridSystem, section: Section, z, p, *, t_max: float = 10.0,
                 max_events: int = 200, **sim_options) -> Trajectory:
    """Simulate from the section point ``z`` until the section's guard fires again.

    Raises a :class:`SimulationError` (guard not reached, too many events, a
    failure event) with a message that names what happened.
    """
    x0 = np.asarray(_lift(section, system)(z, p)).reshape(-1)
    if not np.all(np.isfinite(x0)):
        from .simulate import FailureEvent
        raise FailureEvent(f"{dict(zip(section.coordinate_names, np.asarray(z, float).tolist()))} is outside the "
                           f"section's domain: its lift gives the state {x0.tolist()}")
    traj = simulate(system, x0, p, section.mode, t_max=t_max, stop_at=(section.mode, section.guard),
                    start_guard=section.guard, max_events=max_events, **sim_options)
    if traj.status == "failure":
        from .simulate import FailureEvent
        raise FailureEvent(f"from {section.coordinate_names} = {np.round(z, 12).tolist()}: {traj.reason}")
    if traj.status != "stopped":
        from .simulate import GuardNotReached
        raise GuardNotReached(f"section {section.mode}[{section.guard}] not reached again within "
                              f"t_max = {t_max} s from {np.round(z, 12).tolist()} ({traj.reason})")
    return traj


def simulated_map(system, section, z, p, **options) -> tuple[np.ndarray, Trajectory]:
    """The return map by simulation: (z_next, trajectory)."""
    traj = first_return(system, section, z, p, **options)
    zs, ps = ca.SX.sym("x", system.nx), ca.SX.sym("p", system.np)
    project = ca.Function("project", [zs, ps], [section.project(zs, ps)])
    return np.asarray(project(traj.final_state, p)).reshape(-1), traj


def newton(pmap: PoincareMap, z0, p, durations, *, tol: float = 1e-11, max_iter: int = 40,
           max_step: float | None = None):
    """Newton on F(z) = P(z) - z with backtracking; returns (z, durations, value, iterations)."""
    z = np.asarray(z0, dtype=float).copy()
    n = z.size
    value = pmap.with_jacobian(z, p, durations)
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
                trial = pmap.with_jacobian(z + lam * dz, p, value.durations)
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
                check: bool = True, fd_step: float = 1e-5, max_step: float | None = None) -> FixedPoint:
    """The fixed point of the return map to ``section`` near ``z_guess``.

    ``check`` adds the cross-checks to ``FixedPoint.checks``: residual,
    exact Jacobian vs central finite differences, vs the saltation product,
    and the map's value vs an event-driven simulation from the fixed point.
    """
    p = as_vector(parameters, system.np, "parameters")
    z = as_vector(z_guess, section.nz, "initial guess")
    notes: list[str] = []
    try:
        traj = first_return(system, section, z, p, t_max=t_max, max_events=max_events, rtol=SEED_RTOL)
    except SimulationError as exc:
        raise NoFixedPoint(f"cannot seed Newton: {exc}") from None
    sequence = traj.sequence()
    durations = traj.durations()
    seed_period = float(np.sum(durations))
    for attempt in range(4):
        pmap = poincare_map(system, section, sequence, integrator, integrator_options)
        try:
            z_star, durations, value, iterations = newton(pmap, z, p, durations, tol=tol,
                                                          max_iter=max_iter, max_step=max_step)
        except (MapError, NoFixedPoint) as exc:
            # The rootfinders may have failed because the flow changed its mode sequence on
            # the way: re-simulate from Newton's last iterate and, if so, go on with the new one.
            z_last = z if getattr(exc, "z_last", None) is None else exc.z_last
            try:
                traj = first_return(system, section, z_last, p, t_max=t_max, max_events=max_events,
                                    rtol=SEED_RTOL)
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
                                 rtol=1e-10 if check else SEED_RTOL)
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
                        floquet_multipliers(value.jacobian), residual, iterations, notes=notes, orbit=orbit)
        if check:
            fp.checks = cross_checks(pmap, fp, fd_step=fd_step)
        return fp
    raise SequenceChanged(f"the mode sequence kept changing during Newton: {'; '.join(notes)}")


def cross_checks(pmap: PoincareMap, fp: FixedPoint, fd_step: float = 1e-5) -> dict:
    """Independent routes to the map value and Jacobian at a fixed point."""
    z, p, T = fp.z, fp.parameters, fp.durations
    checks: dict = {"residual": fp.residual, "newton_iterations": fp.iterations}
    try:
        J_fd = finite_difference_jacobian(pmap, z, p, T, step=fd_step)
        checks["jacobian_fd_max_rel_err"] = relative_error(fp.jacobian, J_fd)
        # the multipliers that are not near zero, exact vs FD (impact zeros are ill-conditioned)
        pairs = match_multipliers([m.value for m in fp.multipliers if not m.impact_zero],
                                  np.linalg.eigvals(np.atleast_2d(J_fd)))
        checks["multipliers_fd_max_abs_diff"] = max((d["abs_diff"] for d in pairs), default=0.0)
    except MapError as exc:   # a fixed point at the edge of the sequence's domain
        checks["jacobian_fd_max_rel_err"] = None
        checks["fd_note"] = f"central differences left the mode sequence's domain: {exc}"
    checks["fd_step"] = fd_step
    try:
        J_salt = saltation_jacobian(pmap, z, p, T)
        checks["jacobian_saltation_max_rel_err"] = relative_error(fp.jacobian, J_salt)
    except Exception as exc:  # a model whose resets are not differentiable, say
        checks["jacobian_saltation_max_rel_err"] = None
        checks["saltation_note"] = f"not computed: {exc}"
    zs, ps = ca.SX.sym("x", fp.system.nx), ca.SX.sym("p", fp.system.np)
    project = ca.Function("project", [zs, ps], [fp.section.project(zs, ps)])
    z_sim = np.asarray(project(fp.orbit.final_state, p)).reshape(-1)
    checks["map_vs_simulation_max_abs_err"] = float(np.abs(z_sim - z).max())
    checks["period_vs_simulation_abs_err_s"] = float(abs(fp.orbit.events[-1].time - fp.period))
    simultaneous = [f"{e.mode}[{e.guard}]" for e in fp.orbit.events if e.simultaneous]
    short = [f"{tr.mode}[{tr.guard}]" for tr, d in zip(fp.sequence, T) if d < 1e-9]
    checks["simultaneous_events"] = simultaneous + short
    checks["piecewise_smooth"] = bool(simultaneous or short)
    return checks


def match_multipliers(exact, other) -> list[dict]:
    """Each exact multiplier paired with the nearest one of ``other`` (greedy, without reuse)."""
    pool = list(other)
    out = []
    for lam in exact:
        if not pool:
            break
        j = int(np.argmin([abs(lam - mu) for mu in pool]))
        mu = pool.pop(j)
        out.append({"exact": complex(lam), "other": complex(mu), "abs_diff": float(abs(lam - mu))})
    return out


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
