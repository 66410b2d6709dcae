"""Benchmark: the robot's return map + Jacobian, tripedal (exact CasADi) vs SciPy + finite differences.

    python -m studies.benchmarks.robot_map [--json] [--kst K] [--gait G] [--calibration C]
                                          [--repeat R] [--step H] [--rtol R] [--atol A] [--coulomb]

At the pronking fixed point z* of the apex return map (found as ``tripedal fixed-point`` finds it:
``studies.jobs.orbit.find_orbit``, here without its cross-checks and report):

(a) tripedal: ``with_jacobian`` of the map the robot's orbits use (its solve policy's route,
    ``variational``: DOP853 with the variational equations and implicit event derivatives,
    ``stability.variational``; abstol = reltol = 1e-12) along the orbit's mode sequence. Timed warm
    (median of ``--repeat`` calls); the first, cold call of Newton and the map's build time are
    reported separately. ``jacobian_cost_map_evaluations`` = map + Jacobian time / map value time.
(a0) the CVODES route side by side (the route of every earlier commit, unchanged:
    ``PoincareMap``, CVODES Adams with CasADi's forward sensitivities through the integrators and
    the implicit function theorem through the event rootfinders, ``ROBOT_INTEGRATOR``), timed the
    same way at the same point, and its Jacobian compared with (a)'s (``--no-cvodes`` skips it).
(b) baseline: the return map evaluated with ``studies.benchmarks.baselines.scipy_robot`` (solve_ivp DOP853 over
    Pinocchio calls, one hop from the lifted section point to the next apex, then the section's
    projection; lift / project are the section's CasADi expressions as Functions, as
    the orbit job uses them), the Jacobian by central differences with step ``--step``
    (1e-5, the robot's FD_STEP): 2 nz hops for the Jacobian plus one for the value.
    Tolerances ``--rtol`` / ``--atol`` (default 1e-12 / 1e-12, CVODES's values; DOP853 and CVODES
    Adams measure error differently, so "the same tolerance" is nominal, not equal accuracy).
(c) for reference: central differences of tripedal's own map value (2 nz map calls).
(d) with ``--coulomb``: the Jacobian's cost in map values on the coulomb ground, which has no
    orbit (issue 11): the map along the first hop from the start pose (:func:`coulomb_jacobian_cost`),
    its Jacobian checked against the saltation product.
(a') with ``--compare-compiled``: the map of (a) built again with its vector fields in CasADi's virtual
    machine (compile policy "never") and compiled (policy "always", ``stability.compiled``), each
    timed the same way, with the compile (cold cache) or load (warm) time of the libraries.

The multipliers not near zero of the exact Jacobian are each matched to the nearest eigenvalue of
the finite-difference Jacobians (``stability.fixed_points.match_multipliers``). Ratio = baseline
time / tripedal time (> 1: tripedal faster). The issue's goal: >= 20x with multipliers agreeing
to 1e-6.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

import numpy as np

GOAL_RATIO = 20.0
GOAL_MULTIPLIER_DIFF = 1e-6


def _eigs_not_near_zero(J):
    from stability.floquet import floquet_multipliers
    return [m.value for m in floquet_multipliers(J) if not m.impact_zero]


def _compare(J_exact, J_other):
    from stability.checks import match_multipliers
    from stability.floquet import floquet_multipliers, relative_error
    exact = _eigs_not_near_zero(J_exact)
    pairs = match_multipliers(exact, [m.value for m in floquet_multipliers(J_other)])
    return {
        "jacobian_max_rel_err": float(relative_error(J_exact, J_other)),
        "jacobian_max_abs_err": float(np.abs(J_exact - J_other).max()),
        "multiplier_pairs": pairs,
        "multipliers_max_abs_diff": max((q["abs_diff"] for q in pairs), default=0.0),
    }


def _time_warm(pmap, z, p, durations, repeat: int):
    """(map + Jacobian times, map value times, the last MapValue with its Jacobian): ``repeat``
    warm calls of each, alternating."""
    jac, value, mv = [], [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        mv = pmap.with_jacobian(z, p, durations)
        jac.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        pmap(z, p, durations)
        value.append(time.perf_counter() - t0)
    return jac, value, mv


def _time_map_under(policy: str, system, section, fp, p, repeat: int, J_reference) -> dict:
    """Build the map along ``fp``'s sequence under compile ``policy`` and time it (fresh map object)."""
    from stability import compiled
    from stability.poincare import PoincareMap
    from robots.minitaur.hybrid import ROBOT_INTEGRATOR

    before = compiled.CompileStats(**vars(compiled.STATS))
    t0 = time.perf_counter()
    pmap = PoincareMap(system, section, fp.sequence, "cvodes", dict(ROBOT_INTEGRATOR), compile=policy)
    build = time.perf_counter() - t0
    t0 = time.perf_counter()
    first = pmap.with_jacobian(fp.z, p, fp.durations)
    first_s = time.perf_counter() - t0
    jac, value, mv = _time_warm(pmap, fp.z, p, fp.durations, repeat)
    return {"map_build_s": build, "libraries_compiled": compiled.STATS.compiled - before.compiled,
            "libraries_from_disk": compiled.STATS.disk_hits - before.disk_hits,
            "libraries_in_memory": compiled.STATS.memory_hits - before.memory_hits,
            "compile_s": compiled.STATS.compile_seconds - before.compile_seconds,
            "map_jacobian_first_s": first_s, "map_jacobian_s_median": statistics.median(jac),
            "map_value_s_median": statistics.median(value),
            "jacobian_max_abs_diff_vs_default": float(np.abs(mv.jacobian - J_reference).max()),
            "first_matches_warm": bool(np.allclose(first.jacobian, mv.jacobian, rtol=0, atol=1e-12))}


