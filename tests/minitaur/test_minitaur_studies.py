"""The robot studies end to end (slow: a robot orbit takes minutes; run with ``pytest -m slow``).

* the anchoring test at one gain: its robot orbit is the fixed-point job's, its verdict is
  built from the criteria, the sampled period's energy closes (net joint work = impact
  losses on a periodic orbit), and orbit, spectrum, energetics and verdict equal the shipped
  study's (``paper_figures/stored/anchor.json``) at that gain;
* the cost of transport of the quadrupedal fore-aft orbit: the appendix's heat formula
  (squared mean currents) is below the true Joule heat (Jensen), the energy closes, and its
  row equals the shipped study's (``paper_figures/stored/cot.json``) at that gain;
* a point of the shipped stability map (``paper_figures/stored/map.json``) solved again;
* ``tripedal anchor`` and ``tripedal cot`` from the command line at one gain, then resumed
  (every robot orbit solve forbidden the second time: the same results from the stored orbits).

The cycles study (``paper_figures/stored/cycles.json``) is cheap to recompute and is checked in
the default suite (``test_stored_studies.py``).
"""
import json
import math
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow


def test_anchor_study_at_one_gain(tmp_path):
    from studies.jobs.anchor import anchor_study, format_anchor

    res = anchor_study("tripedal-vertical", [6.5], tmp_path, ("voltage",), check=False, contact="pinned")
    e = res["calibrations"]["voltage"]
    robot = e["robot"][0]
    assert robot["converged"] and robot["stable"]
    assert robot["apex_height"] == pytest.approx(0.1874, abs=5e-4)          # README / issue 4 closing note
    assert abs(robot["multipliers"][0]["re"] - (-0.6625)) < 1e-3
    en = robot["energetics"]
    assert en["net_joint_work_per_hop_J"] == pytest.approx(en["impact_loss_per_hop_J"], rel=1e-3)
    point = e["points"][0]
    assert point["verdict"] in ("anchored", "not anchored") and set(point["failed"]) <= set(point["criteria"])
    assert 0.0 <= point["projection_distance"] < 10.0
    assert "k_st = 6.5" in format_anchor(res)
    # the shipped study (paper_figures/stored/anchor.json) at the same gain, recomputed: its robot
    # orbit, spectrum, energetics and verdict are what the code gives today (issue 15 item 3)
    stored = json.loads((Path(__file__).resolve().parents[2] / "paper_figures" / "stored" / "anchor.json").read_text())
    i = stored["kst"].index(6.5)
    old = stored["calibrations"]["voltage"]["robot"][i]
    assert old["mode_sequence"] == robot["mode_sequence"]
    assert robot["apex_height"] == pytest.approx(old["apex_height"], abs=1e-9)
    assert robot["period"] == pytest.approx(old["period"], abs=1e-9)
    for now, then in zip(robot["multipliers"], old["multipliers"]):
        assert complex(now["re"], now["im"]) == pytest.approx(complex(then["re"], then["im"]), abs=1e-7)
    for key in ("net_joint_work_per_hop_J", "impact_loss_per_hop_J", "joule_power_W", "fore_aft_speed_m_s"):
        assert en[key] == pytest.approx(old["energetics"][key], rel=1e-6, abs=1e-12), key
    old_point = stored["calibrations"]["voltage"]["points"][i]
    assert point["verdict"] == old_point["verdict"] and point["failed"] == old_point["failed"]
    assert point["projection_distance"] == pytest.approx(old_point["projection_distance"], rel=1e-6)


def test_quadrupedal_fore_aft_cost_of_transport(tmp_path):
    from studies.jobs.robot_branch import robot_branch

    rows = robot_branch("quadrupedal-fore-aft", "voltage", [6.5], tmp_path, check=False, contact="pinned")
    r = rows[0]
    assert r["converged"], r.get("error")
    en = r["energetics"]
    assert en["fore_aft_speed_m_s"] > 0.02 and math.isfinite(en["sigma_paper"]) and en["sigma_physical"] > 0
    assert en["paper_heat_power_W"] < en["joule_power_W"]          # mean(I)^2 <= mean(I^2), motor by motor
    assert en["net_joint_work_per_hop_J"] == pytest.approx(en["impact_loss_per_hop_J"], rel=1e-3)
    # the shipped cot study (paper_figures/stored/cot.json) at the same gain, recomputed
    stored = json.loads((Path(__file__).resolve().parents[2] / "paper_figures" / "stored" / "cot.json").read_text())
    old = next(row for row in stored["rows"] if row["gait"] == "quadrupedal-fore-aft" and row["kst"] == 6.5)
    assert r["stable"] == old["stable"] and r["max_abs_multiplier"] == pytest.approx(old["max_abs_multiplier"], abs=1e-7)
    assert r["period"] == pytest.approx(old["period"], abs=1e-9)
    for key in ("fore_aft_speed_m_s", "sigma_paper", "sigma_physical", "joule_power_W", "paper_heat_power_W",
                "positive_mechanical_power_W"):
        assert en[key] == pytest.approx(old[key], rel=1e-6), key


