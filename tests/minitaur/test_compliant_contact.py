"""The compliant ground (--contact compliant): its law, its generalised forces against Pinocchio,
the momentum balances of its vector field, its modes and guards, and its admissibility report."""
import math

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from robots.minitaur import ground
from robots.minitaur.hybrid import build_hybrid
from robots.minitaur.modes import compliant_mode_name, mode_sets
from robots.minitaur.pinocchio_model import leg_indices
from robots.registry import get_model
from studies.cli import main


@pytest.fixture(scope="module")
def h():
    return build_hybrid("tripedal-vertical", contact="compliant")


def test_ground_law_closed_forms():
    k, alpha, mu, vs = 6e5, 5.0, 0.8, 5e-3
    pos, vel = ca.DM([0.1, -0.2, -1e-3]), ca.DM([0.03, -0.04, -0.2])
    f = np.asarray(ground.toe_force(pos, vel, mu, k, alpha, vs)).ravel()
    fn = k * 1e-3**1.5 * (1 + alpha * 0.2)
    assert f[2] == pytest.approx(fn, rel=1e-14)
    ut = np.array([0.03, -0.04])
    assert f[:2] == pytest.approx(-mu * fn * ut / math.sqrt(0.05**2 + vs**2), rel=1e-14)
    assert np.hypot(*f[:2]) < mu * f[2]                      # strictly inside the cone
    # no force at zero penetration (continuous at touchdown) and none above the ground
    for z in (0.0, 1e-3):
        assert np.allclose(np.asarray(ground.toe_force(ca.DM([0, 0, z]), vel, mu, k, alpha, vs)), 0.0)
    # a toe rising faster than 1/alpha feels no force (never a pull), and leaves at ground level
    rising_fast = ca.DM([0, 0, 0.5])                           # delta' = -0.5 < -1/alpha
    assert float(ground.normal_force(pos, rising_fast, k, alpha)) == 0.0
    assert float(ground.separation(pos)) == pytest.approx(1e-3)
    assert float(ground.separation(ca.DM([0, 0, 2e-3]))) < 0


def random_state(h, rng, below=()):
    """A random state; the toes of ``below`` pushed 0.5-2 mm into the ground (the trunk lowered
    and the legs extended), so that the ground acts on them."""
    q = pin.randomConfiguration(h.pin_model, -np.ones(h.nq), np.ones(h.nq))
    q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(*rng.uniform(-0.2, 0.2, 3))).coeffs()
    for leg in h.legs:                                   # extensions inside the 5-bar's reach
        q[leg_indices(h.pin_model, leg).q_extension] = rng.uniform(0.12, 0.22)
    data = h.pin_model.createData()
    pin.framesForwardKinematics(h.pin_model, data, q)
    for j, leg in enumerate(below):
        z = data.oMf[h.pin_model.getFrameId(f"{leg}_toe")].translation[2]
        if j == 0:
            q[2] -= z + rng.uniform(0.5e-3, 2e-3)
        else:                                            # first-order: extend the leg along -z
            q[leg_indices(h.pin_model, leg).q_extension] += (z - data.oMf[h.pin_model.getFrameId(
                f"{below[0]}_toe")].translation[2]) + rng.uniform(0.5e-3, 2e-3)
    return q, rng.normal(0, 0.1, h.nv)