def run(kst: float = 6.5, gait: str = "tripedal-vertical", calibration: str = "voltage", repeat: int = 3,
        step: float = 1e-5, rtol: float = 1e-12, atol: float = 1e-12, tripedal_fd: bool = True,
        log=lambda *a: None, policies: tuple[str, ...] = (), cvodes: bool = True) -> dict:
    from robots.registry import get_model
    from stability.poincare import poincare_map
    from studies.benchmarks.baselines import scipy_robot as sr
    from robots.minitaur.hybrid import ROBOT_INTEGRATOR
    from stability.system import numeric_section
    from studies.jobs.orbit import find_orbit

    out: dict = {"kst": kst, "gait": gait, "calibration": calibration, "fd_step": step}
    t0 = time.perf_counter()
    # the pinned ground: the one the SciPy + Pinocchio baseline implements (its contact model)
    model = get_model("minitaur", gait=gait, calibration=calibration, contact="pinned")
    params = model.resolve({"kst": kst})
    p = model.vector(params)
    sec, sys_ = model.section, model.system
    nz = sec.nz
    out["model_build_s"] = time.perf_counter() - t0

    log("finding the fixed point (settle 20 hops + Newton with the exact Jacobian) ...")
    t0 = time.perf_counter()
    fp = find_orbit(model, params, check=False)
    out["fixed_point_search_s"] = time.perf_counter() - t0
    rep = {"timings_s": {k: v for k, v in fp.timings.items() if not isinstance(v, list)},
           "map_jacobian_evaluations_s": list(fp.timings.get("map_jacobian_evaluations", []))}
    out["fixed_point"] = {"z": fp.z.tolist(), "residual": fp.residual, "newton_iterations": fp.iterations,
                          "period_s": fp.period, "sequence": str(fp.sequence),
                          "n_segments": len(fp.sequence), "nz": nz}
    out["tripedal_search_timings_s"] = rep["timings_s"]
    out["newton_map_jacobian_evaluations_s"] = rep["map_jacobian_evaluations_s"]

    # (a) tripedal: map + exact Jacobian, warm, by the route the robot's orbits use
    route = model.solve.integrator
    pmap = poincare_map(sys_, sec, fp.sequence, route, dict(ROBOT_INTEGRATOR))
    log(f"(a) tripedal map ({route}) + exact Jacobian x {repeat} ...")
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        mv = pmap.with_jacobian(fp.z, p, fp.durations)
        times.append(time.perf_counter() - t0)
    J_exact = mv.jacobian
    t_value = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        pmap(fp.z, p, fp.durations)
        t_value.append(time.perf_counter() - t0)
    out["tripedal"] = {
        "integrator": route, "integrator_options": dict(ROBOT_INTEGRATOR),
        "map_jacobian_s_median": statistics.median(times), "map_jacobian_s_all": times,
        "map_jacobian_first_cold_s": rep["map_jacobian_evaluations_s"][0] if rep["map_jacobian_evaluations_s"] else None,
        "map_value_s_median": statistics.median(t_value),
        "map_build_s": rep["timings_s"].get("map_build"),
        "residual_at_z": float(np.abs(mv.z_next - fp.z).max()),
    }
    out["tripedal"]["jacobian_cost_map_evaluations"] = (out["tripedal"]["map_jacobian_s_median"]
                                                        / out["tripedal"]["map_value_s_median"])
    if cvodes and route != "cvodes":
        log(f"(a0) the CVODES route x {repeat} ...")
        t0 = time.perf_counter()
        cmap = poincare_map(sys_, sec, fp.sequence, "cvodes", dict(ROBOT_INTEGRATOR))
        build = time.perf_counter() - t0
        t0 = time.perf_counter()
        cmap.with_jacobian(fp.z, p, fp.durations)
        first = time.perf_counter() - t0
        cj, cv, cmv = _time_warm(cmap, fp.z, p, fp.durations, repeat)
        out["cvodes_route"] = {
            "map_build_s": build, "map_jacobian_first_s": first,
            "map_jacobian_s_median": statistics.median(cj), "map_value_s_median": statistics.median(cv),
            "jacobian_cost_map_evaluations": statistics.median(cj) / statistics.median(cv),
            "value_max_abs_diff_vs_tripedal": float(np.abs(cmv.z_next - mv.z_next).max()),
            **_compare(mv.jacobian, cmv.jacobian),
        }
        out["cvodes_route"]["speedup_of_tripedal"] = (out["cvodes_route"]["map_jacobian_s_median"]
                                                       / out["tripedal"]["map_jacobian_s_median"])
    exact_nonzero = _eigs_not_near_zero(J_exact)
    out["multipliers_not_near_zero_exact"] = exact_nonzero
    if policies:
        log(f"(a') the same map built under compile policies {list(policies)} ...")
        out["policies"] = {policy: _time_map_under(policy, sys_, sec, fp, p, repeat, J_exact) for policy in policies}

    # (b) baseline: SciPy + Pinocchio hop, central differences
    num_sec = numeric_section(sys_, sec)
    lift, project = num_sec.lift_function, num_sec.project_function
    t0 = time.perf_counter()
    robot = sr.get_robot(gait, calibration)
    out["baseline_build_s"] = time.perf_counter() - t0
    pv = robot.parameter_vector(params)
    expected = [(tr.mode, tr.guard) for tr in fp.sequence.transitions]
    mismatches: list[dict] = []
    n_rhs: list[int] = []

    def base_map(z, label):
        x0 = np.asarray(lift(z, p)).reshape(-1)
        res = robot.simulate(x0, pv, hops=1, t_max=model.max_period, rtol=rtol, atol=atol)
        n_rhs.append(res["n_rhs_calls"])
        if res["status"] != "stopped":
            raise RuntimeError(f"baseline hop from {label} ended with {res['status']}: {res['reason']}")
        seq = [(m, g) for _, m, g in res["events"]]
        if seq != expected:
            mismatches.append({"point": label, "sequence": [f"{m}[{g}]" for m, g in seq]})
        return np.asarray(project(res["apex_state"], p)).reshape(-1)

    log("(b) baseline warm-up hop ...")
    base_map(fp.z, "warm-up")          # first call: any lazy set-up of the baseline
    n_rhs.clear()
    mismatches.clear()
    log(f"(b) baseline value + {2 * nz} central-difference hops (rtol {rtol:g}, atol {atol:g}) ...")
    t0 = time.perf_counter()
    z_base = base_map(fp.z, "z*")
    t_base_value = time.perf_counter() - t0
    J_fd = np.empty((nz, nz))
    t0 = time.perf_counter()
    for j in range(nz):
        e = np.zeros(nz)
        e[j] = step
        J_fd[:, j] = (base_map(fp.z + e, f"z*+h e{j}") - base_map(fp.z - e, f"z*-h e{j}")) / (2 * step)
    t_base_fd = time.perf_counter() - t0
    out["baseline"] = {
        "integrator": "scipy solve_ivp DOP853", "rtol": rtol, "atol": atol,
        "hop_value_s": t_base_value, "fd_jacobian_s": t_base_fd, "map_jacobian_s": t_base_value + t_base_fd,
        "hops": 1 + 2 * nz, "mean_s_per_hop": (t_base_value + t_base_fd) / (1 + 2 * nz),
        "rhs_calls_per_hop_mean": float(np.mean(n_rhs)),
        "map_vs_tripedal_at_z_max_abs_err": float(np.abs(z_base - mv.z_next).max()),
        "residual_at_z": float(np.abs(z_base - fp.z).max()),
        "mode_sequence_mismatches": mismatches,
    }
    out["baseline_vs_exact"] = _compare(J_exact, J_fd)
    out["ratio_baseline_over_tripedal"] = out["baseline"]["map_jacobian_s"] / out["tripedal"]["map_jacobian_s_median"]
    # the keys `tripedal bench --json` reports (issue 12)
    out["ratio_vs_scipy_fd"] = out["ratio_baseline_over_tripedal"]
    out["jacobian_cost_map_evaluations"] = out["tripedal"]["jacobian_cost_map_evaluations"]
    if "cvodes_route" in out:
        out["cvodes_route"]["ratio_vs_scipy_fd"] = out["baseline"]["map_jacobian_s"] / out["cvodes_route"]["map_jacobian_s_median"]
    for timing in out.get("policies", {}).values():
        timing["ratio_baseline_over_this"] = out["baseline"]["map_jacobian_s"] / timing["map_jacobian_s_median"]

    # (c) reference: central differences of tripedal's own map value
    if tripedal_fd:
        log(f"(c) tripedal map value, {2 * nz} central-difference calls ...")
        J_tfd = np.empty((nz, nz))
        t0 = time.perf_counter()
        for j in range(nz):
            e = np.zeros(nz)
            e[j] = step
            J_tfd[:, j] = (pmap(fp.z + e, p, fp.durations).z_next - pmap(fp.z - e, p, fp.durations).z_next) / (2 * step)
        out["tripedal_fd"] = {"fd_jacobian_s": time.perf_counter() - t0, **_compare(J_exact, J_tfd)}

    diff = out["baseline_vs_exact"]["multipliers_max_abs_diff"]
    out["goal"] = {"ratio_at_least": GOAL_RATIO, "multiplier_diff_at_most": GOAL_MULTIPLIER_DIFF,
                   "ratio_met": out["ratio_baseline_over_tripedal"] >= GOAL_RATIO,
                   "multipliers_met": diff <= GOAL_MULTIPLIER_DIFF}
    return out


