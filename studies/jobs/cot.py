"""Cost of transport of fore-aft pronking over the AD gain, four legs vs three (paper Sec. III-D,
figs. sig1/2 and sigm1/2, and its claim: losing a leg costs about twice as much at about 3/4 of
the speed).

:func:`cot_study` computes the robot's orbits over k_st for the quadrupedal and the tripedal
fore-aft gaits (:func:`studies.analysis.robot_branch.robot_branch`, resumable sweeps into ``out_dir``),
the specific resistance of each orbit by the paper's estimate and by the physical figure
(:mod:`studies.analysis.cost_of_transport`), and the claim's two ratios at every gain where both gaits
have an orbit: sigma_tripedal / sigma_quadrupedal and v_tripedal / v_quadrupedal.  A gain where
a gait has no orbit is recorded with the reason and left out of the ratios, never filled in.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

from studies.jobs.robot_branch import ground_record, robot_branch
from studies.store import json_safe, versions

GAITS = ("quadrupedal-fore-aft", "tripedal-fore-aft")
DEFAULT_KST = (5.5, 6.0, 6.5, 7.0, 7.5)
#: The paper's claim (Sec. III-D): sigma x2, speed x3/4 when a leg is lost.
PAPER_COST_RATIO = 2.0
PAPER_SPEED_RATIO = 0.75


def _ratios(quad: dict, tri: dict) -> dict | None:
    if not (quad.get("converged") and tri.get("converged")):
        return None
    eq, et = quad["energetics"], tri["energetics"]
    out = {"kst": quad["kst"], "speed_ratio": et["fore_aft_speed_m_s"] / eq["fore_aft_speed_m_s"]
           if eq["fore_aft_speed_m_s"] else None}
    for key in ("sigma_paper", "sigma_physical", "sigma_battery"):
        if eq.get(key) and et.get(key) is not None:
            out[key.replace("sigma", "cost_ratio")] = et[key] / eq[key]
    return out


def cot_study(kst_values: Sequence[float] = DEFAULT_KST, out_dir="cot", calibration: str = "voltage", *,
              workers: int = 1, progress: bool = False, check: bool = True, contact: str | None = None,
              fixed: Mapping[str, float] | None = None) -> dict:
    """Both fore-aft gaits over ``kst_values``: orbits, speeds, specific resistances, ratios.
    ``contact``: the robot's ground (None: its default); ``fixed``: parameters held (e.g. friction)."""

    out_dir = Path(out_dir)
    kst_values = [float(k) for k in kst_values]
    fixed = dict(fixed or {})
    branches = {g: robot_branch(g, calibration, kst_values, out_dir / g, workers=workers, progress=progress,
                                check=check, contact=contact, fixed=fixed) for g in GAITS}
    rows = []
    for gait, branch in branches.items():
        for r in branch:
            row = {"gait": gait, "kst": r["kst"], "converged": r["converged"]}
            if r["converged"]:
                e = r["energetics"]
                row.update({k: e.get(k) for k in ("fore_aft_speed_m_s", "sigma_paper", "sigma_physical",
                                                  "sigma_battery", "paper_power_W", "physical_power_W",
                                                  "paper_heat_power_W", "joule_power_W",
                                                  "paper_mechanical_power_W", "positive_mechanical_power_W",
                                                  "heat_ratio_physical_over_paper")})
                row.update(stable=r["stable"], max_abs_multiplier=r["max_abs_multiplier"], period=r["period"])
            else:
                row["error"] = r.get("error")
            rows.append(row)
    ratios = [x for x in (_ratios(q, t) for q, t in zip(branches[GAITS[0]], branches[GAITS[1]])) if x]
    return json_safe({"calibration": calibration, "kst": kst_values,
                      "contact": ground_record(GAITS[0], calibration, contact, fixed),
                      "fixed": fixed, "gaits": list(GAITS), "rows": rows,
                      "branches": branches, "ratios": ratios,
                      "paper_claim": {"cost_ratio": PAPER_COST_RATIO, "speed_ratio": PAPER_SPEED_RATIO},
                      "versions": versions()})


def format_cot(result: dict) -> str:
    """A table of :func:`cot_study`'s rows and the claim's ratios."""
    lines = [f"cost of transport ({result['calibration']} calibration): sigma = P / (mu_r g v)",
             f"  {'gait':<22s} {'k_st':>5s} {'v [m/s]':>8s} {'sigma paper':>12s} {'sigma phys.':>12s} "
             f"{'heat phys/paper':>16s}"]
    for r in result["rows"]:
        if not r["converged"]:
            lines.append(f"  {r['gait']:<22s} {r['kst']:>5g}  no orbit: {str(r.get('error'))[:110]}")
            continue
        sp, sf = r.get("sigma_paper"), r.get("sigma_physical")
        hr = r.get("heat_ratio_physical_over_paper")
        lines.append(f"  {r['gait']:<22s} {r['kst']:>5g} {r['fore_aft_speed_m_s']:>8.4f} "
                     f"{(f'{sp:.4g}' if sp is not None else 'n/a'):>12s} {(f'{sf:.4g}' if sf is not None else 'n/a'):>12s} "
                     f"{(f'{hr:.2f}' if hr is not None else 'n/a'):>16s}")
    claim = result["paper_claim"]
    if result["ratios"]:
        for q in result["ratios"]:
            lines.append(f"  k_st {q['kst']:g}: tripedal/quadrupedal cost {q.get('cost_ratio_paper', float('nan')):.3g} "
                         f"(paper's estimate), {q.get('cost_ratio_physical', float('nan')):.3g} (physical); "
                         f"speed {q['speed_ratio']:.3g}   [paper: x{claim['cost_ratio']:g} cost, "
                         f"x{claim['speed_ratio']:g} speed]")
    else:
        lines.append("  no gain where both gaits have an orbit: the paper's ratios cannot be formed")
    return "\n".join(lines)
