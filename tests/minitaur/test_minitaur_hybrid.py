"""The Minitaur as a hybrid system (robots/minitaur/ robot, modes, section, diagnostics, hybrid).

Modes, guards, resets, energy.
"""

import re

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import simpson

from robots.minitaur import hybrid
from robots.minitaur.diagnostics import diagnostics, kinetic_energy, mechanical_energy
from robots.minitaur.modes import mode_legs, mode_name
from robots.minitaur.pinocchio_model import leg_indices
from stability.simulate import simulate
from stability.system import FALLING, RISING, numeric

#: J, over three hops (gross actuator work |tau . v| ~ 15 J, net ~ 0.46 J). The physics closes to
#: ~1e-10 J (6401 samples per segment); Simpson's rule on 1601 samples per segment leaves ~5e-8 J,
#: most of it in the flights right after liftoff (the leg's fast PD transient, ~1 ms).
ENERGY_TOLERANCE = 1e-6
TOE_DRIFT_TOLERANCE = 1e-8  # m, over a stance phase


@pytest.fixture(scope="module")
def template():
    return hybrid.build_hybrid("tripedal-vertical", "template", contact="pinned")


@pytest.fixture(scope="module")
def voltage():
    return hybrid.build_hybrid("tripedal-vertical", "voltage", contact="pinned")


def defaults(h):
    params = {p.name: p.default for p in h.parameters}
    return params, np.array([params[n] for n in h.parameter_names])


@pytest.fixture(scope="module")
def voltage_hops(voltage):
    """Three hops of the vertical gait under the voltage calibration, densely sampled."""
    params, p = defaults(voltage)
    x0 = hybrid.pose_state(voltage, params)
    traj = simulate(voltage.system, x0, p, "flight", t_max=2.0, stop_at=("flight", "apex"), stop_count=3,
                    start_guard="apex", dense_points=1601)
    return traj, params, p


def test_modes_and_guard_directions(template):
    modes = template.system.modes
    assert set(modes) == {"flight", "LF", "LB", "RB", "LF+LB", "LF+RB", "LB+RB", "LF+LB+RB"}
    for name, mode in modes.items():
        stance = mode_legs(name)
        names = {g.name: g for g in mode.guards}
        for leg in template.legs:
            if leg in stance:
                assert names[f"liftoff_force_{leg}"].direction == FALLING
                assert names[f"liftoff_extension_{leg}"].direction == RISING
                rest = mode_name([l for l in stance if l != leg])
                assert names[f"liftoff_force_{leg}"].next_mode == rest == names[f"liftoff_extension_{leg}"].next_mode
                assert f"touchdown_{leg}" not in names
            else:
                g = names[f"touchdown_{leg}"]
                assert g.direction == FALLING and g.reset is not None
                assert set(mode_legs(g.next_mode)) == set(stance) | {leg}
        for failure in ("trunk_ground", "knee_ground", "roll_limit", "pitch_limit", "leg_range"):
            assert names[failure].failure and names[failure].next_mode is None
        assert ("apex" in names) == (name == "flight")
    assert modes["flight"].guard("apex").next_mode == "flight"


def test_section_lift_and_project_are_inverse_and_on_the_apex(template):
    h = template
    params, p = defaults(h)
    z, ps = ca.SX.sym("z", h.section.nz), ca.SX.sym("p", h.system.np)
    lift = ca.Function("lift", [z, ps], [h.section.lift(z, ps)])
    xs = ca.SX.sym("x", h.system.nx)
    project = ca.Function("project", [xs, ps], [h.section.project(xs, ps)])
    assert (h.section.mode, h.section.guard) == ("flight", "apex")
    apex = ca.Function("apex", [xs, ps], [h.system.modes[h.section.mode].guard(h.section.guard).function(xs, ps)])
    rng = np.random.default_rng(3)
    z0 = np.asarray(project(hybrid.pose_state(h, params, 0.03), p)).ravel()
    assert h.section.nz == 8 + 4 * len(h.legs)
    for _ in range(5):
        zi = z0 + 0.05 * rng.standard_normal(h.section.nz)
        x = np.asarray(lift(zi, p)).ravel()
        assert np.allclose(np.asarray(project(x, p)).ravel(), zi, atol=1e-12)
        assert abs(float(apex(x, p))) < 1e-12
        assert np.linalg.norm(x[3:7]) == pytest.approx(1.0, abs=1e-14)
        assert x[0] == 0.0 and x[1] == 0.0     # lift starts at the origin: a period's end state is its displacement


