"""The SciPy + Pinocchio robot baseline against tripedal's simulation of the same hop.

Two independent implementations of the rigid-body mechanics (Pinocchio's ABA / constraint /
impulse dynamics vs tripedal's CasADi SX transcription), of the guards (numeric Pinocchio
kinematics vs SX) and of the event loop (solve_ivp terminal events vs tripedal's sampled guards
and Brent's method); the controller is shared (tripedal's control law, numeric). Same gait
(tripedal-vertical), calibration (voltage), default kst = 6.5, the same start (the model's start
point lifted through its section) and tolerances (DOP853, rtol 1e-10, atol 1e-12).

Tolerances. The difference of two correct codes is bounded by the sum of their global errors.
Measured for the baseline against itself at rtol 1e-13 / atol 1e-15: 3e-12 s on the event times,
1.6e-11 on the apex state (max over components, SI units), 6e-13 m on the apex CoM height (at
rtol 1e-8 those grow to 3e-10 s, 6e-9, 7e-11 m, i.e. about linearly in rtol). The tolerances
below are about 100x the error at rtol 1e-10: 1e-9 s, 1e-9, 1e-10 m; an implementation error
(a wrong sign, a missing Coriolis term, a wrong impact set) shows up at 1e-4 or more. The two
codes in fact agree better than their own errors (~1e-13 s, ~3e-12): both step the same SciPy
DOP853 from the same state with vector fields equal to round-off, so their step sequences, and
with them most of their integration errors, coincide.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from robots.minitaur.hybrid import hybrid_of

from studies.benchmarks.baselines import scipy_robot as sr

GAIT, CALIBRATION = "tripedal-vertical", "voltage"
EVENT_TIME_TOL = 1e-9    # s
APEX_STATE_TOL = 1e-9    # max |difference| over the 25 state components (m, 1, m/s, rad/s)
APEX_HEIGHT_TOL = 1e-10  # m, whole-robot CoM


@pytest.fixture(scope="module")
def tripedal_model():
    from robots.registry import get_model

    return get_model("minitaur", gait=GAIT, calibration=CALIBRATION, contact="pinned")


@pytest.fixture(scope="module")
def start(tripedal_model):
    return sr.start_state(GAIT, CALIBRATION)


@pytest.fixture(scope="module")
def tripedal_hop(tripedal_model, start):
    from stability import simulate

    params = tripedal_model.resolve({})
    sec = tripedal_model.section
    return simulate(tripedal_model.system, start, tripedal_model.vector(params), sec.mode, t_max=2.0,
                    stop_at=(sec.mode, sec.guard), start_guard=sec.guard, rtol=1e-10, atol=1e-12)


@pytest.fixture(scope="module")
def baseline_hop(start):
    return sr.simulate_hop(GAIT, CALIBRATION, x0=start, t_max=2.0, rtol=1e-10, atol=1e-12)


def _com_height(robot, x):
    return float(pin.centerOfMass(robot.model, robot.model.createData(), x[:robot.nq])[2])


def test_start_is_the_models_start(start, tripedal_model):
    robot = sr.get_robot(GAIT, CALIBRATION)
    assert start.shape == (robot.nq + robot.nv,)
    assert np.all(start[robot.nq:] == 0.0)          # at rest: an apex
    assert start[2] > 0.15


def _grouped(events):
    """Events as (time, guards) groups: events within EVENT_TIME_TOL are one instant, and the
    order inside one is the tie-break of the last bits of their roots (it changed between NumPy /
    SciPy releases for the baseline), not physics; the mode after each instant is kept."""
    groups = []
    for t, mode, guard in events:
        if groups and t - groups[-1][0] <= EVENT_TIME_TOL:
            groups[-1][1].add(guard)
        else:
            groups.append((t, {guard}, []))
        groups[-1][2].append(mode)
    return [(t, frozenset(g), modes[0]) for t, g, modes in groups]


def test_event_sequence_and_times_agree(tripedal_hop, baseline_hop):
    assert tripedal_hop.status == "stopped" and baseline_hop["status"] == "stopped"
    ours = _grouped([(e.time, e.mode, e.guard) for e in tripedal_hop.events])
    theirs = _grouped(list(baseline_hop["events"]))
    assert [(g, m) for _, g, m in ours] == [(g, m) for _, g, m in theirs]
    # the coplanar start toes land together, then the staggered liftoffs
    assert theirs[0][1] == {"touchdown_LF", "touchdown_LB", "touchdown_RB"} and theirs[0][2] == "flight"
    assert theirs[-1][1:] == (frozenset({"apex"}), "flight")
    assert len(ours) == len(theirs)
    dt = np.array([t for t, _, _ in ours]) - np.array([t for t, _, _ in theirs])
    assert np.max(np.abs(dt)) < EVENT_TIME_TOL, dt


def test_apex_state_agrees(tripedal_hop, baseline_hop):
    robot = sr.get_robot(GAIT, CALIBRATION)
    x_ours = tripedal_hop.events[-1].state_before
    x_base = baseline_hop["apex_state"]
    assert baseline_hop["apex_time"] == baseline_hop["events"][-1][0]
    assert np.max(np.abs(x_ours - x_base)) < APEX_STATE_TOL
    assert abs(_com_height(robot, x_ours) - _com_height(robot, x_base)) < APEX_HEIGHT_TOL
    assert baseline_hop["n_rhs_calls"] > 0


def test_contact_force_matches_casadi_contact_dynamics(tripedal_model, tripedal_hop):
    """lambda_c of pin.constraintDynamics = tripedal's SX contact dynamics, mid-stance of every stance mode."""
    robot = sr.get_robot(GAIT, CALIBRATION)
    h = hybrid_of(tripedal_model)
    p = tripedal_model.vector(tripedal_model.resolve({}))
    checked = 0
    for seg in tripedal_hop.segments:
        stance = tuple(l for l in h.legs if seg.mode != "flight" and l in seg.mode.split("+"))
        if not stance or len(seg.t) < 3:
            continue
        x = seg.x[len(seg.t) // 2]
        q, v = x[:robot.nq], x[robot.nq:]
        mode = robot.modes[seg.mode]
        a_pin, lam_pin, tau = robot.dynamics(mode, q, v, p)
        a_ca, lam_ca = (np.asarray(m).reshape(-1) for m in h.contact_function(stance)(q, v, tau))
        scale = max(1.0, np.max(np.abs(lam_ca)))
        assert np.max(np.abs(lam_pin - lam_ca)) < 1e-9 * scale, (seg.mode, lam_pin, lam_ca)
        assert np.max(np.abs(a_pin - a_ca)) < 1e-9 * max(1.0, np.max(np.abs(a_ca)))
        # the baseline's guard is the normal force of that toe
        values = robot.guard_values(mode, x, p)
        for j, leg in enumerate(stance):
            assert values[f"liftoff_force_{leg}"] == pytest.approx(lam_ca[3 * j + 2], abs=1e-9 * scale)
        checked += 1
    assert checked >= 3


def test_impacts_match_and_nested_impacts_compose(tripedal_model, tripedal_hop):
    """pin.impulseDynamics = tripedal's SX impact; plastic impacts of nested contact sets at one
    configuration compose to the impact of the largest set, whatever the order (M-orthogonal
    projections onto nested subspaces)."""
    robot = sr.get_robot(GAIT, CALIBRATION)
    h = hybrid_of(tripedal_model)
    first = tripedal_hop.events[0].state_before
    for e in tripedal_hop.events[:3]:
        x_base = robot.impact(e.next_mode, e.state_before)
        assert np.max(np.abs(x_base - e.state_after)) < 1e-12
    one = robot.impact("LF+LB+RB", first)
    for order in (("LF", "LB", "RB"), ("RB", "LB", "LF"), ("LB", "RB", "LF")):
        x = first
        for k in range(1, 4):
            x = robot.impact("+".join(l for l in h.legs if l in order[:k]), x)
        assert np.max(np.abs(x - one)) < 1e-12
