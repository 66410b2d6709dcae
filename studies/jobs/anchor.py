"""The anchoring test: do the three legs anchor the actively damped (AD) monopod template?

The paper hypothesises (Sec. III-A) that the coordinated three-leg controller of eq.
``closed_loop_robot`` anchors the AD template of eq. ``closed_loop`` - the robot's pronk is
the template's limit cycle on an attracting invariant manifold.  This module turns that into
numbers, per gain k_st and per force calibration:

1. **The template at matched parameters** (:func:`matched_template`), built from the gait's
   k_ss, beta_s, mu_r and rest lengths as the calibration transmits them to the ground:

   * ``template`` calibration (F_j = mu_r u_j / n): the virtual leg is exactly the template
     with k = k_ss, c = 2 beta_s sqrt(k_ss mu_r), k_t = k_st, mass mu_r;
   * ``voltage`` calibration (u_j is an SDK command): linearised at stall and unsaturated
     (:func:`robots.minitaur.actuators.linearised_leg_force`), n legs give a force
     n G u - n b chi' [N], so k = n G omega_ss^2, c = n G 2 beta_s omega_ss + n b,
     k_t = n G k_st / mu_r.  The currents on the orbit pass the table's first segment, so this
     template is an upper bound on the force: say so, do not tune it.

   A gait whose name says "vertical" gets the AD hopper (stance gravity on, rest length = mean
   of the legs'); any other gait the AD monopod stepping at the legs' mean touchdown angle.
   The paper's own comparison is "the literal template": k_t = k_st, the template calibration's
   parameters, whatever the robot's calibration; its slope is reported beside the others.

2. **Apex height vs gain** for the robot (CoM apex) and the template: affine fits of both,
   and the slope ratio (robot / template, both per unit k_st).

3. **The spectrum:** the template's multiplier(s), the nearest robot multiplier to each, and
   whether that one is the robot's slowest (largest modulus) - every other robot mode faster
   is what an attracting invariant manifold needs.

4. **The projection:** the robot's stance arc in the AD law's own plane, x1 = chi_bar - rho_bar,
   x2 = chi_bar'/omega_ss (averages over the active legs), vs the template's stance arc in the
   same plane (x1 = leg deflection, x2 = its rate / omega_ss), both resampled on the normalised
   stance phase s in [0, 1] (first touchdown to last liftoff); the normalised distance is
   RMS |robot - template| / RMS |template|.

5. **Trunk pitch and roll amplitudes** (peak to peak over the orbit): the virtual monopod has none.

A verdict per gain: ``anchored`` when every criterion (:data:`CRITERIA`) holds; otherwise the
criteria that fail are named.  No criterion is relaxed to make a verdict come out.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from robots.minitaur.hybrid import hybrid_of
from robots.model import Model
from robots.registry import get_model
from stability import first_return
from studies.analysis.fits import affine_fit
from studies.analysis.robot_cycle import resample_arc
from studies.jobs.orbit import find_orbit
from studies.jobs.robot_branch import branch_model, ground_record, robot_branch
from studies.store import json_safe, versions

#: The thresholds of a verdict (documented choices, the same for every gait and calibration).
CRITERIA = {
    "multiplier_match_abs": 0.1,        # |lambda_robot - lambda_template| for the template's slowest
    "projection_distance_max": 0.25,    # normalised stance-arc distance
    "tilt_amplitude_max_rad": math.radians(5.0),   # pitch and roll, peak to peak
    "slope_ratio_range": (0.5, 2.0),    # robot / template apex slope, over the whole branch
}
#: Samples per segment of the template's cycle.
TEMPLATE_POINTS = 400


# -- the matched template -----------------------------------------------------------------------

def matched_template(h, params: Mapping[str, float], calibration: str, *, literal: bool = False) -> dict:
    """The template model's name, its fixed parameters and the map k_st -> k_t (a factor).

    ``h`` is the robot (:func:`robots.minitaur.hybrid.hybrid_of` of its Model): its legs, gait and
    physical parameters.

    ``literal=True`` gives the paper's comparison (template calibration's parameters, k_t = k_st)
    whatever ``calibration`` is.
    """
    legs = tuple(h.legs)
    n = len(legs)
    mu = float(params["robot_mass"])
    kss, beta = float(params["software_spring"]), float(params["software_damping"])
    omega = math.sqrt(kss / mu)
    rho = float(np.mean([params[f"rest_length_{l}"] for l in legs]))
    theta = float(np.mean([params[f"touchdown_angle_{l}"] for l in legs]))
    vertical = "vertical" in str(getattr(h.gait, "name", ""))
    if calibration == "template" or literal:
        k, c, factor = kss, 2.0 * beta * math.sqrt(kss * mu), 1.0
        how = "template calibration: k = k_ss, c = 2 beta_s sqrt(k_ss mu_r), k_t = k_st"
    elif calibration == "voltage":
        from robots.minitaur.actuators import actuator_from_parameters, linearised_leg_force

        gain, damping = linearised_leg_force(actuator_from_parameters(h.params), h.params, rho)
        k = n * gain * omega**2
        c = n * gain * 2.0 * beta * omega + n * damping
        factor = n * gain / mu
        how = (f"voltage calibration linearised at stall, unsaturated: {n} legs x {gain:.3g} N per unit u, "
               f"back-EMF {damping:.3g} N s/m per leg at rho_bar = {rho:.4g} m (an upper bound on the force)")
    else:
        raise ValueError(f"calibration = {calibration!r} must be 'template' or 'voltage'")
    fixed = {"c": c, "k": k, "mass": mu, "rest_length": rho}
    if vertical:
        name = "hopper"
        fixed["stance_gravity"] = 1.0
    else:
        name = "monopod"
        fixed["touchdown_angle"] = theta
    return {"template": name, "fixed": fixed, "kt_per_kst": factor, "omega_ss": omega, "rho_bar": rho,
            "how": how, "literal": bool(literal or calibration == "template")}


# -- stance arcs in the AD law's plane ------------------------------------------------------------

def template_arc(model: Model, params: Mapping[str, float], z, omega_ss: float) -> np.ndarray:
    """The template's stance arc (x1, x2 = rate/omega_ss) on the normalised stance phase."""
    traj = first_return(model.system, model.section, np.asarray(z, float), model.vector(params),
                        t_max=model.max_period, dense_points=TEMPLATE_POINTS)
    seg = next(s for s in traj.segments if s.mode == "stance")
    x1, rate = model.leg_deflection(seg.x, params)
    return resample_arc(seg.t, x1, rate / omega_ss)