def test_a_point_of_the_shipped_stability_map_recomputed():
    """``paper_figures/stored/map.json`` (the k_st x rest_length_LB map of the vertical gait): its
    point k_st = 6.5, rho_LB = 0.128 m solved again, seeded as the map seeds it (warm, from its
    neighbour rho_LB = 0.138 m: from the start pose the settling run at 0.128 m chatters, 840
    events by t = 0.749 s, a named failure): the same orbit, apex to 1e-9 m and max |multiplier|
    to 1e-7. 12 min in the VM under load (two robot orbits)."""
    from robots.registry import get_model
    from studies.jobs.orbit import find_orbit
    from studies.jobs.paper_data import CONTACT, VERTICAL

    stored = json.loads((Path(__file__).resolve().parents[2] / "paper_figures" / "stored" / "map.json").read_text())
    old = next(row for row in stored["rows"] if row["values"] == {"kst": 6.5, "rest_length_LB": 0.128})
    model = get_model("minitaur", gait=VERTICAL, calibration="voltage", contact=CONTACT)
    neighbour = find_orbit(model, model.resolve({"kst": 6.5, "rest_length_LB": 0.138}), check=False)
    params = model.resolve({"kst": 6.5, "rest_length_LB": 0.128})
    fp = find_orbit(model, params, neighbour.z, check=False)
    assert fp.stable == old["stable"]
    assert model.apex_height(fp.z, params) == pytest.approx(old["apex_height"], abs=1e-9)
    assert max(m.modulus for m in fp.multipliers) == pytest.approx(old["max_abs_multiplier"], abs=1e-7)



def _no_orbit_solves(monkeypatch):
    """Make any robot orbit solve of a sweep fail the test (a resumed study must reuse its own)."""
    import studies.jobs.sweep as sweep_module

    def refuse(*args, **kwargs):
        raise AssertionError("a resumed study solved a robot orbit again")
    monkeypatch.setattr(sweep_module, "find_orbit", refuse)


def test_anchor_and_cot_from_the_command_line_on_one_gain_then_resumed(tmp_path, monkeypatch, capsys):
    """``tripedal anchor`` and ``tripedal cot`` end to end at k_st = 6.5 (pinned, the voltage
    calibration): exit 0, the JSON result and its figures written, the anchor's robot orbit the
    shipped study's; then both run again into the same folders, with every robot orbit solve
    forbidden, and give the same results from the stored orbits (resume)."""
    from studies.cli import main

    stored = json.loads((Path(__file__).resolve().parents[2] / "paper_figures" / "stored" / "anchor.json").read_text())
    old = stored["calibrations"]["voltage"]["robot"][stored["kst"].index(6.5)]
    anchor = ["anchor", "--gait", "tripedal-vertical", "--contact", "pinned", "--vary", "kst=6.5:6.5:1",
              "--calibration", "voltage", "--out", str(tmp_path / "anchor"), "--quiet", "--json"]
    cot = ["cot", "--contact", "pinned", "--vary", "kst=6.5:6.5:1", "--out", str(tmp_path / "cot"), "--quiet", "--json"]
    results = {}
    for run in ("first", "resumed"):
        if run == "resumed":
            _no_orbit_solves(monkeypatch)
        for name, argv in (("anchor", anchor), ("cot", cot)):
            assert main(argv) == 0
            out = capsys.readouterr().out
            results[(name, run)] = json.loads(out)
            assert (tmp_path / name / f"{name}.json").exists()
    robot = results[("anchor", "first")]["calibrations"]["voltage"]["robot"][0]
    assert robot["converged"] and robot["mode_sequence"] == old["mode_sequence"]
    assert robot["apex_height"] == pytest.approx(old["apex_height"], abs=1e-9)
    assert (tmp_path / "anchor" / "anchor.png").stat().st_size > 0
    for name in ("anchor", "cot"):
        first, again = results[(name, "first")], results[(name, "resumed")]
        assert _without_timings(first) == _without_timings(again), name


def _without_timings(obj):
    """A study's JSON with its wall-clock fields removed (they differ between runs)."""
    if isinstance(obj, dict):
        return {k: _without_timings(v) for k, v in obj.items() if "seconds" not in k and "timing" not in k
                and k not in ("elapsed_s", "wall_s")}
    if isinstance(obj, list):
        return [_without_timings(v) for v in obj]
    return obj
