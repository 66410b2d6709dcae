"""The ``variational`` map route (stability.variational) against closed forms, the CVODES route
(CasADi's integrators and sensitivities: another integrator, another differentiation), central
differences and Liouville's formula.

Which bugs these catch: a wrong Runge-Kutta tableau or step control (closed-form values), a
missing saltation term or a wrong sign in the implicit event derivative (the event times of the
nonlinear templates depend on the state, so the Jacobians would differ from CVODES'), a dropped
parameter column (df/dp, dg/dp, dR/dp: the parameter Jacobians), a reset Jacobian applied on the
wrong side (the kicked ball's multiplier is its restitution).
"""
import math

import casadi as ca
import numpy as np
import pytest

from robots.registry import get_model
from robots.templates import slip
from stability import (FALLING, RISING, Guard, HybridSystem, Mode, Section, Variable, first_return, fixed_point,
                       liouville_multiplier, poincare_map)
from stability.system import ModeSequence, Transition
from stability.floquet import finite_difference_jacobian, saltation_jacobian
from stability.poincare import MapError
from stability.variational import VariationalMap
from toy_systems import kicked_ball


def damped_oscillator(guard_scale: float = 1.0) -> tuple[HybridSystem, Section]:
    """x'' + 2 zeta w x' + w^2 x = 0, integrated (no closed-form flow given to the engine); each
    downward pass through x = 0 (guard ``guard_scale`` x) multiplies the speed by k. Apex map
    h -> lambda h, in closed form."""
    def field(x, p):
        w, zeta = p[0], p[1]
        return ca.vertcat(x[1], -w ** 2 * x[0] - 2 * zeta * w * x[1])

    run = Mode("run", field, (
        Guard("pass", lambda x, p: guard_scale * x[0], FALLING, next_mode="run",
              reset=lambda x, p: ca.vertcat(x[0], p[2] * x[1])),
        Guard("apex", lambda x, p: x[1], FALLING, next_mode="run"),
    ))
    system = HybridSystem("oscillator", (Variable("x", "m"), Variable("v", "m/s")),
                          (Variable("w", "rad/s"), Variable("zeta"), Variable("k")), {"run": run})
    section = Section("run", "apex", (Variable("h", "m"),), lambda z, p: ca.vertcat(z[0], 0.0),
                      lambda x, p: x[0], removed=("flow direction (apex)",))
    return system, section


def oscillator_closed_form(h, w, zeta, k):
    """(h', t_pass, t_apex): the apex after one pass, from the solution of the damped oscillator."""
    s, wd = zeta * w, w * math.sqrt(1 - zeta ** 2)
    # from (h, 0): x = h e^{-st}(cos wd t + s/wd sin wd t) = 0 -> tan(wd t) = -wd/s, t in (pi/2, pi)/wd
    t1 = (math.pi - math.atan(wd / s)) / wd
    v1 = -h * math.exp(-s * t1) * (w ** 2 / wd) * math.sin(wd * t1)
    # from (0, k v1): v = k v1 e^{-st}(cos wd t - s/wd sin wd t) = 0 -> tan(wd t) = wd/s; the first
    # zero is the bottom (v rising through 0), the apex is the second, half a period later
    t2 = (math.atan(wd / s) + math.pi) / wd
    h_next = k * v1 * math.exp(-s * t2) * math.sin(wd * t2) / wd
    return h_next, t1, t2


def test_integrated_segments_match_the_closed_form():
    system, section = damped_oscillator()
    w, zeta, k, h = 7.0, 0.05, 1.3, 0.2
    p = [w, zeta, k]
    traj = first_return(system, section, [h], p)
    vm = poincare_map(system, section, traj.sequence(), "variational")
    assert isinstance(vm, VariationalMap)
    mv = vm.with_parameter_jacobian([h], p, traj.durations())
    h_next, t1, t2 = oscillator_closed_form(h, w, zeta, k)
    assert mv.z_next[0] == pytest.approx(h_next, rel=1e-11)
    assert mv.durations == pytest.approx([t1, t2], rel=1e-12)
    # the map is linear in h and in k: dh'/dh = h'/h, dh'/dk = h'/k; d/dw and d/dzeta by
    # central differences of the closed form
    assert mv.jacobian[0, 0] == pytest.approx(h_next / h, rel=1e-10)
    assert mv.parameter_jacobian[0, 2] == pytest.approx(h_next / k, rel=1e-10)
    for j, (name, step) in enumerate((("w", 1e-5), ("zeta", 1e-6))):
        up, down = list(p), list(p)
        up[j] += step
        down[j] -= step
        fd = (oscillator_closed_form(h, *up)[0] - oscillator_closed_form(h, *down)[0]) / (2 * step)
        assert mv.parameter_jacobian[0, j] == pytest.approx(fd, rel=1e-7), name