def test_section_coordinates_are_named_and_unitised_for_what_they_move(template):
    """Each section coordinate's name and unit say which state it is (the reports print them, and
    robustness perturbs by name): at zero tilt the heading frame is the trunk's, so the lift's
    Jacobian column of a coordinate has exactly one entry outside the solved vertical velocity,
    at the named joint or trunk component (1/2 on the quaternion's x or y for a tilt: d q_xyz /
    d angle = axis / 2)."""
    h = template
    params, p = defaults(h)
    nq = h.pin_model.nq
    z, ps = ca.SX.sym("z", h.section.nz), ca.SX.sym("p", h.system.np)
    jac = ca.Function("J", [z, ps], [ca.jacobian(h.section.lift(z, ps), z)])
    xs = ca.SX.sym("x", h.system.nx)
    z0 = np.asarray(ca.Function("pr", [xs, ps], [h.section.project(xs, ps)])(hybrid.pose_state(h, params, 0.03), p)).ravel()
    z0[1:3] = 0.0                                   # zero tilt
    J = np.asarray(jac(z0, p))
    trunk = {"z": (2, 1.0, "m"), "tilt_x": (3, 0.5, "rad"), "tilt_y": (4, 0.5, "rad"),
             "vx_heading": (nq + 0, 1.0, "m/s"), "vy_heading": (nq + 1, 1.0, "m/s"),
             "wx_heading": (nq + 3, 1.0, "rad/s"), "wy_heading": (nq + 4, 1.0, "rad/s"),
             "wz_heading": (nq + 5, 1.0, "rad/s")}
    legs = {"theta_": ("q_angle", 0, "rad"), "r_": ("q_extension", 0, "m"),
            "theta_dot_": ("v_angle", nq, "rad/s"), "r_dot_": ("v_extension", nq, "m/s")}
    seen = set()
    for i, var in enumerate(h.section.coordinates):
        if var.name in trunk:
            row, value, unit = trunk[var.name]
        else:
            prefix, leg = re.fullmatch(r"(theta_dot_|r_dot_|theta_|r_)(LF|LB|RB|RF)", var.name).groups()
            field, offset, unit = legs[prefix]
            row, value = offset + getattr(leg_indices(h.pin_model, leg), field), 1.0
            assert leg in var.description
        assert var.unit == unit, var
        column = J[:, i].copy()
        column[nq + 2] = 0.0                        # the trunk's vertical velocity, solved from the apex condition
        expected = np.zeros_like(column)
        expected[row] = value
        np.testing.assert_allclose(column, expected, atol=1e-12, err_msg=var.name)
        seen.add(var.name)
    assert len(seen) == h.section.nz == 20


def test_model_parameters_and_start(template):
    m = hybrid.model_from_hybrid(template)
    assert m.name == "minitaur"
    for name in ("kst", "software_damping", "software_spring", "robot_mass", "rest_length_LF",
                 "rest_length_LB", "rest_length_RB", "touchdown_angle_RB", "liftoff_angle_LB"):
        assert name in m.parameter_names
    values = m.resolve({"kst": "7.0"})          # as --set kst=7.0 gives it
    assert values["kst"] == 7.0 and values["rest_length_LB"] == 0.138
    z = m.start_point(values)
    assert m.apex_height(z, values) > 0.15
    assert np.all(np.isfinite(m.initial_guess(values)))


def test_plastic_touchdown_stops_the_toe_and_loses_energy(template):
    h = template
    num = numeric(h.system)
    params, p = defaults(h)
    rng = np.random.default_rng(7)
    for mode, leg in (("flight", "LF"), ("LB", "RB"), ("LF+RB", "LB")):
        x = hybrid.pose_state(h, params, 0.0)
        x[h.nq:] = 0.3 * rng.standard_normal(h.nv)
        x[h.nq + 2] = -0.8     # falling
        new = h.system.modes[mode].guard(f"touchdown_{leg}").next_mode
        x_plus = num.resets[(mode, f"touchdown_{leg}")](x, p)
        q, v = x_plus[: h.nq], x_plus[h.nq:]
        _, vel = h.toe_state(q, v, list(mode_legs(new)))
        assert np.max(np.abs(np.asarray(vel))) < 1e-12
        assert np.allclose(x_plus[: h.nq], x[: h.nq])
        assert kinetic_energy(h, x_plus) <= kinetic_energy(h, x) + 1e-12


def test_template_calibration_hop_at_default_kst(template):
    """What the robot does under the template calibration at the paper's parameters.

    It does not hop: under F_j = mu_r u_j / 3 a leg's stiffness is k_ss / 3 = 500 N/m, so even
    the static sag mu_r g / k_ss = 4.0 cm exceeds the 3.8 cm of stroke the shortened diagonal
    leg LB has (rho_LB = 0.138 m, fully folded at l2 - l1 = 0.100 m). The first landing folds LB
    completely, ~50 ms after touchdown (the 'leg_range' failure).
    """
    h = template
    params, p = defaults(h)
    traj = simulate(h.system, hybrid.pose_state(h, params), p, "flight", t_max=2.0,
                    stop_at=("flight", "apex"), stop_count=5, start_guard="apex")
    assert traj.status == "failure" and "5-bar's reach" in traj.reason
    assert traj.events[-1].guard == "leg_range" and traj.events[-1].mode == "LF+LB+RB"
    lb = leg_indices(h.pin_model, "LB").q_extension
    assert traj.events[-1].state_before[lb] == pytest.approx(h.params.min_extension_m, abs=1e-9)
    assert traj.events[-1].time < 0.15
    # the three coplanar toes of the start pose land together: reported as simultaneous
    touchdowns = [e for e in traj.events if e.guard.startswith("touchdown_")]
    assert len(touchdowns) == 3 and all(e.simultaneous for e in touchdowns)


