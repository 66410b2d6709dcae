"""The info job: what the Minitaur model is, and whether a gait's pose stands."""
from __future__ import annotations

import pinocchio as pin

from robots.minitaur.gaits import DEFAULT, load_gait
from robots.minitaur.pinocchio_model import active_legs, build_model
from robots.minitaur.parameters import load_parameters
from robots.minitaur.statics import resting_height, start_procedure


def robot_info(gait_name: str = "tripedal-vertical", missing_leg=DEFAULT, com_offset: float = 0.0) -> dict:
    """Mass, resting heights, leg geometry and the start procedure's static margins (``com_offset``:
    the model option's, m; robots.minitaur.hybrid.with_com_offset)."""
    from robots.minitaur.hybrid import with_com_offset

    params = with_com_offset(load_parameters(), com_offset) if com_offset else load_parameters()
    gait = load_gait(gait_name, missing_leg)
    model = build_model(params, gait.missing_leg)
    four = build_model(params, None)
    steps = start_procedure(model, params, gait)
    rest = resting_height(four, params, params.resting_limb_length_m)
    rest_three = resting_height(model, params, params.resting_limb_length_m)
    return {
        "model": "minitaur",
        "gait": gait.name,
        "gait_file": str(gait.source),
        "missing_leg": gait.missing_leg,
        "active_legs": list(active_legs(model)),
        "mass_kg": float(pin.computeTotalMass(model)),
        "com_offset_m": float(com_offset),
        "paper_mass_kg": params.total_mass_kg,
        "resting_height": {
            "extension_m": params.resting_limb_length_m,
            "marker_height_m": rest["marker_height_m"],
            "paper_resting_height_m": params.resting_height_m,
            "hip_height_m": rest["hip_height_m"],
            "com_height_m_four_legs": rest["com_height_m"],
            "com_height_m_missing_leg_retracted": rest_three["com_height_m"],
            "note": "the marker is placed so that it is at 0.247 m at rest with 0.18 m legs "
                    "(paper footnote): a calibration, not a test",
        },
        "leg_geometry": {
            "upper_link_m": params.upper_link_length_m,
            "lower_link_m": params.lower_link_length_m,
            "extension_range_m": [params.min_extension_m, params.max_extension_m],
            "hip_x_m": params.hip_x_m,
            "hip_y_m": params.hip_y_m,
            "angle_convention": "theta about the body's -y axis, > 0 swings the toe forward",
        },
        "gait_table": {
            "kst_default": gait.kst,
            "software_spring": gait.software_spring,
            "software_damping": gait.software_damping,
            "rest_length_m": dict(gait.rest_length_m),
            "touchdown_angle_rad": dict(gait.touchdown_angle_rad),
            "liftoff_angle_rad": dict(gait.liftoff_angle_rad),
        },
        "start_procedure": [
            {"step": s["step"], "description": s["description"], "stance_legs": list(s["stance_legs"]),
             "support_margin_m": float(s["margin_m"]), "statically_stable": bool(s["statically_stable"]),
             "trunk_height_m": float(s["pose"].trunk_height_m), "roll_rad": float(s["pose"].roll_rad),
             "pitch_rad": float(s["pose"].pitch_rad),
             **({"liftoff_pose_margin_m": float(s["liftoff_margin_m"])} if "liftoff_margin_m" in s else {})}
            for s in steps
        ],
        "static_stability_margin_m": float(steps[-1]["margin_m"]),
    }


def format_info(info: dict) -> str:
    r = info["resting_height"]
    lines = [
        f"minitaur, gait {info['gait']} ({info['gait_file']})",
        f"  missing leg        : {info['missing_leg'] or 'none'}; hopping legs {', '.join(info['active_legs'])}",
        f"  mass               : {info['mass_kg']:.4f} kg (paper {info['paper_mass_kg']} kg)"
        + (f"; centre of mass moved {1e3 * info['com_offset_m']:+.1f} mm forward (--com-offset)"
           if info.get("com_offset_m") else ""),
        f"  at rest, legs {r['extension_m']} m : marker {r['marker_height_m']:.4f} m (paper {r['paper_resting_height_m']} m), "
        f"hips {r['hip_height_m']:.4f} m, CoM {r['com_height_m_four_legs']:.4f} m "
        f"({r['com_height_m_missing_leg_retracted']:.4f} m with the missing leg retracted)",
        f"  legs               : 5-bar {info['leg_geometry']['upper_link_m']} / {info['leg_geometry']['lower_link_m']} m, "
        f"extension {info['leg_geometry']['extension_range_m'][0]:.2f}-{info['leg_geometry']['extension_range_m'][1]:.2f} m; "
        f"{info['leg_geometry']['angle_convention']}",
        "  start procedure (CoM projection vs support polygon):",
    ]
    for s in info["start_procedure"]:
        verdict = "stable" if s["statically_stable"] else "NOT stable"
        lines.append(f"    {s['step']:<28s} margin {1e3 * s['support_margin_m']:+7.2f} mm  {verdict}  ({s['description']})")
    lines.append(f"  static stability margin of the gait's pose: {1e3 * info['static_stability_margin_m']:+.2f} mm")
    return "\n".join(lines)


#: the four missing-leg choices the which-leg table compares (the gait's tables mirrored by the
#: gait files' symmetry rule, robots.minitaur.gaits.map_to_missing_leg)
WHICH_LEGS = ("LF", "LB", "RF", "RB")


def which_leg_table(gait_name: str, offsets_m) -> list[dict]:
    """For each missing leg and each CoM offset (m, ``--com-offset``'s): the static margins of the
    gait's quasi-static touchdown and liftoff poses and of the step that retracts the leg from
    four-legged standing (the statics of issue 14's "which leg to lose"; the dynamic comparison
    needs orbits). With the mass symmetric left-right, LF and RF (LB and RB) are mirror images at
    every offset, and a front leg at X is a rear leg at -X (the fore-aft mirror); the table shows
    all four so that this can be seen."""
    rows = []
    for leg in WHICH_LEGS:
        for x in offsets_m:
            info = robot_info(gait_name, leg, float(x))
            last = info["start_procedure"][-1]
            rows.append({"missing_leg": leg, "com_offset_m": float(x),
                         "retract_margin_m": info["start_procedure"][1]["support_margin_m"],
                         "touchdown_margin_m": last["support_margin_m"],
                         "liftoff_margin_m": last.get("liftoff_pose_margin_m")})
    return rows


def format_which_leg(gait_name: str, rows: list[dict]) -> str:
    lines = [f"minitaur, gait {gait_name} mirrored to each missing leg: static margins (mm; > 0 stands) "
             f"against the CoM offset (mm, + forward)",
             f"  {'missing':<8} {'offset':>7} {'retract':>9} {'touchdown':>10} {'liftoff':>9}"]
    for r in rows:
        lift = "" if r["liftoff_margin_m"] is None else f"{1e3 * r['liftoff_margin_m']:+9.2f}"
        lines.append(f"  {r['missing_leg']:<8} {1e3 * r['com_offset_m']:+7.1f} {1e3 * r['retract_margin_m']:+9.2f} "
                     f"{1e3 * r['touchdown_margin_m']:+10.2f} {lift}")
    return "\n".join(lines)
