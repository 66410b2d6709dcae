"""The robustness study (``tripedal robustness``): how large a perturbation of its apex state, or
a horizontal push at apex, an orbit survives.

For a model's orbit at given parameters (found as ``fixed-point`` finds it), each named
perturbation of the model (:attr:`robots.model.Model.perturbations`; the robot: apex height,
roll, pitch, fore-aft speed, and horizontal impulses at the CoM fore-aft and sideways; a model
without any: each section coordinate) is applied at the orbit's section point with both signs,
and :func:`stability.robustness.basin_extent` finds by bisection the largest size that survives:
``returns`` returns to the section (default 30) with no failure guard, stall or event cap, the
last within ``tol`` (default 1e-3, in the section units of the perturbed coordinates) of the
orbit in the perturbed coordinates. Every trial is kept in the result.

Writes ``DIR/robustness.json`` and ``DIR/robustness.png``/``.pdf`` (one bar per perturbation and
sign: the largest surviving size as a fraction of the range tried, labelled with its value).
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from robots.model import Model, Perturbation
from stability import basin_extent
from studies.analysis.progress import progress_bar
from studies.jobs.orbit import find_orbit
from studies.store import write_json

DEFAULT_RETURNS = 30
DEFAULT_TOL = 1e-3
DEFAULT_BISECTIONS = 6


def pick_perturbations(model: Model, names: Sequence[str] | None = None,
                       max_sizes: Mapping[str, float] | None = None) -> list[Perturbation]:
    """The model's perturbations named in ``names`` (all if None), with ``max_sizes`` overriding
    their default ranges; an unknown name or a bad size is a ValueError naming it."""
    known = {p.name: p for p in model.perturbations_or_coordinates()}
    chosen = list(known) if not names else list(names)
    for name in list(chosen) + list(max_sizes or {}):
        if name not in known:
            raise ValueError(f"unknown perturbation {name!r} for {model.name}; known: {', '.join(known)}")
    out = []
    for name in chosen:
        p = known[name]
        size = float((max_sizes or {}).get(name, p.max_size))
        if not (size > 0 and np.isfinite(size)):
            raise ValueError(f"--max {name}={size!r}: expected a positive size in {p.unit}")
        out.append(Perturbation(p.name, p.unit, p.description, p.direction, size))
    return out


def check_options(model: Model, names=None, max_sizes=None, returns: int = DEFAULT_RETURNS,
                  tol: float = DEFAULT_TOL, bisections: int = DEFAULT_BISECTIONS) -> list[Perturbation]:
    """The chosen perturbations, after checking every option (ValueError naming the bad one)."""
    if returns < 1:
        raise ValueError(f"--returns must be >= 1, got {returns}")
    if not tol > 0:
        raise ValueError(f"--tol must be > 0, got {tol}")
    if bisections < 0:
        raise ValueError(f"--bisections must be >= 0, got {bisections}")
    return pick_perturbations(model, names, max_sizes)


def robustness_study(model: Model, params: Mapping[str, float], *, names: Sequence[str] | None = None,
                     max_sizes: Mapping[str, float] | None = None, returns: int = DEFAULT_RETURNS,
                     tol: float = DEFAULT_TOL, bisections: int = DEFAULT_BISECTIONS, confirm: int = 1,
                     orbit=None, progress: bool = False) -> dict:
    """The study's result (see the module docstring). ``orbit``: a FixedPoint at ``params`` to
    use instead of solving for one. Raises NoFixedPoint / SimulationError when there is no orbit."""
    chosen = check_options(model, names, max_sizes, returns, tol, bisections)
    fp = orbit if orbit is not None else find_orbit(model, params, check=False)
    p = model.vector(params)
    result = {
        "model": model.name, "options": {k: str(v) for k, v in model.options.items()}, "parameters": dict(params),
        "orbit": {"section": fp.section_dict, "period_s": fp.period, "max_abs_multiplier": fp.max_abs_multiplier,
                  "stable": fp.stable, "multipliers": [m.as_dict() for m in fp.multipliers[:6]]},
        "settings": {"returns": returns, "tol": tol, "bisections": bisections, "confirm": confirm,
                     "survives": f"{returns} returns with no failure, the last within {tol:g} of the orbit "
                                 f"in the perturbed section coordinates"},
        "perturbations": [],
    }
    if not fp.stable:
        result["note"] = "the orbit is unstable: nothing near it returns to it, so no perturbation survives"
        return result
    jobs = [(pert, sign) for pert in chosen for sign in (1.0, -1.0)]
    bar = progress_bar(total=len(jobs), desc=f"{model.name} robustness (rays)", enabled=progress)
    for pert, sign in jobs:
        direction = sign * np.asarray(pert.direction, dtype=float)
        ext = basin_extent(model.system, model.section, p, fp.z, direction, max_size=pert.max_size,
                           bisections=bisections, confirm=confirm, returns=returns, tol=tol,
                           t_max_per_return=model.max_period, events_per_return=model.solve.max_events_per_return)
        record = {"name": pert.name, "unit": pert.unit, "description": pert.description, "sign": int(sign),
                  "max_size": pert.max_size, **ext.as_dict()}
        record["survives_whole_range"] = ext.smallest_failing is None
        result["perturbations"].append(record)
        bar.update(1)
    bar.close()
    return result


def format_robustness(result: dict) -> str:
    o = result["orbit"]
    lines = [f"{result['model']}: orbit of period {o['period_s']:.5f} s, max |multiplier| {o['max_abs_multiplier']:.4f} "
             f"({'stable' if o['stable'] else 'unstable'}); survives = {result['settings']['survives']}"]
    if result.get("note"):
        lines.append(result["note"])
    for r in result["perturbations"]:
        sign = "+" if r["sign"] > 0 else "-"
        if r["survives_whole_range"]:
            what = f">= {r['largest_surviving']:.4g} {r['unit']} (the whole range tried survives)"
        else:
            what = (f"{r['largest_surviving']:.4g} {r['unit']} (fails at {r['smallest_failing']:.4g}: "
                    f"{_first_failure(r)})")
        flag = "" if r["monotone"] else "  [a smaller size failed: the basin is not star-shaped along this ray]"
        lines.append(f"  {sign}{r['name']:<18} {what}{flag}")
    return "\n".join(lines)


def _first_failure(record: dict) -> str:
    fails = [t for t in record["trials"] if not t["survived"]]
    if not fails:
        return ""
    t = min(fails, key=lambda t: t["size"])
    return (t["reason"] or "failed")[:160]


def draw_robustness(result: dict, out_base) -> list[Path]:
    """``out_base``.png and .pdf: per perturbation a bar to each side, its length the largest
    surviving size as a fraction of the range tried, labelled with the value and unit."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = {}
    for r in result["perturbations"]:
        rows.setdefault(r["name"], {})[r["sign"]] = r
    names = list(rows)
    fig, ax = plt.subplots(figsize=(7.5, 0.55 * len(names) + 1.4))
    for i, name in enumerate(names):
        for sign, r in rows[name].items():
            frac = r["largest_surviving"] / r["max_size"]
            ax.barh(i, sign * frac, color="tab:green" if r["survives_whole_range"] else "tab:blue", height=0.6)
            label = f"{'>=' if r['survives_whole_range'] else ''}{r['largest_surviving']:.3g} {r['unit']}"
            ax.text(sign * (frac + 0.02), i, label, va="center", ha="left" if sign > 0 else "right", fontsize=8)
    ax.set_yticks(range(len(names)), names)
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set_xlim(-1.45, 1.45)
    ax.set_xlabel("largest surviving perturbation / range tried (- side | + side)")
    o = result["orbit"]
    label = " ".join([result["model"]] + [str(result["options"][k]) for k in ("gait", "contact") if k in result["options"]])
    ax.set_title(f"{label}: "
                 f"{result['settings']['returns']} returns to within {result['settings']['tol']:g}; "
                 f"max |multiplier| {o['max_abs_multiplier']:.3f}", fontsize=9)
    fig.tight_layout()
    out_base = Path(out_base)
    out_base.parent.mkdir(parents=True, exist_ok=True)
    files = []
    for ext in ("png", "pdf"):
        path = out_base.with_suffix(f".{ext}")
        fig.savefig(path, dpi=150)
        files.append(path)
    plt.close(fig)
    return files


def run_robustness(model: Model, params: Mapping[str, float], out_dir, **options) -> tuple[dict, list[Path]]:
    """The study, written to ``out_dir/robustness.json`` and drawn."""
    result = robustness_study(model, params, **options)
    out = Path(out_dir)
    write_json(out / "robustness.json", result)
    return result, [out / "robustness.json"] + draw_robustness(result, out / "robustness")
