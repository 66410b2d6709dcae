"""The three-legged Minitaur's pronking orbit: the apex section and the fixed point with its checks."""

import math

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from robots.minitaur.casadi_spatial import heading_and_tilt
from robots.minitaur.hybrid import hybrid_of
from robots.registry import get_model


@pytest.fixture(scope="module")
def voltage():
    return get_model("minitaur", gait="tripedal-vertical", calibration="voltage", contact="pinned")


def _functions(model):
    sec, sys_ = model.section, model.system
    zs, ps = ca.SX.sym("z", sec.nz), ca.SX.sym("p", sys_.np)
    xs = ca.SX.sym("x", sys_.nx)
    lift = ca.Function("lift", [zs, ps], [sec.lift(zs, ps)])
    project = ca.Function("project", [xs, ps], [sec.project(xs, ps)])
    round_trip_jac = ca.Function("J", [zs, ps], [ca.jacobian(sec.project(sec.lift(zs, ps), ps), zs)])
    apex = ca.Function("apex", [xs, ps], [sys_.modes[sec.mode].guard(sec.guard).function(xs, ps)])
    return lift, project, round_trip_jac, apex


def _vec(fn, *args):
    return np.asarray(fn(*args)).reshape(-1)


def _yawed(h, x, yaw, shift):
    """The state rotated about the world vertical by ``yaw`` and shifted horizontally."""
    rot = pin.utils.rpyToMatrix(0.0, 0.0, yaw)
    q = x[: h.nq].copy()
    q[:3] = rot @ q[:3] + np.array([shift[0], shift[1], 0.0])
    quat = pin.Quaternion(rot) * pin.Quaternion(x[6], x[3], x[4], x[5])
    q[3:7] = [quat.x, quat.y, quat.z, quat.w]
    return np.concatenate([q, x[h.nq:]])      # trunk-frame velocities are unchanged


def test_apex_section_coordinates_round_trip_and_land_on_the_apex(voltage):
    m, h = voltage, hybrid_of(voltage)
    params = m.resolve({})
    p = m.vector(params)
    lift, project, jac, apex = _functions(m)
    assert m.section.nz == 20     # nx = 25 less x, y, heading, |quat| and the vertical velocity
    assert m.section.coordinate_names[:3] == ["z", "tilt_x", "tilt_y"]
    z0 = m.start_point(params)
    rng = np.random.default_rng(7)
    for scale in (0.0, 1e-6, 0.05, 0.3):
        z = z0 + scale * rng.standard_normal(z0.size)
        x = _vec(lift, z, p)
        assert np.abs(_vec(project, x, p) - z).max() < 1e-13
        assert abs(float(apex(x, p))) < 1e-13                       # on the section: CoM z' = 0
        assert np.linalg.norm(x[3:7]) == pytest.approx(1.0, abs=1e-14)
        assert x[0] == 0.0 and x[1] == 0.0 and abs(heading_and_tilt(ca.DM(x[3:7]))[0]) < 1e-15
        assert np.abs(np.asarray(jac(z, p)) - np.eye(z.size)).max() < 1e-12
        # the removed coordinates are cyclic: a yawed, shifted copy projects to the same z,
        # and so does the other sign of the quaternion or a slightly non-unit one
        x2 = _yawed(h, x, rng.uniform(-math.pi, math.pi), rng.standard_normal(2))
        assert np.abs(_vec(project, x2, p) - z).max() < 1e-13
        x3 = x2.copy()
        x3[3:7] *= -1.0 + 1e-9
        assert np.abs(_vec(project, x3, p) - z).max() < 1e-13


