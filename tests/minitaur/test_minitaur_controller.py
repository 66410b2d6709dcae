"""The leg controller of eq. closed_loop_robot (robots/minitaur/controller.py)."""
import math

import casadi as ca
import numpy as np
import pytest

from robots.minitaur import actuators
from robots.minitaur.controller import (
    PHASE_EPS, ControllerError, Gains, controller_function, leg_controller, physical_angle_gains)
from robots.minitaur.gaits import load_gait
from robots.minitaur.pinocchio_model import active_legs, build_model, leg_indices, neutral_configuration
from robots.minitaur.parameters import load_parameters

PARAMS = load_parameters()
MODEL = build_model(PARAMS, "RF")
LEGS = active_legs(MODEL)
GAIT = load_gait("tripedal-vertical")


def gains(rest=None, **kw) -> Gains:
    g = dict(kst=GAIT.kst, software_damping=GAIT.software_damping, software_spring=GAIT.software_spring,
             robot_mass=GAIT.robot_mass_kg, rest_length=rest or dict(GAIT.rest_length_m),
             touchdown_angle=dict(GAIT.touchdown_angle_rad), liftoff_angle=dict(GAIT.liftoff_angle_rad))
    g.update(kw)
    return Gains(**g)


def evaluate(q, v, stance, g, calibration="template", phase="deflection"):
    qs, vs = ca.SX.sym("q", MODEL.nq), ca.SX.sym("v", MODEL.nv)
    out = leg_controller(MODEL, qs, vs, stance, g, calibration=calibration, phase=phase, params=PARAMS)
    named = out.byproducts()
    fn = ca.Function("c", [qs, vs], [out.tau, *named.values()])
    res = fn(q, v)
    return np.asarray(res[0]).ravel(), {k: float(r) for k, r in zip(named, res[1:])}


def state(chi, chi_dot, theta=None, theta_dot=None):
    q = neutral_configuration(MODEL, PARAMS)
    v = np.zeros(MODEL.nv)
    for leg in LEGS:
        i = leg_indices(MODEL, leg)
        q[i.q_extension], v[i.v_extension] = chi[leg], chi_dot[leg]
        q[i.q_angle] = 0.0 if theta is None else theta[leg]
        v[i.v_angle] = 0.0 if theta_dot is None else theta_dot[leg]
    return q, v


def template_force(mu, beta, omega, kt, chi, chi_dot, rho):
    """The template's leg force mu (-2 beta omega chi' - omega^2 (chi - rho) + k_t cos angle x)."""
    x1, x2 = chi - rho, chi_dot / omega
    return mu * (-2 * beta * omega * chi_dot - omega**2 * (chi - rho) + kt * x2 / math.hypot(x1, x2))


@pytest.mark.parametrize("chi, chi_dot", [(0.15, -0.4), (0.16, 0.3), (0.175, 0.05), (0.12, -0.01)])
def test_template_calibration_with_equal_legs_is_the_template(chi, chi_dot):
    rho = 0.17
    g = gains(rest={leg: rho for leg in LEGS})
    q, v = state({l: chi for l in LEGS}, {l: chi_dot for l in LEGS})
    _, out = evaluate(q, v, LEGS, g)
    total = sum(out[f"leg_force_{l}"] for l in LEGS)
    expected = template_force(g.robot_mass, g.software_damping, float(g.omega), g.kst, chi, chi_dot, rho)
    assert total == pytest.approx(expected, rel=1e-12, abs=1e-12)
    # each leg carries a third of it
    for l in LEGS:
        assert out[f"leg_force_{l}"] == pytest.approx(expected / 3, rel=1e-12, abs=1e-12)


