"""The CLI contract: JSON on stdout, one-line errors on stderr, exit codes 0 / 2 / 3."""
import json
import re
import subprocess
import sys

import pytest

from studies.cli import main


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_fixed_point_json_contract(capsys):
    code, out, err = run(capsys, "fixed-point", "hopper", "--set", "kt=5.5", "--set", "c=11.9", "--json")
    assert code == 0
    report = json.loads(out)
    for key in ("model", "parameters", "section", "apex_height", "period", "multipliers", "stable",
                "mode_sequence", "checks"):
        assert key in report
    assert report["parameters"]["stance_gravity"] is True and report["parameters"]["k"] == 1500.0
    assert report["apex_height"] == pytest.approx(report["section"]["chi"] + 0.18)
    assert report["checks"]["jacobian_fd_max_rel_err"] < 1e-6
    assert report["multipliers"][0]["im"] == 0.0 and report["stable"]
    assert [s["mode"] for s in report["mode_sequence"]] == ["flight", "stance", "flight"]


def test_fixed_point_all(capsys):
    code, out, _ = run(capsys, "fixed-point", "hopper", "--set", "kt=2", "--set", "c=11.9", "--all", "--json")
    assert code == 0 and len(json.loads(out)["fixed_points"]) == 1


@pytest.mark.parametrize("argv, needle", [
    (["fixed-point", "hopper"], "kt"),
    (["fixed-point", "hopper", "--set", "kt=nan"], "kt"),
    (["fixed-point", "hopper", "--set", "kt=3", "--set", "mass=-1"], "mass"),
    (["fixed-point", "hopper", "--set", "kt=3", "--set", "k=0"], "k"),
    (["fixed-point", "hopper", "--set", "kt=3", "--set", "wings=2"], "wings"),
    (["fixed-point", "hopper", "--set", "kt"], "NAME=VALUE"),
    (["fixed-point", "hopper", "--set", "kt=3", "--set", "stance_gravity=maybe"], "stance_gravity"),
    (["fixed-point", "unicorn", "--set", "kt=3"], "unicorn"),
])
def test_bad_input_is_one_line_exit_2(capsys, argv, needle):
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    assert needle in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_no_orbit_exit_3(capsys):
    code, out, err = run(capsys, "fixed-point", "hopper", "--set", "kt=0")
    assert code == 3 and "no periodic orbit" in err and "|P(z)-z|" in err
    code, out, err = run(capsys, "fixed-point", "hopper", "--set", "kt=0", "--all", "--json")
    assert code == 3 and json.loads(out) == {"fixed_points": []}


def test_simulate_writes_table_and_plot(capsys, tmp_path):
    code, out, _ = run(capsys, "simulate", "hopper", "--set", "kt=5.5", "--set", "c=11.9", "--hops", "4",
                       "--out", str(tmp_path), "--json")
    result = json.loads(out)
    assert code == 0 and len(result["apex_heights"]) == 4
    assert (tmp_path / "trajectory.csv").stat().st_size > 0 and (tmp_path / "trajectory.png").exists()
    # the paper's start is 0.28 m; the stable orbit at these parameters is at 0.51 m: hops climb toward it
    assert 0.28 < result["apex_heights"][0] < result["apex_heights"][-1] < 0.51


def test_console_script_help():
    out = subprocess.run([sys.executable, "-m", "studies.cli", "--help"], capture_output=True, text=True)
    assert out.returncode == 0 and "fixed-point" in out.stdout and "examples" in out.stdout


def test_info_minitaur(capsys):
    code, out, _ = run(capsys, "info", "minitaur", "--json")
    info = json.loads(out)
    assert code == 0 and info["missing_leg"] == "RF" and info["mass_kg"] == pytest.approx(6.173, abs=1e-9)
    assert info["resting_height"]["marker_height_m"] == pytest.approx(0.247, abs=1e-9)
    steps = {s["step"]: s for s in info["start_procedure"]}
    assert not steps["retract_missing_leg"]["statically_stable"]
    assert steps["shift_to_three_legged_pose"]["statically_stable"] and info["static_stability_margin_m"] > 0.01


def test_info_bad_gait_exit_2(capsys):
    code, out, err = run(capsys, "info", "minitaur", "--gait", "moonwalk")
    assert code == 2 and "moonwalk" in err and out == ""


def test_simulate_minitaur_voltage_pronks_and_writes_table_plot_animation(capsys, tmp_path):
    code, out, _ = run(capsys, "simulate", "minitaur", "--gait", "tripedal-vertical", "--contact", "pinned", "--hops", "3",
                       "--out", str(tmp_path), "--json")
    result = json.loads(out)
    assert code == 0 and result["status"] == "stopped" and result["options"]["calibration"] == "voltage"
    assert len(result["apex_heights"]) == 3 and all(0.15 < h < 0.25 for h in result["apex_heights"])
    for name in ("trajectory.csv", "trajectory.png", "animation.gif"):
        assert (tmp_path / name).stat().st_size > 0
    header = (tmp_path / "trajectory.csv").read_text().splitlines()[0].split(",")
    for column in ("time_s", "mode", "z_m", "roll_rad", "LF_extension_m", "RB_force_z_N", "LB_current_0_A"):
        assert column in header