def arc_distance(robot: np.ndarray, template: np.ndarray) -> float:
    """RMS |robot - template| / RMS |template| over the normalised stance phase."""
    scale = math.sqrt(float(np.mean(np.sum(template**2, axis=1))))
    return math.sqrt(float(np.mean(np.sum((robot - template) ** 2, axis=1)))) / scale


# -- the template branch -------------------------------------------------------------------------

def template_branch(match: dict, kst_values: Sequence[float]) -> list[dict]:
    """The matched template's orbit at k_t = kt_per_kst * k_st for every k_st (failures recorded)."""
    model = get_model(match["template"])
    out, previous = [], None
    for kst in kst_values:
        kt = match["kt_per_kst"] * float(kst)
        params = model.resolve({**match["fixed"], "kt": kt})
        try:
            fp = find_orbit(model, params, guess=previous, check=False)
        except Exception as exc:   # noqa: BLE001 - a gain without an orbit is a result
            out.append({"kst": float(kst), "kt": kt, "converged": False, "error": f"{type(exc).__name__}: {exc}"})
            continue
        previous = fp.z
        arc = template_arc(model, params, fp.z, match["omega_ss"])
        out.append({"kst": float(kst), "kt": kt, "converged": True, "apex_height": model.apex_height(fp.z, params),
                    "section": fp.section_dict, "period": fp.period,
                    "multipliers": [m.as_dict() for m in fp.multipliers], "stable": bool(fp.stable),
                    "arc": arc.tolist()})
    return out


# -- verdicts -----------------------------------------------------------------------------------

def _complex(m) -> complex:
    """A multiplier as stored ({re, im, ...}) or already a number."""
    return complex(m["re"], m["im"]) if isinstance(m, Mapping) else complex(m)


def spectrum_comparison(robot_mults: Sequence[Mapping], template_mults: Sequence[Mapping]) -> dict:
    """Template multipliers vs the robot's (impact zeros excluded)."""
    robot = [_complex(m) for m in robot_mults if not m.get("impact_zero")]
    templ = sorted((_complex(m) for m in template_mults), key=abs, reverse=True)
    slowest_robot = max(robot, key=abs)
    pairs = []
    for lam in templ:
        near = min(robot, key=lambda r: abs(r - lam))
        pairs.append({"template": lam, "robot_nearest": near, "abs_diff": abs(near - lam)})
    lead = pairs[0]
    others = sorted((abs(r) for r in robot if r != lead["robot_nearest"]), reverse=True)
    return {"pairs": pairs, "robot_slowest": slowest_robot, "template_slowest": lead["template"],
            "matched_is_slowest": lead["robot_nearest"] == slowest_robot,
            "next_robot_modulus": others[0] if others else None}


