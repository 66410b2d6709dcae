"""``out_dir/report.md``: the model's numbers next to the paper's claims.

Built from whatever data files are in ``out_dir/data`` (a figure that was
not generated is listed as missing), so it never recomputes anything.
"""
from __future__ import annotations

import json
from pathlib import Path

from .common import data_path


def _load(out_dir: Path, name: str):
    path = data_path(out_dir, name)
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def _fit_line(fit: dict, unit: str, bunit: str) -> str:
    if not fit or fit.get("a") is None:
        return "n/a"
    return (f"a = {fit['a']:.6g} {unit}, b = {fit['b']:.6g} {bunit}; residual max {fit['max_abs_residual']:.3g} "
            f"{unit}, RMS {fit['rms_residual']:.3g} {unit} ({fit['relative_max_residual']:.2e} of the span), "
            f"n = {fit['n']}, k_t in [{fit['x_range'][0]:.3g}, {fit['x_range'][1]:.3g}]")


def kt1_section(d) -> list[str]:
    from .kt1 import affine_verdict

    if d is None:
        return ["## kt1 (fig:kt1)", "", "not generated", ""]
    p = d["inputs"]["parameters"]
    lines = ["## kt1 (fig:kt1): is the apex height affine in k_t?", "",
             "Paper (from De & Koditschek 2015): the steady-state apex height is an affine function of k_t.",
             "", f"Model: AD hopper, c = {p['c']:g} N s/m, k = {p['k']:g} N/m, mu = {p['mass']:g} kg, "
             f"rho = {p['rest_length']:g} m; k_t from {d['inputs']['kt_min']:g} to {d['inputs']['kt_max']:g} m/s^2 "
             f"({d['inputs']['points']} points).", ""]
    for key, s in d["series"].items():
        f = s["fits"]
        lines += [f"### {s['label']}", "",
                  f"- apex height rho + chi* = a + b k_t: **{affine_verdict(f['apex_height'])}** - "
                  + _fit_line(f["apex_height"], "m", "s^2"),
                  f"- liftoff speed sqrt(2 gamma chi*) = a + b k_t: **{affine_verdict(f['liftoff_speed'])}** - "
                  + _fit_line(f["liftoff_speed"], "m/s", "s"),
                  "- chi* = a + b k_t^2: " + _fit_line(f["chi_star_vs_kt_squared"], "m", "s^4/m")]
        if s.get("closed_form_max_rel_err") is not None:
            lines.append(f"- closed form chi* = (mu k_t / c)^2 / (2 gamma): max relative error "
                         f"{s['closed_form_max_rel_err']:.2e}")
        lines.append(f"- unphysical (mass reaches the ground, chi <= -rho) above k_t = "
                     + (f"{s['unphysical_above_kt']:.4f}" if s["unphysical_above_kt"] is not None else "(not in range)"))
        if s["orbit_exists_above_kt"] is not None:
            lines.append(f"- no orbit below k_t ~ {s['orbit_exists_above_kt']:.3f} (the hop dies out; "
                         f"estimate by bisection on the growth of a {d['inputs']['existence_probe_hop']:g} m hop)")
        lo, hi = s["min_leg_force_range"]
        lines.append(f"- minimum leg force over the orbits: {lo:.3g} to {hi:.3g} N"
                     + (" (the ground must pull on every orbit)" if s["ground_must_pull_everywhere"] else ""))
        lines.append("")
    return lines


def limit_cycle_section(name, d) -> list[str]:
    if d is None:
        return [f"## {name}", "", "not generated", ""]
    fp, lit, tr = d["fixed_point"], d["literal_form_fixed_point"], d["transient"]
    p = d["inputs"]["parameters"]
    lines = [f"## {name} ({d['paper_figure']}): limit cycle at k_t = {p['kt']:g} m/s^2, c = {p['c']:g} N s/m", ""]
    for label, f in (("stance gravity on (drawn)", fp), ("literal form (no stance gravity)", lit)):
        lines.append(f"- {label}: apex height {f['apex_height']:.4f} m (chi* = {f['chi_star']:.4f} m), period "
                     f"{f['period']:.4f} s, multiplier {f['max_abs_multiplier']:.5f}, max compression "
                     f"{f['max_compression']:.4f} m = {f['compression_over_rest_length']:.2f} rho, min mass height "
                     f"{f['min_mass_height']:.4f} m, min leg force {f['min_leg_force']:.3g} N"
                     + (" - UNPHYSICAL (the mass passes through the ground)" if f["unphysical"] else ""))
    lines.append(f"- literal form closed form: chi* = {lit['closed_form_chi_star']:.6f} m, max compression "
                 f"{lit['closed_form_max_compression']:.6f} m")
    lines.append(f"- transient from {d['inputs']['start_height']:g} m: {len(tr['apex_chi']) - 1} hops, within 1 % of "
                 f"the fixed point after {tr['hops_to_1_percent']} hops; simulated convergence rate "
                 + (f"{tr['convergence_rate_simulated']:.5f}" if tr["convergence_rate_simulated"] else "n/a")
                 + f" per hop vs multiplier {fp['max_abs_multiplier']:.5f}")
    lines.append("")
    return lines


def write_report(out_dir) -> Path:
    from .limit_cycles import FIGURES as LC

    out_dir = Path(out_dir)
    lines = ["# Paper figures: the model's numbers against the paper's claims", "",
             "k_t in m/s^2 as in the paper's equations; nothing rescaled. Generated by `paper_figures`.", ""]
    lines += kt1_section(_load(out_dir, "kt1"))
    for name in LC:
        lines += limit_cycle_section(name, _load(out_dir, name))
    path = out_dir / "report.md"
    path.write_text("\n".join(lines))
    return path
