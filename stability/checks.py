"""Independent routes to a fixed point's map value, Jacobian and multipliers: one vocabulary.

:func:`cross_checks` returns one dict, whatever the model; its keys are the
contract of every report (``tripedal fixed-point --json`` ``checks``, sweep
records, stored studies):

``residual``, ``newton_iterations``
    |P(z*) - z*| (max norm) and Newton's iteration count.
``map_vs_simulation_max_abs_err``, ``period_vs_simulation_abs_err_s``, ``simulation_mode_sequence_matches``
    the map's value and period against an event-driven simulation from z* (SciPy's DOP853 with
    guards sampled on each step: no CasADi integrator, no rootfinder).
``fd_step``, ``jacobian_fd_max_rel_err``, ``multipliers_fd``, ``multipliers_fd_max_abs_diff``
    the exact Jacobian against central finite differences of the map, and its multipliers that
    are not impact zeros against the nearest ones of the FD Jacobian (impact zeros are
    ill-conditioned and not compared).
``jacobian_saltation_max_rel_err``, ``multipliers_saltation_max_abs_diff``
    the same against the product of flow Jacobians and saltation matrices.
``simultaneous_events``, ``piecewise_smooth``
    events that fired together (or zero-length segments): the map is only piecewise smooth there.
``decay`` (when asked)
    the slowest multiplier against the decay of deviations in a long simulation started off the
    orbit (:func:`decay_check`).
The seconds each check took go to the ``timings`` dict given (not into the checks: they are
the only machine-dependent numbers, and records of a sweep must not depend on the machine).
The decay check runs in a forked process on a second core while the other two run, where that
is safe (:mod:`stability.forked`); ``timings`` then also has ``check_decay_waited``, the seconds
the parent waited for it after its own checks.
"""
from __future__ import annotations

import math
import time
from contextlib import contextmanager, nullcontext

import numpy as np

from .forked import Forked
from .floquet import finite_difference_jacobian, floquet_multipliers, relative_error, saltation_jacobian
from .orbit import FixedPoint, section_points
from .poincare import MapError, PoincareMap
from .system import numeric_section

#: Seed of the random direction of the decay check's perturbation (reproducible reports).
DECAY_SEED = 0


@contextmanager
def _timed(timings: dict, name: str):
    t0 = time.perf_counter()
    try:
        yield
    finally:
        timings[name] = timings.get(name, 0.0) + time.perf_counter() - t0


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


def cross_checks(pmap: PoincareMap, fp: FixedPoint, *, fd_step: float = 1e-5, decay_hops: int = 0,
                 decay_perturbation: float = 1e-3, t_max: float = 10.0, timings: dict | None = None,
                 events_per_return: int = 20) -> dict:
    """The checks of a fixed point (keys: see the module docstring).

    ``fp.orbit`` must be the simulation from ``fp.z`` (``fixed_point`` leaves it there).
    ``decay_hops > 0`` adds the decay check with ``decay_perturbation`` (max norm, section units).
    ``timings`` (if given) receives ``check_<name>`` seconds. ``events_per_return`` bounds the
    events of one return in the decay simulation (more: TooManyEvents, a Zeno execution).
    """
    z, p, T = fp.z, fp.parameters, fp.durations
    timings = {} if timings is None else timings
    checks: dict = {"residual": fp.residual, "newton_iterations": fp.iterations, "fd_step": fd_step}
    nonzero = [m.value for m in fp.multipliers if not m.impact_zero]

    z_sim = numeric_section(fp.system, fp.section).project(fp.orbit.final_state, p)
    checks["map_vs_simulation_max_abs_err"] = float(np.abs(z_sim - z).max())
    checks["period_vs_simulation_abs_err_s"] = float(abs(fp.orbit.events[-1].time - fp.orbit.t[0] - fp.period))
    checks["simulation_mode_sequence_matches"] = fp.orbit.sequence() == fp.sequence
    simultaneous = [f"{e.mode}[{e.guard}]" for e in fp.orbit.events if e.simultaneous]
    short = [f"{tr.mode}[{tr.guard}]" for tr, d in zip(fp.sequence, T) if d < 1e-9]
    checks["simultaneous_events"] = simultaneous + short
    checks["piecewise_smooth"] = bool(simultaneous or short)

    decay = None
    if decay_hops > 0:   # independent of the two checks below: on the second core if there is one
        def run_decay():
            t0 = time.perf_counter()
            out = decay_check(fp, decay_hops, decay_perturbation, t_max=t_max, events_per_return=events_per_return)
            return out, time.perf_counter() - t0
        decay = Forked(run_decay)
    with decay if decay is not None else nullcontext():
        _independent_checks(pmap, fp, z, p, T, nonzero, fd_step, checks, timings)
        if decay is not None:
            t0 = time.perf_counter()
            checks["decay"], timings["check_decay_simulation"] = decay.result()
            if decay.forked:
                timings["check_decay_waited"] = time.perf_counter() - t0
    return checks


