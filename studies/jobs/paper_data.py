"""The robot studies the robot figures are drawn from, computed once and stored as JSON.

``python -m studies.jobs.paper_data --out DIR [--only PART ...] [--workers N]`` computes into DIR:

* ``anchor.json`` - :func:`studies.jobs.anchor.anchor_study` of the vertical gait over the paper's 7
  set points k_st = 5.5 ... 7.5, both calibrations (the robot's apex vs gain: fig:kt2's model
  analogue; spectra vs gain; the anchoring diagnostic);
* ``cot.json`` - :func:`studies.jobs.cot.cot_study`: both fore-aft gaits over the gain
  (fig:sig1/2, fig:sigm1/2);
* ``cycles.json`` - the robot's simulated analogue of the mocap limit cycles (fig:subim2 and
  fig:subim4): 20 hops at k_st = 5.5 and 7.5 from the start pose, as in the paper's trials (if
  the transient fails, from the orbit perturbed, and the file says so), and one period of the
  orbit at 6.5 as configurations for the animation;
* ``map.json`` - a 2-D stability map of the vertical gait over k_st x rho_LB (the rest length
  of the leg diagonal to the missing one); Newton with the exact Jacobian at every point, the
  cross-checks left to the anchor study's branch (they are 2/3 of a point's cost).

The template figures' data (fig:kt1, fig:subim1, fig:subim3: the AD hopper's orbits and affine
fits) are computed here too, by :func:`compute_kt1` and :func:`compute_limit_cycle`, which the
figures job (:mod:`studies.jobs.figures`) calls and stores; so is the animation's drawing data
(:func:`animation_frames`, the robot's points per frame). :mod:`paper_figures` only draws.

The robot orbits are sweeps (``DIR/studies/...``): a killed run resumes.  The repository ships
such a directory (``paper_figures/stored``, with the command and versions that made it), so
``tripedal figures`` draws the robot figures without recomputing them.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from paper_figures.common import STORED
from studies.analysis.animation import frames_of
from studies.analysis.progress import progress_bar
from studies.store import versions, write_json

PARTS = ("anchor", "cot", "cycles", "map")
VERTICAL = "tripedal-vertical"
#: The stored figures reproduce the paper's rigid model: the pinned (bilateral, no-slip) ground,
#: named, since the robot's default ground is coulomb, on which the vertical gait has no orbit
#: (README, "The ground"). Redrawing them on a physical ground is the paper-questions issue's.
CONTACT = "pinned"
ANCHOR_KST = tuple(float(k) for k in np.linspace(5.5, 7.5, 7))   # the paper's 7 set points
COT_KST = (5.5, 6.5, 7.5)
CYCLE_KST = (5.5, 7.5)
CYCLE_HOPS = 20
ANIMATION_KST = 6.5
MAP_AXES = (("kst", (5.5, 6.5, 7.5)), ("rest_length_LB", (0.128, 0.138, 0.148)))
#: Perturbation of the orbit's section point when the transient from the start pose fails (m, m/s, rad).
CYCLE_PERTURBATION = 5e-3


def _write(path: Path, obj) -> Path:
    return write_json(path, obj)


def _provenance(part: str) -> dict:
    return {"part": part, "command": " ".join(sys.argv), "versions": versions()}


def compute_anchor(out: Path, workers: int, progress: bool) -> Path:
    from studies.jobs.anchor import anchor_study

    res = anchor_study(VERTICAL, ANCHOR_KST, out / "studies" / "anchor-vertical", ("voltage", "template"),
                       workers=workers, progress=progress, contact=CONTACT)
    return _write(out / "anchor.json", {**res, "provenance": _provenance("anchor")})


def compute_cot(out: Path, workers: int, progress: bool) -> Path:
    from studies.jobs.cot import cot_study

    # the orbits' cross-checks are carried by the anchor branch; here Newton + exact Jacobian only
    res = cot_study(COT_KST, out / "studies" / "cot", workers=workers, progress=progress, check=False,
                    contact=CONTACT)
    res.pop("branches", None)   # the rows and ratios carry what the figures need
    return _write(out / "cot.json", {**res, "provenance": _provenance("cot")})


def _com_series(h, traj, p) -> dict:
    import pinocchio as pin

    data = h.pin_model.createData()
    marker = h.pin_model.getFrameId("height_marker")
    t, z, vz, zm = [], [], [], []
    for seg in traj.segments:
        for ti, x in zip(seg.t, seg.x):
            q = np.array(x[: h.nq]); q[3:7] /= np.linalg.norm(q[3:7])
            v = np.array(x[h.nq:])
            pin.centerOfMass(h.pin_model, data, q, v)
            pin.framesForwardKinematics(h.pin_model, data, q)
            # stored to 1e-6 (s, m, m/s): a figure's resolution, a third of the file
            t.append(round(float(ti), 6)); z.append(round(float(data.com[0][2]), 6))
            vz.append(round(float(data.vcom[0][2]), 6)); zm.append(round(float(data.oMf[marker].translation[2]), 6))
    return {"t": t, "com_height": z, "com_vertical_velocity": vz, "marker_height": zm}


def compute_cycles(out: Path, workers: int, progress: bool) -> Path:
    import casadi as ca

    from robots.minitaur.hybrid import hybrid_of
    from robots.registry import get_model
    from stability import SimulationError, first_return, simulate
    from studies.jobs.sweep import load_sweep

    model = get_model("minitaur", gait=VERTICAL, calibration="voltage", contact=CONTACT)
    h, sec = hybrid_of(model), model.section
    zs, ps = ca.SX.sym("z", sec.nz), ca.SX.sym("p", model.system.np)
    lift = ca.Function("lift", [zs, ps], [sec.lift(zs, ps)])
    orbits = {}
    anchor_dir = out / "studies" / "anchor-vertical" / "robot-voltage"
    if (anchor_dir / "spectra.jsonl").exists():
        for rec in (r["spectrum"] or {} for r in load_sweep(anchor_dir)[1]):
            if rec.get("converged"):
                orbits[round(float(rec["values"]["kst"]), 9)] = [rec["section"][n] for n in sec.coordinate_names]
    cycles = []
    for kst in CYCLE_KST:
        params = model.resolve({"kst": kst})
        p = model.vector(params)
        entry = {"kst": kst, "hops": CYCLE_HOPS}
        starts = [("start pose (the paper's trial)", model.start_point(params))]
        if round(kst, 9) in orbits:
            z = np.array(orbits[round(kst, 9)])
            rng = np.random.default_rng(1)
            starts.append((f"the orbit perturbed by {CYCLE_PERTURBATION:g} (max abs, section units)",
                           z + CYCLE_PERTURBATION * rng.uniform(-1, 1, z.size)))
        for label, z0 in starts:
            x0 = np.asarray(lift(z0, p)).reshape(-1)
            try:
                traj = simulate(model.system, x0, p, sec.mode, t_max=model.max_period * CYCLE_HOPS,
                                stop_at=(sec.mode, sec.guard), stop_count=CYCLE_HOPS, start_guard=sec.guard,
                                dense_points=25)
            except SimulationError as exc:
                entry.setdefault("attempts", []).append({"start": label, "error": f"{type(exc).__name__}: {exc}"})
                continue
            if traj.status != "stopped":
                entry.setdefault("attempts", []).append({"start": label, "error": traj.reason or traj.status})
                continue
            entry.update(start=label, **_com_series(h, traj, p))
            break
        cycles.append(entry)
    animation = None
    if round(ANIMATION_KST, 9) in orbits:
        params = model.resolve({"kst": ANIMATION_KST})
        traj = first_return(model.system, sec, np.array(orbits[round(ANIMATION_KST, 9)]), model.vector(params),
                            t_max=model.max_period, dense_points=25)
        animation = {"kst": ANIMATION_KST, "t": [float(t) for s in traj.segments for t in s.t],
                     "q": [[float(v) for v in x[: h.nq]] for s in traj.segments for x in s.x]}
    return _write(out / "cycles.json", {"cycles": cycles, "animation": animation, "provenance": _provenance("cycles")})


def compute_map(out: Path, workers: int, progress: bool) -> Path:
    from studies.jobs.sweep import load_sweep, run_sweep

    d = out / "studies" / "map-vertical"
    # Newton with the exact Jacobian at every point, without the per-point cross-checks (finite
    # differences, saltation: 2/3 of a point's cost); the anchor study's branch carries them
    run_sweep("minitaur", [(n, list(v)) for n, v in MAP_AXES], {}, d, workers=workers, progress=progress,
              model_options={"gait": VERTICAL, "calibration": "voltage", "contact": CONTACT}, check=False)
    records = [r["spectrum"] or {} for r in load_sweep(d)[1]]
    rows = [{"values": r["values"], "converged": r.get("converged"), "max_abs_multiplier": r.get("max_abs_multiplier"),
             "stable": r.get("stable"), "apex_height": r.get("apex_height"), "error": r.get("error"),
             "start": r.get("start")} for r in records]
    return _write(out / "map.json", {"axes": {n: list(v) for n, v in MAP_AXES}, "gait": VERTICAL,
                                     "calibration": "voltage", "rows": rows, "provenance": _provenance("map")})


# ============================================================================ the template figures
# Their data are computed here (fixed points by studies.jobs.orbit, affine fits by
# studies.analysis.fits) and drawn by paper_figures.kt1 / paper_figures.limit_cycles.

#: Bumped whenever the content of a template figure's data file changes meaning; a file with
#: another version is recomputed (studies.jobs.figures).
DATA_VERSION = 1


def metadata(model_name: str) -> dict:
    return {"model": model_name, "data_version": DATA_VERSION, "versions": versions(),
            "generator": "studies.jobs.figures"}


# ----------------------------------------------------------------------------- kt1

#: c for fig:kt1: Table "Model Parameters", footnote ("increased to 11.9").
C_KT1 = 11.9
#: A leg force below -PULL_TOLERANCE N counts as "the ground must pull" (the
#: literal-form orbits touch down and lift off with zero force, ~1e-9 N).
PULL_TOLERANCE = 1e-6
#: Height of the small hop used to estimate where the orbit stops existing (m).
EXISTENCE_PROBE_HOP = 1e-5
#: Samples per segment of the dense orbit the physical flags are read from.
DENSE_POINTS = 400


def kt1_inputs(points: int = 25, kt_range=(1.0, 8.0)) -> dict:
    from paper_figures.kt1 import SERIES
    from robots.registry import get_model

    model = get_model("hopper")
    base = model.resolve({"kt": 1.0, "c": C_KT1})
    base.pop("kt")
    base.pop("stance_gravity")
    return {"kt_min": float(kt_range[0]), "kt_max": float(kt_range[1]), "points": int(points),
            "parameters": base, "stance_gravity": [s["stance_gravity"] for s in SERIES],
            "pull_tolerance": PULL_TOLERANCE, "dense_points": DENSE_POINTS,
            "existence_probe_hop": EXISTENCE_PROBE_HOP}


def orbit_point(model, params: dict, guess=None) -> dict:
    """One fixed point of fig:kt1: the numbers the figure needs, or ``exists: False`` with the reason.

    Physical flags (from the fixed-point orbit sampled densely): ``unphysical`` when the mass
    would reach the ground (chi <= -rho), ``ground_must_pull`` when the leg force drops below
    -PULL_TOLERANCE (the AD input jumps at touchdown and liftoff)."""
    from stability import NoFixedPoint, SimulationError, first_return
    from studies.jobs.orbit import find_orbit

    rec: dict = {"kt": float(params["kt"])}
    try:
        fp = find_orbit(model, params, guess=guess)
    except (NoFixedPoint, SimulationError) as exc:
        rec.update(exists=False, reason=str(exc))
        return rec
    p = model.vector(params)
    dense = first_return(model.system, model.section, fp.z, p, t_max=model.max_period,
                         dense_points=DENSE_POINTS)
    diag = model.diagnostics(dense, params)
    chi = float(fp.z[0])
    lift = [e for e in fp.orbit.events if e.guard == "liftoff"]
    stance = [d for tr, d in zip(fp.sequence, fp.durations) if tr.mode == "stance"]
    rec.update(
        exists=True,
        chi_star=chi,
        apex_height=model.apex_height(fp.z, params),
        liftoff_speed=math.sqrt(2.0 * params["gravity"] * max(chi, 0.0)),
        liftoff_speed_simulated=float(lift[0].state_before[1]) if lift else None,
        multipliers=[m.as_dict() for m in fp.multipliers],
        max_abs_multiplier=fp.max_abs_multiplier,
        stable=fp.stable,
        period=fp.period,
        stance_duration=float(sum(stance)),
        max_compression=float(diag["max_compression"]),
        min_mass_height=float(diag["min_mass_height"]),
        min_leg_force=float(diag["min_leg_force"]),
        unphysical=bool(diag["unphysical"]),
        ground_must_pull=bool(diag["min_leg_force"] < -PULL_TOLERANCE),
        jacobian_fd_max_rel_err=fp.checks.get("jacobian_fd_max_rel_err"),
        residual=fp.residual,
    )
    return rec


def closed_form_literal(params: dict) -> dict:
    """Fixed point of the literal form (no stance gravity): on the circle |x| = mu k_t / (c omega)
    the AD term cancels the damping, so v_lo = mu k_t / c and chi* = v_lo^2 / (2 gamma)."""
    mu, c, k, g = params["mass"], params["c"], params["k"], params["gravity"]
    v = mu * params["kt"] / c
    omega = math.sqrt(k / mu)
    return {"liftoff_speed": v, "chi_star": v**2 / (2 * g), "max_compression": v / omega,
            "period": math.pi / omega + 2 * v / g}


def _bisect(f, lo, hi, tol=1e-4, max_iter=40):
    """A root of f between lo (f < 0) and hi (f >= 0)."""
    for _ in range(max_iter):
        if hi - lo <= tol:
            break
        mid = 0.5 * (lo + hi)
        if f(mid) < 0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _unphysical_threshold(model, base, rows):
    """k_t at which the orbit's lowest mass height reaches the ground (bisection), or None."""
    ok = [r for r in rows if r["exists"]]
    for a, b in zip(ok, ok[1:]):
        if not a["unphysical"] and b["unphysical"]:
            def f(kt, guess=[a["chi_star"]]):
                rec = orbit_point(model, {**base, "kt": kt}, guess=[guess[0]])
                if not rec["exists"]:
                    raise RuntimeError(f"orbit lost at kt = {kt} while bisecting: {rec['reason']}")
                guess[0] = rec["chi_star"]
                return rec["max_compression"] - base["rest_length"]
            return _bisect(f, a["kt"], b["kt"])
    return None