@pytest.mark.parametrize("guard_scale", [1e-6, 1e-9])
def test_a_guard_in_small_units_still_gives_the_event_time(guard_scale):
    """A guard whose values are tiny in its own units (as a toe's slip speed squared, ~1e-6 m^2/s^2):
    |g| <= 1e-13 alone would stop the event Newton iteration up to 1e-13 / (guard_scale |x'|) s
    from the event (0.1 us and 0.1 ms here). Measured on the robot (Dec 22 2026): that left the
    map's value flipping by 6e-10 between points 1e-11 apart. The event times and the map must
    match the closed form as with a unit guard. Catches stopping on |g| alone again."""
    system, section = damped_oscillator(guard_scale)
    w, zeta, k, h = 7.0, 0.05, 1.3, 0.2
    p = [w, zeta, k]
    traj = first_return(system, section, [h], p)
    h_next, t1, t2 = oscillator_closed_form(h, w, zeta, k)
    for guess in (traj.durations(), [t1 * (1 + 1e-3), t2]):
        mv = poincare_map(system, section, traj.sequence(), "variational").with_jacobian([h], p, guess)
        assert mv.durations == pytest.approx([t1, t2], rel=1e-12, abs=1e-13)
        assert mv.z_next[0] == pytest.approx(h_next, rel=1e-11)
        assert mv.jacobian[0, 0] == pytest.approx(h_next / h, rel=1e-10)


def test_closed_form_flows_and_resets_kicked_ball():
    # multiplier = restitution e exactly; parameter derivatives from h* = b^2 / (2 g (1 - e)^2)
    system, section = kicked_ball()
    g, e, b = 9.81, 0.6, 2.0
    fp = fixed_point(system, section, [g, e, b], [0.3], integrator="variational", check=False)
    h_star = b ** 2 / (2 * g * (1 - e) ** 2)
    assert fp.z[0] == pytest.approx(h_star, rel=1e-12)
    vm = poincare_map(system, section, fp.sequence, "variational")
    mv = vm.with_parameter_jacobian(fp.z, [g, e, b], fp.durations)
    assert mv.jacobian[0, 0] == pytest.approx(e, rel=1e-12)
    # h' = (e sqrt(2 g h) + b)^2 / (2 g): dh'/db = 2 (e sqrt(2 g h) + b) / (2 g) at h*
    v_up = e * math.sqrt(2 * g * h_star) + b
    assert mv.parameter_jacobian[0, 2] == pytest.approx(v_up / g, rel=1e-12)
    assert mv.parameter_jacobian[0, 1] == pytest.approx(v_up * math.sqrt(2 * g * h_star) / g, rel=1e-12)


HOPPER = get_model("hopper")


@pytest.mark.parametrize("kt, c", [(2.0, 11.9), (5.5, 11.9), (3.0, 3.2)])
def test_hopper_agrees_with_the_cvodes_route_and_liouville(kt, c):
    prm = HOPPER.resolve({"kt": kt, "c": c})
    p = HOPPER.vector(prm)
    fp = fixed_point(HOPPER.system, HOPPER.section, p, HOPPER.initial_guess(prm), integrator="variational")
    cv = poincare_map(HOPPER.system, HOPPER.section, fp.sequence).with_parameter_jacobian(fp.z, p, fp.durations)
    vm = poincare_map(HOPPER.system, HOPPER.section, fp.sequence, "variational")
    va = vm.with_parameter_jacobian(fp.z, p, fp.durations)
    assert np.abs(va.z_next - cv.z_next).max() < 1e-10
    assert np.abs(va.durations - cv.durations).max() < 1e-10   # CVODES: ~1e-10 over a stance
    assert np.abs(va.jacobian - cv.jacobian).max() < 1e-8
    assert np.abs(va.parameter_jacobian - cv.parameter_jacobian).max() < 1e-8 * max(1, np.abs(cv.parameter_jacobian).max())
    assert liouville_multiplier(vm, fp.z, p, fp.durations) == pytest.approx(fp.multipliers[0].value.real, rel=1e-8)
    # the checks of a variational fixed point: central differences and the saltation product
    # (SciPy on the variational equation)
    assert fp.checks["jacobian_fd_max_rel_err"] < 1e-6
    assert fp.checks["jacobian_saltation_max_rel_err"] < 1e-9
    assert fp.checks["map_vs_simulation_max_abs_err"] < 1e-8