def verdict(point: dict) -> dict:
    """The criteria at one gain, each with its value, threshold and pass/fail."""
    if not point.get("robot_converged"):
        return {"verdict": "no robot orbit", "criteria": {}, "failed": ["robot orbit"]}
    if not point.get("template_converged"):
        return {"verdict": "no template orbit", "criteria": {}, "failed": ["template orbit"]}
    spec = point["spectrum"]
    lead = spec["pairs"][0]
    c = {
        "robot_stable": {"value": point["robot_max_abs_multiplier"], "threshold": "< 1",
                         "pass": point["robot_max_abs_multiplier"] < 1.0},
        "template_stable": {"value": abs(spec["template_slowest"]), "threshold": "< 1",
                            "pass": abs(spec["template_slowest"]) < 1.0},
        "template_multiplier_present": {"value": lead["abs_diff"], "threshold": CRITERIA["multiplier_match_abs"],
                                        "pass": lead["abs_diff"] <= CRITERIA["multiplier_match_abs"]},
        "template_multiplier_slowest": {"value": abs(spec["robot_slowest"]), "threshold": "the matched one",
                                        "pass": bool(spec["matched_is_slowest"])},
        "projection_distance": {"value": point["projection_distance"],
                                "threshold": CRITERIA["projection_distance_max"],
                                "pass": point["projection_distance"] <= CRITERIA["projection_distance_max"]},
        "pitch_amplitude": {"value": point["pitch_amplitude_rad"], "threshold": CRITERIA["tilt_amplitude_max_rad"],
                            "pass": point["pitch_amplitude_rad"] <= CRITERIA["tilt_amplitude_max_rad"]},
        "roll_amplitude": {"value": point["roll_amplitude_rad"], "threshold": CRITERIA["tilt_amplitude_max_rad"],
                           "pass": point["roll_amplitude_rad"] <= CRITERIA["tilt_amplitude_max_rad"]},
    }
    failed = [k for k, v in c.items() if not v["pass"]]
    return {"verdict": "anchored" if not failed else "not anchored", "criteria": c, "failed": failed}


# -- the study ----------------------------------------------------------------------------------

DEFAULT_KST = (5.5, 6.0, 6.5, 7.0, 7.5)


def _compare(robot_row: dict, template_row: dict) -> dict:
    point = {"kst": robot_row["kst"], "robot_converged": robot_row["converged"],
             "template_converged": template_row.get("converged", False)}
    if not robot_row["converged"]:
        point["robot_error"] = robot_row.get("error")
    if not point["template_converged"]:
        point["template_error"] = template_row.get("error")
    if point["robot_converged"] and point["template_converged"]:
        point.update({
            "spectrum": spectrum_comparison(robot_row["multipliers"], template_row["multipliers"]),
            "robot_max_abs_multiplier": robot_row["max_abs_multiplier"],
            "projection_distance": arc_distance(np.asarray(robot_row["arc"]), np.asarray(template_row["arc"])),
            "pitch_amplitude_rad": robot_row["pitch_amplitude_rad"],
            "roll_amplitude_rad": robot_row["roll_amplitude_rad"],
            "robot_apex_height": robot_row["apex_height"], "template_apex_height": template_row["apex_height"],
            "robot_period": robot_row["period"], "template_period": template_row["period"],
        })
    point.update(verdict(point))
    return point


def _slopes(robot_rows, template_rows, factor) -> dict:
    r = [(x["kst"], x["apex_height"]) for x in robot_rows if x["converged"]]
    t = [(x["kst"], x["apex_height"]) for x in template_rows if x.get("converged")]
    fr = affine_fit(*zip(*r)) if len(r) >= 2 else None
    ft = affine_fit(*zip(*t)) if len(t) >= 2 else None
    out = {"robot_fit_vs_kst": fr, "template_fit_vs_kst": ft, "kt_per_kst": factor}
    if fr and ft and ft["b"]:
        out["slope_ratio_robot_over_template"] = fr["b"] / ft["b"]
        lo, hi = CRITERIA["slope_ratio_range"]
        out["slope_ratio_within"] = [lo, hi]
        out["slope_ratio_pass"] = bool(lo <= out["slope_ratio_robot_over_template"] <= hi)
    return out


