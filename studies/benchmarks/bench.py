"""``tripedal bench``: rerun the benchmark measurements and print their ratios.

Each section is its benchmark module's own measurement (see BENCHMARKS.md for what they mean):

1. templates: fixed point + multipliers vs SciPy + finite differences (``studies.benchmarks.templates``);
   median of 7 runs, ``--quick`` 3.
2. the hopper compiled vs in CasADi's VM, both against SciPy + FD (``studies.benchmarks.compiled``).
3. the robot's dynamics per call: Pinocchio vs CasADi VM vs compiled (``studies.benchmarks.dynamics``;
   2000 calls, ``--quick`` 300).
4. the robot's map + exact Jacobian vs SciPy + Pinocchio + FD, with the map also built in the VM and
   compiled (``studies.benchmarks.robot_map``, policies never and always): several minutes
   (the orbit is found first), so ``--quick`` skips it.
5. ``tripedal fixed-point minitaur`` (pinned, every check) twice as separate processes, the second
   warm, against the stored reference time (``studies.benchmarks.robot_fixed_point``): a few
   minutes, skipped under ``--quick``.
6. sweep scaling over executors (``studies.benchmarks.scaling``, its quick grid under ``--quick``).

The robot's headline numbers are repeated at the top level under ``robot_map``
(``ratio_vs_scipy_fd``, ``jacobian_cost_map_evaluations``) and ``robot_fixed_point``
(``seconds_warm``, ``speedup_vs_reference``), None where their section was skipped.

The machine's load average is recorded before and after: the numbers are wall times, and other
work on the machine inflates them (the ratios of one section come from the same run).
"""
from __future__ import annotations

import os
import platform
import time


def _scaling(quick: bool) -> dict:
    try:
        from studies.benchmarks import scaling as benchmark_scaling
    except ImportError as exc:
        return {"skipped": f"studies.benchmarks.scaling could not be imported ({exc})"}
    return {"result": benchmark_scaling.measure(quick=quick)}


def run(quick: bool = False, log=None) -> dict:
    """Every section's result (JSON-safe), with the load average before and after."""
    import casadi
    import scipy

    from stability import compiled
    from studies.benchmarks import compiled as benchmark_compiled, dynamics as benchmark_dynamics, templates as benchmark
    from studies.store import json_safe

    say = log or (lambda msg: None)
    out: dict = {"quick": quick, "load_before": list(os.getloadavg()), "cpus": os.cpu_count(),
                 "python": platform.python_version(), "casadi": casadi.__version__, "scipy": scipy.__version__,
                 "compiler": compiled.find_compiler(), "cache_directory": str(compiled.cache_dir()),
                 "sections": {}, "seconds": {}}

    def section(name, fn):
        say(f"{name} ...")
        t0 = time.perf_counter()
        out["sections"][name] = fn()
        out["seconds"][name] = time.perf_counter() - t0

    section("templates", lambda: benchmark.run(3 if quick else 7))
    section("hopper_compiled", lambda: benchmark_compiled.run(3 if quick else 5))
    section("robot_dynamics", lambda: benchmark_dynamics.run(300 if quick else 2000))
    if quick:
        out["sections"]["robot_map"] = {"skipped": "--quick: the robot's map + Jacobian takes several minutes"}
    else:
        from studies.benchmarks import robot_map as benchmark_robot_map

        def robot_map():
            r = benchmark_robot_map.run(repeat=3, tripedal_fd=False, policies=("never", "always"),
                                        log=lambda *a: say("robot map: " + " ".join(map(str, a))))
            r["coulomb"] = benchmark_robot_map.coulomb_jacobian_cost(
                3, log=lambda *a: say("robot map: " + " ".join(map(str, a))))
            r["jacobian_cost_map_evaluations_coulomb"] = r["coulomb"]["jacobian_cost_map_evaluations"]
            return r

        section("robot_map", robot_map)
    if quick:
        out["sections"]["robot_fixed_point"] = {"skipped": "--quick: two robot fixed-point runs take minutes"}
    else:
        from studies.benchmarks import robot_fixed_point as benchmark_robot_fixed_point

        section("robot_fixed_point", lambda: benchmark_robot_fixed_point.run(
            log=lambda *a: say("robot fixed point: " + " ".join(map(str, a)))))
    section("scaling", lambda: _scaling(quick))
    rm, rf = out["sections"]["robot_map"], out["sections"]["robot_fixed_point"]
    out["robot_map"] = {"ratio_vs_scipy_fd": rm.get("ratio_vs_scipy_fd"),
                        "jacobian_cost_map_evaluations": rm.get("jacobian_cost_map_evaluations"),
                        "jacobian_cost_map_evaluations_coulomb": rm.get("jacobian_cost_map_evaluations_coulomb")}
    out["robot_fixed_point"] = {"seconds_warm": rf.get("seconds_warm"),
                                "speedup_vs_reference": rf.get("speedup_vs_reference"),
                                "reference": rf.get("reference")}
    out["load_after"] = list(os.getloadavg())
    return json_safe(out)


def format_report(r: dict) -> str:
    from studies.benchmarks import compiled as benchmark_compiled, dynamics as benchmark_dynamics, templates as benchmark

    s = r["sections"]
    load = lambda a: ", ".join(f"{x:.2f}" for x in a)   # noqa: E731
    parts = [f"tripedal bench{' --quick' if r['quick'] else ''}: {r['cpus']} CPUs, Python {r['python']}, "
             f"CasADi {r['casadi']}, SciPy {r['scipy']}, compiler {r['compiler'] or 'none'}; load average "
             f"(1, 5, 15 min) {load(r['load_before'])} before, {load(r['load_after'])} after"]
    if r["load_before"][0] > 0.5 * r["cpus"] or r["load_after"][0] > 0.5 * r["cpus"]:
        parts.append("NOTE: other work was running on this machine; absolute times are inflated")
    parts += ["", "## Templates: fixed point + multipliers vs SciPy + FD", benchmark.table(s["templates"]),
              "", "## Compiled vs CasADi VM: hopper", benchmark_compiled.format_table(s["hopper_compiled"]),
              "", "## Robot dynamics per call", benchmark_dynamics.table(s["robot_dynamics"]),
              "", "## Robot map + Jacobian vs SciPy + Pinocchio + FD"]
    if "skipped" in s["robot_map"]:
        parts.append(f"skipped: {s['robot_map']['skipped']}")
    else:
        from studies.benchmarks import robot_map as benchmark_robot_map

        parts.append(benchmark_robot_map.format_table(s["robot_map"]))
    parts += ["", "## Robot fixed point, warm, vs the stored reference"]
    if "skipped" in s["robot_fixed_point"]:
        parts.append(f"skipped: {s['robot_fixed_point']['skipped']}")
    else:
        from studies.benchmarks import robot_fixed_point as benchmark_robot_fixed_point

        parts.append(benchmark_robot_fixed_point.format_table(s["robot_fixed_point"]))
    parts += ["", "## Sweep scaling"]
    if "skipped" in s["scaling"]:
        parts.append(f"skipped: {s['scaling']['skipped']}")
    else:
        from studies.benchmarks import scaling as benchmark_scaling

        parts.append(benchmark_scaling.format_table(s["scaling"]["result"]))
    parts += ["", "section times: " + ", ".join(f"{k} {v:.0f} s" for k, v in r["seconds"].items())]
    return "\n".join(parts)