def test_ad_term_uses_averages_spring_damper_individual_data():
    g = gains()
    chi = {"LF": 0.160, "LB": 0.130, "RB": 0.170}
    chi_dot = {"LF": -0.30, "LB": -0.20, "RB": -0.35}
    omega, beta = float(g.omega), g.software_damping
    for perturbed in LEGS:
        base_q, base_v = state(chi, chi_dot)
        chi2 = dict(chi)
        chi2[perturbed] += 0.004
        q, v = state(chi2, chi_dot)
        _, a = evaluate(base_q, base_v, LEGS, g)
        _, b = evaluate(q, v, LEGS, g)
        for leg in LEGS:
            # by hand: the AD term from the averages over the stance legs, the rest per leg
            def u(c):
                x1 = np.mean([c[l] for l in LEGS]) - np.mean([g.rest_length[l] for l in LEGS])
                x2 = np.mean([chi_dot[l] for l in LEGS]) / omega
                return (-2 * beta * omega * chi_dot[leg] - omega**2 * (c[leg] - g.rest_length[leg])
                        + g.kst * x2 / math.hypot(x1, x2))
            assert b[f"command_{leg}"] == pytest.approx(u(chi2), rel=1e-12)
            change = b[f"command_{leg}"] - a[f"command_{leg}"]
            ad_change = b["ad_term"] - a["ad_term"]
            assert ad_change != 0.0
            spring = -omega**2 * 0.004 if leg == perturbed else 0.0
            assert change == pytest.approx(ad_change + spring, rel=1e-9, abs=1e-12)


def test_average_is_over_the_legs_in_stance_only():
    g = gains()
    chi = {"LF": 0.160, "LB": 0.130, "RB": 0.170}
    chi_dot = {"LF": -0.30, "LB": 0.20, "RB": -0.35}
    q, v = state(chi, chi_dot)
    _, out = evaluate(q, v, ["LF", "RB"], g)
    x1 = (0.160 + 0.170) / 2 - (g.rest_length["LF"] + g.rest_length["RB"]) / 2
    x2 = (-0.30 - 0.35) / 2 / float(g.omega)
    assert out["ad_term"] == pytest.approx(g.kst * x2 / math.hypot(x1, x2), rel=1e-12)
    # the flying leg LB: spring-damper only (held at its rest length), force shared over 2 legs
    u_lb = -2 * g.software_damping * float(g.omega) * 0.20 - float(g.omega) ** 2 * (0.130 - g.rest_length["LB"])
    assert out["command_LB"] == pytest.approx(u_lb, rel=1e-12)
    assert out["leg_force_LB"] == pytest.approx(g.robot_mass * u_lb / 2, rel=1e-12)


def test_flight_has_no_ad_term_and_holds_rest_length():
    g = gains()
    q, v = state(dict(g.rest_length), {l: 0.0 for l in LEGS})
    tau, out = evaluate(q, v, [], g)
    assert out["ad_term"] == 0.0
    for l in LEGS:
        assert out[f"leg_force_{l}"] == pytest.approx(0.0, abs=1e-12)
    q, v = state({l: g.rest_length[l] - 0.01 for l in LEGS}, {l: 0.0 for l in LEGS})
    _, out = evaluate(q, v, [], g)
    for l in LEGS:  # a PD: k_ss / n [N/m] with n = 3 active legs
        assert out[f"leg_force_{l}"] == pytest.approx(g.software_spring / 3 * 0.01, rel=1e-12)


def test_phase_angle_convention_injects_energy_and_is_defined_at_rest():
    g = gains(rest={l: 0.17 for l in LEGS})
    for chi_dot in (-0.5, -0.1, 0.1, 0.5):
        for chi in (0.14, 0.165, 0.17):
            q, v = state({l: chi for l in LEGS}, {l: chi_dot for l in LEGS})
            _, out = evaluate(q, v, LEGS, g)
            assert out["ad_term"] * chi_dot >= 0.0   # tau chi' >= 0: the AD input injects energy
            assert out["phase_x1"] == pytest.approx(chi - 0.17)
            assert out["phase_x2"] == pytest.approx(chi_dot / float(g.omega))
    q, v = state({l: 0.17 for l in LEGS}, {l: 0.0 for l in LEGS})
    _, out = evaluate(q, v, LEGS, g)
    assert out["ad_term"] == 0.0 and PHASE_EPS > 0
    # the literal reading x1 = chi_bar (an extension, not a deflection) nearly kills the AD term
    q, v = state({l: 0.15 for l in LEGS}, {l: -0.3 for l in LEGS})
    _, literal = evaluate(q, v, LEGS, g, phase="extension")
    _, default = evaluate(q, v, LEGS, g)
    assert abs(literal["ad_term"]) < 0.2 * abs(default["ad_term"])


