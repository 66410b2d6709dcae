"""The crosscheck job: the robot hopped by tripedal and by an independent engine, hop by hop.

Tripedal's side is :func:`studies.jobs.simulate.run_simulation` (the model's hybrid system:
``contact = pinned``, rigid bilateral no-slip toes and plastic impacts, the controller's stance
set the contact set; ``contact = compliant``, the one-sided Hunt-Crossley ground with regularised
Coulomb friction of robots.minitaur.ground, the controller's stance sensed from leg compression).
MuJoCo's is :func:`robots.minitaur.mujoco_sim.simulate_mujoco` (the exported MJCF, soft
unilateral frictional contact, the same controller and the same stance rule as the model's:
by contact for pinned, by sensed compression with the same ``stance_compression`` for compliant,
reported as ``controller_stance_rule``). Both start from the same state, the model's start point
lifted by its section, and both count hops from apex to apex of the whole-robot CoM in flight
(no toe on the ground, no leg in stance; the start is an apex).

Per hop both give: the CoM apex height [m], the hop period [s] (apex to apex), the trunk's mean
fore-aft speed over the hop [m/s] (its origin's displacement along the start heading / period),
roll, pitch and yaw at the apex [rad] (ZYX), the touchdown order (first toe touchdown of each leg
in the hop; legs whose first touchdowns fall within ``SIMULTANEOUS_S`` are one group), the number
of toe touchdowns (contact onsets, re-contacts included: tripedal's ``touchdown_<leg>`` events,
MuJoCo's new toe-floor contacts) and of the controller's stance entries (pinned: tripedal's
touchdowns; compliant: its ``stance_<leg>`` events). Falls are each side's failure (tripedal's
failure guard, MuJoCo's same conditions on its state), with the hop they end and the trunk's
roll, pitch and yaw then.

The comparison is over the hops both reached, and over the last half of them ("settled": the
start transient left out): max |apex height difference| [m], max |period difference| / tripedal's
period, max |fore-aft speed difference| [m/s], max |angle difference| [rad], touchdown orders
that agree. ``target`` is the issue's: settled apex heights within 5 mm and periods within 3 %.
"""
from __future__ import annotations

import dataclasses
import math
import time
from typing import Mapping

import numpy as np

from robots.minitaur.diagnostics import rpy
from robots.minitaur.modes import mode_sets
from robots.model import Model

ENGINES = ("mujoco",)
#: Touchdowns closer than this [s] are one simultaneous group (tripedal's simultaneous events share
#: a time; MuJoCo's happen at one step).
SIMULTANEOUS_S = 1e-9
TARGET_APEX_HEIGHT_M = 0.005
TARGET_PERIOD_REL = 0.03
NOTES = {
    "pinned": "tripedal: stance toes pinned (no slip, bilateral: the ground may pull), plastic impacts, exact "
              "events; the controller's stance set is the contact set",
    "compliant": "tripedal: one-sided Hunt-Crossley ground (ground_stiffness, ground_damping), regularised "
                 "Coulomb friction (slip_speed), no impacts, exact events; the controller's stance is sensed "
                 "(compression rho - r >= stance_compression on, r back at rho while extending off)",
    "coulomb": "tripedal: rigid one-sided toes, Coulomb friction mu, frictional plastic impacts, the stick/slip/leave "
               "set solved at every event (robots.minitaur.coulomb); the controller's stance is sensed "
               "(compression rho - r >= stance_compression on, r back at rho while extending off)",
    "contact": "mujoco: soft unilateral contact (solref/solimp), elliptic friction cone of the stated mu, toe spheres "
               "that roll; the controller's stance switch follows MuJoCo's contacts (a toe the controller pulls up "
               "lifts off and lands again)",
    "compression": "mujoco: soft unilateral contact (solref/solimp), elliptic friction cone of the stated mu, toe "
                   "spheres that roll; the controller's stance switch is tripedal's sensed compression rule with "
                   "the same stance_compression, the contact flag is not read",
}


class CrosscheckError(ValueError):
    """A bad crosscheck request (engine, hops, an engine setting); the message names it and its value."""


