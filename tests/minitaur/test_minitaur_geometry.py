"""5-bar kinematics: closure, round trips, finite-difference Jacobian, virtual work."""
import numpy as np
import pytest

from robots.minitaur import geometry as geo
from robots.minitaur.parameters import load_parameters

PARAMS = load_parameters()
RNG = np.random.default_rng(7)


def random_motor_angles(n=50):
    theta = RNG.uniform(-1.0, 1.0, n)
    m = RNG.uniform(0.2, np.pi - 0.2, n)
    return theta + m, theta - m


def test_extension_range_and_resting_opening():
    assert geo.extension_from_opening(0.0, PARAMS) == pytest.approx(0.1)
    assert geo.extension_from_opening(np.pi, PARAMS) == pytest.approx(0.3)
    # MINITAUR_FACTS: r = 0.18 m at m ~ 1.64 rad, where dr/dm ~ 0.104 m/rad.
    m_rest = geo.opening_from_extension(0.18, PARAMS)
    assert m_rest == pytest.approx(1.64, abs=0.005)
    assert geo.extension_rate_per_opening(m_rest, PARAMS) == pytest.approx(0.104, abs=0.002)


def test_links_close_the_loop():
    """Each knee is l2 from the toe: the formula for r is the 5-bar's closure."""
    for phi0, phi1 in zip(*random_motor_angles()):
        theta, r = geo.leg_from_motor_angles(phi0, phi1, PARAMS)
        toe = geo.toe_position_in_leg_plane(theta, r)
        for knee in geo.knee_positions_in_leg_plane(phi0, phi1, PARAMS):
            assert np.linalg.norm(toe - knee) == pytest.approx(PARAMS.lower_link_length_m, abs=1e-14)


def test_round_trips():
    phi0, phi1 = random_motor_angles()
    theta, r = geo.leg_from_motor_angles(phi0, phi1, PARAMS)
    back0, back1 = geo.motor_angles_from_leg(theta, r, PARAMS)
    np.testing.assert_allclose(back0, phi0, atol=1e-12)
    np.testing.assert_allclose(back1, phi1, atol=1e-12)
    m = RNG.uniform(0.01, np.pi - 0.01, 50)
    np.testing.assert_allclose(geo.opening_from_extension(geo.extension_from_opening(m, PARAMS), PARAMS), m, atol=1e-9)


def test_jacobian_matches_central_differences():
    h = 1e-6
    for phi0, phi1 in zip(*random_motor_angles(20)):
        numeric = np.empty((2, 2))
        for j, step in enumerate(([h, 0.0], [0.0, h])):
            plus = geo.leg_from_motor_angles(phi0 + step[0], phi1 + step[1], PARAMS)
            minus = geo.leg_from_motor_angles(phi0 - step[0], phi1 - step[1], PARAMS)
            numeric[:, j] = (np.array(plus) - np.array(minus)) / (2 * h)
        np.testing.assert_allclose(geo.leg_jacobian(phi0, phi1, PARAMS), numeric, rtol=1e-8, atol=1e-10)


def test_torques_do_the_same_virtual_work_as_the_leg_force():
    for phi0, phi1 in zip(*random_motor_angles(20)):
        tau_theta, f_r = RNG.normal(size=2)
        torques = geo.motor_torques_from_leg_force(phi0, phi1, tau_theta, f_r, PARAMS)
        motor_rates = RNG.normal(size=2)
        leg_rates = geo.leg_jacobian(phi0, phi1, PARAMS) @ motor_rates
        assert torques @ motor_rates == pytest.approx(tau_theta * leg_rates[0] + f_r * leg_rates[1], abs=1e-13)
        back = geo.leg_force_from_motor_torques(phi0, phi1, *torques, PARAMS)
        np.testing.assert_allclose(back, [tau_theta, f_r], atol=1e-12)


def test_sdk_style_command_doubles_the_leg_force():
    """tau0 = r' u_ext + u_ang, tau1 = -r' u_ext + u_ang gives f_r = 2 u_ext, tau_theta = 2 u_ang."""
    phi0, phi1 = geo.motor_angles_from_leg(0.1, 0.18, PARAMS)
    dr_dm = geo.extension_rate_per_opening(0.5 * (phi0 - phi1), PARAMS)
    u_ext, u_ang = 1.3, -0.4
    tau_theta, f_r = geo.leg_force_from_motor_torques(phi0, phi1, dr_dm * u_ext + u_ang, -dr_dm * u_ext + u_ang, PARAMS)
    assert f_r == pytest.approx(2 * u_ext)
    assert tau_theta == pytest.approx(2 * u_ang)


def test_positive_angle_moves_the_toe_forward():
    assert geo.toe_position_in_leg_plane(0.2, 0.18)[0] > 0
    assert geo.toe_position_in_leg_plane(0.0, 0.18) == pytest.approx([0.0, -0.18])


def test_out_of_reach_extension_names_the_value():
    with pytest.raises(geo.LegGeometryError, match="0.35"):
        geo.opening_from_extension(0.35, PARAMS)
    with pytest.raises(geo.LegGeometryError, match="opening"):
        geo.leg_from_motor_angles(0.0, 0.5, PARAMS)
