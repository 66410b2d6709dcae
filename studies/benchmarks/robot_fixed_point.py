"""Benchmark: ``tripedal fixed-point minitaur`` with every check, warm, against a stored reference.

    python -m studies.benchmarks.robot_fixed_point [--json] [--runs N]

Runs ``tripedal fixed-point minitaur --gait tripedal-vertical --contact pinned --json`` (settling 20
hops, Newton with the exact Jacobian, central differences, the saltation product, the map vs an
event-driven simulation, the 25-hop decay check) ``--runs`` times (default 2) as separate
processes, each on the compile cache the previous one left: the first may compile, the last is
"warm". ``seconds_warm`` is the last run's wall time, process start included.
``speedup_vs_reference`` = :data:`REFERENCE_SECONDS` / ``seconds_warm``: the same command timed
the same way at the reference commit on the project's machine kind (2 cores, no GPU), unloaded.
Run on another machine kind, or under load, the ratio compares unlike things: the report carries
the load average to say so.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

COMMAND = ["fixed-point", "minitaur", "--gait", "tripedal-vertical", "--contact", "pinned", "--json"]
#: s; the command above, warm, at commit a2529f4 (the CVODES route), 2026-12-20, 2-core VM,
#: load average 0.5 before the run: 63.7 s (Newton 23.9 s, FD 10.3 s, saltation 9.0 s, decay
#: 6.1 s, settling 9.2 s).
REFERENCE_SECONDS = 63.7
REFERENCE = {"commit": "a2529f4", "date": "2026-12-20", "seconds": REFERENCE_SECONDS,
             "machine": "2 cores, 24 GB, no GPU, load average 0.5"}


def run(runs: int = 2, log=lambda *a: None) -> dict:
    out: dict = {"command": "tripedal " + " ".join(COMMAND), "reference": REFERENCE, "runs": [],
                 "load_before": list(os.getloadavg())}
    for k in range(runs):
        log(f"run {k + 1} of {runs} ...")
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "studies.cli", *COMMAND], capture_output=True, text=True)
        seconds = time.perf_counter() - t0
        entry: dict = {"seconds": seconds, "exit_code": proc.returncode}
        if proc.returncode == 0:
            rep = json.loads(proc.stdout)
            entry["timings_s"] = rep.get("timings_s", {})
            entry["max_abs_multiplier"] = rep.get("max_abs_multiplier")
            checks = rep.get("checks", {})
            entry["checks"] = {key: checks.get(key) for key in (
                "jacobian_fd_max_rel_err", "multipliers_fd_max_abs_diff", "jacobian_saltation_max_rel_err",
                "multipliers_saltation_max_abs_diff", "map_vs_simulation_max_abs_err")}
        else:
            entry["stderr_tail"] = proc.stderr.strip().splitlines()[-3:]
        out["runs"].append(entry)
    out["load_after"] = list(os.getloadavg())
    last = out["runs"][-1]
    out["seconds_warm"] = last["seconds"] if last["exit_code"] == 0 else None
    out["speedup_vs_reference"] = (REFERENCE_SECONDS / out["seconds_warm"]) if out["seconds_warm"] else None
    return out


def format_table(r: dict) -> str:
    lines = [f"{r['command']}: {len(r['runs'])} runs"]
    for k, e in enumerate(r["runs"]):
        t = e.get("timings_s", {})
        parts = ", ".join(f"{name} {v:.1f}" for name, v in t.items() if isinstance(v, (int, float)))
        lines.append(f"  run {k + 1}: {e['seconds']:.1f} s (exit {e['exit_code']}) {parts}")
    if r["seconds_warm"]:
        lines.append(f"warm {r['seconds_warm']:.1f} s vs reference {r['reference']['seconds']:.1f} s at "
                     f"{r['reference']['commit']}: {r['speedup_vs_reference']:.2f}x")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    r = run(args.runs, log=lambda *a: print("benchmark_robot_fixed_point:", *a, file=sys.stderr, flush=True))
    print(json.dumps(r, indent=2) if args.json else format_table(r))
    return 0


if __name__ == "__main__":
    sys.exit(main())