def _existence_threshold(model, base, rows, probe=EXISTENCE_PROBE_HOP):
    """Estimate of the smallest k_t with an orbit: hops of EXISTENCE_PROBE_HOP grow (bisection)."""
    from stability import SimulationError, simulated_map

    for a, b in zip(rows, rows[1:]):
        if not a["exists"] and b["exists"]:
            z0 = probe

            def growth(kt):
                p = model.vector({**base, "kt": kt})
                try:
                    return float(simulated_map(model.system, model.section, [z0], p,
                                               t_max=model.max_period)[0][0]) - z0
                except SimulationError:   # the hop never lifts off again: it died out
                    return -1.0
            return _bisect(growth, a["kt"], b["kt"], tol=1e-3)
    return None


def compute_kt1(inputs: dict, progress: bool = True) -> dict:
    """fig:kt1's data: the AD hopper's fixed point over k_t, with and without stance gravity,
    affine fits of the apex height and the liftoff speed (see :mod:`paper_figures.kt1`)."""
    from paper_figures.kt1 import SERIES, summarize
    from robots.registry import get_model
    from studies.analysis.fits import affine_fit

    model = get_model("hopper")
    kts = np.linspace(inputs["kt_min"], inputs["kt_max"], inputs["points"])
    out: dict = {"meta": metadata(model.name), "series": {}}
    bar = progress_bar(total=len(kts) * len(SERIES), desc="kt1 fixed points", enabled=progress, leave=False)
    for s in SERIES:
        base = {**inputs["parameters"], "stance_gravity": s["stance_gravity"]}
        rows = []
        guess = None
        prev = None
        # descending: each point warm-starts the next; where the branch ends (small k_t) Newton
        # falls back to find_orbit's scan, which then records why there is no orbit.
        for kt in kts[::-1]:
            if prev is not None:
                guess = [max(prev["chi_star"] * (kt / prev["kt"]) ** 2, 1e-3)]
            rec = orbit_point(model, {**base, "kt": float(kt)}, guess=guess)
            if rec["exists"]:
                prev = rec
            if s["stance_gravity"] == 0.0 and rec["exists"]:
                cf = closed_form_literal({**base, "kt": float(kt)})
                rec["closed_form"] = cf
                rec["closed_form_rel_err"] = abs(rec["chi_star"] - cf["chi_star"]) / cf["chi_star"]
            rows.append(rec)
            bar.update(1)
            bar.set_postfix_str(f"{s['key']} kt={kt:.2f}")
        rows = rows[::-1]
        ok = [r for r in rows if r["exists"]]
        phys = [r for r in ok if not r["unphysical"]]
        kt_ok = np.array([r["kt"] for r in ok])
        h = np.array([r["apex_height"] for r in ok])
        v = np.array([r["liftoff_speed"] for r in ok])
        fits = {
            "apex_height": affine_fit(kt_ok, h),
            "liftoff_speed": affine_fit(kt_ok, v),
            "apex_height_physical_only": affine_fit([r["kt"] for r in phys], [r["apex_height"] for r in phys]),
            "liftoff_speed_physical_only": affine_fit([r["kt"] for r in phys], [r["liftoff_speed"] for r in phys]),
            # chi* against kt^2 (a + b kt^2): the literal form's exact law
            "chi_star_vs_kt_squared": affine_fit(kt_ok**2, h - base["rest_length"]),
        }
        series = {
            "stance_gravity": s["stance_gravity"],
            "label": s["label"],
            "points": rows,
            "fits": fits,
            "unphysical_above_kt": _unphysical_threshold(model, base, rows),
            "orbit_exists_above_kt": _existence_threshold(model, base, rows, inputs["existence_probe_hop"]),
            "ground_must_pull_everywhere": bool(ok) and all(r["ground_must_pull"] for r in ok),
            "min_leg_force_range": [min((r["min_leg_force"] for r in ok), default=None),
                                    max((r["min_leg_force"] for r in ok), default=None)],
        }
        if s["stance_gravity"] == 0.0 and ok:
            series["closed_form_max_rel_err"] = max(r["closed_form_rel_err"] for r in ok)
        out["series"][s["key"]] = series
    bar.close()
    out["summary"] = summarize(out)
    return out