def run_crosscheck(model: Model, params: Mapping[str, float], hops: int, engine: str = "mujoco",
                   **mujoco_settings) -> dict:
    """Hop the robot ``hops`` apexes with tripedal and with ``engine`` and compare hop by hop.

    ``mujoco_settings``: fields of :class:`robots.minitaur.mujoco_sim.MujocoSettings`
    (``timestep_s``, ``solref``, ``solimp``, ``toe_radius_m``, ``friction``); the friction
    coefficient defaults to the model's ``friction`` parameter if it has one, else 0.8.
    """
    if engine not in ENGINES:
        raise CrosscheckError(f"engine = {engine!r}: expected one of {', '.join(ENGINES)}")
    if isinstance(hops, bool) or not isinstance(hops, int) or hops < 1:
        raise CrosscheckError(f"hops = {hops!r} must be an integer >= 1")
    from robots.minitaur import mujoco_sim as ms
    from robots.minitaur.hybrid import hybrid_of

    h = hybrid_of(model)
    fields = {f.name for f in dataclasses.fields(ms.MujocoSettings)}
    unknown = sorted(set(mujoco_settings) - fields)
    if unknown:
        raise CrosscheckError(f"unknown MuJoCo setting(s) {unknown}; known: {sorted(fields)}")
    try:
        settings = ms.MujocoSettings(**{"friction": params.get("friction", ms.MujocoSettings.friction),
                                        **mujoco_settings})
        ms.load_model(h, settings)     # a setting the exporter or MuJoCo refuses fails before any hop
    except ValueError as exc:
        raise CrosscheckError(str(exc)) from None

    x0 = ms.lifted_start(model, params)
    started = time.perf_counter()
    tri = _tripedal(model, params, hops)
    tri_wall = time.perf_counter() - started
    mj = ms.simulate_mujoco(h, x0, params, hops, t_max=model.max_period * hops, settings=settings)
    mj_wall = mj.pop("wall_time_s")

    yaw0 = rpy(x0[3:7])[2]
    tri_hops = _hops(tri["apexes"], tri["touchdowns"], tri["stance_entries"], x0, yaw0)
    mj_hops = _hops(mj["apexes"], mj["toe_touchdowns"], mj["stance_entries"], x0, yaw0)
    n = min(len(tri_hops), len(mj_hops))
    settled = n // 2
    report = settings.report()
    result = {
        "model": model.name, "engine": engine, "options": {k: _plain(v) for k, v in model.options.items()},
        "parameters": dict(params), "hops_requested": hops, "hops_compared": n,
        "hops_reached": {"tripedal": len(tri_hops), engine: len(mj_hops)},
        **_compare(tri_hops[:n], mj_hops[:n]),
        "settled": {"hops": [settled + 1, n] if n else [], **_compare(tri_hops[settled:n], mj_hops[settled:n])},
        "controller_stance_rule": mj["controller_stance_rule"],
        **report,
        "solref_effective": [max(settings.solref[0], 2.0 * settings.timestep_s), settings.solref[1]],
        "start_state_max_abs_diff": float(np.max(np.abs(tri["x0"] - x0))),
        "falls": {"tripedal": tri["fall"], engine: mj["fall"]},
        "tripedal": {"status": tri["status"], "stopped": tri["stopped"], **tri["physics"]},
        engine: {k: mj[k] for k in ("mujoco_version", "status", "duration_s", "steps", "max_penetration_m",
                                    "max_toe_slip_m", "max_friction_ratio")},
        "per_hop": [{"hop": k + 1, "tripedal": tri_hops[k] if k < len(tri_hops) else None,
                     engine: mj_hops[k] if k < len(mj_hops) else None} for k in range(max(len(tri_hops), len(mj_hops)))],
        "notes": [NOTES[model.options.get("contact", "pinned")], NOTES[mj["controller_stance_rule"]["rule"]]],
        "runtime_s": {"tripedal": tri_wall, engine: mj_wall, "total": time.perf_counter() - started},
    }
    s = result["settled"]
    result["target"] = {
        "apex_height_m": TARGET_APEX_HEIGHT_M, "period_rel": TARGET_PERIOD_REL,
        "met": bool(n and s["apex_height_max_abs_diff_m"] <= TARGET_APEX_HEIGHT_M
                    and s["period_max_rel_diff"] <= TARGET_PERIOD_REL and n == hops),
    }
    return result


