"""The continuation job: follow a model's periodic orbit in one parameter and report where its
stability changes.

``tripedal continuation MODEL --parameter NAME --to VALUE [--step H] [--method natural|arclength]
[--across K] [--set ...] [--out FILE] [--json]`` starts from the orbit at the model's parameters
(:func:`studies.jobs.orbit.find_orbit`, the model's solve policy) and runs
:func:`stability.continuation` towards VALUE, with the policy's method and step unless given (the
robot: natural steps of 0.25, since arclength would mix 20 section units with the parameter's).  The report lists every branch point (parameter, apex height, max |multiplier|,
stability) and every event the engine located between them: ``fold``, ``period_doubling``,
``neimark_sacker`` (a multiplier leaving or entering the unit circle), ``branch_point`` and
``sequence_change`` (where the map of the followed mode sequence stops being the system's map),
with the stop reason. With ``--across K`` (K >= 1) a ``sequence_change`` does not end the run:
:func:`stability.continuation_across` solves the orbit again just past it, along the sequence the
flow takes there, and goes on, up to K times; each point then carries its ``branch`` index, and
``switches`` lists each change with the multipliers on both sides (the map is not smooth there).
"""
from __future__ import annotations

import time
from typing import Callable, Mapping

from robots.registry import get_model
from stability.continuation import continuation, continuation_across
from studies.jobs.orbit import find_orbit
from studies.store import json_safe, versions, write_json


def run_continuation(model_name: str, parameter: str, to: float, fixed: Mapping[str, float] | None = None, *,
                     model_options: Mapping[str, object] | None = None, step: float | None = None,
                     method: str | None = None, max_points: int = 200, across: int = 0, out=None,
                     progress: Callable[[str], None] | None = None) -> dict:
    """Continue ``model_name``'s orbit in ``parameter`` from its value in ``fixed`` to ``to``.

    ``progress`` receives one line per point as it joins the branch (parameter, Newton
    iterations, max |multiplier|, seconds so far): a robot branch takes minutes a point, and the
    result is otherwise seen only at the end."""
    model = get_model(model_name, **dict(model_options or {}))
    params = model.resolve(dict(fixed or {}))
    model.parameter(parameter)
    start_value = float(params[parameter])
    if to == start_value:
        raise ValueError(f"--to {to!r} equals the start value of {parameter} ({start_value!r})")
    if isinstance(across, bool) or not isinstance(across, int) or across < 0:
        raise ValueError(f"--across {across!r}: give a number of sequence switches >= 0")
    policy = model.solve
    options: dict = {"integrator": policy.integrator}
    if policy.integrator_options is not None:
        options["integrator_options"] = dict(policy.integrator_options)
    method = method or policy.continuation_method
    step = step or policy.continuation_step or 0.1 * abs(to - start_value)
    t0 = time.perf_counter()
    fp = find_orbit(model, params, check=False)
    t_start = time.perf_counter() - t0
    direction = 1 if to > start_value else -1
    common = dict(bounds=(min(start_value, to), max(start_value, to)), step=step, direction=direction,
                  method=method, t_max=model.max_period, max_points=max_points, **options)
    if progress is not None:
        def on_point(pt):
            progress(f"tripedal: continuation: {parameter} = {pt.parameter:.10g} ({pt.iterations} Newton "
                     f"iterations), {_stability(pt.max_abs_multiplier, pt.stable)}, {time.perf_counter() - t0:.0f} s")
        common["on_point"] = on_point
    if across:
        pw = continuation_across(model.system, model.section, model.vector(params), parameter, fp,
                                 max_switches=across, **common)
        branches, switches, stop_reason = pw.branches, [s.as_dict() for s in pw.switches], pw.stop_reason
    else:
        branch = continuation(model.system, model.section, model.vector(params), parameter, fp, **common)
        branches, switches, stop_reason = [branch], None, branch.stop_reason
    lift_params = dict(params)
    points = []
    for index, branch in enumerate(branches):
        for pt in branch.points:
            lift_params[parameter] = pt.parameter
            points.append({"parameter": pt.parameter, "apex_height": model.apex_height(pt.z, lift_params),
                           "section": dict(zip(model.section.coordinate_names, map(float, pt.z))),
                           "max_abs_multiplier": pt.max_abs_multiplier, "stable": pt.stable,
                           "unstable_count": pt.unstable_count, "multipliers": [m.as_dict() for m in pt.multipliers],
                           **({"branch": index} if across else {})})
    extra = {} if not across else {"mode_sequences": [str(b.sequence) for b in branches], "switches": switches,
                                   "across": across}
    result = json_safe({
        "model": model.name, "model_options": dict(model_options or {}), "parameter": parameter,
        "from": start_value, "to": float(to), "method": method, "step": step, "fixed": params,
        "mode_sequence": str(branches[0].sequence), "points": points, **extra,
        "events": [e.as_dict() for b in branches for e in b.events], "stop_reason": stop_reason,
        "elapsed_s": {"start_orbit": t_start, "continuation": time.perf_counter() - t0 - t_start},
        "versions": versions(),
    })
    if out is not None:
        write_json(out, result)
    return result


def _stability(max_abs_multiplier: float, stable: bool, gap: str = " ") -> str:
    """A point's "max|mult| 0.71359 stable" (or UNSTABLE), as the report and the progress lines print it."""
    return f"max|mult| {max_abs_multiplier:.5f}{gap}{'stable' if stable else 'UNSTABLE'}"


def format_continuation(res: dict) -> str:
    lines = [f"{res['model']}: continuation in {res['parameter']} from {res['from']:g} to {res['to']:g} "
             f"({res['method']}, {len(res['points'])} points) along {res['mode_sequence']}"]
    for p in res["points"]:
        lines.append(f"  {res['parameter']} = {p['parameter']:<10.6g} apex {p['apex_height']:.6g} m  "
                     f"{_stability(p['max_abs_multiplier'], p['stable'], '  ')}")
    for e in res["events"]:
        lines.append(f"  EVENT {e['kind']} at {res['parameter']} = {e.get('value')}: stability "
                     f"{e.get('stability', '?')}" + (f", multiplier {e['multiplier']}" if e.get("multiplier") else ""))
    for sw in res.get("switches") or []:
        def slowest(ms):
            return "none" if not ms else f"{max(m['abs'] for m in ms):.6g}"
        lines.append(f"  SWITCH at {res['parameter']} = {sw['event']['value']}: {sw['event']['from']} -> "
                     f"{sw['event']['to']}; max|mult| {slowest(sw['multipliers_before'])} before, "
                     f"{slowest(sw['multipliers_after'])} after" + (f" ({sw['note']})" if sw["note"] else ""))
    if not res["events"]:
        lines.append("  no fold, period doubling, Neimark-Sacker or sequence change on the way")
    lines.append(f"  stopped: {res['stop_reason']}")
    return "\n".join(lines)