# ----------------------------------------------------------------------------- subim1, subim3

#: samples per segment: the fixed-point orbit, and the (long) transient
ORBIT_POINTS = 300
TRANSIENT_POINTS = 40
#: the transient is "converged" once |z_n - z*| is below this fraction of z*
CONVERGED = 0.01


def limit_cycle_inputs(name: str, hops: int = 150) -> dict:
    from paper_figures.limit_cycles import FIGURES
    from robots.registry import get_model
    from robots.templates.hopper import START_HEIGHT

    model = get_model("hopper")
    params = model.resolve({"kt": FIGURES[name]["kt"]})   # Table defaults: c = 3.2, stance gravity on
    return {"name": name, "parameters": params, "start_height": START_HEIGHT, "hops": int(hops),
            "orbit_points": ORBIT_POINTS, "transient_points": TRANSIENT_POINTS}


def _guess(params) -> list[float]:
    """The literal form's exact apex chi* = (mu k_t / c)^2 / (2 gamma): a good Newton start."""
    return [(params["mass"] * params["kt"] / params["c"]) ** 2 / (2 * params["gravity"])]


def fixed_point_summary(model, params) -> tuple[dict, object]:
    from stability import first_return
    from studies.jobs.orbit import find_orbit

    fp = find_orbit(model, params, guess=_guess(params))
    p = model.vector(params)
    dense = first_return(model.system, model.section, fp.z, p, t_max=model.max_period,
                         dense_points=ORBIT_POINTS)
    diag = model.diagnostics(dense, params)
    rec = {
        "chi_star": float(fp.z[0]),
        "apex_height": model.apex_height(fp.z, params),
        "multipliers": [m.as_dict() for m in fp.multipliers],
        "max_abs_multiplier": fp.max_abs_multiplier,
        "stable": fp.stable,
        "period": fp.period,
        "segment_durations": [float(d) for d in fp.durations],
        "mode_sequence": fp.sequence.as_list(),
        "max_compression": float(diag["max_compression"]),
        "compression_over_rest_length": float(diag["max_compression"] / params["rest_length"]),
        "min_mass_height": float(diag["min_mass_height"]),
        "min_leg_force": float(diag["min_leg_force"]),
        "unphysical": bool(diag["unphysical"]),
        "ground_must_pull": bool(diag["min_leg_force"] < -1e-6),
        "liftoff_speed": math.sqrt(2 * params["gravity"] * max(float(fp.z[0]), 0.0)),
        "checks": fp.checks,
    }
    return rec, dense


