"""Guards whose outcome is chosen at the event (Guard.choose / Guard.branch): the engine feature the
rigid Coulomb contact needs (which toes stick, slide or leave is decided by the state at impact).

Closed forms from tests/toy_systems.ball_with_chosen_impact: the fixed point of the kicked ball has
sqrt(2 g h*) = b / (1 - e) and multiplier exactly e, with e the restitution of the branch chosen.
"""
import math

import numpy as np
import pytest

from stability import fixed_point
from stability.simulate import simulate
from stability.system import Guard, FALLING, numeric
from tests.toy_systems import ball_with_chosen_impact

G, B = 9.81, 1.0


def _params(e_hard=0.5, e_soft=0.2, v_c=1.5, v_gap=0.05):
    return np.array([G, e_hard, e_soft, B, v_c, v_gap])


def _h_star(e):
    return (B / (1 - e)) ** 2 / (2 * G)


@pytest.mark.parametrize("branch, e", [("impact hard", 0.5), ("impact soft", 0.2)])
def test_fixed_point_follows_the_chosen_branch(branch, e):
    """The map held on the discovered sequence uses the chosen branch's reset: its multiplier is
    that branch's restitution (catches: the parent guard's reset used, the branch ignored, the
    other branch's reset differentiated)."""
    system, section = ball_with_chosen_impact()
    # impact speed at the fixed point: b/(1-e) = 2.0 (hard) or 1.25 (soft) against v_c = 1.5
    fp = fixed_point(system, section, _params(), [_h_star(e) * 1.05], check=True)
    assert fp.z[0] == pytest.approx(_h_star(e), rel=1e-10)
    assert fp.multipliers[0].modulus == pytest.approx(e, abs=1e-8)
    c = fp.checks
    assert c["jacobian_fd_max_rel_err"] < 1e-6 and c["jacobian_saltation_max_rel_err"] < 1e-9
    assert c["map_vs_simulation_max_abs_err"] < 1e-9 and c["simulation_mode_sequence_matches"]
    assert [t.guard for t in fp.sequence] == [branch, "apex"]


def test_simulation_records_branch_and_switches_with_the_state():
    """A ball dropped from high bounces hard until its impact speed falls below v_c - v_gap,
    then soft: the events name each branch, and the branch's reset is applied (catches: choose
    asked once and cached, the state before the crossing passed to choose)."""
    system, _ = ball_with_chosen_impact()
    p = _params(e_hard=0.5, e_soft=0.5, v_c=2.5, v_gap=0.01)
    h0 = 1.0   # impact speed 4.43 m/s, then 0.5 * 4.43 + 1 = 3.21, 2.61, 2.30 (< 2.49: soft)
    traj = simulate(system, [h0, 0.0], p, "air", t_max=3.0, start_guard="apex", max_events=12)
    impacts = [e for e in traj.events if e.guard.startswith("impact")]
    speeds = [-e.state_before[1] for e in impacts]
    assert speeds[0] == pytest.approx(math.sqrt(2 * G * h0), rel=1e-9)
    for e, speed in zip(impacts, speeds):
        expected = "impact hard" if speed > 2.51 else "impact soft"
        assert e.guard == expected
        assert e.state_after[1] == pytest.approx(0.5 * speed + B, rel=1e-12)
    assert {"impact hard", "impact soft"} <= {e.guard for e in impacts}


def test_undefined_outcome_stops_with_a_named_failure():
    """choose raising OutcomeUndefined stops the simulation as a failure that names the guard and
    the reason (catches: the exception escaping, or the event silently taking a branch)."""
    system, _ = ball_with_chosen_impact()
    h0 = 1.5**2 / (2 * G)   # impact speed exactly v_c
    traj = simulate(system, [h0, 0.0], _params(), "air", t_max=2.0, start_guard="apex")
    assert traj.status == "failure"
    assert "air.impact" in traj.reason and "within v_gap" in traj.reason


def test_branches_are_built_only_when_chosen():
    """Numeric functions are built on first use, per mode and per guard or branch (a robot with
    hundreds of contact modes visits a few)."""
    system, section = ball_with_chosen_impact()
    num = numeric(system)
    assert not dict.keys(num.resets)
    simulate(system, [_h_star(0.5), 0.0], _params(), "air", t_max=0.5, start_guard="apex")
    assert ("air", "impact hard") in dict.keys(num.resets)
    assert ("air", "impact soft") not in dict.keys(num.resets)
    assert num.resets[("air", "impact")] is None   # the parent of chosen outcomes resets nothing


def test_guard_needs_both_choose_and_branch():
    with pytest.raises(ValueError, match="both choose and branch"):
        Guard("g", lambda x, p: x[0], FALLING, choose=lambda x, p: "g a")
    with pytest.raises(ValueError, match="next_mode, a failure reason or choose"):
        Guard("g", lambda x, p: x[0], FALLING)
