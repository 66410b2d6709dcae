"""Benchmark: tripedal vs the SciPy + finite-difference way, same models, same run.

    python -m studies.benchmarks.templates [--repeat N] [--json]

For each case both codes start from the same guess with the same
integration tolerances: tripedal (event-driven seed, Newton with the exact
Jacobian by the model's route, ``model.solve.integrator``, multipliers from it; with the
CVODES route timed beside it when that is not the model's) against ``studies.benchmarks.baselines`` (SciPy
``solve_ivp`` DOP853 with events, ``fsolve``, a central finite-difference
derivative, the same closed-form flight).  Times are medians over
``--repeat`` runs after one warm-up (tripedal's one-off cost of building
its CasADi functions is reported separately).  The ratio is
baseline time / tripedal time.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time


RTOL, ATOL = 1e-10, 1e-12


def timed_median(fn, repeat):
    """(median wall time of ``repeat`` calls, the last result)."""
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def hopper_cases():
    return [{"kt": kt, "c": 11.9} for kt in (2.0, 3.5, 5.5, 7.5)]


def slip_cases():
    return [{"touchdown_angle": a} for a in (67.0, 68.0)]


def run_case(model_name, overrides, guess, baseline, repeat):
    from robots.registry import get_model
    from stability import fixed_point

    model = get_model(model_name)
    params = model.resolve(overrides)
    p = model.vector(params)
    options = {"integrator_options": {"reltol": RTOL, "abstol": ATOL}, "check": False, "t_max": model.max_period,
               "integrator": model.solve.integrator}
    t0 = time.perf_counter()
    fixed_point(model.system, model.section, p, guess, **options)
    first = time.perf_counter() - t0
    t_ours, fp = timed_median(lambda: fixed_point(model.system, model.section, p, guess, **options), repeat)
    t_cvodes = None
    if model.solve.integrator != "cvodes":   # the route of the earlier commits, side by side
        cv = {**options, "integrator": "cvodes"}
        fixed_point(model.system, model.section, p, guess, **cv)
        t_cvodes, fp_cv = timed_median(lambda: fixed_point(model.system, model.section, p, guess, **cv), repeat)
    t_base, ref = timed_median(baseline, repeat)
    ours = fp.multipliers[0].value.real
    return {
        "model": model_name, "case": overrides, "guess": list(map(float, guess)), "route": model.solve.integrator,
        "tripedal_s": t_ours, "tripedal_first_call_s": first, "tripedal_cvodes_s": t_cvodes, "baseline_s": t_base,
        "ratio": t_base / t_ours, "fixed_point": float(fp.z[0]), "baseline_fixed_point": ref["z"],
        "multiplier": ours, "baseline_multiplier": ref["multiplier"],
        "multiplier_abs_diff": abs(ours - ref["multiplier"]),
        "baseline_map_evaluations": ref.get("map_evaluations"), "baseline_method": ref.get("method", "fsolve"),
    }


def run(repeat: int = 5) -> list[dict]:
    from studies.benchmarks.baselines import scipy_templates as base

    rows = []
    for case in hopper_cases():
        guess = [0.10]   # the paper's start chi0 = 0.28 m, i.e. chi = 0.10 m

        def baseline(case=case):
            r = base.hopper_fixed_point({**case}, chi_guess=0.10, rtol=RTOL, atol=ATOL)
            return {**r, "z": r["chi"]}
        rows.append(run_case("hopper", case, guess, baseline, repeat))
    try:
        import robots.templates.slip  # noqa: F401
    except ImportError:
        return rows
    for case in slip_cases():
        ref0 = base.slip_fixed_points(base.slip_params(case), samples=60)
        y0 = min(r["y"] for r in ref0) + 0.01   # start 1 cm above the low (self-stable) branch

        def baseline(case=case, y0=y0):
            r = base.slip_fixed_point(base.slip_params(case), y_guess=y0, rtol=RTOL, atol=ATOL)
            return {**r, "z": r["y"]}
        rows.append(run_case("slip", case, [y0], baseline, repeat))
    return rows


def table(rows) -> str:
    lines = ["| model | case | route | tripedal (ms) | first call (ms) | CVODES route (ms) | SciPy+FD (ms) | ratio | |Δλ| |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        case = ", ".join(f"{k}={v:g}" for k, v in r["case"].items())
        cv = r.get("tripedal_cvodes_s")
        lines.append(f"| {r['model']} | {case} | {r.get('route', 'cvodes')} | {1e3 * r['tripedal_s']:.1f} | "
                     f"{1e3 * r['tripedal_first_call_s']:.0f} | {'' if cv is None else f'{1e3 * cv:.1f}'} | "
                     f"{1e3 * r['baseline_s']:.1f} ({r['baseline_method']}) | {r['ratio']:.1f}x | "
                     f"{r['multiplier_abs_diff']:.1e} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    rows = run(args.repeat)
    if args.json:
        json.dump(rows, sys.stdout, indent=2)
        print()
    else:
        print(table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
