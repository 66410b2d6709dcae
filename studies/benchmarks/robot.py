"""Benchmark: one simulated hop of the three-legged Minitaur, tripedal vs SciPy solve_ivp + Pinocchio.

    python -m studies.benchmarks.robot [--hops N] [--repeat R] [--gait G] [--calibration C] [--json]

Both codes start from the same state (the model's start point lifted through its apex section:
the gait's quasi-static three-legged pose dropped from 2 cm, at rest) with the same integrator
and tolerances (SciPy DOP853, rtol 1e-10, atol 1e-12) and run until the first apex after a
stance (and until the N-th apex, ``--hops N``):

* tripedal: ``stability.simulate`` on the model's CasADi functions (SX transcription of the
  rigid-body algorithms; guards sampled on the solver's dense output, Brent's method);
* baseline: ``studies.benchmarks.baselines.scipy_robot`` (``solve_ivp`` per mode with terminal events,
  ``pin.aba`` / ``pin.constraintDynamics`` / ``pin.impulseDynamics``, guards from Pinocchio's
  kinematics). Both apply tripedal's controller (a numeric CasADi function of the same law), so
  the comparison is of the dynamics, guards and integration / event loop.

Times are medians over ``--repeat`` runs after one warm-up run; tripedal's one-off costs
(building the model's CasADi expressions, then its numeric functions on the first simulation)
and the baseline's (its Pinocchio data and controller functions) are reported separately.
The ratio is baseline time / tripedal time (> 1: tripedal is faster).
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from studies.benchmarks.templates import timed_median

RTOL, ATOL = 1e-10, 1e-12




def run(hops: int = 5, repeat: int = 5, gait: str = "tripedal-vertical", calibration: str = "voltage") -> dict:
    import pinocchio as pin

    t0 = time.perf_counter()
    from robots.registry import get_model
    from stability import simulate
    from stability.system import numeric

    # the pinned ground: the one the SciPy + Pinocchio baseline implements (its contact model)
    model = get_model("minitaur", gait=gait, calibration=calibration, contact="pinned")
    t_model = time.perf_counter() - t0
    params = model.resolve({})
    p = model.vector(params)
    sec = model.section

    from studies.benchmarks.baselines import scipy_robot as sr

    x0 = sr.start_state(gait, calibration)
    t0 = time.perf_counter()
    numeric(model.system)
    t_numeric = time.perf_counter() - t0

    def ours(n):
        return simulate(model.system, x0, p, sec.mode, t_max=model.max_period * n, stop_at=(sec.mode, sec.guard),
                        stop_count=n, start_guard=sec.guard, rtol=RTOL, atol=ATOL)

    t0 = time.perf_counter()
    ours(1)
    t_first = time.perf_counter() - t0

    t0 = time.perf_counter()
    robot = sr.get_robot(gait, calibration)
    t_base_build = time.perf_counter() - t0

    def base(n):
        return robot.simulate(x0, robot.parameter_vector(params), hops=n, t_max=model.max_period * n,
                              rtol=RTOL, atol=ATOL)

    rows = []
    for n in sorted({1, hops}):
        ours(n), base(n)   # warm-up
        t_ours, traj = timed_median(lambda: ours(n), repeat)
        t_base, ref = timed_median(lambda: base(n), repeat)
        same = [(e.mode, e.guard) for e in traj.events] == [(m, g) for _, m, g in ref["events"]]
        dt = (max(abs(e.time - b[0]) for e, b in zip(traj.events, ref["events"])) if same else None)
        xa, xb = traj.events[-1].state_before, ref["apex_state"]
        data = robot.model.createData()
        za = float(pin.centerOfMass(robot.model, data, xa[:robot.nq])[2])
        zb = float(pin.centerOfMass(robot.model, data, xb[:robot.nq])[2])
        rows.append({
            "hops": n, "events": len(traj.events), "same_event_sequence": same,
            "tripedal_s": t_ours, "baseline_s": t_base, "ratio": t_base / t_ours,
            "max_event_time_diff_s": dt, "apex_time_s": traj.events[-1].time,
            "apex_com_height_m": za, "apex_com_height_diff_m": za - zb,
            "apex_state_max_diff": float(np.max(np.abs(xa - xb))),
            "baseline_rhs_calls": ref["n_rhs_calls"], "baseline_dynamics_calls": ref["n_dynamics_calls"],
            "baseline_steps": ref["n_steps"],
        })
    return {
        "gait": gait, "calibration": calibration, "kst": params["kst"], "rtol": RTOL, "atol": ATOL,
        "repeat": repeat, "tripedal_model_build_s": t_model, "tripedal_numeric_build_s": t_numeric,
        "tripedal_first_simulation_s": t_first, "baseline_build_s": t_base_build, "rows": rows,
    }


def table(result: dict) -> str:
    lines = [
        f"minitaur {result['gait']} ({result['calibration']} calibration), kst = {result['kst']:g}; "
        f"DOP853 rtol {result['rtol']:g}, atol {result['atol']:g}; median of {result['repeat']} runs after a warm-up",
        "",
        "| hops | events | tripedal (ms) | SciPy+Pinocchio (ms) | ratio | same events | max \\|Δt_event\\| (s) "
        "| apex CoM height (m) | \\|Δ apex height\\| (m) | max \\|Δ apex state\\| | baseline RHS calls |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in result["rows"]:
        dt = f"{r['max_event_time_diff_s']:.1e}" if r["max_event_time_diff_s"] is not None else "-"
        lines.append(
            f"| {r['hops']} | {r['events']} | {1e3 * r['tripedal_s']:.0f} | {1e3 * r['baseline_s']:.0f} | "
            f"{r['ratio']:.2f}x | {'yes' if r['same_event_sequence'] else 'NO'} | {dt} | {r['apex_com_height_m']:.6f} | "
            f"{abs(r['apex_com_height_diff_m']):.1e} | {r['apex_state_max_diff']:.1e} | {r['baseline_rhs_calls']} |")
    lines += [
        "",
        f"One-off costs (not in the times above): tripedal model build {result['tripedal_model_build_s']:.2f} s, "
        f"its numeric functions {result['tripedal_numeric_build_s']:.2f} s, first simulation "
        f"{result['tripedal_first_simulation_s']:.2f} s; baseline set-up (Pinocchio data, controller functions, "
        f"incl. its own build of the hybrid model for the controller) {result['baseline_build_s']:.2f} s.",
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hops", type=int, default=5, help="also time this many hops (default 5)")
    ap.add_argument("--repeat", type=int, default=5, help="timed runs per case (median; default 5)")
    ap.add_argument("--gait", default="tripedal-vertical")
    ap.add_argument("--calibration", default="voltage")
    ap.add_argument("--json", action="store_true", help="print the results as JSON instead of a table")
    args = ap.parse_args(argv)
    if args.hops < 1 or args.repeat < 1:
        ap.error("--hops and --repeat must be >= 1")
    result = run(args.hops, args.repeat, args.gait, args.calibration)
    print(json.dumps(result, indent=2) if args.json else table(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