def test_generalized_forces_sit_on_the_leg_joints():
    g = gains()
    q, v = state({"LF": 0.16, "LB": 0.13, "RB": 0.17}, {"LF": -0.2, "LB": -0.1, "RB": 0.1},
                 theta={"LF": 0.05, "LB": -0.1, "RB": 0.25}, theta_dot={"LF": 0.3, "LB": 0.0, "RB": -1.0})
    tau, out = evaluate(q, v, LEGS, g)
    assert np.all(tau[:6] == 0.0)
    kp, kd = physical_angle_gains(PARAMS)
    assert (kp, kd) == pytest.approx(actuators.sdk_pd_to_physical(2.0, 0.03, actuators.actuator_from_parameters()))
    assert kp == pytest.approx(32.8, abs=0.05) and kd == pytest.approx(0.590, abs=0.001)
    thetas = {"LF": (0.05, 0.3), "LB": (-0.1, 0.0), "RB": (0.25, -1.0)}
    for l in LEGS:
        i = leg_indices(MODEL, l)
        assert tau[i.v_extension] == out[f"leg_force_{l}"]
        theta, rate = thetas[l]
        expected = kp * (g.liftoff_angle[l] - theta) - kd * rate
        assert tau[i.v_angle] == pytest.approx(expected, rel=1e-12)
    # mechanical power is tau . v
    assert out["mechanical_power"] == pytest.approx(float(tau @ v), rel=1e-12)


def test_template_currents_from_the_jacobian_transpose():
    g = gains()
    q, v = state({l: 0.18 for l in LEGS}, {l: 0.0 for l in LEGS})
    _, out = evaluate(q, v, LEGS, g)
    kt = PARAMS.quantities["motor.torque_constant"].value
    for l in LEGS:
        # zero angle error on LF (theta_lo = 0): the two motors share the extension force
        if l == "LF":
            f = out[f"leg_force_{l}"]
            drdm = float(actuators.extension_rate_per_opening_sx(1.6378, PARAMS))
            assert out["current_LF_0"] == pytest.approx(0.5 * drdm * f / kt, rel=2e-3)
            assert out["current_LF_1"] == pytest.approx(-out["current_LF_0"], rel=1e-12)
    assert out["joule_heat"] > 0.0


def test_voltage_calibration_is_about_eight_times_the_template():
    """MINITAUR_FACTS: ~16.4 N per unit u (linear motor, 17.2 N with the table's first segment)
    vs the template's mu_r / 3 = 2.06 N: a factor 8 to 8.4 at stall, unsaturated."""
    g = gains(rest={l: 0.18 for l in LEGS}, kst=0.0, liftoff_angle={l: 0.0 for l in LEGS})
    q, v = state({l: 0.18 - 0.001 for l in LEGS}, {l: 0.0 for l in LEGS})  # u = omega^2 * 1 mm = 0.243
    _, tmpl = evaluate(q, v, LEGS, g, "template")
    _, volt = evaluate(q, v, LEGS, g, "voltage")
    u = tmpl["command_LF"]
    assert u == pytest.approx(float(g.omega) ** 2 * 0.001, rel=1e-9)
    assert tmpl["leg_force_LF"] / u == pytest.approx(GAIT.robot_mass_kg / 3, rel=1e-12)
    ratio = volt["leg_force_LF"] / tmpl["leg_force_LF"]
    assert 7.5 < ratio < 9.0, ratio
    # saturation: a command of 7 is far from 8x the template's force (table motor: 67.6 N)
    g7 = gains(rest={l: 0.18 for l in LEGS}, kst=7.0, liftoff_angle={l: 0.0 for l in LEGS})
    q, v = state({l: 0.18 for l in LEGS}, {l: 1e-6 for l in LEGS})    # cos = 1: u = 7 (+ tiny damping)
    _, volt7 = evaluate(q, v, LEGS, g7, "voltage")
    assert volt7["leg_force_LF"] == pytest.approx(67.6, abs=1.0)
    # back-EMF: extending at 0.5 m/s with u = 0 gives about -9 N s/m * 0.5 m/s
    g0 = gains(rest={l: 0.18 for l in LEGS}, kst=0.0, software_damping=0.0, liftoff_angle={l: 0.0 for l in LEGS})
    q, v = state({l: 0.18 for l in LEGS}, {l: 0.5 for l in LEGS})
    _, emf = evaluate(q, v, LEGS, g0, "voltage")
    assert emf["leg_force_LF"] == pytest.approx(-9.1 * 0.5, rel=0.1)


