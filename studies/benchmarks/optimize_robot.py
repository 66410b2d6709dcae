"""Benchmark: the robot's gait optimisation, ``tripedal optimize``'s reduced NLP (IPOPT, sequence
following) against derivative-free search with the constraint as a penalty: SciPy's Nelder-Mead
and the ``cma`` package (``pip install -e ".[bench]"``), at their defaults, from the same start.

    python -m studies.benchmarks.optimize_robot [--json] [--quick] [--methods ipopt,nelder-mead,cma]
        [--penalties 1e4,1e6,1e8] [--max-evaluations N]

The problem: the three-legged Minitaur's vertical pronk on the pinned ground at the defaults
(kst 6.5, software_damping 0.25; rho 0.6625), free kst and software_damping, the nearest gait in
relative change of the two (:func:`stability.optimize.distance_objective`, state weight 0) with
spectral radius <= 0.6. The derivative-free methods evaluate, at each trial point, the orbit the
flow takes there (:func:`stability.fixed_points.fixed_point`: a seeding simulation, then Newton
with the exact Jacobian; warm-started from the nearest orbit found so far) and minimise

    distance(q) + mu * max(0, rho(q) / rho_max - 1)^2

(1e10 where no orbit is found), in the same scaled variables v = (q - q0) / |q0|, from v = 0:
Nelder-Mead from SciPy's default simplex (5 % of each coordinate) with xatol 1e-8, fatol 1e-12,
at most 600 evaluations; CMA-ES with sigma0 = 0.05, tolx 1e-8, at most 600 evaluations, seed 1.
``--quick``: one penalty (1e6) and at most 150 evaluations each.

Costs: wall time, and map-evaluation equivalents (wall time / one map value at the start,
measured in the same run). Accuracy: the distance and the constraint at each method's result,
and the distance of its q from IPOPT's optimum (the reduced NLP's optimum is verified by Newton
and simulation in ``tripedal optimize``; the kst-only version is a slow test against brentq).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

import numpy as np

from studies.benchmarks import emit

RHO_MAX = 0.6
FREE = ("kst", "software_damping")
PENALTIES = (1e4, 1e6, 1e8)


def problem():
    from robots.registry import get_model
    from studies.jobs.orbit import find_orbit

    model = get_model("minitaur", gait="tripedal-vertical", calibration="voltage", contact="pinned")
    params = model.resolve({})
    fp = find_orbit(model, params, check=False)
    return model, params, fp


def _route(model) -> dict:
    return {"integrator": model.solve.integrator, "integrator_options": dict(model.solve.integrator_options)}


def run_ipopt(model, params, fp) -> dict:
    from stability.optimize import distance_objective
    from stability.reduced import ReducedOrbitNLP, optimize_following_sequences

    p0 = model.vector(params)
    free = [model.system.parameter_names.index(n) for n in FREE]
    nlp = ReducedOrbitNLP(model.system, model.section, fp.sequence, p0, fp.z, fp.durations, free, rho_max=RHO_MAX,
                          objective=distance_objective(fp.z, p0, free, state_weight=0.0),
                          bounds=[(0.0, math.inf)] * len(free), variational_options=dict(model.solve.integrator_options))
    t0 = time.perf_counter()
    opt, switches, _ = optimize_following_sequences(nlp, max_switches=3, t_max=model.max_period, **_route(model))
    wall = time.perf_counter() - t0
    return {"method": "IPOPT, reduced NLP (sequence following)", "q": opt.parameters[free].tolist(),
            "distance": opt.objective, "spectral_radius": opt.spectral_radius, "feasible": opt.feasible,
            "wall_s": wall, "evaluations": opt.cost["newton_solves"], "evaluation_kind": "Newton solves (held sequence)",
            "iterations": opt.cost["iterations"], "switches": len(switches), "status": opt.status}


class Penalised:
    """distance + mu * violation^2 of the flow's own orbit at each trial point."""

    def __init__(self, model, params, fp, mu: float):
        from stability.optimize import variable_scale

        self.model, self.params, self.fp, self.mu = model, params, fp, mu
        self.p0 = model.vector(params)
        self.free = [model.system.parameter_names.index(n) for n in FREE]
        self.q0 = self.p0[self.free]
        self.scale = variable_scale(self.q0)
        self.known: list[tuple[np.ndarray, np.ndarray]] = [(self.q0.copy(), np.asarray(fp.z, float))]
        self.evaluations, self.failures, self.best = 0, 0, None
        self.t0 = time.perf_counter()

    def orbit(self, q):
        from stability import fixed_point

        z = min(self.known, key=lambda kz: float(np.abs((kz[0] - q) / self.scale).max()))[1]
        p = self.p0.copy()
        p[self.free] = q
        return fixed_point(self.model.system, self.model.section, p, z, check=False, t_max=self.model.max_period,
                           tol=self.model.solve.newton_tol, **_route(self.model))

    def __call__(self, v) -> float:
        from stability.orbit import NoFixedPoint
        from stability.simulate import SimulationError

        self.evaluations += 1
        v = np.asarray(v, float).reshape(-1)
        q = self.q0 + self.scale * v
        if np.any(q < 0):
            return 1e10
        try:
            fp = self.orbit(q)
        except (NoFixedPoint, SimulationError, RuntimeError):
            self.failures += 1
            return 1e10
        self.known.append((q.copy(), fp.z))
        distance = 0.5 * float(np.sum(v ** 2))
        violation = max(0.0, fp.max_abs_multiplier / RHO_MAX - 1.0)
        value = distance + self.mu * violation ** 2
        if self.best is None or value < self.best["value"]:
            self.best = {"value": value, "q": q.tolist(), "distance": distance, "spectral_radius": fp.max_abs_multiplier,
                         "at_s": time.perf_counter() - self.t0, "at_evaluation": self.evaluations}
        return value


