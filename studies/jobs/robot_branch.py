"""The robot's orbits over k_st for one gait and calibration, with what the anchoring test and the
cost of transport need from each: the branch both studies stand on.

:func:`robot_branch` runs (or resumes) the sweep job of :mod:`studies.jobs.sweep` into
``out_dir`` - so the orbits, full spectra and cross-checks are stored in the usual
``results.csv`` / ``spectra.jsonl`` and a killed study resumes - then samples one period of
every converged orbit (:mod:`studies.analysis.robot_cycle`) for: the CoM apex height, trunk pitch and
roll amplitudes (peak to peak), the fore-aft speed, the stance arc in the AD law's plane
(:func:`studies.analysis.robot_cycle.robot_arc`) and the energetics (:mod:`studies.analysis.cost_of_transport`).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from robots.minitaur.hybrid import hybrid_of
from robots.registry import get_model
from studies.analysis.cost_of_transport import energetics
from studies.analysis.robot_cycle import robot_arc, sample_orbit
from studies.jobs.sweep import load_sweep, run_sweep


def branch_model(gait: str, calibration: str, contact: str | None = None):
    """The robot model a branch is computed on (``contact`` None: the robot's default ground)."""
    return get_model("minitaur", gait=gait, calibration=calibration, **({} if contact is None else {"contact": contact}))


def ground_record(gait: str, calibration: str, contact: str | None, fixed: Mapping[str, float]) -> dict:
    """What a study reports of its ground: ``{"model": contact model, "friction": mu}``."""
    model = branch_model(gait, calibration, contact)
    return {"model": model.options["contact"], "friction": model.resolve(fixed)["friction"]}


def robot_branch(gait: str, calibration: str, kst_values: Sequence[float], out_dir, *,
                 fixed: Mapping[str, float] | None = None, workers: int = 1, progress: bool = False,
                 check: bool = True, contact: str | None = None) -> list[dict]:
    """One dict per k_st: the orbit (or the reason there is none) and its sampled-period facts.
    ``contact``: the ground (None: the robot's default); ``fixed``: parameters held (e.g. friction)."""
    out_dir = Path(out_dir)
    kst_values = [float(k) for k in kst_values]
    options = {"gait": gait, "calibration": calibration}
    if contact is not None:
        options["contact"] = contact
    run_sweep("minitaur", [("kst", kst_values)], dict(fixed or {}), out_dir, workers=workers, progress=progress,
              model_options=options, check=check)
    _, records = load_sweep(out_dir)
    model = branch_model(gait, calibration, contact)
    rows = []
    for rec in (r["spectrum"] or {} for r in sorted(records, key=lambda r: r["point"])):
        kst = float(rec["values"]["kst"])
        row = {"kst": kst, "converged": bool(rec.get("converged")), "start": rec.get("start")}
        if not row["converged"]:
            row["error"] = rec.get("error")
            rows.append(row)
            continue
        params = model.resolve({**(fixed or {}), "kst": kst})
        z = [rec["section"][n] for n in model.section.coordinate_names]
        samples = sample_orbit(model, params, z)
        omega_ss = math.sqrt(params["software_spring"] / params["robot_mass"])
        checks = rec.get("checks") or {}
        row.update({
            "apex_height": rec["apex_height"], "period": rec["period"], "section": rec["section"],
            "multipliers": rec["multipliers"], "max_abs_multiplier": rec["max_abs_multiplier"],
            "stable": rec["stable"], "mode_sequence": rec.get("mode_sequence"),
            "jacobian_fd_max_rel_err": checks.get("jacobian_fd_max_rel_err"),
            "multipliers_fd_max_abs_diff": checks.get("multipliers_fd_max_abs_diff"),
            "pitch_amplitude_rad": float(np.ptp(samples.pitch)), "roll_amplitude_rad": float(np.ptp(samples.roll)),
            "fore_aft_speed_m_s": samples.forward_per_hop / samples.period,
            "arc": robot_arc(samples, params, omega_ss).tolist(),
            "energetics": energetics(samples, params, hybrid_of(model)),
            "flags": rec.get("flags", []),
        })
        rows.append(row)
    return rows