def _segments(traj, omega) -> list[dict]:
    return [{"mode": s.mode, "t": s.t, "chi": s.x[:, 0], "x2": s.x[:, 1] / omega} for s in traj.segments]


def compute_limit_cycle(inputs: dict, progress: bool = True) -> dict:
    """fig:subim1 / fig:subim3's data: the fixed-point orbit at the figure's k_t (and the literal
    form's), and the transient from the Table's initial height (see :mod:`paper_figures.limit_cycles`)."""
    from paper_figures.limit_cycles import FIGURES
    from robots.registry import get_model
    from stability import simulate

    model = get_model("hopper")
    params = dict(inputs["parameters"])
    omega = math.sqrt(params["k"] / params["mass"])
    rho = params["rest_length"]
    bar = progress_bar(total=3, desc=f"{inputs['name']} (k_t = {params['kt']:g})", enabled=progress, leave=False)

    fp, dense = fixed_point_summary(model, params)
    bar.update(1)
    literal_params = {**params, "stance_gravity": 0.0}
    literal, _ = fixed_point_summary(model, literal_params)
    mu, c, g = params["mass"], params["c"], params["gravity"]
    literal["closed_form_chi_star"] = (mu * params["kt"] / c) ** 2 / (2 * g)
    literal["closed_form_max_compression"] = mu * params["kt"] / (c * omega)
    bar.update(1)

    hops = inputs["hops"]
    chi0 = inputs["start_height"] - rho
    traj = simulate(model.system, [chi0, 0.0], model.vector(params), "flight",
                    t_max=1.3 * hops * fp["period"] + 20.0, stop_at=("flight", "apex"), stop_count=hops,
                    start_guard="apex", max_events=4 * hops + 20, dense_points=inputs["transient_points"])
    bar.update(1)
    bar.close()
    apexes = [chi0] + [float(e.state_before[0]) for e in traj.events if e.guard == "apex"]
    err = np.abs(np.array(apexes) - fp["chi_star"])
    converged = next((n for n, e in enumerate(err) if e < CONVERGED * fp["chi_star"]), None)
    # the rate of the simulated convergence over its last stretch vs the Floquet multiplier
    tail = [n for n in range(len(err) - 1) if err[n] < 0.05 * fp["chi_star"] and err[n + 1] > 1e-9]
    rate = float(np.exp(np.mean(np.log(err[1:][tail] / err[:-1][tail])))) if len(tail) >= 3 else None
    events = [{"t": e.time, "guard": e.guard, "chi": float(e.state_before[0]),
               "x2": float(e.state_before[1]) / omega} for e in traj.events]
    return {
        "meta": metadata(model.name),
        "paper_figure": FIGURES[inputs["name"]]["label"],
        "omega": omega,
        "fixed_point": fp,
        "literal_form_fixed_point": literal,
        "orbit": _segments(dense, omega),
        "transient": {
            "status": traj.status, "reason": traj.reason, "start_chi": chi0,
            "segments": _segments(traj, omega),
            "events": events,
            "apex_chi": apexes,
            "hops_to_1_percent": converged,
            "final_apex_error": float(err[-1]),
            "convergence_rate_simulated": rate,
        },
    }