def anchor_study(gait: str, kst_values: Sequence[float] = DEFAULT_KST, out_dir="anchor",
                 calibrations: Sequence[str] = ("voltage", "template"), *, workers: int = 1,
                 progress: bool = False, check: bool = True, contact: str | None = None,
                 fixed: Mapping[str, float] | None = None) -> dict:
    """The anchoring test of ``gait`` at every k_st and calibration; a JSON-safe dict.

    Robot orbits are computed (or resumed) by :func:`studies.analysis.robot_branch.robot_branch` into
    ``out_dir/robot-<calibration>``; the template's are cheap and recomputed. ``contact``: the
    robot's ground (None: its default); ``fixed``: parameters held at a value (e.g. friction).
    """

    out_dir = Path(out_dir)
    kst_values = [float(k) for k in kst_values]
    fixed = dict(fixed or {})
    result = {"gait": gait, "kst": kst_values, "contact": ground_record(gait, calibrations[0], contact, fixed),
              "fixed": fixed, "criteria": CRITERIA, "calibrations": {}, "versions": versions()}
    for cal in calibrations:
        robot = branch_model(gait, cal, contact)
        params = robot.resolve(fixed)
        rows = robot_branch(gait, cal, kst_values, out_dir / f"robot-{cal}", workers=workers, progress=progress,
                            check=check, contact=contact, fixed=fixed)
        match = matched_template(hybrid_of(robot), params, cal)
        tmpl = template_branch(match, kst_values)
        entry = {"robot": rows, "template_match": match, "template": tmpl,
                 "points": [_compare(r, t) for r, t in zip(rows, tmpl)],
                 "apex_vs_gain": _slopes(rows, tmpl, match["kt_per_kst"])}
        if not match["literal"]:
            literal = matched_template(hybrid_of(robot), params, cal, literal=True)
            lt = template_branch(literal, kst_values)
            entry["literal_template_match"] = literal
            entry["literal_template"] = lt
            entry["apex_vs_gain_literal"] = _slopes(rows, lt, 1.0)
        verdicts = [p["verdict"] for p in entry["points"]]
        entry["summary"] = {
            "anchored_at": [p["kst"] for p in entry["points"] if p["verdict"] == "anchored"],
            "verdicts": dict(zip(map(str, kst_values), verdicts)),
            "failed_criteria": sorted({c for p in entry["points"] for c in p["failed"]}),
            "slope_ratio": entry["apex_vs_gain"].get("slope_ratio_robot_over_template"),
        }
        entry["summary"]["verdict"] = ("anchored at every gain" if all(v == "anchored" for v in verdicts) and
                                       entry["apex_vs_gain"].get("slope_ratio_pass") else
                                       "anchored at some gains" if "anchored" in verdicts else "not anchored")
        result["calibrations"][cal] = entry
    return json_safe(result)


def format_anchor(result: dict) -> str:
    """A human summary of :func:`anchor_study`'s result."""
    lines = [f"anchoring test, gait {result['gait']}, k_st = {', '.join(f'{k:g}' for k in result['kst'])}"]
    for cal, e in result["calibrations"].items():
        m = e["template_match"]
        lines.append(f"\n[{cal}] template: {m['template']} with " +
                     ", ".join(f"{k} = {v:.4g}" for k, v in m["fixed"].items()) +
                     f", k_t = {m['kt_per_kst']:.4g} k_st  ({m['how']})")
        for p in e["points"]:
            head = f"  k_st = {p['kst']:<5g} {p['verdict']:<16s}"
            if p["verdict"] in ("no robot orbit", "no template orbit"):
                why = p.get("robot_error") or p.get("template_error") or ""
                lines.append(f"{head} {why[:150]}")
                continue
            s = p["spectrum"]
            lam, near = _complex(s["pairs"][0]["template"]), _complex(s["pairs"][0]["robot_nearest"])
            lines.append(f"{head} template lambda {lam.real:+.4f}{lam.imag:+.4f}j, "
                         f"robot nearest {near.real:+.4f}{near.imag:+.4f}j, "
                         f"robot slowest |{abs(_complex(s['robot_slowest'])):.4f}|; distance {p['projection_distance']:.3f}; "
                         f"pitch {math.degrees(p['pitch_amplitude_rad']):.2f} deg, "
                         f"roll {math.degrees(p['roll_amplitude_rad']):.2f} deg")
            if p["failed"]:
                lines.append(f"      fails: {', '.join(p['failed'])}")
        for key, label in (("apex_vs_gain", "matched"), ("apex_vs_gain_literal", "literal (k_t = k_st)")):
            a = e.get(key)
            if not a:
                continue
            fr, ft = a.get("robot_fit_vs_kst"), a.get("template_fit_vs_kst")
            if fr and ft:
                lines.append(f"  apex slope per unit k_st: robot {fr['b'] * 1e3:.3f} mm, template ({label}) "
                             f"{ft['b'] * 1e3:.3f} mm; ratio {a['slope_ratio_robot_over_template']:.3f}")
        lines.append(f"  verdict: {e['summary']['verdict']}")
    return "\n".join(lines)