def _tripedal(model: Model, params: Mapping[str, float], hops: int) -> dict:
    """run_simulation, with the model's diagnostics hook also keeping the start state, the apex
    states and the touchdowns (run_simulation reports the apexes in section coordinates only)."""
    from studies.jobs.simulate import run_simulation

    sec, kept = model.section, {}

    def gained(e, which):      # the legs an event adds to the contact (0) or stance (1) set
        if e.next_mode is None:
            return []
        before, after = mode_sets(e.mode)[which], mode_sets(e.next_mode)[which]
        return [leg for leg in after if leg not in before]

    def diagnostics(traj, p):
        kept["x0"] = np.asarray(traj.segments[0].x[0], float)
        kept["apexes"] = [(e.time, np.asarray(e.state_before, float)) for e in traj.events
                          if (e.mode, e.guard) == (sec.mode, sec.guard)]
        kept["touchdowns"] = [{"time": e.time, "leg": leg} for e in traj.events for leg in gained(e, 0)]
        kept["stance_entries"] = [{"time": e.time, "leg": leg} for e in traj.events for leg in gained(e, 1)]
        kept["fall"] = None
        if traj.status == "failure" and traj.events:
            last = traj.events[-1]
            angles = rpy(np.asarray(last.state_before, float)[3:7])
            kept["fall"] = {"time": last.time, "reason": last.guard, "hop": len(kept["apexes"]) + 1,
                            **dict(zip(("roll_rad", "pitch_rad", "yaw_rad"), map(float, angles)))}
        return model.diagnostics(traj, p) if model.diagnostics is not None else {}

    sim = run_simulation(dataclasses.replace(model, diagnostics=diagnostics), params, hops=hops, animation=False)
    apexes = []
    for (t, x), height in zip(kept["apexes"], sim["apex_heights"]):
        roll, pitch, yaw = rpy(x[3:7])
        apexes.append({"time": t, "com_height_m": height, "trunk_x_m": float(x[0]), "trunk_y_m": float(x[1]),
                       "roll_rad": roll, "pitch_rad": pitch, "yaw_rad": yaw})
    physics = sim.get("physics") or {}
    return {"apexes": apexes, "touchdowns": kept["touchdowns"], "stance_entries": kept["stance_entries"],
            "fall": kept["fall"], "x0": kept["x0"],
            "status": sim["status"], "stopped": sim["stopped"],
            "physics": {k: physics[k] for k in ("fore_aft_speed", "yaw_drift", "friction_coefficient_needed",
                                                "min_normal_force", "ground_must_pull", "contact") if k in physics}}


def _hops(apexes: list[dict], touchdowns: list[dict], entries: list[dict], x0: np.ndarray,
          yaw0: float) -> list[dict]:
    """Per-hop facts (module docstring) from one side's apexes, toe touchdowns and stance entries."""
    out, t_prev, xy_prev = [], 0.0, np.asarray(x0[:2], float)
    heading = np.array([math.cos(yaw0), math.sin(yaw0)])
    yaw_prev = yaw0
    for k, a in enumerate(apexes):
        period = a["time"] - t_prev
        xy = np.array([a["trunk_x_m"], a["trunk_y_m"]])
        yaw = yaw_prev + math.remainder(a["yaw_rad"] - yaw_prev, 2 * math.pi)    # unwrapped
        in_hop = [td for td in touchdowns if t_prev < td["time"] <= a["time"]]
        stance_entries = sum(t_prev < e["time"] <= a["time"] for e in entries)
        out.append({"apex_time_s": a["time"], "apex_height_m": a["com_height_m"], "period_s": period,
                    "fore_aft_speed_m_s": float(heading @ (xy - xy_prev)) / period if period > 0 else 0.0,
                    "trunk_x_m": a["trunk_x_m"], "trunk_y_m": a["trunk_y_m"],
                    "roll_rad": a["roll_rad"], "pitch_rad": a["pitch_rad"], "yaw_rad": yaw,
                    "touchdown_order": _order(in_hop), "touchdowns": len(in_hop),
                    "stance_entries": stance_entries})
        t_prev, xy_prev, yaw_prev = a["time"], xy, yaw
    return out