def _independent_checks(pmap, fp, z, p, T, nonzero, fd_step, checks, timings) -> None:
    """The exact Jacobian and its multipliers against central differences and against the
    saltation product (keys: see the module docstring)."""
    with _timed(timings, "check_finite_differences"):
        try:
            J_fd = finite_difference_jacobian(pmap, z, p, T, step=fd_step)
            checks["jacobian_fd_max_rel_err"] = relative_error(fp.jacobian, J_fd)
            pairs = match_multipliers(nonzero, [m.value for m in floquet_multipliers(J_fd)])
            checks["multipliers_fd"] = pairs
            checks["multipliers_fd_max_abs_diff"] = max((d["abs_diff"] for d in pairs), default=0.0)
        except MapError as exc:   # a fixed point at the edge of the sequence's domain
            checks["jacobian_fd_max_rel_err"] = None
            checks["multipliers_fd_max_abs_diff"] = None
            checks["fd_note"] = f"central differences left the mode sequence's domain: {exc}"
    with _timed(timings, "check_saltation"):
        try:
            J_salt = saltation_jacobian(pmap, z, p, T)
            checks["jacobian_saltation_max_rel_err"] = relative_error(fp.jacobian, J_salt)
            pairs = match_multipliers(nonzero, [m.value for m in floquet_multipliers(J_salt)])
            checks["multipliers_saltation_max_abs_diff"] = max((d["abs_diff"] for d in pairs), default=0.0)
        except Exception as exc:  # noqa: BLE001 - a model whose resets are not differentiable, say
            checks["jacobian_saltation_max_rel_err"] = None
            checks["multipliers_saltation_max_abs_diff"] = None
            checks["saltation_note"] = f"not computed: {exc}"


def decay_rate(deviations, skip: int = 3) -> float:
    """Per-return decay factor of deviation norms: exp of the least-squares slope of log|d_k|
    over k >= ``skip`` (the transient of the faster multipliers dropped); nan if too few."""
    d = np.asarray(deviations, dtype=float)
    k = np.arange(d.size)
    keep = (k >= skip) & (d > 0)
    if keep.sum() < 2:
        return float("nan")
    return float(math.exp(np.polyfit(k[keep], np.log(d[keep]), 1)[0]))


def decay_check(fp: FixedPoint, hops: int, perturbation: float = 1e-3, *, t_max: float = 10.0,
                rtol: float = 1e-11, seed: int = DECAY_SEED, events_per_return: int = 20) -> dict:
    """The slowest multiplier against a simulation started ``perturbation`` off the orbit.

    The deviation after each return, projected on the slowest mode's left eigenvector, shrinks
    by the slowest multiplier per return once the faster modes have died out; the fitted rate of
    the deviation's norm does too. Both are independent of the map's Jacobian (a simulation).
    """
    rng = np.random.default_rng(seed)
    direction = rng.standard_normal(fp.section.nz)
    z_off = fp.z + perturbation * direction / np.abs(direction).max()
    k = fp.returns                        # a period-k orbit: one "hop" of P^k is k returns
    z_hops, traj = section_points(fp.system, fp.section, z_off, fp.parameters, hops * k, t_max_per_return=t_max,
                                  rtol=rtol, events_per_return=events_per_return)
    z_hops = z_hops[k - 1::k]
    dev = np.vstack([z_off, z_hops]) - fp.z
    norms = np.abs(dev).max(axis=1)
    slowest = fp.multipliers[0].value
    eigval, left = np.linalg.eig(fp.jacobian.T)
    w = left[:, int(np.argmin(np.abs(eigval - slowest)))]
    comp = dev @ w
    ratios = comp[1:] / comp[:-1]
    head = ratios[:15]
    return {
        "hops": int(len(z_hops)), "status": traj.status, "perturbation_max_abs": perturbation,
        "deviation_max_abs_per_hop": norms, "fitted_rate_per_hop": decay_rate(norms, skip=5),
        "slowest_component_ratio_per_hop": ratios,
        "slowest_component_ratio_median_hops_1_15": complex(np.median(head.real), np.median(head.imag)),
        "slowest_multiplier": slowest,
    }
