"""The figures job (studies.jobs.figures) and paper_figures' template figures: files written,
data cross-checked, redraw without recompute.

Runs ``generate`` once (module fixture) on a reduced grid: 3 k_t points in
[2, 6] for kt1 (an orbit exists everywhere there, so no slow scans) and 8
hops of transient for subim1/subim3.
"""
from __future__ import annotations

import json
import math

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest

import paper_figures
from paper_figures import kt1, limit_cycles
from robots.registry import get_model
from studies.jobs import figures as figures_job
from studies.jobs import paper_data
from studies.jobs.orbit import find_orbit

QUICK = dict(kt_points=3, kt_range=(2.0, 6.0), hops=8)
#: the template figures, computed here; the robot's are drawn from stored studies
#: (tests/test_robot_figures.py)
TEMPLATE_FIGURES = [kt1.NAME, *limit_cycles.FIGURES]


@pytest.fixture(scope="module")
def figures(tmp_path_factory):
    out = tmp_path_factory.mktemp("figures")
    paths = figures_job.generate(out, only=TEMPLATE_FIGURES, progress=False, **QUICK)
    return out, paths


def _data(out, name):
    return json.loads((out / "data" / f"{name}.json").read_text())


def test_png_and_pdf_for_every_figure(figures):
    out, paths = figures
    for name in TEMPLATE_FIGURES:
        for ext in ("png", "pdf"):
            f = out / f"{name}.{ext}"
            assert f in paths and f.exists() and f.stat().st_size > 10_000, f
        assert (out / "data" / f"{name}.json").exists()
    assert (out / "report.md").exists()
    assert (out / "kt1.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "kt1.pdf").read_bytes()[:5] == b"%PDF-"


def test_kt1_points_agree_with_independent_find_orbit(figures):
    out, _ = figures
    data = _data(out, "kt1")
    model = get_model("hopper")
    for key, sg in (("gravity_on", 1.0), ("gravity_off", 0.0)):
        rows = data["series"][key]["points"]
        for rec in (rows[0], rows[-1]):   # k_t = 2 and 6
            params = model.resolve({"kt": rec["kt"], "c": 11.9, "stance_gravity": sg})
            fp = find_orbit(model, params)
            assert rec["exists"]
            assert rec["chi_star"] == pytest.approx(float(fp.z[0]), rel=1e-8, abs=1e-10)
            assert rec["apex_height"] == pytest.approx(model.apex_height(fp.z, params), rel=1e-8)
            assert rec["max_abs_multiplier"] == pytest.approx(fp.max_abs_multiplier, rel=1e-6)
            assert rec["period"] == pytest.approx(fp.period, rel=1e-8)
            # liftoff speed from chi* vs the simulated liftoff event
            assert rec["liftoff_speed"] == pytest.approx(rec["liftoff_speed_simulated"], rel=1e-7)
    # the literal form against its closed form chi* = (mu kt / c)^2 / (2 gamma)
    for rec in data["series"]["gravity_off"]["points"]:
        cf = (6.173 * rec["kt"] / 11.9) ** 2 / (2 * 9.81)
        assert rec["chi_star"] == pytest.approx(cf, rel=1e-8)


def test_affine_fit_residuals_match_recomputation(figures):
    out, _ = figures
    data = _data(out, "kt1")
    for key, s in data["series"].items():
        ok = [r for r in s["points"] if r["exists"]]
        kt = np.array([r["kt"] for r in ok])
        for coord in ("apex_height", "liftoff_speed"):
            y = np.array([r[coord] for r in ok])
            A = np.vstack([np.ones_like(kt), kt]).T
            (a, b), *_ = np.linalg.lstsq(A, y, rcond=None)
            r = y - (a + b * kt)
            fit = s["fits"][coord]
            assert fit["a"] == pytest.approx(a, abs=1e-9)
            assert fit["b"] == pytest.approx(b, rel=1e-9)
            assert fit["max_abs_residual"] == pytest.approx(np.abs(r).max(), rel=1e-6, abs=1e-12)
            assert fit["rms_residual"] == pytest.approx(math.sqrt(np.mean(r**2)), rel=1e-6, abs=1e-12)
    # what the figure says: literal form affine in the liftoff speed, not in the apex height
    summ = data["summary"]["gravity_off"]
    assert summ["liftoff_speed"] == "affine" and summ["apex_height"] == "not affine"


def test_kt1_flags_unphysical_above_threshold(figures):
    out, _ = figures
    data = _data(out, "kt1")
    for key, s in data["series"].items():
        k_u = s["unphysical_above_kt"]
        assert k_u is not None and 2.0 < k_u < 6.0
        for r in s["points"]:
            assert r["unphysical"] == (r["kt"] > k_u)
    # literal form: max compression mu kt/(c omega) = rho at kt = rho c omega / mu
    k_cf = 0.18 * 11.9 * math.sqrt(1500 / 6.173) / 6.173
    assert data["series"]["gravity_off"]["unphysical_above_kt"] == pytest.approx(k_cf, abs=2e-4)


def test_limit_cycle_data(figures):
    out, _ = figures
    model = get_model("hopper")
    for name, spec in limit_cycles.FIGURES.items():
        d = _data(out, name)
        fp = d["fixed_point"]
        params = model.resolve({"kt": spec["kt"]})
        ref = find_orbit(model, params, guess=[fp["chi_star"] * 1.05])
        assert fp["chi_star"] == pytest.approx(float(ref.z[0]), rel=1e-8)
        assert fp["max_abs_multiplier"] == pytest.approx(ref.max_abs_multiplier, rel=1e-6)
        assert fp["unphysical"] and fp["max_compression"] > params["rest_length"]
        tr = d["transient"]
        assert tr["status"] == "stopped" and len(tr["apex_chi"]) == QUICK["hops"] + 1
        assert tr["apex_chi"][0] == pytest.approx(0.28 - 0.18)


def test_unknown_figure_name_is_a_clear_error(tmp_path):
    with pytest.raises(ValueError) as exc:
        figures_job.generate(tmp_path, only=["kt1", "nosuch"], progress=False)
    msg = str(exc.value)
    assert "nosuch" in msg and all(n in msg for n in paper_figures.FIGURES)
    assert not (tmp_path / "kt1.png").exists()


def test_redraw_from_data_does_not_recompute(figures, monkeypatch):
    out, _ = figures
    before = {n: (out / "data" / f"{n}.json").read_text() for n in TEMPLATE_FIGURES}
    (out / "kt1.png").unlink()

    def boom(*a, **k):
        raise AssertionError("recomputed although the stored data match")

    monkeypatch.setattr(paper_data, "compute_kt1", boom)
    monkeypatch.setattr(paper_data, "compute_limit_cycle", boom)
    paths = figures_job.generate(out, only=TEMPLATE_FIGURES, progress=False, **QUICK)
    assert (out / "kt1.png").exists() and out / "kt1.png" in paths
    for n, text in before.items():
        assert (out / "data" / f"{n}.json").read_text() == text

    # other inputs, or recompute=True, do recompute
    calls = []
    monkeypatch.setattr(paper_data, "compute_limit_cycle", lambda inputs, progress=True: calls.append(inputs) or boom())
    with pytest.raises(AssertionError):
        figures_job.generate(out, only=["subim1"], progress=False, recompute=True, hops=QUICK["hops"])
    with pytest.raises(AssertionError):
        figures_job.generate(out, only=["subim1"], progress=False, hops=QUICK["hops"] + 1)
    assert len(calls) == 2


def test_tripedal_figures_end_to_end_then_resumed(tmp_path, capsys, monkeypatch):
    """``tripedal figures --out DIR`` at its defaults (the full k_t grid, 150 hops of transient, the
    shipped robot studies): exit 0, every figure as PNG and PDF (the animation as a GIF) and the
    report, each file printed. Run again into the same folder with every computation forbidden
    (the kt1 orbits, the limit cycles, the animation's frames, the robot description): it draws
    every figure again from its stored data, which it leaves byte for byte unchanged (the resume
    of a figures run). About 40 s."""
    from studies.cli import main

    out = tmp_path / "figs"
    assert main(["figures", "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out.split()
    for name in paper_figures.FIGURES:
        files = [out / f"{name}.gif"] if name == "animation" else [out / f"{name}.png", out / f"{name}.pdf"]
        for f in files:
            assert f.stat().st_size > 0 and str(f) in printed, f
    assert (out / "report.md").exists() and str(out / "report.md") in printed
    data = {p.name: p.read_bytes() for p in (out / "data").glob("*.json")}
    assert set(data) == {"kt1.json", "subim1.json", "subim3.json", "animation.json", "robot_info.json"}
    for f in out.glob("*.png"):
        f.unlink()

    def boom(*a, **k):
        raise AssertionError("a resumed figures run computed again")
    for fn in ("compute_kt1", "compute_limit_cycle", "animation_frames", "robot_info_data"):
        monkeypatch.setattr(paper_data, fn, boom)
    assert main(["figures", "--out", str(out), "--quiet"]) == 0
    assert "robot info not computed" not in capsys.readouterr().err
    assert all((out / f"{n}.png").exists() for n in paper_figures.FIGURES if n != "animation")
    assert {p.name: p.read_bytes() for p in (out / "data").glob("*.json")} == data
