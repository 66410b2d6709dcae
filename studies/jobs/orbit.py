"""The fixed-point job: a model's periodic orbit, its multipliers and every cross-check.

How the orbit is sought is the model's :class:`robots.model.SolvePolicy`, never a question of
which model this is:

* ``settle_returns`` > 0 (the robot): simulate that many returns to the section from the
  model's start, seed Newton with the last one (the way the paper's trials start); a fall on
  the way is the answer (no orbit from the start pose);
* otherwise (the templates): Newton from the model's initial guess and, if it fails, a scan of
  the model's search range for every fixed point (the stable one, or the one nearest the guess).

Newton runs on the exact CasADi Jacobian (:func:`stability.fixed_point`); the checks are the
engine's (:func:`stability.cross_checks`: residual, map vs simulation, Jacobian and multipliers
vs central differences and vs the saltation product, the decay check when the policy asks).
:func:`orbit_report` is the JSON object of ``tripedal fixed-point MODEL --json``.
"""
from __future__ import annotations

import time
from typing import Mapping

import numpy as np

from robots.model import Model
from stability import (FailureEvent, FixedPoint, NoFixedPoint, SimulationError, first_return, fixed_point,
                       fixed_points, section_points)
from stability.checks import decay_rate
from stability.floquet import IMPACT_ZERO
from studies.store import json_safe

#: Scan resolution for ``--all`` and for the fallback search (points per coordinate).
SCAN_SAMPLES_1D = 80
SCAN_SAMPLES_ND = 5
#: Relative tolerance of the settling simulation (it only seeds Newton).
SETTLE_RTOL = 1e-8


def _options(model: Model, check: bool) -> dict:
    policy = model.solve
    opts = {"t_max": model.max_period, "tol": policy.newton_tol, "check": check, "fd_step": policy.fd_step,
            "integrator": policy.integrator}
    if policy.integrator_options is not None:
        opts["integrator_options"] = dict(policy.integrator_options)
    if check and policy.decay_hops > 0:
        opts.update(decay_hops=policy.decay_hops, decay_perturbation=policy.decay_perturbation,
                    events_per_return=policy.max_events_per_return)
    return opts


def settle(model: Model, params: Mapping[str, float]) -> tuple[np.ndarray, float]:
    """The section points of the model's settling run from its start, and its wall time [s];
    raises FailureEvent (naming why) when the run stops before ``settle_returns`` returns, and a
    SimulationError that stops it (a stall, a Zeno execution) again with the run and its build
    options named."""
    count = model.solve.settle_returns
    built = f" ({', '.join(f'{k} = {v}' for k, v in model.options.items())})" if model.options else ""
    t0 = time.perf_counter()
    try:
        zs, traj = section_points(model.system, model.section, model.start_point(params), model.vector(params),
                                  count, t_max_per_return=model.max_period, rtol=SETTLE_RTOL,
                                  events_per_return=model.solve.max_events_per_return)
    except SimulationError as exc:   # a stall or a Zeno execution: the same error, saying where and on what
        named = type(exc)(f"the settling simulation from the start pose{built}: {exc}")
        named.trajectory = getattr(exc, "trajectory", None)
        raise named from None
    if traj.status != "stopped" or len(zs) < count:
        raise FailureEvent(f"the settling simulation from the start pose{built} stopped after {len(zs)} of {count} "
                           f"returns: {traj.reason or traj.status}")
    return zs, time.perf_counter() - t0


#: The longest period the settling run is searched for when Newton fails (settled_period_hint).
HINT_MAX_RETURNS = 4


def settled_period_hint(points, returns: int = 1) -> str | None:
    """What the settling run's section points say about the motion it settled to, when Newton on
    P^returns failed from its last point: the k <= HINT_MAX_RETURNS with the smallest
    d_k = max |z_n - z_(n-k)| over its last k returns n, if it is not ``returns`` and repeats at
    least 3x more closely (then P^k is the map to try: a period-k motion, not a period-1 one).
    None when no such k exists, or the run has too few returns to tell."""
    z = np.asarray(points, dtype=float)
    distances = {}
    for k in range(1, HINT_MAX_RETURNS + 1):
        if len(z) < 2 * k + 1:
            break
        distances[k] = float(max(np.abs(z[-1 - j] - z[-1 - j - k]).max() for j in range(k)))
    if returns not in distances or len(distances) < 2:
        return None
    best = min(distances, key=lambda k: (distances[k], k))
    if best == returns or distances[best] * 3.0 > distances[returns]:
        return None
    listed = ", ".join(f"k = {k}: {d:.2g}" for k, d in distances.items())
    return (f"the settling run repeats every {best} returns (max |z_n - z_(n-k)| over its last k returns: {listed}); "
            f"try --returns {best}")