def _order(touchdowns: list[dict]) -> list[list[str]]:
    """First touchdown of each leg, in time order, simultaneous ones grouped (legs sorted)."""
    first: dict[str, float] = {}
    for td in touchdowns:
        first.setdefault(td["leg"], td["time"])
    groups: list[list[str]] = []
    last = -math.inf
    for leg, t in sorted(first.items(), key=lambda kv: kv[1]):
        if groups and t - last <= SIMULTANEOUS_S:
            groups[-1].append(leg)
        else:
            groups.append([leg])
            last = t
    return [sorted(g) for g in groups]


def _compare(a: list[dict], b: list[dict]) -> dict:
    """Differences of two sides' hops (same length); None where there is no hop."""
    if not a:
        return {"apex_height_max_abs_diff_m": None, "period_max_rel_diff": None,
                "fore_aft_speed_max_abs_diff_m_s": None, "roll_max_abs_diff_rad": None,
                "pitch_max_abs_diff_rad": None, "yaw_max_abs_diff_rad": None, "touchdown_order_agrees": 0,
                "mean": None}

    def col(side, key):
        return np.array([hop[key] for hop in side])

    def worst(key):
        return float(np.max(np.abs(col(b, key) - col(a, key))))

    return {
        "apex_height_max_abs_diff_m": worst("apex_height_m"),
        "period_max_rel_diff": float(np.max(np.abs(col(b, "period_s") - col(a, "period_s")) / col(a, "period_s"))),
        "fore_aft_speed_max_abs_diff_m_s": worst("fore_aft_speed_m_s"),
        "roll_max_abs_diff_rad": worst("roll_rad"), "pitch_max_abs_diff_rad": worst("pitch_rad"),
        "yaw_max_abs_diff_rad": worst("yaw_rad"),
        "touchdown_order_agrees": sum(x["touchdown_order"] == y["touchdown_order"] for x, y in zip(a, b)),
        "mean": {key: {"tripedal": float(np.mean(col(a, key))), "engine": float(np.mean(col(b, key)))}
                 for key in ("apex_height_m", "period_s", "fore_aft_speed_m_s")},
    }


def _plain(value):
    return value if value is None or isinstance(value, (str, bool, int, float)) else str(value)