#: The coulomb ground's hop measured: the vertical gait from its start pose at mu = 1.5 (the top
#: of the sim-to-real range, MINITAUR_FACTS.md). There the first hop reaches its apex with no two
#: events at once (a smooth map: central differences can check it); the second falls, and at the
#: default mu = 0.8 the first already does, or lands its toes together: no orbit exists (issue 11).
COULOMB_SETTINGS = {"friction": 1.5}


def coulomb_jacobian_cost(repeat: int = 3, log=lambda *a: None) -> dict:
    """The exact Jacobian's cost in map values on the ``coulomb`` ground, where no orbit exists:
    the map along the first hop's mode sequence (start pose -> first apex: 25 segments of
    touchdowns with their impact outcomes, stick/slip switches, liftoffs) at the start point, by
    the model's route, with the Jacobian checked against the saltation product (flow Jacobians by
    SciPy, saltation matrices). Not against central differences: a toe re-lands 0.14 us after
    another there, so a perturbation of 1e-5 already changes the mode sequence."""
    from robots.registry import get_model
    from stability.orbit import first_return
    from stability.poincare import poincare_map
    from stability.floquet import relative_error, saltation_jacobian

    model = get_model("minitaur", gait="tripedal-vertical", contact="coulomb")
    params = model.resolve(COULOMB_SETTINGS)
    p, sec, sys_ = model.vector(params), model.section, model.system
    z0 = model.start_point(params)
    log("coulomb: the first hop from the start pose ...")
    traj = first_return(sys_, sec, z0, p, t_max=model.max_period, max_events=model.solve.max_events_per_return)
    sequence, durations = traj.sequence(), traj.durations()
    pmap = poincare_map(sys_, sec, sequence, model.solve.integrator, dict(model.solve.integrator_options or {}))
    pmap.with_jacobian(z0, p, durations)                       # first call: builds and loads
    jac, value, mv = _time_warm(pmap, z0, p, durations, repeat)
    log("coulomb: the saltation product along the hop ...")
    J_salt = saltation_jacobian(pmap, z0, p, mv.durations)
    short = float(np.min(mv.durations))
    return {"settings": dict(COULOMB_SETTINGS), "integrator": model.solve.integrator,
            "segments": len(sequence), "sequence": str(sequence), "shortest_segment_s": short,
            "map_jacobian_s_median": statistics.median(jac), "map_value_s_median": statistics.median(value),
            "jacobian_cost_map_evaluations": statistics.median(jac) / statistics.median(value),
            "jacobian_saltation_max_rel_err": float(relative_error(mv.jacobian, J_salt))}