# ============================================================================ the robot figures' drawings

def robot_info_data(inputs: dict, progress: bool = True) -> dict:
    """The robot description the report's static re-balancing claim is decided from."""
    from studies.jobs.info import robot_info

    return {"meta": metadata("minitaur"), "info": robot_info(inputs["gait"])}


def animation_frames(inputs: dict, progress: bool = True) -> dict:
    """The animation's frames: the stored orbit samples (cycles.json) resampled at ``fps`` in
    simulated time, each drawn by the model's skeleton (Pinocchio kinematics: named polylines of
    world points)."""
    from robots.registry import get_model

    a = inputs["samples"]
    model = get_model("minitaur", gait=VERTICAL, calibration="voltage", contact=CONTACT)
    times, qs = np.asarray(a["t"], dtype=float), np.asarray(a["q"], dtype=float)
    fps = inputs["fps"]
    frame_times, frames = frames_of(times, qs, model.skeleton, fps)
    # NaN rows (breaks between the trunk's edges) are stored as None (JSON has no NaN)
    return {"meta": metadata(model.name), "kst": a.get("kst"), "fps": fps, "ground_tol": inputs["ground_tol"],
            "frame_times": frame_times, "frames": frames}


COMPUTE = {"anchor": compute_anchor, "cot": compute_cot, "cycles": compute_cycles, "map": compute_map}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m studies.jobs.paper_data", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(STORED), help=f"output folder (default {STORED})")
    ap.add_argument("--only", nargs="+", choices=PARTS, help="only these parts (cycles needs anchor's orbits)")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for part in args.only or PARTS:
        print(f"paper_data: {part} ...", file=sys.stderr, flush=True)
        path = COMPUTE[part](out, args.workers, not args.quiet)
        print(f"paper_data: wrote {path}", file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
