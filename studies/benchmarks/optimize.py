"""Benchmark: ``tripedal optimize`` (IPOPT, exact first and second map derivatives) against SciPy's
Nelder-Mead with the constraints as penalties, on the same hopper problem from the same start.

    python -m studies.benchmarks.optimize [--json]

The problem: the hopper at kt = 5 m/s^2, c = 11.9 N s/m (|lambda| = 0.7866), free kt, the orbit
nearest the start (:func:`stability.optimize.distance_objective`) with spectral radius <= 0.75.
Both solve it in the same scaled variables y = (z, kt) of :class:`stability.optimize.OrbitNLP`,
starting at the start orbit (y = 0). Nelder-Mead minimises

    objective(y) + mu * (sum of squared scaled fixed-point residuals
                         + sum of squared violations of the scaled inequality constraints)

one map value with its exact Jacobian per evaluation (the CasADi function IPOPT's constraints
are built from; no second derivatives), for mu = 1e2, 1e4, 1e6, 1e8, from a simplex of size 0.1 in y,
with xatol = 1e-10, fatol = 1e-14, at most 4000 evaluations: a derivative-free method with
penalties, as one would first write it. Costs are wall time and map-evaluation equivalents
(wall time / one map value at the start, measured in the same run); accuracy is |kt - kt*|
against IPOPT's optimum (verified in tests/test_optimize.py against brentq on the multiplier),
with the result's own fixed-point residual and spectral radius. ``to_1e-6_s``: the wall time
until the iterate first lies within 1e-6 (relative) of kt* with a residual below 1e-8 m.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from studies.benchmarks import emit

START = {"kt": 5.0, "c": 11.9}
RHO_MAX = 0.75
PENALTIES = (1e2, 1e4, 1e6, 1e8)


def problem():
    from robots.registry import get_model
    from stability.optimize import OrbitNLP, distance_objective
    from studies.jobs.orbit import find_orbit

    model = get_model("hopper")
    params = model.resolve(START)
    fp = find_orbit(model, params, check=False)
    p0 = model.vector(params)
    free = [model.system.parameter_names.index("kt")]
    nlp = OrbitNLP(model.system, model.section, fp.sequence, p0, fp.z, fp.durations, free, rho_max=RHO_MAX,
                   objective=distance_objective(fp.z, p0, free), bounds=[(0.0, np.inf)])
    return model, nlp


def run_ipopt(nlp) -> dict:
    from stability.optimize import optimize_orbit

    opt = optimize_orbit(nlp)
    c = opt.cost
    return {"method": "IPOPT (exact derivatives, L-BFGS Hessian)", "kt": float(opt.parameters[nlp.free[0]]),
            "residual_m": opt.residual, "spectral_radius": opt.spectral_radius, "wall_s": c["wall_s"],
            "map_seconds": c["map_seconds"], "map_evaluation_equivalents": c["map_evaluation_equivalents"],
            "iterations": c["iterations"], "evaluations": c["evaluations"], "status": opt.status}


def run_nelder_mead(nlp, mu: float, kt_star: float, map_seconds: float) -> dict:
    from scipy.optimize import minimize

    from stability.floquet import floquet_multipliers, max_modulus
    from stability.poincare import quiet_casadi

    nz = nlp.section.nz
    trace: list[tuple[float, float, float]] = []     # (seconds since start, kt, residual) per evaluation
    t0 = time.perf_counter()

    def penalised(y):
        try:
            z, p, z_next, _T, _J, g, f = nlp.evaluate(y)
        except RuntimeError:      # the held sequence has no event here (a rootfinder fails)
            trace.append((time.perf_counter() - t0, float("nan"), float("inf")))
            return 1e10
        g = np.array(g).reshape(-1)
        residual = float(np.abs(np.array(z_next) - np.array(z)).max())
        trace.append((time.perf_counter() - t0, float(np.array(p).reshape(-1)[nlp.free[0]]), residual))
        return float(f) + mu * (float(np.sum(g[:nz] ** 2)) + float(np.sum(np.minimum(g[nz:], 0.0) ** 2)))

    simplex = np.vstack([np.zeros(nz + 1), 0.1 * np.eye(nz + 1)])
    with quiet_casadi():
        res = minimize(penalised, np.zeros(nz + 1), method="Nelder-Mead",
                       options={"initial_simplex": simplex, "xatol": 1e-10, "fatol": 1e-14, "maxfev": 4000})
    wall = time.perf_counter() - t0
    z, p, z_next, _T, J, _g, _f = nlp.evaluate(res.x)
    kt = float(np.array(p).reshape(-1)[nlp.free[0]])
    close = [t for t, k, r in trace if abs(k - kt_star) <= 1e-6 * kt_star and r <= 1e-8]
    return {"method": f"Nelder-Mead, penalty mu = {mu:g}", "kt": kt,
            "residual_m": float(np.abs(np.array(z_next) - np.array(z)).max()),
            "spectral_radius": max_modulus(floquet_multipliers(np.array(J))), "wall_s": wall,
            "map_evaluation_equivalents": wall / map_seconds, "evaluations": int(res.nfev),
            "to_1e-6_s": close[0] if close else None, "status": res.message}


def run() -> dict:
    _, nlp = problem()
    ipopt = run_ipopt(nlp)
    kt_star = ipopt["kt"]
    rows = [ipopt] + [run_nelder_mead(nlp, mu, kt_star, ipopt["map_seconds"]) for mu in PENALTIES]
    for r in rows:
        r["kt_abs_err"] = abs(r["kt"] - kt_star)
    return {"problem": {"model": "hopper", "start": START, "free": ["kt"], "rho_max": RHO_MAX,
                        "objective": "distance"}, "load_1min": os.getloadavg()[0], "rows": rows}


def table(result: dict) -> str:
    lines = [f"hopper {result['problem']['start']}, free kt, rho <= {RHO_MAX} (load {result['load_1min']:.1f})",
             "| method | kt (m/s^2) | abs err kt | residual (m) | rho | evaluations | wall (s) | map-eval equiv. |",
             "|---|---|---|---|---|---|---|---|"]
    for r in result["rows"]:
        ev = r["evaluations"]
        ev = ", ".join(f"{k} {v}" for k, v in ev.items()) if isinstance(ev, dict) else str(ev)
        lines.append(f"| {r['method']} | {r['kt']:.10f} | {r['kt_abs_err']:.2g} | {r['residual_m']:.2g} | "
                     f"{r['spectral_radius']:.8f} | {ev} | {r['wall_s']:.3g} | {r['map_evaluation_equivalents']:.0f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    result = run()
    return emit(result, args.json, table)


if __name__ == "__main__":
    sys.exit(main())