def test_controller_function_and_bad_options():
    fn = controller_function(MODEL, LEGS, lambda p: gains(kst=p[0]), 1)
    q, v = state({l: 0.16 for l in LEGS}, {l: -0.2 for l in LEGS})
    res = fn(q, v, [6.5])
    assert np.asarray(res[0]).shape == (MODEL.nv, 1)
    assert "leg_force_LF" in fn.name_out() and "electrical_power" in fn.name_out()
    qs, vs = ca.SX.sym("q", MODEL.nq), ca.SX.sym("v", MODEL.nv)
    with pytest.raises(ControllerError, match="calibration"):
        leg_controller(MODEL, qs, vs, LEGS, gains(), calibration="bogus")
    with pytest.raises(ControllerError, match="RF"):
        leg_controller(MODEL, qs, vs, ["RF"], gains())
    with pytest.raises(ControllerError, match="phase"):
        leg_controller(MODEL, qs, vs, LEGS, gains(), phase="bogus")


# ----------------------------------------------------------------------------------------------
# Leg-angle convention: angle_sign and angle_frame (docs/sdk_conventions.md section 5)

import pinocchio as pin  # noqa: E402

from robots.minitaur.controller import ANGLE_FRAMES, ANGLE_SIGNS, trunk_pitch_sx  # noqa: E402
from robots.minitaur.gaits import GAIT_NAMES  # noqa: E402

ANGLED = dict(chi={"LF": 0.16, "LB": 0.13, "RB": 0.17}, chi_dot={"LF": -0.2, "LB": -0.1, "RB": 0.1},
              theta={"LF": 0.05, "LB": -0.1, "RB": 0.25}, theta_dot={"LF": 0.3, "LB": 0.0, "RB": -1.0})
STANCES = (LEGS, [], ["LF", "RB"])


def evaluate_with(q, v, stance, g, calibration="template", model=MODEL, **kw):
    """tau and its Jacobian d tau / d q at (q, v)."""
    qs, vs = ca.SX.sym("q", model.nq), ca.SX.sym("v", model.nv)
    out = leg_controller(model, qs, vs, stance, g, calibration=calibration, params=PARAMS, **kw)
    fn = ca.Function("c", [qs, vs], [out.tau, ca.jacobian(out.tau, qs)])
    tau, jac = fn(q, v)
    return np.asarray(tau).ravel(), np.asarray(jac)


def quaternion_xyzw(roll=0.0, pitch=0.0, yaw=0.0):
    """q[3:7] of R = Rz(yaw) Ry(pitch) Rx(roll)."""
    quat = pin.Quaternion(pin.rpy.rpyToMatrix(roll, pitch, yaw))
    return np.array([quat.x, quat.y, quat.z, quat.w])


def negated(g):
    return gains(touchdown_angle={l: -a for l, a in g.touchdown_angle.items()},
                 liftoff_angle={l: -a for l, a in g.liftoff_angle.items()})


def test_angle_settings_constants():
    assert ANGLE_SIGNS == ("toe-forward", "toe-aft") and ANGLE_FRAMES == ("trunk", "absolute")