def test_simulate_minitaur_template_calibration_reports_the_failure(capsys):
    # at the paper's gains the template calibration's legs are too soft: the short leg folds
    code, out, _ = run(capsys, "simulate", "minitaur", "--calibration", "template", "--contact", "pinned", "--hops", "2",
                         "--json")
    result = json.loads(out)
    assert code == 0 and result["status"] == "failure" and "leg" in result["stopped"]


def test_robot_options_rejected_for_templates(capsys):
    code, out, err = run(capsys, "simulate", "hopper", "--set", "kt=3", "--gait", "tripedal-vertical")
    assert code == 2 and "--gait" in err and "minitaur" in err


def test_sweep_cli_and_resume(capsys, tmp_path):
    argv = ["sweep", "hopper", "--vary", "kt=2:4:3", "--set", "c=11.9", "--out", str(tmp_path), "--quiet"]
    code, _, err = run(capsys, *argv)
    assert code == 0 and "3 converged, 0 failed" in err
    rows = (tmp_path / "results.csv").read_text().splitlines()
    assert len(rows) == 4 and (tmp_path / "metadata.json").exists() and (tmp_path / "spectra.jsonl").exists()
    code, _, err = run(capsys, *argv)
    assert code == 0 and "3 reused" in err
    code, _, err = run(capsys, "sweep", "hopper", "--vary", "kt=2:4", "--out", str(tmp_path / "x"))
    assert code == 2 and "kt=2:4" in err


def test_continuation_json_reports_points_events_and_the_stop(capsys, tmp_path):
    out = tmp_path / "branch.json"
    code, stdout, err = run(capsys, "continuation", "hopper", "--set", "kt=2", "--set", "c=11.9",
                            "--parameter", "kt", "--to", "7.5", "--json", "--out", str(out))
    assert code == 0
    res = json.loads(stdout)
    assert json.loads(out.read_text()) == res
    # progress on stderr: one line per point as it joins the branch, the same parameter values
    shown = [float(m) for m in re.findall(r"^tripedal: continuation: kt = (\S+) \(", err, flags=re.M)]
    assert shown == pytest.approx([p["parameter"] for p in res["points"]], rel=1e-9)
    assert res["points"][0]["parameter"] == 2.0 and res["points"][-1]["parameter"] == 7.5
    assert res["events"] == [] and res["stop_reason"].startswith("reached the bound")
    # the same branch point as an independent fixed point (tests/test_continuation.py has the value)
    assert res["points"][-1]["section"]["chi"] == pytest.approx(0.6584, abs=1e-4)
    # the literal hopper's orbit leaves its mode sequence as c drops: reported, with where
    code, stdout, _ = run(capsys, "continuation", "hopper", "--set", "kt=5", "--set", "c=3.2",
                          "--set", "stance_gravity=0", "--parameter", "c", "--to", "0.5", "--json")
    res = json.loads(stdout)
    assert code == 0 and [e["kind"] for e in res["events"]] == ["sequence_change"]
    assert 0.5 < res["events"][0]["value"] < 3.2 and "mode sequence changed" in res["stop_reason"]
    # --across 1: past the change the orbit does not return within t_max: the switch says so, with
    # the spectrum on the side it has, and the branch is the same as without --across
    code, stdout, _ = run(capsys, "continuation", "hopper", "--set", "kt=5", "--set", "c=3.2",
                          "--set", "stance_gravity=0", "--parameter", "c", "--to", "0.5", "--across", "1", "--json")
    across = json.loads(stdout)
    assert code == 0 and len(across["switches"]) == 1 and across["mode_sequences"] == [res["mode_sequence"]]
    (switch,) = across["switches"]
    assert switch["event"] == res["events"][0] and switch["multipliers_after"] is None
    assert "no fixed point" in switch["note"] and switch["note"] in across["stop_reason"]
    assert switch["multipliers_before"][0]["abs"] == pytest.approx(res["points"][-1]["max_abs_multiplier"], abs=1e-3)
    assert [p["parameter"] for p in across["points"]] == [p["parameter"] for p in res["points"]]
    assert {p["branch"] for p in across["points"]} == {0}


@pytest.mark.parametrize("argv, needle", [
    (["continuation", "hopper", "--set", "kt=2", "--parameter", "nope", "--to", "3"], "nope"),
    (["continuation", "hopper", "--set", "kt=2", "--parameter", "kt", "--to", "2"], "--to"),
    (["continuation", "hopper", "--set", "kt=2", "--parameter", "kt", "--to", "3", "--across", "-1"], "--across"),
    (["anchor", "--gait", "no-such-gait"], "no-such-gait"),
    (["anchor", "--vary", "kst=5:6"], "--vary"),
    (["fixed-point", "hopper", "--set", "kt=3", "--from-gait", "tripedal-vertical"], "--from-gait"),
    (["fixed-point", "minitaur", "--gait", "tripedal-fore-aft", "--from-gait", "quadrupedal-fore-aft"],
     "quadrupedal-fore-aft"),
])
def test_continuation_and_anchor_bad_input_exit_2(capsys, argv, needle):
    code, _, err = run(capsys, *argv)
    assert code == 2 and needle in err and len(err.strip().splitlines()) == 1
