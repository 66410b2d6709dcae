"""Direct-drive motor model and the SDK 'voltage' command, smooth (CasADi) vs hard (NumPy)."""
import casadi as ca
import numpy as np
import pytest

from robots.minitaur import actuators as am
from robots.minitaur.geometry import (
    extension_rate_per_opening,
    leg_force_from_motor_torques,
    motor_torques_from_leg_force,
    opening_from_extension,
)
from robots.minitaur.parameters import load_parameters

PARAMS = load_parameters()
ACT = am.actuator_from_parameters(PARAMS)
LINEAR = am.actuator_from_parameters(PARAMS, torque_model="linear")
M_REST = float(opening_from_extension(0.18, PARAMS))
CORNERS = np.array(ACT.saturation_current_A)


def test_parameters_and_derived_constants():
    assert (ACT.torque_constant_Nm_per_A, ACT.resistance_ohm, ACT.battery_voltage_V) == (0.0954, 0.186, 16.0)
    assert ACT.no_load_speed_rad_s == pytest.approx(167.7, abs=0.1)
    assert ACT.stall_current_A == pytest.approx(86.02, abs=0.01)
    assert ACT.stall_torque_Nm == pytest.approx(3.5)  # past the table's end
    assert LINEAR.stall_torque_Nm == pytest.approx(0.0954 * 16.0 / 0.186)
    with pytest.raises(am.ActuatorError, match="resistance_ohm"):
        am.actuator_from_parameters(PARAMS, resistance_ohm=-1.0)
    with pytest.raises(am.ActuatorError, match="saturation table"):
        am.actuator_from_parameters(PARAMS, saturation_torque_Nm=(0.0, 1.0, 0.5, 2.45, 3.0, 3.25, 3.5))


def test_stall_and_back_emf():
    tau, cur = am.motor_output_hard(1.0, 0.0, ACT)
    assert cur == pytest.approx(16.0 / 0.186) and tau == pytest.approx(3.5)
    tau, cur = am.motor_output(1.0, ACT.no_load_speed_rad_s, ACT)
    assert abs(cur) < 0.7 and abs(tau) < 0.07  # smooth clip: 1 - s ln2 at d = 1 -> -0.6 A (hard: exactly 0)
    tau, cur = am.motor_output(2.0, ACT.no_load_speed_rad_s, ACT)  # deep in the clip: exact
    assert abs(cur) < 1e-9 and abs(tau) < 1e-9
    tau, cur = am.motor_output(0.5, 50.0, LINEAR)
    assert cur == pytest.approx((0.5 * 16.0 - 0.0954 * 50.0) / 0.186)
    assert tau == pytest.approx(0.0954 * cur)


def test_smooth_motor_matches_hard_away_from_the_corners():
    rng = np.random.default_rng(3)
    duty = rng.uniform(-1.6, 1.6, 4000)
    speed = rng.uniform(-170.0, 170.0, 4000)
    tau_s, cur_s = am.motor_output(duty, speed, ACT)
    tau_h, cur_h = am.motor_output_hard(duty, speed, ACT)
    far_clip = np.abs(np.abs(duty) - 1.0) >= 0.1
    err_cur = np.abs(cur_s - cur_h)[far_clip]
    assert err_cur.max() < 16.0 / 0.186 * 5e-7  # duty deviation < 5e-7
    far = far_clip & (np.min(np.abs(np.abs(cur_h)[:, None] - CORNERS[None, :]), axis=1) >= 3.0)
    assert far.sum() > 1000
    assert np.abs(tau_s - tau_h)[far].max() < 1.8e-3
    # everywhere: at most the corner deviations of the module docstring
    assert np.abs(tau_s - tau_h).max() < 0.035 * ACT.current_smoothing_A * np.log(2) + 0.1 * 0.0069 * 86.0


def test_smooth_saturation_is_odd_monotone_and_bounded():
    current = ca.SX.sym("i")
    f = ca.Function("s", [current], [am.smooth_torque_from_current(current, ACT)])
    grid = np.linspace(-200.0, 200.0, 40001)
    tau = np.asarray(f(grid[None, :])).ravel()
    np.testing.assert_allclose(tau, -tau[::-1], atol=1e-12)
    assert np.diff(tau).min() > -1e-12 and np.abs(tau).max() <= 3.5 + 1e-12
    assert np.abs(tau - am.hard_torque_from_current(grid, ACT)).max() == pytest.approx(0.035 * np.log(2), rel=0.02)


