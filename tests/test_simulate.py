"""The simulate job, called directly: one job for every model, its files from what the model declares."""
import json

import numpy as np
import pytest

from robots.registry import get_model
from studies.jobs.simulate import format_simulation, run_simulation
from studies.store import json_text


def test_hopper_writes_state_table_and_plot_no_animation(tmp_path):
    model = get_model("hopper")
    result = run_simulation(model, model.resolve({"kt": 5.5, "c": 11.9}), hops=4, out_dir=tmp_path)
    assert result["status"] == "stopped" and len(result["apex_heights"]) == 4
    # the paper's start is 0.28 m; the stable orbit at these parameters is at 0.51 m: hops climb toward it
    assert 0.28 < result["apex_heights"][0] < result["apex_heights"][-1] < 0.51
    header = (tmp_path / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert header[:2] == ["time_s", "mode"] and len(header) == 2 + model.system.nx
    assert (tmp_path / "trajectory.png").stat().st_size > 0 and not (tmp_path / "animation.gif").exists()
    text = format_simulation(result)
    assert text.splitlines()[0] == "hopper: 4 apexes, stopped: 4 apexes reached"
    assert "apex   4:" in text and "trajectory.csv" in text and "fore-aft" not in text


@pytest.fixture(scope="module")
def minitaur():
    return get_model("minitaur", gait="tripedal-vertical", calibration="voltage", contact="pinned")


def test_minitaur_voltage_pronks_and_writes_table_plot_animation(minitaur, tmp_path):
    params = minitaur.resolve({})
    result = run_simulation(minitaur, params, hops=3, out_dir=tmp_path)
    assert result["status"] == "stopped" and result["options"]["calibration"] == "voltage"
    assert result["options"]["gait"] == "tripedal-vertical"
    # the leg the robot lacks is recorded by name, not as "the gait file's" sentinel; both
    # spellings build one robot
    assert result["options"]["missing_leg"] == "RF"
    assert get_model("minitaur", missing_leg="RF", contact="pinned") is minitaur
    assert len(result["apex_heights"]) == 3 and all(0.15 < h < 0.25 for h in result["apex_heights"])
    # the generic apex height (model.apex_height of the section point) is the robot's CoM apex
    assert result["apex_heights"] == pytest.approx([a["com"] for a in result["physics"]["apex_heights"]], abs=1e-9)
    assert abs(result["physics"]["fore_aft_speed"]) < 0.1 and abs(result["physics"]["yaw_drift"]) < 0.2
    for name in ("trajectory.csv", "trajectory.png", "animation.gif"):
        assert (tmp_path / name).stat().st_size > 0
    lines = (tmp_path / "trajectory.csv").read_text().splitlines()
    header = lines[0].split(",")
    for column in ("time_s", "mode", "z_m", "roll_rad", "LF_extension_m", "RB_force_z_N", "LB_current_0_A",
                   "electrical_power_W", "joule_heat_W"):
        assert column in header
    assert "RF_extension_m" not in header                     # the missing leg has no columns
    rows = [dict(zip(header, ln.split(","))) for ln in lines[1:]]
    flight = [r for r in rows if r["mode"] == "flight"]
    assert flight and all(float(r["LF_force_z_N"]) == 0.0 for r in flight)
    json.loads(json_text(result))                             # the --json output is plain JSON
    text = format_simulation(result)
    assert text.startswith("minitaur: 3 apexes, stopped: 3 apexes reached")
    assert "calibration voltage" in text and "fore-aft speed" in text and "yaw drift" in text


def test_minitaur_skeleton_draws_trunk_legs_and_com(minitaur):
    from robots.minitaur.hybrid import hybrid_of, pose_state

    h = hybrid_of(minitaur)
    params = minitaur.resolve({})
    pts = minitaur.skeleton(pose_state(h.robot, params))
    assert set(pts) == {"trunk", "LF", "LB", "RB", "~RF", "com"}
    assert pts["com"].shape == (1, 3) and pts["trunk"].shape == (12 * 3 - 1, 3)
    # the start pose: stance toes 2 cm above the ground, the missing leg retracted above them
    for leg in ("LF", "LB", "RB"):
        assert pts[leg][-1, 2] == pytest.approx(0.02, abs=1e-6)
    assert pts["~RF"][-1, 2] > 0.03
    assert np.nanmin(pts["trunk"][:, 2]) > pts["LF"][-1, 2]


def test_minitaur_template_calibration_reports_the_failure():
    # at the paper's gains the template calibration's legs are too soft: the short leg folds
    model = get_model("minitaur", calibration="template", contact="pinned")
    result = run_simulation(model, model.resolve({}), hops=2)
    assert result["status"] == "failure" and "leg" in result["stopped"] and result["files"] == []


def test_a_run_that_ends_in_a_simulation_error_still_reports_its_hops(tmp_path):
    """A Zeno execution or a stall raises inside the engine; the run up to it (its events and
    completed segments) goes with the error, and the job reports it (status failure, the error
    named, the apexes before it, the CSV written) instead of losing it. Here the hopper's event
    cap is cut to 1 a return, so the 5-event cap of 4 hops is exceeded in the second hop."""
    from dataclasses import replace

    from stability import TooManyEvents, simulate
    hopper = get_model("hopper")
    capped = replace(hopper, solve=replace(hopper.solve, max_events_per_return=1))
    params = capped.resolve({"kt": 5.5, "c": 11.9})
    result = run_simulation(capped, params, hops=4, out_dir=tmp_path)
    assert result["status"] == "failure" and result["simulation_error"].startswith("TooManyEvents: more than")
    assert result["stopped"] == result["simulation_error"].split(": ", 1)[1]
    assert len(result["events"]) == 6 and len(result["apex_heights"]) >= 1
    full = run_simulation(hopper, params, hops=4)
    assert result["apex_heights"] == full["apex_heights"][:len(result["apex_heights"])]
    assert (tmp_path / "trajectory.csv").exists()
    # the engine's side: the error carries the trajectory so far
    x0 = np.array([0.1, 0.0])
    with pytest.raises(TooManyEvents) as err:
        simulate(hopper.system, x0, hopper.vector(params), "flight", t_max=10.0, max_events=3)
    assert err.value.trajectory.status == "failure" and len(err.value.trajectory.events) == 4