def test_slip_agrees_with_the_cvodes_route():
    # two state-dependent events with closed-form flight and an integrated stance (4 states)
    model = slip.model()
    prm = model.resolve({"touchdown_angle": 68.0})
    p = model.vector(prm)
    fp = fixed_point(model.system, model.section, p, [0.95], integrator="variational", check=False)
    assert fp.z[0] == pytest.approx(0.9402671444, abs=1e-8)   # the SciPy baseline (tests/test_slip.py)
    cv = poincare_map(model.system, model.section, fp.sequence).with_parameter_jacobian(fp.z, p, fp.durations)
    va = poincare_map(model.system, model.section, fp.sequence, "variational").with_parameter_jacobian(
        fp.z, p, fp.durations)
    assert np.abs(va.z_next - cv.z_next).max() < 1e-10
    assert np.abs(va.jacobian - cv.jacobian).max() < 1e-8
    scale = max(1.0, np.abs(cv.parameter_jacobian).max())
    assert np.abs(va.parameter_jacobian - cv.parameter_jacobian).max() < 1e-8 * scale


def test_jacobian_matches_central_differences_off_the_orbit():
    # away from a fixed point (state-dependent event times, a non-trivial Jacobian)
    prm = HOPPER.resolve({"kt": 4.0, "c": 11.9})
    p = HOPPER.vector(prm)
    z = [0.12]
    traj = first_return(HOPPER.system, HOPPER.section, z, p)
    vm = poincare_map(HOPPER.system, HOPPER.section, traj.sequence(), "variational")
    J = vm.with_jacobian(z, p, traj.durations()).jacobian
    fd = finite_difference_jacobian(vm, z, p, traj.durations(), step=1e-5)
    assert np.abs(J - fd).max() < 1e-7 * max(1.0, np.abs(J).max())
    assert np.abs(J - saltation_jacobian(vm, z, p, traj.durations())).max() < 1e-9


def test_bad_options_and_unreachable_events_are_named():
    system, section = damped_oscillator()
    traj = first_return(system, section, [0.2], [7.0, 0.05, 1.3])
    with pytest.raises(ValueError, match="rtol"):
        VariationalMap(system, section, traj.sequence(), {"rtol": -1.0})
    vm = VariationalMap(system, section, traj.sequence())
    # an undamped, unkicked oscillator started at rest at x = 0 never passes through x = 0 downwards
    with pytest.raises(MapError, match="pass"):
        vm([0.0], [7.0, 0.0, 1.0], traj.durations())


def test_an_integration_that_cannot_go_on_names_its_segment():
    """y' = 1 / (0.5 - c)^3 beside a clock c' = 1 blows up at c = 0.5, before the lap at c = 1: the
    step size underflows there. The map's error names the segment (mode and guard), as the event
    Newton's errors do; the robot's failed Newton trial points said only "step size underflow at
    t = 0.0373 s". Catches the segment's name dropped."""
    run = Mode("run", lambda x, p: ca.vertcat(1.0 + 0 * x[0], 1.0 / (0.5 - x[0]) ** 3), (
        Guard("lap", lambda x, p: x[0] - 1.0, RISING, next_mode="run",
              reset=lambda x, p: ca.vertcat(x[0] - 1.0, x[1])),))
    system = HybridSystem("blowup", (Variable("c", "s"), Variable("y")), (Variable("L", "1/s"),), {"run": run})
    section = Section("run", "lap", (Variable("y"),), lambda z, p: ca.vertcat(0.0, z[0]), lambda x, p: x[1])
    vm = VariationalMap(system, section, ModeSequence((Transition("run", "lap"),)))
    with pytest.raises(MapError, match=r"event run\[lap\]: (step size underflow|integration stalled)"):
        vm([0.0], [1.0], [1.0])


def stiff_decay(L: float) -> tuple[HybridSystem, Section]:
    """z' = -L z beside a clock c' = 1; a lap (c = 1, reset to 0) is the map of z, whose Jacobian
    is exp(-L) in closed form. At z = 0 the state sits exactly on the slow manifold."""
    run = Mode("run", lambda x, p: ca.vertcat(1.0 + 0 * x[0], -p[0] * x[1]), (
        Guard("lap", lambda x, p: x[0] - 1.0, RISING, next_mode="run",
              reset=lambda x, p: ca.vertcat(x[0] - 1.0, x[1])),))
    system = HybridSystem("decay", (Variable("c", "s"), Variable("z")), (Variable("L", "1/s"),), {"run": run})
    section = Section("run", "lap", (Variable("z"),), lambda z, p: ca.vertcat(0.0, z[0]), lambda x, p: x[1])
    return system, section


