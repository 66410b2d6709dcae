"""The fixed-point job: find a model's periodic orbit(s) and report them.

``find_orbit`` tries Newton from the model's own starting guess (for the
hopper: the paper's starting height chi0) and, if that fails, scans the
model's search range for every fixed point and takes the stable one (or the
one nearest the guess).  ``orbit_report`` turns a fixed point into the JSON
object of the CLI contract.
"""
from __future__ import annotations

import platform
from typing import Mapping

import numpy as np

from robots.model import Model
from studies.jsonio import json_safe
from stability import FixedPoint, NoFixedPoint, first_return, fixed_point, fixed_points

#: Scan resolution for ``--all`` and for the fallback search (points per coordinate).
SCAN_SAMPLES_1D = 80
SCAN_SAMPLES_ND = 5
#: Samples per segment of the orbit handed to a model's diagnostics.
DIAGNOSTIC_POINTS = 2000


def find_orbit(model: Model, params: Mapping[str, float], guess=None, **options) -> FixedPoint:
    """The model's periodic orbit at ``params``; raises NoFixedPoint with the residual."""
    p = model.vector(params)
    z0 = np.asarray(model.initial_guess(params) if guess is None else guess, dtype=float)
    try:
        return fixed_point(model.system, model.section, p, z0, t_max=model.max_period, **options)
    except NoFixedPoint as first:
        found = find_all_orbits(model, params, **options)
        if not found:
            raise NoFixedPoint(f"{model.name}: no periodic orbit found (Newton from "
                               f"{dict(zip(model.section.coordinate_names, z0.tolist()))}: {first}; "
                               f"a scan of {model.search_range(params) if model.search_range else 'no range'} "
                               f"found none)", first.residual) from None
        stable = [fp for fp in found if fp.stable]
        pool = stable or found
        return min(pool, key=lambda fp: float(np.abs(fp.z - z0).max()))


def find_all_orbits(model: Model, params: Mapping[str, float], **options) -> list[FixedPoint]:
    if model.search_range is None:
        return []
    ranges = model.search_range(params)
    samples = SCAN_SAMPLES_1D if len(ranges) == 1 else SCAN_SAMPLES_ND
    return fixed_points(model.system, model.section, model.vector(params), ranges, samples=samples,
                        t_max=model.max_period, **options)


def multiplier_list(fp: FixedPoint) -> list[dict]:
    return [m.as_dict() for m in fp.multipliers]


def orbit_report(model: Model, params: Mapping[str, float], fp: FixedPoint) -> dict:
    """The JSON object of ``tripedal fixed-point MODEL --json``."""
    report = {
        "model": model.name,
        "parameters": {k: (bool(v) if model.parameter(k).boolean else float(v)) for k, v in params.items()},
        "section": fp.section_dict,
        "section_units": {c.name: c.unit for c in fp.section.coordinates},
        "apex_height": model.apex_height(fp.z, params),
        "period": fp.period,
        "segment_durations": [float(d) for d in fp.durations],
        "multipliers": multiplier_list(fp),
        "max_abs_multiplier": fp.max_abs_multiplier,
        "stable": fp.stable,
        "trivial_multipliers_removed": list(fp.section.removed),
        "mode_sequence": fp.sequence.as_list(),
        "checks": json_safe(fp.checks),
        "notes": list(fp.notes) + list(model.notes),
    }
    if model.diagnostics is not None and fp.orbit is not None:
        # the diagnostics (extreme compression, minimum force) need the orbit finely sampled,
        # not at the solver's steps
        dense = first_return(model.system, model.section, fp.z, fp.parameters, t_max=model.max_period,
                             dense_points=DIAGNOSTIC_POINTS)
        report["physics"] = json_safe(model.diagnostics(dense, params))
    return report


def versions() -> dict:
    import casadi
    import scipy

    out = {"python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__,
           "casadi": casadi.__version__}
    try:
        import pinocchio

        out["pinocchio"] = pinocchio.__version__
    except ImportError:  # the templates do not need it
        pass
    return out
