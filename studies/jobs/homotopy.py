"""Carry an orbit from one model's parameters to another's: for a gait whose pronk does not
settle from its start pose (the tripedal fore-aft one).

:func:`reach_by_homotopy` finds the source's orbit, carries it along the straight line of
parameters to the target's (``stability.homotopy``: Newton at every step, halving on failure),
then solves the target's orbit from the point reached with every cross-check.
:func:`staged_homotopy` moves one group of parameters at a time, to say which group stops the
path. Both need the same system on both sides (same parameter names and section): for the
robot, two gaits with the same missing leg.
"""
from __future__ import annotations

import sys
import time
from typing import Callable, Mapping, Sequence

from robots.model import Model
from stability import FixedPoint, homotopy
from studies.jobs.orbit import find_orbit
from studies.store import json_safe


def check_same_system(target: Model, source: Model, source_label: str = "source model") -> None:
    """ValueError unless ``source`` and ``target`` have the same parameters and section."""
    if list(source.system.parameter_names) != list(target.system.parameter_names) or \
            source.section.coordinate_names != target.section.coordinate_names:
        raise ValueError(f"{source_label} and the target differ in their parameters or section coordinates: "
                         "homotopy needs the same system (for the robot: the same missing leg)")


def _print_step(step) -> None:
    state = (f"converged, max |multiplier| {step.max_abs_multiplier:.4f}" if step.converged
             else f"failed ({(step.error or '')[:100]}), halving the step")
    print(f"tripedal: homotopy s = {step.s:.4f}: {state}", file=sys.stderr, flush=True)


def _path_options(model: Model) -> dict:
    opts = {"tol": model.solve.newton_tol, "t_max": model.max_period, "integrator": model.solve.integrator}
    if model.solve.integrator_options is not None:
        opts["integrator_options"] = dict(model.solve.integrator_options)
    return opts


def reach_by_homotopy(target: Model, params: Mapping[str, float], source: Model, source_params: Mapping[str, float],
                      *, source_label: str = "source model", steps: int = 8,
                      on_step: Callable | None = _print_step) -> tuple[FixedPoint, dict]:
    """The target's orbit at ``params`` reached from the source's orbit; (fixed point, path record)."""
    check_same_system(target, source, source_label)
    t0 = time.perf_counter()
    src_fp = find_orbit(source, source_params, check=False)
    p0, p1 = source.vector(source_params), target.vector(params)
    fp_end, path = homotopy(target.system, target.section, p0, p1, src_fp.z, steps=steps, check_end=False,
                            on_step=on_step, **_path_options(target))
    elapsed = time.perf_counter() - t0
    fp = find_orbit(target, params, guess=fp_end.z)
    changed = {n: (float(a), float(b)) for n, a, b in zip(target.system.parameter_names, p0, p1) if a != b}
    record = json_safe({"from": source_label, "parameters_changed": changed, "source_orbit_z": src_fp.z,
                        "source_max_abs_multiplier": src_fp.max_abs_multiplier,
                        "steps": [s.as_dict() for s in path], "elapsed_s": elapsed})
    return fp, record


def staged_homotopy(target: Model, params: Mapping[str, float], source: Model, source_params: Mapping[str, float],
                    stages: Sequence[tuple[str, Sequence[str]]], *, steps: int = 8,
                    on_step: Callable | None = _print_step, log: Callable[[str], None] | None = None) -> dict:
    """Move the parameter groups of ``stages`` [(label, names)] one after the other from the
    source's values to the target's (the names of no stage last), each by :func:`stability.homotopy`.

    Returns a record: every stage's steps, where a stage stalled (then no later stage runs), and
    the target's checked orbit (``orbit``: a FixedPoint) when all stages finish.
    """
    check_same_system(target, source)
    log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    names = list(target.system.parameter_names)
    fp = find_orbit(source, source_params, check=False)
    log(f"source orbit: max |multiplier| {fp.max_abs_multiplier:.4f}")
    current = dict(source_params)
    record: dict = {"stages": [], "reached": False}
    for label, group in list(stages) + [("the remaining parameters", [n for n in names
                                                                     if not any(n in g for _, g in stages)])]:
        nxt = {**current, **{n: params[n] for n in group}}
        changed = [n for n in names if current[n] != nxt[n]]
        log(f"{label}: {', '.join(changed) or 'nothing to change'}")
        if not changed:
            continue
        try:
            fp, path = homotopy(target.system, target.section, target.vector(current), target.vector(nxt), fp.z,
                                steps=steps, check_end=False, on_step=on_step, **_path_options(target))
        except Exception as exc:   # noqa: BLE001 - HomotopyFailed carries the steps; recorded, not raised
            record["stages"].append({"label": label, "changed": changed, "stalled": str(exc)[:500],
                                     "steps": [s.as_dict() for s in getattr(exc, "steps", [])]})
            record["stalled_at"] = label
            return json_safe(record)
        record["stages"].append({"label": label, "changed": changed, "steps": [s.as_dict() for s in path],
                                 "max_abs_multiplier": fp.max_abs_multiplier})
        current = nxt
    record["orbit"] = find_orbit(target, params, guess=fp.z)
    record["reached"] = True
    return record