@pytest.mark.parametrize("calibration", ["template", "voltage"])
@pytest.mark.parametrize("alias", ["toe-aft", "sdk"])
def test_toe_aft_is_the_toe_forward_controller_with_negated_set_points(calibration, alias):
    g = gains()
    q, v = state(**ANGLED)
    q[3:7] = quaternion_xyzw(0.03, -0.07, 0.4)
    for stance in STANCES:
        aft, aft_jac = evaluate_with(q, v, stance, g, calibration, angle_sign=alias)
        fwd, fwd_jac = evaluate_with(q, v, stance, negated(g), calibration)
        np.testing.assert_array_equal(aft, fwd)
        np.testing.assert_array_equal(aft_jac, fwd_jac)
        # and it is a different controller: the set points are not symmetric (LB -0.15, RB +0.2)
        assert not np.array_equal(aft, evaluate_with(q, v, stance, g, calibration)[0])
    # with the absolute frame too: the sign maps the numbers, then the pitch is added
    aft, _ = evaluate_with(q, v, LEGS, g, calibration, angle_sign=alias, angle_frame="absolute")
    fwd, _ = evaluate_with(q, v, LEGS, negated(g), calibration, angle_frame="absolute")
    np.testing.assert_array_equal(aft, fwd)


@pytest.mark.parametrize("pitch", [-0.3, -0.0748, 0.05, 0.4])
def test_absolute_frame_shifts_the_target_by_the_trunk_pitch(pitch):
    """theta_trunk = theta_abs + pitch (pitch > 0 nose down): closed form with the template's PD."""
    g = gains()
    kp, kd = physical_angle_gains(PARAMS)
    q, v = state(**ANGLED)
    q[3:7] = [0.0, math.sin(pitch / 2), 0.0, math.cos(pitch / 2)]
    for sign_name, sign in (("toe-forward", 1.0), ("toe-aft", -1.0)):
        for stance in STANCES:
            tau, jac = evaluate_with(q, v, stance, g, angle_sign=sign_name, angle_frame="absolute")
            for l in LEGS:
                i = leg_indices(MODEL, l)
                theta, rate = ANGLED["theta"][l], ANGLED["theta_dot"][l]
                set_point = g.liftoff_angle[l] if l in stance else g.touchdown_angle[l]
                expected = kp * (sign * set_point + pitch - theta) - kd * rate
                assert tau[i.v_angle] == pytest.approx(expected, rel=1e-13, abs=1e-12)
                # exact Jacobian: d tau_theta / d pitch along the pitch path of the quaternion is kp
                dq_dpitch = np.zeros(MODEL.nq)
                dq_dpitch[3:7] = [0.0, 0.5 * math.cos(pitch / 2), 0.0, -0.5 * math.sin(pitch / 2)]
                assert jac[i.v_angle] @ dq_dpitch == pytest.approx(kp, rel=1e-12)
            # the same as the trunk-frame controller with the set points shifted by the pitch
            shifted = gains(touchdown_angle={l: sign * a + pitch for l, a in g.touchdown_angle.items()},
                            liftoff_angle={l: sign * a + pitch for l, a in g.liftoff_angle.items()})
            np.testing.assert_allclose(tau, evaluate_with(q, v, stance, shifted)[0], rtol=1e-13, atol=1e-12)


@pytest.mark.parametrize("calibration", ["template", "voltage"])
def test_absolute_and_trunk_frames_agree_exactly_at_zero_pitch(calibration):
    g = gains()
    q, v = state(**ANGLED)
    for quat in ([0.0, 0.0, 0.0, 1.0], quaternion_xyzw(yaw=0.9), 2.5 * quaternion_xyzw(yaw=-2.0)):
        q[3:7] = quat
        for stance in STANCES:
            for sign in ANGLE_SIGNS:
                absolute, _ = evaluate_with(q, v, stance, g, calibration, angle_sign=sign, angle_frame="absolute")
                trunk, _ = evaluate_with(q, v, stance, g, calibration, angle_sign=sign)
                np.testing.assert_array_equal(absolute, trunk)
    # and they differ once the trunk pitches
    q[3:7] = quaternion_xyzw(pitch=0.1)
    assert not np.array_equal(evaluate_with(q, v, LEGS, g, calibration, angle_frame="absolute")[0],
                              evaluate_with(q, v, LEGS, g, calibration)[0])