def test_voltage_calibration_hops_and_records_liftoff_reasons(voltage, voltage_hops):
    traj, params, _ = voltage_hops
    assert traj.status == "stopped"
    d = diagnostics(voltage, traj, params)
    heights = [a["com"] for a in d["apex_heights"]]
    assert len(heights) == 3 and min(heights) > 0.175
    reasons = {(l["leg"], l["reason"]) for l in d["liftoffs"]}
    assert {r for _, r in reasons} == {"normal force", "extension at rest length"}
    for e, l in zip([e for e in traj.events if e.guard.startswith("liftoff_")], d["liftoffs"]):
        assert e.guard.endswith(l["leg"])
        assert ("force" in e.guard) == (l["reason"] == "normal force")
    assert d["ground_must_pull"] and d["contact"]["min_normal_force_N"] < 0   # the AD term pulls at touchdown
    assert 0.0 < d["friction_coefficient_needed"] < d["friction_coefficient_needed_any_load"]
    assert d["simultaneous_events"] >= 2      # the first landing (coplanar toes)
    assert abs(d["yaw_drift"]) < 0.2 and abs(d["fore_aft_speed"]) < 0.1


def test_energy_bookkeeping_over_three_hops(voltage, voltage_hops):
    """Actuator work = change of mechanical energy + kinetic energy lost in the impacts."""
    h = voltage
    traj, params, p = voltage_hops
    work = 0.0
    for seg in traj.segments:
        if len(seg.t) < 3:
            continue
        fn = h.mode_outputs(seg.mode)
        power = [h.unpack_outputs(seg.mode, fn(x, p))["mechanical_power"] for x in seg.x]
        work += simpson(power, x=seg.t)
    start, end = traj.segments[0].x[0], traj.segments[-1].x[-1]
    delta = mechanical_energy(h, end) - mechanical_energy(h, start)
    losses = sum(kinetic_energy(h, e.state_before) - kinetic_energy(h, e.state_after)
                 for e in traj.events if e.guard.startswith("touchdown_"))
    assert losses > 0.0 and abs(work) > 0.1
    print(f"energy: W = {work:.9f} J, dE = {delta:.9f} J, impact losses = {losses:.9f} J, "
          f"closure error = {work - delta - losses:.3e} J")
    assert abs(work - delta - losses) < ENERGY_TOLERANCE, (work, delta, losses)


def test_toe_drift_in_stance(voltage, voltage_hops):
    """The contact is an acceleration-level constraint: drift is integration error only."""
    h = voltage
    traj, _, _ = voltage_hops
    worst = 0.0
    for seg in traj.segments:
        stance = list(mode_legs(seg.mode))
        if not stance or len(seg.t) < 2:
            continue
        pos0 = np.asarray(h.toe_state(seg.x[0][: h.nq], seg.x[0][h.nq:], stance)[0])
        for x in seg.x:
            worst = max(worst, float(np.max(np.abs(np.asarray(h.toe_state(x[: h.nq], x[h.nq:], stance)[0]) - pos0))))
    print(f"toe drift in stance: {worst:.3e} m")
    assert worst < TOE_DRIFT_TOLERANCE, worst


@pytest.mark.slow
def test_symmetric_drop_of_the_quadruped_reports_simultaneous_touchdowns():
    h = hybrid.build_hybrid("quadrupedal-fore-aft", "voltage", None, contact="pinned")
    params, p = defaults(h)
    x0 = hybrid.pose_state(h, params, 0.02)
    traj = simulate(h.system, x0, p, "flight", t_max=0.2, start_guard="apex", max_events=50)
    touchdowns = [e for e in traj.events if e.guard.startswith("touchdown_")]
    assert len(touchdowns) == 4
    assert all(e.simultaneous for e in touchdowns)
    assert len({e.time for e in touchdowns}) == 1
    assert diagnostics(h, traj, params)["simultaneous_events"] >= 4


@pytest.mark.slow
def test_voltage_calibration_settles_to_a_steady_pronk(voltage):
    params, p = defaults(voltage)
    traj = simulate(voltage.system, hybrid.pose_state(voltage, params), p, "flight", t_max=5.0,
                    stop_at=("flight", "apex"), stop_count=10, start_guard="apex")
    assert traj.status == "stopped"
    heights = [a["com"] for a in diagnostics(voltage, traj, params)["apex_heights"]]
    assert np.ptp(heights[-4:]) < 1e-3