def _complex(v) -> complex:
    """A multiplier as stored in memory (complex) or in JSON ({"re", "im"})."""
    return complex(v["re"], v["im"]) if isinstance(v, dict) else complex(v)


def format_table(r: dict) -> str:
    t, b = r["tripedal"], r["baseline"]
    fpd = r["fixed_point"]
    lines = [f"minitaur {r['gait']} / {r['calibration']}, kst = {r['kst']}: fixed point along {fpd['n_segments']} segments, "
             f"period {fpd['period_s']:.6f} s, nz = {fpd['nz']}, Newton residual {fpd['residual']:.2e}",
             "",
             f"{'method':58s} {'time [s]':>10s}",
             f"{'(a) tripedal map + exact Jacobian (%s, 1e-12), warm' % t.get('integrator', 'cvodes'):58s} {t['map_jacobian_s_median']:10.3f}",
             f"{'    its cost in map values':58s} {t.get('jacobian_cost_map_evaluations', float('nan')):10.1f}",
             f"{'    first (cold) call in Newton':58s} {t['map_jacobian_first_cold_s'] or float('nan'):10.3f}",
             f"{'    map value only':58s} {t['map_value_s_median']:10.3f}",
             f"{'    map build (one-off)':58s} {t['map_build_s'] or float('nan'):10.3f}",
             *([f"{'(a0) CVODES route (the earlier commits), map + Jacobian':58s} {r['cvodes_route']['map_jacobian_s_median']:10.3f}",
                f"{'    its cost in map values':58s} {r['cvodes_route']['jacobian_cost_map_evaluations']:10.1f}",
                f"{'    map value only':58s} {r['cvodes_route']['map_value_s_median']:10.3f}",
                f"{'    (a) faster by':58s} {r['cvodes_route']['speedup_of_tripedal']:9.1f}x",
                f"{'    Jacobian vs (a): max rel err':58s} {r['cvodes_route']['jacobian_max_rel_err']:10.2e}",
                f"{'    multipliers vs (a): max |diff|':58s} {r['cvodes_route']['multipliers_max_abs_diff']:10.2e}"]
               if "cvodes_route" in r else []),
             f"{'(b) SciPy DOP853 + Pinocchio, value + %d-hop central FD' % (b['hops'] - 1):58s} {b['map_jacobian_s']:10.3f}",
             f"{'    per hop (rtol %g, atol %g)' % (b['rtol'], b['atol']):58s} {b['mean_s_per_hop']:10.3f}"]
    if "tripedal_fd" in r:
        lines.append(f"{'(c) tripedal map value, central FD (reference)':58s} {r['tripedal_fd']['fd_jacobian_s']:10.3f}")
    if "coulomb" in r:
        c = r["coulomb"]
        lines += [f"{'(d) coulomb, first hop (%d segments): map + exact Jacobian' % c['segments']:58s} "
                  f"{c['map_jacobian_s_median']:10.3f}",
                  f"{'    map value only':58s} {c['map_value_s_median']:10.3f}",
                  f"{'    its cost in map values':58s} {c['jacobian_cost_map_evaluations']:10.1f}",
                  f"{'    Jacobian vs the saltation product: max rel err':58s} {c['jacobian_saltation_max_rel_err']:10.2e}"]
    for policy, q in r.get("policies", {}).items():
        if q["libraries_compiled"]:
            cache = f"{q['libraries_compiled']} libraries compiled in {q['compile_s']:.1f} s"
        elif q["libraries_from_disk"]:
            cache = f"{q['libraries_from_disk']} libraries from the disk cache"
        elif q.get("libraries_in_memory"):
            cache = f"{q['libraries_in_memory']} libraries already loaded"
        else:
            cache = "all in the VM"
        label = f"(a') compile = {policy}: map + exact Jacobian, warm"
        lines.append(f"{label:58s} {q['map_jacobian_s_median']:10.3f}   ratio (b) / this "
                     f"{q['ratio_baseline_over_this']:.2f}")
        lines.append(f"{'    map value only':58s} {q['map_value_s_median']:10.3f}")
        lines.append(f"{'    map build (' + cache + ')':58s} {q['map_build_s']:10.3f}")
    lines += ["", f"ratio (b) / (a) = {r['ratio_baseline_over_tripedal']:.2f}  (goal >= {GOAL_RATIO:g}: "
              f"{'met' if r['goal']['ratio_met'] else 'NOT met'})",
              f"baseline map vs tripedal map at z*: {b['map_vs_tripedal_at_z_max_abs_err']:.2e}; "
              f"mode-sequence mismatches in FD hops: {len(b['mode_sequence_mismatches'])}",
              "", "multipliers not near zero (exact)  vs nearest FD eigenvalue (SciPy)      |diff|"]
    for q in r["baseline_vs_exact"]["multiplier_pairs"]:
        e, o = _complex(q["exact"]), _complex(q["other"])
        lines.append(f"  {e.real: .9f}{e.imag:+.9f}i   {o.real: .9f}{o.imag:+.9f}i   {q['abs_diff']:.2e}")
    bv = r["baseline_vs_exact"]
    lines.append(f"max |diff| {bv['multipliers_max_abs_diff']:.2e} (goal <= {GOAL_MULTIPLIER_DIFF:g}: "
                 f"{'met' if r['goal']['multipliers_met'] else 'NOT met'}); Jacobian max rel err {bv['jacobian_max_rel_err']:.2e}")
    if "tripedal_fd" in r:
        c = r["tripedal_fd"]
        lines.append(f"reference, tripedal FD vs exact: multipliers max |diff| {c['multipliers_max_abs_diff']:.2e}, "
                     f"Jacobian max rel err {c['jacobian_max_rel_err']:.2e}")
    return "\n".join(lines)