def test_generalised_ground_forces_match_pinocchio_jacobians(h):
    rng = np.random.default_rng(11)
    params = get_model("minitaur", contact="compliant").resolve({})
    p = np.array([params[n] for n in h.parameter_names])
    data = h.pin_model.createData()
    for _ in range(5):
        q, v = random_state(h, rng)
        F, Q = (np.asarray(a) for a in h.robot.ground_forces(q, v, p))
        pin.forwardKinematics(h.pin_model, data, q, v)
        pin.updateFramePlacements(h.pin_model, data)
        for j, leg in enumerate(h.legs):
            fid = h.pin_model.getFrameId(f"{leg}_toe")
            J = pin.computeFrameJacobian(h.pin_model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
            position = data.oMf[fid].translation
            velocity = J @ v
            expected = np.asarray(ground.toe_force(ca.DM(position), ca.DM(velocity), params["friction"],
                                                   params["ground_stiffness"], params["ground_damping"],
                                                   params["slip_speed"])).ravel()
            assert F[:, j] == pytest.approx(expected, rel=1e-10, abs=1e-9)
            assert Q[:, j] == pytest.approx(J.T @ expected, rel=1e-10, abs=1e-9)


def test_vector_field_balances_linear_and_angular_momentum(h):
    """m a_com = sum F + m g and dL_com/dt = sum (p_i - c) x F_i (Pinocchio's centroidal terms):
    the controller's torques are internal, the ground's forces enter at the toes."""
    rng = np.random.default_rng(5)
    params = get_model("minitaur", contact="compliant").resolve({})
    p = np.array([params[n] for n in h.parameter_names])
    data = h.pin_model.createData()
    mass = pin.computeTotalMass(h.pin_model)
    g = h.pin_model.gravity.linear
    x = ca.SX.sym("x", h.nq + h.nv)
    for contact in (("LF",), ("LF", "LB", "RB")):
        fn = ca.Function("f", [x], list(h.robot.compliant_dynamics(x, ca.DM(p), contact, ("LF",))[:2]))
        for _ in range(3):
            q, v = random_state(h, rng, below=contact)
            a, forces = (np.asarray(o).ravel() for o in fn(np.concatenate([q, v])))
            forces = forces.reshape(-1, 3)
            pin.forwardKinematics(h.pin_model, data, q, v, a)
            pin.updateFramePlacements(h.pin_model, data)
            pin.centerOfMass(h.pin_model, data, q, v, a)
            c = data.com[0]
            total = forces.sum(axis=0)
            assert np.abs(forces[:, 2]).max() > 1.0                 # the ground does act
            assert mass * data.acom[0] == pytest.approx(total + mass * g, abs=1e-8 * max(1.0, np.abs(total).max()))
            dh = pin.computeCentroidalMomentumTimeVariation(h.pin_model, data, q, v, a)
            torque = sum((np.cross(data.oMf[h.pin_model.getFrameId(f"{leg}_toe")].translation - c, f)
                          for leg, f in zip(contact, forces)), np.zeros(3))
            assert dh.angular == pytest.approx(torque, abs=1e-8 * max(1.0, np.abs(torque).max()))


def test_modes_and_guards(h):
    legs = h.legs
    assert len(h.system.modes) == 4 ** len(legs) and "flight" in h.system.modes
    name = compliant_mode_name(("LF", "RB"), ("LF",))
    assert name == "LF+RB/LF" and mode_sets(name) == (("LF", "RB"), ("LF",))
    assert mode_sets("air/LB") == ((), ("LB",)) and mode_sets("LF/swing") == (("LF",), ())
    guards = {g.name: g for g in h.system.modes[name].guards}
    assert guards["liftoff_LF"].next_mode == "RB/LF" and guards["touchdown_LB"].next_mode == "LF+LB+RB/LF"
    assert guards["swing_LF"].next_mode == "LF+RB/swing" and guards["stance_RB"].next_mode == "LF+RB/LF+RB"
    assert all(g.reset is None for g in guards.values())       # no impacts on the compliant ground
    assert "apex" in {g.name for g in h.system.modes["flight"].guards} and "apex" not in guards


def test_one_hop_is_admissible_and_reports_the_contact(h):
    from studies.jobs.simulate import run_simulation
    model = get_model("minitaur", contact="compliant")
    result = run_simulation(model, model.resolve({"stance_compression": 0.0065}), hops=2, animation=False)
    assert result["status"] == "stopped", result["stopped"]
    c = result["physics"]["contact"]
    assert c["model"] == "compliant" and c["friction"] == 0.8 and c["admissible"]
    assert c["min_normal_force_N"] > -1e-8 and c["max_friction_utilisation"] <= 1.0
    assert c["min_normal_impulse_Ns"] is None and 8 <= c["max_events_per_hop"] <= 40
    guards = [e["guard"] for e in result["events"]]
    assert {"stance_LF", "swing_LF", "liftoff_LF", "touchdown_LF"} <= set(guards)
    assert result["options"]["contact"] == "compliant"


def test_pinned_reports_what_it_would_need(capsys):
    from studies.jobs.simulate import run_simulation
    model = get_model("minitaur", contact="pinned")
    assert model.options["contact"] == "pinned"
    c = run_simulation(model, model.resolve({}), hops=1, animation=False)["physics"]["contact"]
    # the bilateral no-slip toes: the ground pulls after touchdown and at the impacts, and the
    # sideways squeeze needs far more friction than mu = 0.8 (issue 11's numbers)
    assert c["min_normal_force_N"] < -10 and c["min_normal_impulse_Ns"] < 0
    assert c["max_friction_utilisation"] > 10 and not c["admissible"] and c["sliding"] == []


@pytest.mark.parametrize("argv", [
    ["simulate", "minitaur", "--contact", "nonsense"],
    ["simulate", "minitaur", "--set", "friction=0"],
    ["simulate", "minitaur", "--set", "friction=-1"],
    ["simulate", "minitaur", "--set", "friction=nan"],
    ["simulate", "minitaur", "--contact", "compliant", "--set", "slip_speed=0"],
    ["simulate", "minitaur", "--set", "ground_stiffness=1e6"],        # pinned has no ground law
])
def test_bad_contact_input_exits_2(capsys, argv):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.strip()


def test_no_vertical_orbit_on_the_compliant_ground_is_exit_3_with_the_reason(capsys):
    # measured: at the defaults the robot rolls onto a knee in its first hop (issue 11, item 8)
    assert main(["fixed-point", "minitaur", "--contact", "compliant"]) == 3
    err = capsys.readouterr().err
    assert "settling simulation" in err and "touched the ground" in err


def test_ground_law_has_finite_second_derivatives_on_and_off_the_ground():
    # CVODES' Newton iteration on the sensitivity equations differentiates the vector field twice:
    # a NaN or inf there (delta*sqrt(delta) at 0, power(delta, 1.5) below 0) stops the Jacobian
    z, w = ca.SX.sym("z"), ca.SX.sym("w")
    X = ca.vertcat(z, w)
    f = ground.normal_force(ca.vertcat(0, 0, z), ca.vertcat(0, 0, w), 6e5, 5.0)
    fn = ca.Function("f", [X], [f, ca.jacobian(f, X), ca.hessian(f, X)[0]])
    for point in ([1e-3, 0.1], [0.0, -0.1], [-1e-3, 0.1], [-1e-3, -0.3]):
        for out in fn(point):
            assert np.all(np.isfinite(np.asarray(out)))


def test_compliant_map_jacobian_matches_finite_differences_and_saltation():
    """One hop of the compliant robot (11 segments: touchdowns, sensed stance and swing switches,
    a re-landing toe, liftoffs): the exact Jacobian against central differences and against the
    product of flow Jacobians and saltation matrices, and the map against the simulation."""
    from robots.minitaur.hybrid import COMPLIANT_INTEGRATOR
    from stability.floquet import finite_difference_jacobian, relative_error, saltation_jacobian
    from stability.orbit import first_return, section_points, simulated_map
    from stability.poincare import poincare_map
    model = get_model("minitaur", contact="compliant")
    params = model.resolve({"stance_compression": 0.0065})
    p = model.vector(params)
    zs, _ = section_points(model.system, model.section, model.start_point(params), p, 1, t_max_per_return=2.0,
                           events_per_return=40)
    traj = first_return(model.system, model.section, zs[0], p, t_max=2.0, max_events=60)
    guards = [t.guard for t in traj.sequence()]
    assert {"stance_LF", "swing_LF", "liftoff_LF", "touchdown_LF"} <= set(guards) and len(guards) >= 10
    pmap = poincare_map(model.system, model.section, traj.sequence(), integrator_options=COMPLIANT_INTEGRATOR)
    T = traj.durations()
    value = pmap.with_jacobian(zs[0], p, T)
    z_sim, _ = simulated_map(model.system, model.section, zs[0], p, t_max=2.0, max_events=60)
    assert np.abs(value.z_next - z_sim).max() < 1e-9              # measured 4.5e-11
    # FD step 1e-6 on a map computed to 1e-12: error ~ 1e-12/1e-6 + 1e-12 |P'''|; measured 5.7e-7
    assert relative_error(value.jacobian, finite_difference_jacobian(pmap, zs[0], p, T, 1e-6)) < 5e-6
    assert relative_error(value.jacobian, saltation_jacobian(pmap, zs[0], p, T)) < 1e-8   # measured 5.7e-10


@pytest.mark.slow
def test_the_vertical_pronk_on_the_compliant_ground_is_a_stable_period_three_orbit():
    """Measured Dec 2026 (README, issue 11): at mu = 0.8 with the controller entering stance at
    6.5 mm of compression, the settled pronk repeats every 3 hops; P^3 has a stable fixed point
    (max |multiplier| 0.5227, real and negative), every cross-check passing, the ground admissible
    (no pull, friction inside the cone, toes sliding). 7 minutes from the CLI, 14 under pytest here."""
    from studies.jobs.orbit import find_orbit
    model = get_model("minitaur", contact="compliant")
    params = model.resolve({"stance_compression": 0.0065})
    fp = find_orbit(model, params, returns=3)
    assert fp.returns == 3 and fp.stable
    slowest = fp.multipliers[0].value
    assert abs(slowest.imag) < 1e-9 and slowest.real == pytest.approx(-0.5227, abs=1e-3)
    assert fp.period == pytest.approx(0.7677, abs=1e-3)
    c = fp.checks
    assert c["residual"] < 1e-10 and c["simulation_mode_sequence_matches"] and not c["piecewise_smooth"]
    assert c["multipliers_fd_max_abs_diff"] < 1e-5                 # measured 6.9e-7
    assert c["multipliers_saltation_max_abs_diff"] < 1e-8          # measured 6.0e-10
    assert c["map_vs_simulation_max_abs_err"] < 1e-8               # measured 7.5e-10
    ratio = c["decay"]["slowest_component_ratio_median_hops_1_15"]
    assert complex(ratio).real == pytest.approx(slowest.real, abs=1e-3)   # a simulation, not the Jacobian
    contact = model.diagnostics(fp.orbit, params)["contact"]
    assert contact["admissible"] and contact["sliding"]