def run_nelder_mead(model, params, fp, mu: float, maxfev: int) -> dict:
    from scipy.optimize import minimize

    from stability.poincare import quiet_casadi

    f = Penalised(model, params, fp, mu)
    with quiet_casadi():
        res = minimize(f, np.zeros(len(FREE)), method="Nelder-Mead",
                       options={"xatol": 1e-8, "fatol": 1e-12, "maxfev": maxfev})
    wall = time.perf_counter() - f.t0
    return {"method": f"Nelder-Mead, penalty mu = {mu:g}", "q": f.best["q"], "distance": f.best["distance"],
            "spectral_radius": f.best["spectral_radius"], "feasible": f.best["spectral_radius"] <= RHO_MAX * (1 + 1e-7),
            "wall_s": wall, "evaluations": f.evaluations, "evaluation_kind": "fixed_point (simulation + Newton)",
            "failures": f.failures, "status": str(res.message)}


def run_cma(model, params, fp, mu: float, maxfev: int) -> dict:
    import cma

    from stability.poincare import quiet_casadi

    f = Penalised(model, params, fp, mu)
    es = cma.CMAEvolutionStrategy(np.zeros(len(FREE)), 0.05,
                                  {"tolx": 1e-8, "maxfevals": maxfev, "verbose": -9, "seed": 1})
    with quiet_casadi():
        es.optimize(f)
    wall = time.perf_counter() - f.t0
    return {"method": f"CMA-ES, penalty mu = {mu:g}", "q": f.best["q"], "distance": f.best["distance"],
            "spectral_radius": f.best["spectral_radius"], "feasible": f.best["spectral_radius"] <= RHO_MAX * (1 + 1e-7),
            "wall_s": wall, "evaluations": f.evaluations, "evaluation_kind": "fixed_point (simulation + Newton)",
            "failures": f.failures, "status": str(es.stop())}