def test_factor_two_virtual_work_and_the_facts_consequences():
    r_prime = float(extension_rate_per_opening(M_REST, PARAMS))
    assert M_REST == pytest.approx(1.64, abs=0.005) and r_prime == pytest.approx(0.104, abs=0.001)
    out = am.sdk_leg_command(7.0, 0.0, M_REST, 0.0, 0.0, PARAMS, ACT)
    np.testing.assert_allclose(out["duties"], [7.0 * r_prime, -7.0 * r_prime])
    assert out["duties"][0] == pytest.approx(0.725, abs=0.005)
    assert out["currents"][0] > 60.0  # past the table's last point at stall
    # linear motor: 2 Kt V u / R per unit u_ext (both motors push), i.e. 16.4 N
    per_unit = am.sdk_leg_command(1.0, 0.0, M_REST, 0.0, 0.0, PARAMS, LINEAR)["f_r"]
    assert per_unit == pytest.approx(2 * 0.0954 * 16.0 / 0.186) and per_unit == pytest.approx(16.41, abs=0.01)
    # virtual work: the same torques through geometry.py's J^T
    phi0, phi1 = M_REST + 0.1, 0.1 - M_REST
    out = am.sdk_leg_command_hard(0.8, 0.05, M_REST, 0.0, 0.0, PARAMS, LINEAR)
    np.testing.assert_allclose(leg_force_from_motor_torques(phi0, phi1, *out["torques"], PARAMS),
                               [out["tau_theta"], out["f_r"]], rtol=1e-12)
    # table motor below 10 A: its 0.1 N m/A first segment
    assert am.sdk_leg_command_hard(0.5, 0.0, M_REST, 0.0, 0.0, PARAMS, ACT)["f_r"] == pytest.approx(2 * 0.1 * 16 / 0.186 * 0.5)
    # clipping starts at |u_ext| = 1 / r'
    assert 1.0 / r_prime == pytest.approx(9.65, abs=0.01)
    hard = am.sdk_leg_command_hard(12.0, 0.0, M_REST, 0.0, 0.0, PARAMS, LINEAR)
    assert hard["f_r"] == pytest.approx(2 * LINEAR.stall_torque_Nm / r_prime)


def test_back_emf_damping_on_the_leg():
    r_prime = float(extension_rate_per_opening(M_REST, PARAMS))
    r_dot = 0.3
    out = am.sdk_leg_command(0.0, 0.0, M_REST, 0.0, r_dot / r_prime, PARAMS, LINEAR)
    damping = -out["f_r"] / r_dot
    assert damping == pytest.approx(2 * 0.0954**2 / (0.186 * r_prime**2), rel=1e-6)
    assert damping == pytest.approx(9.1, abs=0.1)
    out = am.sdk_leg_command(0.0, 0.0, M_REST, 2.0, 0.0, PARAMS, LINEAR)
    assert out["tau_theta"] == pytest.approx(-2 * 0.0954**2 * 2.0 / 0.186, rel=1e-6)


def test_smooth_leg_command_matches_hard_and_power_balances():
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(800):
        u_ext, u_ang = rng.uniform(-12, 12), rng.uniform(-0.3, 0.3)
        m, th_dot, m_dot = rng.uniform(1.0, 2.4), rng.uniform(-3, 3), rng.uniform(-5, 5)
        s = am.sdk_leg_command(u_ext, u_ang, m, th_dot, m_dot, PARAMS, ACT)
        h = am.sdk_leg_command_hard(u_ext, u_ang, m, th_dot, m_dot, PARAMS, ACT)
        np.testing.assert_allclose(s["electrical_power"], s["joule_heat"] + ACT.torque_constant_Nm_per_A * np.dot(s["currents"], s["motor_speeds"]), rtol=1e-9, atol=1e-9)
        if np.all(np.abs(np.abs(h["duties"]) - 1.0) >= 0.1) and np.all(
                np.min(np.abs(np.abs(h["currents"])[:, None] - CORNERS[None, :]), axis=1) >= 5.0):
            checked += 1
            np.testing.assert_allclose(s["torques"], h["torques"], atol=3e-4)
            np.testing.assert_allclose(s["currents"], h["currents"], atol=1e-4)
            assert s["tau_theta"] == pytest.approx(h["tau_theta"], abs=6e-4)
            assert s["joule_heat"] == pytest.approx(h["joule_heat"], rel=1e-5, abs=1e-4)
    assert checked > 60


