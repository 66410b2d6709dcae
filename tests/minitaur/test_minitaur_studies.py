"""The robot studies end to end (slow: a robot orbit takes minutes; run with ``pytest -m slow``).

* the anchoring test at one gain: its robot orbit is the fixed-point job's, its verdict is
  built from the criteria, and the sampled period's energy closes (net joint work = impact
  losses on a periodic orbit);
* the cost of transport of the quadrupedal fore-aft orbit: the appendix's heat formula
  (squared mean currents) is below the true Joule heat (Jensen), and the energy closes.
"""
import math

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


def test_quadrupedal_fore_aft_cost_of_transport(tmp_path):
    from studies.jobs.robot_branch import robot_branch

    rows = robot_branch("quadrupedal-fore-aft", "voltage", [6.5], tmp_path, check=False, contact="pinned")
    r = rows[0]
    assert r["converged"], r.get("error")
    en = r["energetics"]
    assert en["fore_aft_speed_m_s"] > 0.02 and math.isfinite(en["sigma_paper"]) and en["sigma_physical"] > 0
    assert en["paper_heat_power_W"] < en["joule_power_W"]          # mean(I)^2 <= mean(I^2), motor by motor
    assert en["net_joint_work_per_hop_J"] == pytest.approx(en["impact_loss_per_hop_J"], rel=1e-3)