def run(quick: bool = False, methods=("ipopt", "nelder-mead", "cma"), penalties=None, maxfev=None) -> dict:
    model, params, fp = problem()
    from stability.poincare import poincare_map

    pmap = poincare_map(model.system, model.section, fp.sequence, "variational", dict(model.solve.integrator_options))
    p0 = model.vector(params)
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        pmap(fp.z, p0, fp.durations)
        times.append(time.perf_counter() - t0)
    seconds = float(np.median(times))
    print(f"optimize_robot: one map value {seconds * 1e3:.1f} ms (median of 5), load {os.getloadavg()[0]:.1f}",
          file=sys.stderr, flush=True)
    rows = []

    def done(row):
        rows.append(row)
        print(f"optimize_robot: {json.dumps(row, default=str)}", file=sys.stderr, flush=True)

    maxfev = maxfev or (150 if quick else 600)
    penalties = penalties or ((1e6,) if quick else PENALTIES)
    if "ipopt" in methods:
        done(run_ipopt(model, params, fp))
    if "nelder-mead" in methods:
        for mu in penalties:
            done(run_nelder_mead(model, params, fp, mu, maxfev))
    if "cma" in methods:
        try:
            import cma  # noqa: F401
        except ImportError:
            done({"method": "CMA-ES", "skipped": "the cma package is not installed (pip install -e '.[bench]')"})
        else:
            for mu in penalties:
                done(run_cma(model, params, fp, mu, maxfev))
    if "ipopt" not in methods:
        nlp = run_ipopt(model, params, fp)   # the reference optimum, not timed against the others
        nlp["method"] += " (reference, timed in its own run)"
        rows.insert(0, nlp)
    q_star = np.array(rows[0]["q"])
    scale = np.abs(model.vector(params)[[model.system.parameter_names.index(n) for n in FREE]])
    for r in rows:
        if "q" in r:
            r["map_evaluation_equivalents"] = r["wall_s"] / seconds
            r["q_rel_err_vs_ipopt"] = float(np.abs((np.array(r["q"]) - q_star) / scale).max())
    return {"problem": {"model": "minitaur", "contact": "pinned", "gait": "tripedal-vertical", "free": list(FREE),
                        "rho_max": RHO_MAX, "objective": "distance (state weight 0)"},
            "map_seconds": seconds, "load_1min": os.getloadavg()[0], "quick": quick, "rows": rows}


def table(result: dict) -> str:
    lines = [f"minitaur pinned vertical, free {', '.join(FREE)}, rho <= {RHO_MAX} (one map value "
             f"{result['map_seconds'] * 1e3:.1f} ms; load {result['load_1min']:.1f})",
             "| method | kst | software_damping | distance | rho | evaluations | wall (s) | map-eval equiv. | q vs IPOPT |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in result["rows"]:
        if "skipped" in r:
            lines.append(f"| {r['method']} | skipped: {r['skipped']} | | | | | | | |")
            continue
        lines.append(f"| {r['method']} | {r['q'][0]:.8f} | {r['q'][1]:.8f} | {r['distance']:.8g} | "
                     f"{r['spectral_radius']:.8f} | {r['evaluations']} | {r['wall_s']:.0f} | "
                     f"{r['map_evaluation_equivalents']:.0f} | {r['q_rel_err_vs_ipopt']:.2g} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--quick", action="store_true", help="one penalty, at most 150 evaluations per method")
    ap.add_argument("--methods", default="ipopt,nelder-mead,cma", help="comma-separated: ipopt, nelder-mead, cma")
    ap.add_argument("--penalties", default=None, help=f"comma-separated penalty weights (default {PENALTIES})")
    ap.add_argument("--max-evaluations", type=int, default=None, help="per derivative-free run (default 600, --quick 150)")
    args = ap.parse_args(argv)
    methods = tuple(m.strip() for m in args.methods.split(","))
    bad = [m for m in methods if m not in ("ipopt", "nelder-mead", "cma")]
    if bad:
        ap.error(f"--methods: unknown {bad}; choose from ipopt, nelder-mead, cma")
    penalties = tuple(float(x) for x in args.penalties.split(",")) if args.penalties else None
    result = run(args.quick, methods, penalties, args.max_evaluations)
    return emit(result, args.json, table)


if __name__ == "__main__":
    sys.exit(main())