def test_pitch_expression_is_pinocchios_zyx_pitch():
    qs = ca.SX.sym("q", MODEL.nq)
    pitch = ca.Function("pitch", [qs], [trunk_pitch_sx(qs)])
    rng = np.random.default_rng(11)
    q = neutral_configuration(MODEL, PARAMS)
    for k in range(200):
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        rotation = pin.Quaternion(quat[3], quat[0], quat[1], quat[2]).toRotationMatrix()
        expected = pin.rpy.matrixToRpy(rotation)[1]
        q[3:7] = quat
        assert float(pitch(q)) == pytest.approx(expected, abs=1e-12), quat
        q[3:7] = (0.5 + k / 100.0) * quat  # independent of the quaternion's norm
        assert float(pitch(q)) == pytest.approx(expected, abs=1e-12), quat
    # sense: positive = nose down (the trunk's x axis dips below the horizon)
    q[3:7] = quaternion_xyzw(pitch=0.2)
    assert float(pitch(q)) == pytest.approx(0.2, abs=1e-15)
    rotation = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
    assert rotation[2, 0] == pytest.approx(-math.sin(0.2))


@pytest.mark.parametrize("yaw, pitch", [(0.0, 0.2), (1.1, -0.15), (-2.5, 0.35)])
def test_absolute_set_point_is_the_legs_angle_to_the_vertical(yaw, pitch):
    """Physical check with Pinocchio's kinematics: the joint angle the absolute-frame PD drives to
    puts the toe at angle theta_abs from the vertical below the hip (+ = toward the heading)."""
    g = gains()
    kp, _ = physical_angle_gains(PARAMS)
    q, v = state(ANGLED["chi"], {l: 0.0 for l in LEGS})  # leg angles 0, no rates
    q[3:7] = quaternion_xyzw(pitch=pitch, yaw=yaw)
    tau, _ = evaluate_with(q, v, LEGS, g, angle_frame="absolute")
    data = MODEL.createData()
    heading = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    for l in LEGS:
        i = leg_indices(MODEL, l)
        q_target = q.copy()
        q_target[i.q_angle] = tau[i.v_angle] / kp  # the set point: zero angle error there
        pin.framesForwardKinematics(MODEL, data, q_target)
        hip = data.oMf[MODEL.getFrameId(f"{l}_thigh")].translation
        toe = data.oMf[MODEL.getFrameId(f"{l}_toe")].translation
        leg = (toe - hip) / np.linalg.norm(toe - hip)
        theta_abs = g.liftoff_angle[l]
        np.testing.assert_allclose(leg, math.sin(theta_abs) * heading + [0.0, 0.0, -math.cos(theta_abs)],
                                   atol=1e-12)


@pytest.mark.parametrize("name", GAIT_NAMES)
@pytest.mark.parametrize("calibration", ["template", "voltage"])
def test_shipped_gaits_give_bit_identical_tau_with_their_settings(name, calibration):
    """The shipped files' settings are today's convention: tau and d tau/dq are bit for bit those
    of the controller called without the new keywords (which is the code before them)."""
    gait = load_gait(name)
    assert (gait.angle_sign, gait.angle_frame) == ("toe-forward", "trunk")
    model = MODEL if gait.missing_leg == "RF" else build_model(PARAMS, gait.missing_leg)
    legs = active_legs(model)
    g = Gains(kst=gait.kst, software_damping=gait.software_damping, software_spring=gait.software_spring,
              robot_mass=gait.robot_mass_kg, rest_length=dict(gait.rest_length_m),
              touchdown_angle=dict(gait.touchdown_angle_rad), liftoff_angle=dict(gait.liftoff_angle_rad))
    rng = np.random.default_rng(3)
    qs, vs = ca.SX.sym("q", model.nq), ca.SX.sym("v", model.nv)
    for stance in (legs, [], legs[:2]):
        with_settings = leg_controller(model, qs, vs, stance, g, calibration=calibration, params=PARAMS,
                                       angle_sign=gait.angle_sign, angle_frame=gait.angle_frame)
        without = leg_controller(model, qs, vs, stance, g, calibration=calibration, params=PARAMS)
        assert str(with_settings.tau) == str(without.tau)  # the same expression, not just the same values
        fa = ca.Function("a", [qs, vs], [with_settings.tau, ca.jacobian(with_settings.tau, qs)])
        fb = ca.Function("b", [qs, vs], [without.tau, ca.jacobian(without.tau, qs)])
        for _ in range(3):
            q = neutral_configuration(model, PARAMS)
            quat = rng.normal(size=4)
            q[3:7] = quat / np.linalg.norm(quat)
            for leg in legs:
                i = leg_indices(model, leg)
                q[i.q_extension], q[i.q_angle] = 0.15 + 0.03 * rng.random(), 0.3 * rng.normal()
            v = rng.normal(size=model.nv)
            for a, b in zip(fa(q, v), fb(q, v)):
                np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_bad_angle_settings_are_named():
    qs, vs = ca.SX.sym("q", MODEL.nq), ca.SX.sym("v", MODEL.nv)
    with pytest.raises(ControllerError, match=r"angle_sign = 'toe-backward'"):
        leg_controller(MODEL, qs, vs, LEGS, gains(), angle_sign="toe-backward")
    with pytest.raises(ControllerError, match=r"angle_frame = 'world'.*\('trunk', 'absolute'\)"):
        leg_controller(MODEL, qs, vs, LEGS, gains(), angle_frame="world")


