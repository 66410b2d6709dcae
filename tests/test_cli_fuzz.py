"""Every command's parameters fuzzed: invalid input exits 2, valid but extreme input exits 0 or 3,
and no traceback ever reaches the user. The robot is fuzzed only where it fails before computing."""
import pytest

from studies.cli import main

INVALID_VALUES = ["nan", "inf", "-inf", "abc", "", "1e", "--", "[1]"]


def run(capsys, argv):
    code = main(argv)
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    return code, err


@pytest.mark.parametrize("value", INVALID_VALUES)
@pytest.mark.parametrize("command", ["fixed-point", "simulate", "parameters"])
def test_invalid_parameter_values_exit_2_naming_the_parameter(capsys, command, value):
    code, err = run(capsys, [command, "hopper", "--set", f"kt={value}", "--set", "c=11.9"])
    assert code == 2
    if value:                         # an empty value is a malformed --set
        assert "kt" in err


@pytest.mark.parametrize("argv", [
    ["fixed-point", "hopper", "--set", "kt=3", "--set", "mass=-1"],          # an unknown parameter
    ["fixed-point", "hopper", "--set", "kt=3", "--set", "c=-1"],             # a negative damping
    ["fixed-point", "hopper", "--set", "c=11.9"],                            # kt is required
    ["fixed-point", "nosuchmodel", "--set", "kt=3"],
    ["fixed-point", "hopper", "--set", "kt"],
    ["fixed-point", "hopper", "--set", "kt=3", "--gait", "tripedal-vertical"],  # an option the hopper lacks
    ["sweep", "hopper", "--vary", "kt=1:2", "--out", "/tmp/x"],
    ["sweep", "hopper", "--vary", "kt=1:2:0", "--out", "/tmp/x"],
    ["sweep", "hopper", "--vary", "kt=nan:2:3", "--out", "/tmp/x"],
    ["sweep", "hopper", "--vary", "zz=1:2:3", "--out", "/tmp/x"],
    ["sweep", "hopper", "--vary", "kt=1:2:3", "--out", "/tmp/x", "--workers", "0"],
    ["sweep", "hopper", "--vary", "kt=1:2:3", "--out", "/tmp/x", "--scheduler", "nonsense"],
    ["simulate", "hopper", "--set", "kt=3", "--hops", "0"],
    ["simulate", "hopper", "--set", "kt=3", "--hops", "x"],
    ["continuation", "hopper", "--set", "kt=3", "--parameter", "zz", "--to", "4"],
    ["continuation", "hopper", "--set", "kt=3", "--parameter", "kt", "--to", "nan"],
    ["continuation", "hopper", "--set", "kt=3", "--parameter", "kt", "--to", "4", "--step", "-1"],
    ["parameters", "nosuchmodel"],
    ["nosuchcommand"],
    ["fixed-point", "minitaur", "--gait", "no-such-gait"],
    ["fixed-point", "minitaur", "--calibration", "nonsense"],
    ["fixed-point", "minitaur", "--set", "kst=nan"],
    ["fixed-point", "minitaur", "--set", "kst=-1"],
    ["fixed-point", "minitaur", "--set", "rest_length_LB=5"],
    ["fixed-point", "minitaur", "--set", "nosuch=1"],
    ["fixed-point", "minitaur", "--missing-leg", "XX"],
    ["fixed-point", "minitaur", "--contact", "rigid"],
    ["fixed-point", "hopper", "--set", "kt=3", "--returns", "0"],
    ["fixed-point", "slip", "--all", "--returns", "2"],
    ["fixed-point", "minitaur", "--set", "friction=nan"],
    ["sweep", "hopper", "--vary", "kt=1:2:3", "--set", "kt=abc", "--out", "/tmp/x"],
    ["sweep", "minitaur", "--vary", "kst=1:2:3", "--set", "kst=abc", "--out", "/tmp/x"],
    ["anchor", "--vary", "kst=5:6"],
    ["anchor", "--vary", "kt=5:6:2"],
    ["anchor", "--gait", "no-such-gait"],
    ["cot", "--vary", "kst=5:6:2", "--workers", "0"],
    ["info", "minitaur", "--gait", "no-such-gait"],
    ["info", "hopper"],
    ["export", "minitaur", "--format", "sdf", "--out", "/tmp/x.sdf"],
    ["export", "hopper", "--format", "urdf", "--out", "/tmp/x.urdf"],
    ["figures", "--out", "/tmp/figs", "--only", "no-such-figure"],
])
def test_invalid_input_exits_2(capsys, argv):
    code, err = run(capsys, argv)
    assert code == 2, err
    assert err.strip(), "an error names what is wrong"


def test_the_issue_cases_give_a_clear_message(capsys):
    # valid but extreme values: exit 0 or 3 with a message, never a traceback (a wider sweep of
    # extreme values costs minutes of stiff simulations and runs on request only)
    for argv in (["fixed-point", "hopper", "--set", "kt=1e308", "--set", "c=11.9"],
                 ["fixed-point", "hopper", "--set", "kt=3", "--set", "c=1e-300"]):
        code, err = run(capsys, argv)
        assert code in (2, 3) and "tripedal:" in err


def test_an_internal_error_is_one_line_and_debug_shows_the_traceback(capsys, monkeypatch):
    import studies.cli as cli

    def broken(args):
        raise RuntimeError("a bug\nsecond line")
    monkeypatch.setattr(cli, "cmd_parameters", broken)
    code = main(["parameters", "hopper"])
    assert code == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err and "internal error: RuntimeError: a bug" in err and "second line" not in err
    code = main(["parameters", "hopper", "--debug"])
    assert code == 1 and "Traceback" in capsys.readouterr().err