def format_crosscheck(result: dict) -> str:
    """The human summary: settings, the differences (all hops, settled), the target, one line per hop."""
    e = result["engine"]
    opts = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in result["options"].items() if v is not None)
    lines = [
        f"{result['model']} ({opts}): tripedal vs {e}, {result['hops_compared']} of {result['hops_requested']} hops "
        f"compared (reached: tripedal {result['hops_reached']['tripedal']}, {e} {result['hops_reached'][e]})",
        f"  {e}: timestep {result['timestep_s']:g} s, solref {_v(result['solref'])} (effective "
        f"{_v(result['solref_effective'])}), solimp {_v(result['solimp'])}, toe radius {result['toe_radius_m']:g} m, "
        f"friction {result['friction']:g}, cone {result['cone']}, condim {result['condim']}",
        f"  {e} controller stance: {_rule_text(result['controller_stance_rule'])}",
    ]
    for label, part in (("all hops", result), (f"settled (hops {'-'.join(map(str, result['settled']['hops']))})",
                                               result["settled"])):
        if part["apex_height_max_abs_diff_m"] is None:
            lines.append(f"  {label}: no hop to compare")
            continue
        mean = part["mean"]
        lines.append(
            f"  {label}: apex height max |diff| {1e3 * part['apex_height_max_abs_diff_m']:.2f} mm (mean "
            f"{mean['apex_height_m']['tripedal']:.4f} vs {mean['apex_height_m']['engine']:.4f} m), period max rel diff "
            f"{100 * part['period_max_rel_diff']:.1f} % (mean {mean['period_s']['tripedal']:.4f} vs "
            f"{mean['period_s']['engine']:.4f} s), fore-aft speed max |diff| {part['fore_aft_speed_max_abs_diff_m_s']:.3f} m/s, "
            f"roll/pitch/yaw max |diff| {math.degrees(part['roll_max_abs_diff_rad']):.1f}/"
            f"{math.degrees(part['pitch_max_abs_diff_rad']):.1f}/{math.degrees(part['yaw_max_abs_diff_rad']):.1f} deg, "
            f"touchdown order agrees in {part['touchdown_order_agrees']}")
    t = result["target"]
    lines.append(f"  target (settled apex within {1e3 * t['apex_height_m']:g} mm, period within "
                 f"{100 * t['period_rel']:g} %): {'met' if t['met'] else 'NOT met'}")
    falls = result["falls"]
    lines.append(f"  falls: tripedal {_fall(falls['tripedal'])}, {e} {_fall(falls[e])}")
    m, tr = result[e], result["tripedal"]
    f_min = tr.get("min_normal_force", (tr.get("contact") or {}).get("min_normal_force_N"))
    lines.append(f"  {e}: max penetration {1e3 * m['max_penetration_m']:.2f} mm, max toe slip per contact "
                 f"{1e3 * m['max_toe_slip_m']:.2f} mm, max friction ratio {m['max_friction_ratio']:.2f}; tripedal: "
                 f"friction needed {tr.get('friction_coefficient_needed', float('nan')):.2f}, min normal force "
                 f"{f_min if f_min is not None else float('nan'):.1f} N")
    lines.append(f"  {'hop':>3s}  {'apex tri':>9s} {'apex ' + e:>11s}  {'T tri':>7s} {'T ' + e:>9s}  "
                 f"{'vx tri':>7s} {'vx ' + e:>9s}  {'roll/pitch tri':>14s} {e:>11s} [deg]  "
                 f"touchdowns (toe/stance) tri | {e}")
    for row in result["per_hop"]:
        a, b = row["tripedal"], row[e]
        cells = []
        for key, fmt in (("apex_height_m", "{:9.4f}"), ("period_s", "{:7.4f}"), ("fore_aft_speed_m_s", "{:7.3f}")):
            cells.append(fmt.format(a[key]) if a else " " * len(fmt.format(0.0)))
            cells.append((" " * 2 + fmt.format(b[key])) if b else " " * (2 + len(fmt.format(0.0))))
        angles = [_angles_text(a).rjust(14), _angles_text(b).rjust(11)]
        order = f"{_order_text(a)} | {_order_text(b)}"
        lines.append(f"  {row['hop']:3d}  {cells[0]} {cells[1]}  {cells[2]} {cells[3]}  {cells[4]} {cells[5]}  "
                     f"{angles[0]} {angles[1]}        {order}")
    r = result["runtime_s"]
    lines.append(f"  runtime: tripedal {r['tripedal']:.1f} s, {e} {r[e]:.1f} s")
    return "\n".join(lines)


def _v(values) -> str:
    return "(" + ", ".join(f"{x:g}" for x in values) + ")"


def _fall(fall) -> str:
    if fall is None:
        return "none"
    text = f"{fall['reason']} at {fall['time']:.3f} s"
    if "hop" in fall:
        text += (f" (hop {fall['hop']}, roll/pitch/yaw {math.degrees(fall['roll_rad']):.1f}/"
                 f"{math.degrees(fall['pitch_rad']):.1f}/{math.degrees(fall['yaw_rad']):.1f} deg)")
    return text


def _rule_text(rule: dict) -> str:
    return f"{rule['rule']} (enter: {rule['enter']}; leave: {rule['leave']})"


def _angles_text(hop) -> str:
    return "-" if hop is None else f"{math.degrees(hop['roll_rad']):.1f}/{math.degrees(hop['pitch_rad']):.1f}"


def _order_text(hop) -> str:
    if hop is None:
        return "-"
    return (" > ".join("=".join(g) for g in hop["touchdown_order"]) or "none") + \
        f" ({hop['touchdowns']}/{hop['stance_entries']})"