def _json_default(o):
    if isinstance(o, complex):
        return {"re": o.real, "im": o.imag}
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kst", type=float, default=6.5)
    ap.add_argument("--gait", default="tripedal-vertical")
    ap.add_argument("--calibration", default="voltage")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--step", type=float, default=1e-5)
    ap.add_argument("--rtol", type=float, default=1e-12)
    ap.add_argument("--atol", type=float, default=1e-12)
    ap.add_argument("--no-tripedal-fd", action="store_true", help="skip the reference FD of tripedal's map")
    ap.add_argument("--compare-compiled", action="store_true",
                    help="also time the map with its vector fields in the VM and compiled (a')")
    ap.add_argument("--no-cvodes", action="store_true", help="skip (a0), the CVODES route side by side")
    ap.add_argument("--coulomb", action="store_true",
                    help="also (d): the Jacobian's cost on the coulomb ground (its first hop's map)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    r = run(args.kst, args.gait, args.calibration, args.repeat, args.step, args.rtol, args.atol,
            tripedal_fd=not args.no_tripedal_fd, log=lambda *a: print("benchmark_robot_map:", *a, file=sys.stderr, flush=True),
            policies=("never", "always") if args.compare_compiled else (), cvodes=not args.no_cvodes)
    if args.coulomb:
        r["coulomb"] = coulomb_jacobian_cost(args.repeat, log=lambda *a: print(
            "benchmark_robot_map:", *a, file=sys.stderr, flush=True))
        r["jacobian_cost_map_evaluations_coulomb"] = r["coulomb"]["jacobian_cost_map_evaluations"]
    if args.json:
        print(json.dumps(r, indent=2, default=_json_default))
    else:
        print(format_table(r))
    return 0


if __name__ == "__main__":
    sys.exit(main())