def test_the_derivatives_of_a_stiff_mode_are_error_controlled():
    """At z = 0 nothing in the state moves but the clock, so the state's error lets DOP853's steps
    grow far beyond the stability limit of the fast mode (|h L| > ~6), where every step multiplies
    a derivative off the slow manifold by a huge factor: dz(1)/dz(0) came out astronomically wrong
    instead of exp(-L). With the derivatives' error in the step control (CVODES' errconS) it is
    exp(-L) to the tolerance (the robot's coulomb ground has such stiff, unexcited modes)."""
    L = 1.0e4
    system, section = stiff_decay(L)
    vm = poincare_map(system, section, ModeSequence((Transition("run", "lap"),)), "variational",
                      {"reltol": 1e-10, "abstol": 1e-12})
    mv = vm.with_jacobian([0.0], [L], [1.0])
    assert mv.durations[0] == pytest.approx(1.0, abs=1e-12) and mv.z_next[0] == 0.0
    assert abs(mv.jacobian[0, 0]) <= 1e-9
    # where the derivative is not negligible the control costs nothing in accuracy: L = 2
    system, section = stiff_decay(2.0)
    vm = poincare_map(system, section, ModeSequence((Transition("run", "lap"),)), "variational",
                      {"reltol": 1e-10, "abstol": 1e-12})
    assert vm.with_jacobian([0.0], [2.0], [1.0]).jacobian[0, 0] == pytest.approx(math.exp(-2.0), rel=1e-9)


def test_the_fused_step_is_the_trial_step_and_the_sensitivity_step():
    """The templates' one-call step (state, its error, stages, Theta and Theta's error) returns
    what the two separate calls return, to rounding; the robot-sized route keeps them apart."""
    from robots.registry import get_model
    from stability.variational import _mode_functions

    model = get_model("slip")
    p = model.vector(model.resolve({}))
    mf = _mode_functions(model.system, "stance", "never")
    fused = mf.fused(model.system.nx, 0)
    assert fused is not None
    rng = np.random.default_rng(3)
    y = np.array([0.9, 0.2, -1.0, 0.5, 0.1])[:model.system.nx] + 0.01 * rng.standard_normal(model.system.nx)
    theta = np.eye(model.system.nx) + 0.1 * rng.standard_normal((model.system.nx, model.system.nx))
    f0 = np.array(mf.value(y, p)[0])
    h = 0.004
    y_new, errs, K, theta_new, errs_theta = (np.array(o) for o in fused(y, f0, theta, h, p, 1e-10, 1e-12))
    y_ref, errs_ref, K_ref = (np.array(o) for o in mf.steps.step(y, f0, h, p, 1e-10, 1e-12))
    theta_ref, err_theta_ref = mf.sensitivity(model.system.nx, 0)(y, K_ref, theta, h, p, 1e-10, 1e-12)
    np.testing.assert_allclose(y_new, y_ref, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(K, K_ref, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(errs, errs_ref, rtol=1e-6, atol=1e-30)
    np.testing.assert_allclose(theta_new, theta_ref, rtol=1e-13, atol=1e-14)
    from stability.dop853 import error_norm
    assert error_norm(h, float(errs_theta[0]), float(errs_theta[1]), theta.size) == \
        pytest.approx(err_theta_ref, rel=1e-6)


@pytest.mark.parametrize("closed_form", [True, False])
def test_an_event_that_grazes_without_crossing_is_named(closed_form):
    """Asked for a sequence whose sensor event does not happen (the sensor ball's apex 1 um below
    its level, as just past a grazing bifurcation), the event Newton cannot converge; its message
    says that the guard keeps its sign while its rate changes sign (a grazing), not only that it
    failed. Closed-form and integrated flight."""
    import dataclasses

    from stability.variational import VariationalMap
    from toy_systems import kicked_ball_with_sensor
    system, section = kicked_ball_with_sensor()
    if not closed_form:
        system = dataclasses.replace(system, modes={n: dataclasses.replace(m, flow=None) for n, m in system.modes.items()})
    G, e, b, h = 9.81, 0.5, 2.0, 0.3
    s = math.sqrt(2 * G * h)
    v_plus = e * s + b
    H = v_plus**2 / (2 * G) + 1e-6
    p = np.array([G, e, b, H, 0.9])
    seq = ModeSequence((Transition("air", "impact"), Transition("air", "sensor"), Transition("air", "apex")))
    vm = VariationalMap(system, section, seq)
    assert vm._modes["air"].closed_form == closed_form
    with pytest.raises(MapError, match="grazes zero without crossing") as info:
        vm(np.array([h]), p, np.array([s / G, 0.9 * v_plus / G, 1e-3]))
    assert "closest |g| = " in str(info.value) and "air[sensor]" in str(info.value)