def find_orbit(model: Model, params: Mapping[str, float], guess=None, *, check: bool = True,
               returns: int = 1) -> FixedPoint:
    """The model's periodic orbit at ``params`` (see the module docstring); raises NoFixedPoint
    or SimulationError with the reason. ``guess`` (section coordinates) replaces the policy's seed.
    The settling run's points, if any, are kept in ``fp.checks["decay"]`` (its settling rate).
    ``returns`` = k > 1: a period-k orbit (a fixed point of P^k), seeded the same way."""
    policy = model.solve
    opts = _options(model, check)
    if returns != 1:
        opts["returns"] = int(returns)
    p = model.vector(params)
    settled, settle_time = None, 0.0
    if guess is not None:
        z0 = np.asarray(guess, dtype=float)
    elif policy.settle_returns > 0:
        settled, settle_time = settle(model, params)
        z0 = settled[-1]
    else:
        z0 = np.asarray(model.initial_guess(params), dtype=float)
    try:
        fp = fixed_point(model.system, model.section, p, z0, **opts)
    except NoFixedPoint as first:
        if settled is not None and guess is None and (hint := settled_period_hint(settled, returns)):
            raise NoFixedPoint(f"{first}; {hint}", first.residual) from None
        if guess is not None or policy.settle_returns > 0 or not policy.scan_fallback:
            raise
        found = find_all_orbits(model, params, check=check)
        if not found:
            raise NoFixedPoint(f"{model.name}: no periodic orbit found (Newton from "
                               f"{dict(zip(model.section.coordinate_names, z0.tolist()))}: {first}; "
                               f"a scan of {model.search_range(params) if model.search_range else 'no range'} "
                               f"found none)", first.residual) from None
        pool = [fp for fp in found if fp.stable] or found
        fp = min(pool, key=lambda f: float(np.abs(f.z - z0).max()))
    if settled is not None:
        fp.timings["settle_simulation"] = settle_time
        if "decay" in fp.checks and fp.returns == 1:
            deviation = np.abs(settled - fp.z).max(axis=1)
            fp.checks["decay"]["settling_deviation_max_abs_per_hop"] = deviation
            fp.checks["decay"]["settling_fitted_rate_last_10_hops"] = decay_rate(deviation, skip=len(deviation) - 10)
        fp.checks["seed_residual"] = float(np.abs(settled[-1] - settled[-2]).max()) if len(settled) > 1 else None
    return fp


def find_all_orbits(model: Model, params: Mapping[str, float], *, check: bool = True) -> list[FixedPoint]:
    """Every fixed point in the model's search range (none if it has no range)."""
    if model.search_range is None:
        return []
    ranges = model.search_range(params)
    samples = SCAN_SAMPLES_1D if len(ranges) == 1 else SCAN_SAMPLES_ND
    opts = _options(model, check)
    opts.pop("t_max")
    return fixed_points(model.system, model.section, model.vector(params), ranges, samples=samples,
                        t_max=model.max_period, **opts)


def orbit_report(model: Model, params: Mapping[str, float], fp: FixedPoint) -> dict:
    """The JSON object of ``tripedal fixed-point MODEL --json``.

    ``physics``: the model's diagnostics on the orbit sampled densely (extreme compression and
    minimum force need it), ``summary``: the model's own facts of the orbit (the robot's per-hop
    displacement and heading change), ``timings_s``: where the time went.
    """
    orbit = first_return(model.system, model.section, fp.z, fp.parameters, t_max=model.max_period,
                         dense_points=model.solve.diagnostic_points, returns=fp.returns,
                         max_events=model.solve.max_events_per_return * 2)
    scale = IMPACT_ZERO * max(1.0, float(np.abs(fp.jacobian).max()))
    report = {
        "model": model.name,
        "options": dict(model.options),
        "parameters": {k: (bool(v) if model.parameter(k).boolean else float(v)) for k, v in params.items()},
        "section": fp.section_dict,
        "section_units": {c.name: c.unit for c in fp.section.coordinates},
        "apex_height": model.apex_height(fp.z, params),
        "period": fp.period,
        "returns": fp.returns,
        "segment_durations": [float(d) for d in fp.durations],
        "multipliers": [m.as_dict() for m in fp.multipliers],
        "max_abs_multiplier": fp.max_abs_multiplier,
        "stable": fp.stable,
        "impact_zeros": sum(m.impact_zero for m in fp.multipliers),
        "jacobian_rank": int(np.linalg.matrix_rank(fp.jacobian, tol=scale)),
        "trivial_multipliers_removed": list(fp.section.removed),
        "mode_sequence": fp.sequence.as_list(),
        "checks": fp.checks,
        "notes": list(fp.notes) + list(model.notes),
    }
    if model.diagnostics is not None:
        report["physics"] = model.diagnostics(orbit, params)
    if model.orbit_summary is not None:
        report["summary"] = model.orbit_summary(fp, orbit, params)
    report["timings_s"] = {k: (float(np.sum(v)) if isinstance(v, list) else v) for k, v in fp.timings.items()}
    report["map_jacobian_evaluations_s"] = list(fp.timings.get("map_jacobian_evaluations", []))
    return json_safe(report)