def test_tilt_is_the_rotation_vector_in_the_heading_frame(voltage):
    m, h = voltage, hybrid_of(voltage)
    p = m.vector(m.resolve({}))
    _, project, _, _ = _functions(m)
    x = np.zeros(m.system.nx)
    x[2] = 0.2
    for roll, pitch, yaw in ((0.3, 0.0, 1.1), (0.0, -0.2, -2.0), (1e-5, 2e-5, 0.4)):
        rot = pin.utils.rpyToMatrix(0.0, 0.0, yaw) @ pin.exp3(np.array([roll, pitch, 0.0]))
        quat = pin.Quaternion(rot)
        x[3:7] = [quat.x, quat.y, quat.z, quat.w]
        v_world = np.array([0.3, -0.1, 0.05])
        w_world = np.array([0.2, 0.4, -0.7])
        x[h.nq:h.nq + 3] = rot.T @ v_world
        x[h.nq + 3:h.nq + 6] = rot.T @ w_world
        z = _vec(project, x, p)
        heading, tilt, _ = heading_and_tilt(ca.DM(x[3:7]))
        assert float(heading) == pytest.approx(yaw, abs=1e-14)
        assert z[1:3] == pytest.approx([roll, pitch], abs=1e-14)
        rz = pin.utils.rpyToMatrix(0.0, 0.0, yaw)
        nl = 2 * len(h.legs)
        assert z[3 + nl:5 + nl] == pytest.approx((rz.T @ v_world)[:2], abs=1e-14)
        assert z[5 + nl:8 + nl] == pytest.approx(rz.T @ w_world, abs=1e-14)


@pytest.mark.slow
def test_tripedal_vertical_pronking_orbit_and_its_checks(voltage):
    """~4-5 min: settle 20 hops, Newton with the exact Jacobian (~13 s per evaluation), checks."""
    from studies.jobs.orbit import find_orbit, orbit_report

    params = voltage.resolve({})
    fp = find_orbit(voltage, params)
    rep = orbit_report(voltage, params, fp)
    assert [f"{t.mode}[{t.guard}]" for t in fp.sequence] == [
        "flight[touchdown_RB]", "RB[touchdown_LB]", "LB+RB[touchdown_LF]", "LF+LB+RB[liftoff_force_LB]",
        "LF+RB[liftoff_extension_RB]", "LF[liftoff_force_LF]", "flight[apex]"]
    assert fp.residual < 1e-10
    assert 0.24 < fp.period < 0.26
    assert 0.18 < rep["apex_height"] < 0.195
    assert fp.stable
    ch = rep["checks"]
    assert not ch["piecewise_smooth"] and ch["simulation_mode_sequence_matches"]
    assert ch["map_vs_simulation_max_abs_err"] < 1e-7
    # the map is the variational route (stability.variational); its checks are central differences
    # of that map and the saltation product over SciPy's integration of the variational equation
    # (measured Dec 2026: 6e-8, multipliers 6e-9; saltation 7e-9, multipliers 1e-10)
    assert voltage.solve.integrator == "variational"
    assert ch["jacobian_fd_max_rel_err"] < 1e-6
    assert ch["multipliers_fd_max_abs_diff"] < 1e-6
    assert ch["jacobian_saltation_max_rel_err"] < 1e-7
    assert ch["multipliers_saltation_max_abs_diff"] < 1e-8
    # the plastic impacts collapse 12 of the 20 directions (three toes pinned)
    assert rep["impact_zeros"] == 12 and rep["jacobian_rank"] == 8
    assert len([m for m in rep["multipliers"] if not m.get("impact_zero")]) == 8
    lam1 = fp.multipliers[0].value
    assert abs(lam1.imag) < 1e-12
    decay = ch["decay"]
    assert decay["slowest_component_ratio_median_hops_1_15"]["re"] == pytest.approx(lam1.real, abs=1e-3)
    assert decay["fitted_rate_per_hop"] == pytest.approx(abs(lam1), abs=0.02)