def test_jacobian_matches_central_differences():
    syms = [ca.SX.sym(n) for n in ("u_ext", "u_ang", "m", "th_dot", "m_dot")]
    out = am.sdk_leg_command_sx(*syms, PARAMS, ACT)
    y = ca.vertcat(out["tau_theta"], out["f_r"], out["currents"], out["electrical_power"], out["joule_heat"])
    x = ca.vertcat(*syms)
    f = ca.Function("f", [x], [y])
    jf = ca.Function("j", [x], [ca.jacobian(y, x)])
    rng = np.random.default_rng(11)
    for _ in range(20):
        x0 = np.array([rng.uniform(-12, 12), rng.uniform(-0.5, 0.5), rng.uniform(1.0, 2.4), rng.uniform(-10, 10), rng.uniform(-15, 15)])
        jac = np.asarray(jf(x0))
        fd = np.zeros_like(jac)
        for k in range(5):
            h = 1e-6 * max(1.0, abs(x0[k]))
            e = np.zeros(5)
            e[k] = h
            fd[:, k] = (np.asarray(f(x0 + e)).ravel() - np.asarray(f(x0 - e)).ravel()) / (2 * h)
        np.testing.assert_allclose(jac, fd, rtol=1e-5, atol=1e-5 * np.abs(jac).max())


def test_template_calibration_currents_by_static_jacobian_transpose():
    m = 1.3
    phi0, phi1 = 0.2 + m, 0.2 - m
    out = am.physical_leg_force_from_command(1.5, 40.0, m, PARAMS, ACT)
    torques = np.asarray(out["torques"]).ravel()
    np.testing.assert_allclose(torques, motor_torques_from_leg_force(phi0, phi1, 1.5, 40.0, PARAMS), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(out["currents"]).ravel(), torques / 0.0954, rtol=1e-12)
    assert float(out["joule_heat"]) == pytest.approx(0.186 * np.sum((torques / 0.0954) ** 2))
    # static: no back-EMF, the battery supplies only the Joule heat
    assert float(out["electrical_power"]) == pytest.approx(float(out["joule_heat"]))
    # consistency with the voltage model: the duties it asks for, fed to the linear motor, give the force back
    moving = am.physical_leg_force_from_command(1.5, 40.0, m, PARAMS, ACT, leg_angle_rate=1.0, opening_rate=-3.0)
    d0, d1 = np.asarray(moving["duties"]).ravel()
    r_prime = float(extension_rate_per_opening(m, PARAMS))
    back = am.sdk_leg_command_hard((d0 - d1) / (2 * r_prime), (d0 + d1) / 2, m, 1.0, -3.0, PARAMS, LINEAR)
    assert back["tau_theta"] == pytest.approx(1.5) and back["f_r"] == pytest.approx(40.0)
    assert back["electrical_power"] == pytest.approx(float(moving["electrical_power"]))


def test_sdk_angle_pd_in_physical_units():
    stiffness, damping = am.sdk_pd_to_physical(2.0, 0.03, ACT, PARAMS)
    assert stiffness == pytest.approx(2 * 0.0954 * 16 * 2.0 / 0.186) and stiffness == pytest.approx(32.83, abs=0.01)
    assert damping == pytest.approx(2 * 0.0954 * 16 * 0.03 / 0.186 + 2 * 0.0954**2 / 0.186)
    assert damping == pytest.approx(0.590, abs=0.001)
    # cross-check on the motor model itself: small angle error, linear motor, hard version
    dth, th_dot = 0.01, 0.5
    u_ang = -2.0 * dth - 0.03 * th_dot
    out = am.sdk_leg_command_hard(0.0, u_ang, M_REST, th_dot, 0.0, PARAMS, LINEAR)
    assert out["tau_theta"] == pytest.approx(-stiffness * dth - damping * th_dot, rel=1e-12)
    with pytest.raises(am.ActuatorError, match="P"):
        am.sdk_pd_to_physical(float("nan"), 0.03, ACT, PARAMS)