def format_contact(contact: dict) -> str:
    """The ground's admissibility in one line (the ``physics.contact`` block of a model's diagnostics)."""
    def g(key, fmt=".4g"):
        v = contact.get(key)
        return "n/a" if v is None else format(v, fmt)
    slides = sorted({s["leg"] for s in contact.get("sliding") or []})
    line = (f"  contact: {contact.get('model')}, mu {g('friction')}; min normal force {g('min_normal_force_N')} N, "
            f"min touchdown impulse {g('min_normal_impulse_Ns')} N s, friction utilisation "
            f"{g('max_friction_utilisation')}, sliding toes {'+'.join(slides) or 'none'}, "
            f"{g('events_per_hop', '.3g')} events/hop"
            + (f", {contact['stick_preferred_events']} decided by the stick preference"
               if contact.get("stick_preferred_events") else "")
            + ("" if contact.get("admissible", True) else "  INADMISSIBLE: the ground pulls or friction exceeds mu"))
    return line


def format_orbit(report: dict) -> str:
    """The human-readable form of :func:`orbit_report`."""
    seq = " -> ".join(f"{s['mode']}[{s['guard']}]" for s in report["mode_sequence"])
    lines = [f"{report['model']}: periodic orbit along {seq}"]
    if report.get("options"):
        lines.append("  " + ", ".join(f"{k} {v}" for k, v in report["options"].items()))
    units = report.get("section_units", {})
    for name, value in report["section"].items():
        lines.append(f"  section {name:>12s} = {value:.10g} {units.get(name, '')}")
    lines.append(f"  apex height         = {report['apex_height']:.10g} m")
    lines.append(f"  period              = {report['period']:.10g} s"
                 + (f" ({report['returns']} returns to the section: multipliers of P^{report['returns']})"
                    if report.get("returns", 1) != 1 else ""))
    mults = [m for m in report["multipliers"] if not m.get("impact_zero")]
    shown = ", ".join(f"{m['re']:.8g}{m['im']:+.4g}j" if m["im"] else f"{m['re']:.8g}" for m in mults)
    zeros = report["impact_zeros"]
    lines.append(f"  multipliers         = {shown}" + (f" (+ {zeros} impact zeros)" if zeros else "")
                 + f"   ({'stable' if report['stable'] else 'UNSTABLE'})")
    lines.append(f"  removed by section  = {'; '.join(report['trivial_multipliers_removed'])}")
    c = report["checks"]

    def num(key):
        v = c.get(key)
        return "n/a" if v is None else f"{v:.2e}"
    if c:
        lines.append(f"  checks: residual {num('residual')}, Jacobian vs central FD {num('jacobian_fd_max_rel_err')}"
                     f" (multipliers {num('multipliers_fd_max_abs_diff')}), vs saltation product "
                     f"{num('jacobian_saltation_max_rel_err')}, map vs simulation {num('map_vs_simulation_max_abs_err')}")
        if c.get("decay"):
            d = c["decay"]
            ratio = d["slowest_component_ratio_median_hops_1_15"]
            lines.append(f"  slowest multiplier vs a {d['hops']}-hop simulation off the orbit: fitted rate "
                         f"{d['fitted_rate_per_hop']:.5f}/hop, slowest-mode ratio {ratio['re']:.5f}{ratio['im']:+.2g}j")
        if c.get("piecewise_smooth"):
            lines.append(f"  WARNING: simultaneous events {c['simultaneous_events']}: the map is only piecewise "
                         f"smooth here")
    for key, value in (report.get("physics") or {}).items():
        if isinstance(value, (list, dict)):
            continue
        shown = f"{value:.6g}" if isinstance(value, float) else value
        lines.append(f"  {key:<20s}= {shown}")
    for key, value in (report.get("summary") or {}).items():
        shown = f"{value:.6g}" if isinstance(value, float) else value
        lines.append(f"  {key:<20s}= {shown}")
    flags = report.get("physics") or {}
    contact = flags.get("contact")
    if isinstance(contact, dict):
        lines.append(format_contact(contact))
    if flags.get("unphysical"):
        lines.append("  FLAG: unphysical orbit - the body would reach the ground (compression beyond the rest length)")
    if flags.get("ground_must_pull"):
        lines.append("  FLAG: the leg force goes negative in stance - the ground would have to pull")
    for note in report.get("notes", []):
        lines.append(f"  note: {note}")
    if report.get("timings_s"):
        lines.append("  timings: " + ", ".join(f"{k} {v:.2f} s" for k, v in report["timings_s"].items()))
    return "\n".join(lines)