@pytest.mark.slow
def test_variational_map_agrees_with_the_cvodes_route_at_the_orbit(voltage):
    """~2 min (longer with a cold compile cache): the robot's map and Jacobians by the two routes,
    CVODES Adams with CasADi's forward sensitivities and rootfinders, and the variational
    equations with implicit event derivatives (measured Dec 2026: values 1.7e-11, Jacobian 1.2e-9
    relative, parameter Jacobian 5e-10)."""
    from robots.minitaur.hybrid import ROBOT_INTEGRATOR
    from stability import poincare_map
    from studies.jobs.orbit import find_orbit

    params = voltage.resolve({})
    p = voltage.vector(params)
    fp = find_orbit(voltage, params, check=False)
    args = (voltage.system, voltage.section, fp.sequence)
    va = poincare_map(*args, "variational", ROBOT_INTEGRATOR).with_parameter_jacobian(fp.z, p, fp.durations)
    cv = poincare_map(*args, "cvodes", ROBOT_INTEGRATOR).with_parameter_jacobian(fp.z, p, fp.durations)
    assert np.abs(va.z_next - cv.z_next).max() < 1e-9
    assert np.abs(va.durations - cv.durations).max() < 1e-10
    for a, b in ((va.jacobian, cv.jacobian), (va.parameter_jacobian, cv.parameter_jacobian)):
        assert np.abs(a - b).max() / max(1.0, np.abs(b).max()) < 1e-8
    ea, eb = np.linalg.eigvals(va.jacobian), np.linalg.eigvals(cv.jacobian)
    for lam in ea[np.abs(ea) > 1e-3]:
        assert np.abs(eb - lam).min() < 1e-8


def test_the_robustness_perturbations_are_what_they_say(voltage):
    """The robot's named perturbations for the robustness study, through the section's lift and
    Pinocchio's centroidal momentum (an independent route): an impulse P at the CoM, fore-aft or
    sideways, changes the robot's linear momentum by exactly P along the heading frame's x or y
    and neither its angular momentum about the CoM nor any joint rate; apex height, roll and pitch
    move only the trunk height and the tilt rotation vector's x and y."""
    h = hybrid_of(voltage)
    lift, project, _, _ = _functions(voltage)
    params = voltage.resolve({})
    p = voltage.vector(params)
    z = voltage.start_point(params)
    z[3 + 2 * len(h.legs)] = 0.05        # some forward speed and a tilt, so the frames matter
    z[1:3] = [0.04, -0.03]
    perts = {pp.name: pp for pp in voltage.perturbations}
    assert list(perts) == ["apex_height", "roll", "pitch", "fore_aft_speed", "impulse_fore_aft", "impulse_sideways"]
    data = h.pin_model.createData()

    def momentum(zz):
        x = _vec(lift, zz, p)
        q, v = x[: h.nq], x[h.nq:]
        hg = pin.computeCentroidalMomentum(h.pin_model, data, q, v)
        return np.concatenate([hg.linear, hg.angular]), v
    base, v0 = momentum(z)
    mass = sum(i.mass for i in h.pin_model.inertias)
    for name, axis in (("impulse_fore_aft", 0), ("impulse_sideways", 1)):
        P = 0.7   # N s
        pushed, v1 = momentum(z + P * np.asarray(perts[name].direction))
        expected = base.copy()
        expected[axis] += P            # heading 0: the heading frame's axes are the world's
        np.testing.assert_allclose(pushed, expected, rtol=0, atol=1e-12 * mass)
        np.testing.assert_allclose(v1[6:], v0[6:], rtol=0, atol=0)
    assert perts["impulse_fore_aft"].direction[3 + 2 * len(h.legs)] == pytest.approx(1.0 / mass, rel=1e-12)
    names = voltage.section.coordinate_names
    for name, coord in (("apex_height", "z"), ("roll", "tilt_x"), ("pitch", "tilt_y"), ("fore_aft_speed", "vx_heading")):
        d = np.asarray(perts[name].direction)
        assert d[names.index(coord)] == 1.0 and np.count_nonzero(d) == 1