@pytest.mark.parametrize("calibration", ["template", "voltage"])
def test_stance_legs_servo_to_the_liftoff_angle_and_flight_legs_to_the_touchdown_angle(calibration):
    """The paper's fixed-angle stepping (Sec. III, Table 'Control Parameters'): a leg in stance is
    driven to theta_lo ("when the robot is lifting off, theta_lo is set"), a leg in flight to
    theta_td. With the tripedal fore-aft gait's angles, which differ per leg (the vertical gait's
    are equal, so no other test sees the two swapped): at each leg's own set point and at rest
    the angle torque is zero, and one radian off it gives the PD's P gain, in the mode where that
    set point applies and not in the other."""
    fore_aft = load_gait("tripedal-fore-aft")
    td, lo = dict(fore_aft.touchdown_angle_rad), dict(fore_aft.liftoff_angle_rad)
    assert all(td[l] != lo[l] for l in LEGS)
    g = gains(touchdown_angle=td, liftoff_angle=lo)
    chi = {"LF": 0.16, "LB": 0.13, "RB": 0.17}
    zero = {l: 0.0 for l in LEGS}
    for stance in (LEGS, [], ["LF", "RB"]):
        target = {l: lo[l] if l in stance else td[l] for l in LEGS}
        other = {l: td[l] if l in stance else lo[l] for l in LEGS}
        q, v = state(chi, zero, theta=target, theta_dot=zero)
        tau, _ = evaluate_with(q, v, stance, g, calibration)
        q_off, _ = state(chi, zero, theta={l: target[l] - 1.0 for l in LEGS}, theta_dot=zero)
        tau_off, _ = evaluate_with(q_off, v, stance, g, calibration)
        q_other, _ = state(chi, zero, theta=other, theta_dot=zero)
        tau_other, _ = evaluate_with(q_other, v, stance, g, calibration)
        for l in LEGS:
            i = leg_indices(MODEL, l).v_angle
            assert abs(tau[i]) < 1e-12, (stance, l)
            assert tau_off[i] > 0.0 and abs(tau_other[i]) > 1e-3 * abs(tau_off[i]), (stance, l)
            if calibration == "template":
                assert tau_off[i] == pytest.approx(physical_angle_gains(PARAMS)[0], rel=1e-12)


# -- the by-products' bookkeeping (survivors of the controller's mutation run, Dec 24 2026) --------

MIXED = dict(chi={"LF": 0.16, "LB": 0.13, "RB": 0.17}, chi_dot={"LF": -0.2, "LB": -0.1, "RB": 0.1},
             theta={"LF": 0.05, "LB": -0.1, "RB": 0.25}, theta_dot={"LF": 0.3, "LB": 0.0, "RB": -1.0})


@pytest.mark.parametrize("stance", [LEGS, ("LF", "RB"), ()])
def test_template_battery_power_is_joule_heat_plus_the_mechanical_power(stance):
    """Under "template" the motors are linear and static (actuators.physical_leg_force_from_command):
    per motor V d I = R I^2 + Kt I omega, and (tau0, tau1) = J^T (tau_theta, f_r) conserves power,
    so sum Kt I omega = tau . v. Hence electrical = joule + mechanical, with joule = R sum I^2 over
    the six motors' currents and each motor's torque, duty and current consistent with its leg's
    (tau_theta, f_r) and rates: a power summed with the wrong sign or from a non-zero start, or a
    by-product filed under another leg's or quantity's name, breaks one of these."""
    act = actuators.actuator_from_parameters(PARAMS)
    kt, res, volt = act.torque_constant_Nm_per_A, act.resistance_ohm, act.battery_voltage_V
    q, v = state(**MIXED)
    tau, out = evaluate(q, v, stance, gains())
    currents = [out[f"current_{l}_{k}"] for l in LEGS for k in range(2)]
    assert out["joule_heat"] == pytest.approx(res * sum(i * i for i in currents), rel=1e-12)
    assert out["mechanical_power"] == pytest.approx(float(tau @ v), rel=1e-12)
    assert out["electrical_power"] == pytest.approx(out["joule_heat"] + out["mechanical_power"], rel=1e-12)
    for l in LEGS:
        i = leg_indices(MODEL, l)
        assert out[f"angle_torque_{l}"] == tau[i.v_angle]
        drdm = float(actuators.extension_rate_per_opening_sx(
            float(ca.acos((PARAMS.lower_link_length_m**2 - PARAMS.upper_link_length_m**2 - MIXED["chi"][l]**2)
                          / (2 * PARAMS.upper_link_length_m * MIXED["chi"][l]))), PARAMS))
        t0, t1 = out[f"motor_torque_{l}_0"], out[f"motor_torque_{l}_1"]
        assert t0 + t1 == pytest.approx(out[f"angle_torque_{l}"], rel=1e-12, abs=1e-12)
        assert t0 - t1 == pytest.approx(drdm * out[f"leg_force_{l}"], rel=1e-12, abs=1e-12)
        m_dot = MIXED["chi_dot"][l] / drdm
        for k, (torque, speed) in enumerate(((t0, MIXED["theta_dot"][l] + m_dot), (t1, MIXED["theta_dot"][l] - m_dot))):
            current = out[f"current_{l}_{k}"]
            assert current == pytest.approx(torque / kt, rel=1e-12, abs=1e-15)
            assert out[f"duty_{l}_{k}"] == pytest.approx((res * current + kt * speed) / volt, rel=1e-12, abs=1e-15)


def test_voltage_joule_heat_is_r_times_the_sum_of_squared_currents():
    act = actuators.actuator_from_parameters(PARAMS)
    q, v = state(**MIXED)
    _, out = evaluate(q, v, LEGS, gains(), "voltage")
    currents = [out[f"current_{l}_{k}"] for l in LEGS for k in range(2)]
    assert min(abs(i) for i in currents) > 0.0
    assert out["joule_heat"] == pytest.approx(act.resistance_ohm * sum(i * i for i in currents), rel=1e-12)
    # the battery power is then the heat plus the shaft power: it exceeds the heat where the legs do work
    assert out["electrical_power"] != pytest.approx(out["joule_heat"], rel=1e-3)


@pytest.mark.parametrize("scale", [1.0, 3.0])
def test_the_phase_regularisation_is_phase_eps_metres(scale):
    """|x| = sqrt(x1^2 + x2^2 + PHASE_EPS^2): at x1 = 0, x2 = s PHASE_EPS the AD term is
    k_st s / sqrt(s^2 + 1) exactly (1/sqrt 2 of k_st at s = 1), a closed form that a different
    regularisation (eps doubled, or eps^3 in place of eps^2) misses by 30 % or more."""
    g = gains(rest={l: 0.17 for l in LEGS})
    rate = scale * PHASE_EPS * float(g.omega)          # chi' = x2 omega
    q, v = state({l: 0.17 for l in LEGS}, {l: rate for l in LEGS})
    _, out = evaluate(q, v, LEGS, g)
    assert out["phase_x1"] == 0.0
    assert out["ad_term"] == pytest.approx(g.kst * scale / math.sqrt(scale**2 + 1.0), rel=1e-9)
