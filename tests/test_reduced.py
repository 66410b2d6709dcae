"""stability.reduced and ``tripedal optimize --nlp reduced``: the optimum over the free parameters
alone, each trial point's orbit solved by Newton along the held sequence.

Independent routes: the hopper's nearest stable gain is the root of |lambda(kt)| = rho_max, by
brentq on the ordinary fixed point's multiplier (tests/test_optimize.py's route); the sensor
ball's closed forms (the kick at which the apex reaches the sensor); the full NLP's optimum on
the same problem; the implicit function theorem's dz/dp against differences of Newton's orbits."""
import dataclasses
import json

import numpy as np
import pytest
from scipy.optimize import brentq

from robots.registry import get_model
from stability import fixed_point
from stability.optimize import Objective, distance_objective
from stability.reduced import (
    ReducedOrbitNLP,
    StartNotEvaluable,
    optimize_following_sequences,
    optimize_reduced,
    reduced_gradient_check,
    spectral_gap,
)
from studies.cli import main
from studies.jobs.orbit import find_orbit

RHO_MAX = 0.75
G, E, H, KAPPA = 9.81, 0.5, 0.5, 0.8


@pytest.fixture(scope="module")
def hopper():
    model = get_model("hopper")
    params = model.resolve({"kt": 5.0, "c": 11.9})
    fp = find_orbit(model, params, check=False)
    p0 = model.vector(params)
    free = [model.system.parameter_names.index("kt")]
    problem = ReducedOrbitNLP(model.system, model.section, fp.sequence, p0, fp.z, fp.durations, free,
                              rho_max=RHO_MAX, objective=distance_objective(fp.z, p0, free), bounds=[(0.0, np.inf)],
                              variational_options=dict(model.solve.integrator_options))
    lines = []
    return model, params, fp, problem, optimize_reduced(problem, log=lines.append), lines


def _rho(model, params, fp, kt):
    p = model.vector({**params, "kt": kt})
    return fixed_point(model.system, model.section, p, fp.z, integrator=model.solve.integrator,
                       integrator_options=dict(model.solve.integrator_options), check=False).max_abs_multiplier


def test_the_hoppers_reduced_optimum_is_the_root_of_its_multiplier(hopper):
    model, params, fp, problem, opt, lines = hopper
    kt_root = brentq(lambda kt: _rho(model, params, fp, kt) - RHO_MAX, 2.0, 5.0, xtol=1e-12)
    kt = opt.parameters[problem.free[0]]
    assert opt.feasible and opt.status == "Solve_Succeeded" and opt.formulation == "reduced"
    assert kt == pytest.approx(kt_root, rel=1e-7)
    assert opt.spectral_radius <= RHO_MAX * (1 + 1e-7) and opt.spectral_radius == pytest.approx(RHO_MAX, abs=1e-8)
    assert opt.residual < 1e-11
    # the orbit at the optimum is Newton's at those parameters
    assert opt.z == pytest.approx(fixed_point(model.system, model.section, opt.parameters, fp.z, check=False).z,
                                  abs=1e-10)
    assert opt.binding == ["spectral_radius[rho(J) <= rho_max; nearest the circle: a real multiplier at +rho_max "
                           f"(lambda = {opt.jacobian[0, 0]:.9g})]"]
    assert len(lines) == len(opt.iterations) >= 2 and "rho 0.750000" in lines[-1]
    assert opt.cost["newton_solves"] >= 3 * opt.cost["iterations"]   # a value and two differences per iteration


def test_the_reduced_gradients_and_the_orbits_derivative_check(hopper):
    _, _, _, problem, opt, _ = hopper
    check = reduced_gradient_check(problem, opt.y)
    assert check["max_rel_err"] < 1e-6
    assert check["dz_dq_max_rel_err"] < 1e-7
    jac = problem.jacobian(opt.y)
    assert abs(jac[1, 0]) > 1e-2          # the spectral row is not zero, so the comparison says something


def _highest_apex_problem():
    """The sensor ball from b = 1.2 on impact -> apex: maximise the apex height, b in [0, 3], rho <= 0.9."""
    from toy_systems import kicked_ball_with_sensor

    system, section = kicked_ball_with_sensor()
    p = np.array([G, E, 1.2, H, KAPPA])
    fp = fixed_point(system, section, p, [0.3], t_max=5.0, check=False)
    height = Objective("height", "minus the apex height (m)", lambda z, p: -z[0])
    return ReducedOrbitNLP(system, section, fp.sequence, p, fp.z, fp.durations, [2], rho_max=0.9,
                           objective=height, bounds=[(0.0, 3.0)])


def test_a_guard_outside_the_held_sequence_bounds_the_reduced_optimum_too():
    """As tests/test_optimize.py's: maximising the apex on impact -> apex stops at b_c, where the
    sensor would fire first."""
    problem = _highest_apex_problem()
    opt = optimize_reduced(problem)
    assert opt.feasible and opt.parameters[2] == pytest.approx((1 - E) * np.sqrt(2 * G * H), rel=1e-8)
    assert opt.z[0] == pytest.approx(H, rel=1e-8)
    assert opt.binding == ["unfired[air[apex]: sensor]"]


def _sensor_branch(b):
    """Closed form on impact -> sensor -> apex (tests/test_optimize.py): apex h, multiplier."""
    A, B, C = 1 - KAPPA**2 * E**2, -2 * KAPPA**2 * E * b, -(KAPPA**2 * b**2 + 2 * G * H * (1 - KAPPA**2))
    s = (-B + np.sqrt(B * B - 4 * A * C)) / (2 * A)
    return s**2 / (2 * G), KAPPA**2 * E * (E * s + b) / s


def test_following_sequences_crosses_the_sensor_and_goes_on_to_the_bound():
    """Maximising the apex with b <= 3: on impact -> apex the sensor stops the solve at b_c; one
    switch later, on impact -> sensor -> apex, the apex keeps rising with b up to the bound, where
    the closed form gives h and the multiplier. The switch records both sides: multiplier e = 0.5
    on the held side (the no-sensor branch's is e for every b), the sensor branch's just past b_c
    (its infimum kappa^2 e = 0.32 is at the graze)."""
    problem = _highest_apex_problem()
    lines = []
    opt, switches, last = optimize_following_sequences(problem, log=lines.append, t_max=5.0)
    h3, lam3 = _sensor_branch(3.0)
    assert opt.feasible and opt.parameters[2] == pytest.approx(3.0, rel=1e-8) and opt.binding == ["bound[b <= 3]"]
    assert opt.z[0] == pytest.approx(h3, rel=1e-8) and opt.spectral_radius == pytest.approx(lam3, rel=1e-8)
    assert str(last.sequence) == "air[impact] -> air[sensor] -> air[apex]"
    (sw,) = switches
    b_c = (1 - E) * np.sqrt(2 * G * H)
    assert sw["switched"] and sw["constraint"] == "unfired[air[apex]: sensor]"
    assert sw["from"] == "air[impact] -> air[apex]" and sw["to"] == str(last.sequence)
    assert sw["at"]["b"] == pytest.approx(b_c, rel=1e-8) and b_c < sw["past"]["b"] < 1.01 * b_c
    assert sw["spectral_radius_before"] == pytest.approx(E, abs=1e-9)
    assert sw["spectral_radius_after"] == pytest.approx(_sensor_branch(sw["past"]["b"])[1], rel=1e-8)
    assert sw["objective_before"] == pytest.approx(-H, rel=1e-8) and sw["feasible_before"] is True
    assert sw["multipliers_before"] == [{"re": pytest.approx(E), "im": 0.0, "abs": pytest.approx(E)}]
    assert not any(line.startswith("kept solve") for line in lines)      # the last solve is the best
    assert opt.cost["map_evaluation_equivalents"] == pytest.approx(opt.cost["wall_s"] / opt.cost["map_seconds"])
    assert all(n >= 0 for n in opt.cost["evaluations"].values()) and opt.cost["evaluations"]["nlp_f"] > 0
    assert opt.objective_start == pytest.approx(-problem.z0[0]) and opt.cost["solves"] == 2
    assert sum(line.startswith("sequence switch") for line in lines) == 1
    # the summed cost has a single solve's keys, so the report can read it as one
    single = optimize_reduced(last, max_iter=3).cost
    assert set(single) <= set(opt.cost) and set(single["evaluations"]) == set(opt.cost["evaluations"])
    assert opt.cost["iterations"] == len(opt.iterations) - 2    # IPOPT counts no iteration 0; the log does
    # the report prints the switch, each sequence in brackets
    from studies.jobs.optimize import _switch_lines

    (line,) = _switch_lines({"sequence_switches": switches})
    assert line.startswith(f"sequence switch 1 at b = {sw['at']['b']:.10g} (unfired[air[apex]: sensor] binds): "
                           "from [air[impact] -> air[apex]] to [air[impact] -> air[sensor] -> air[apex]]")


def test_without_switches_allowed_the_sequence_is_held():
    problem = _highest_apex_problem()
    opt, switches, last = optimize_following_sequences(problem, max_switches=0, t_max=5.0)
    assert switches == [] and last is problem and opt.binding == ["unfired[air[apex]: sensor]"]
    with pytest.raises(ValueError, match="max_switches"):
        optimize_following_sequences(problem, max_switches=-1)
    for past in (0, 0.0, 1, 1.5, float("nan"), "0.1"):
        with pytest.raises(ValueError, match=r"past must be a number in \(0, 1\)"):
            optimize_following_sequences(problem, past=past)


def test_where_the_held_sequence_has_no_orbit_the_values_are_nan():
    """On impact -> sensor -> apex, a kick too small for the apex to reach the sensor has no
    sensor event: the rootfinder fails, so the point has no value (IPOPT cuts its step back)."""
    from toy_systems import kicked_ball_with_sensor

    system, section = kicked_ball_with_sensor()
    p = np.array([G, E, 2.0, H, KAPPA])
    fp = fixed_point(system, section, p, [0.8], t_max=5.0, check=False)
    assert "sensor" in str(fp.sequence)
    problem = ReducedOrbitNLP(system, section, fp.sequence, p, fp.z, fp.durations, [2], rho_max=0.9,
                              objective=distance_objective(fp.z, p, [2]))
    assert np.all(np.isfinite(problem.values([0.0])))
    assert np.all(np.isnan(problem.values([-0.5])))     # b = 1.0 < b_c = 1.566


def test_a_start_at_the_edge_of_its_sequence_is_refused_by_name():
    """A start orbit so near a graze that a difference point has no orbit on the held sequence
    (the sensor branch at b_c (1 + 1e-7), the step 1e-5 of b's scale) cannot give the objective's
    gradient: a ValueError that says so (it was an AttributeError of a half-built problem, met on
    the robot's period-2 orbit at S = 6.5 mm, Dec 24 2026)."""
    from toy_systems import kicked_ball_with_sensor

    system, section = kicked_ball_with_sensor()
    b_c = (1 - E) * np.sqrt(2 * G * H)
    p = np.array([G, E, b_c * (1 + 1e-7), H, KAPPA])
    fp = fixed_point(system, section, p, [H], t_max=5.0, check=False)
    assert "sensor" in str(fp.sequence)
    with pytest.raises(StartNotEvaluable, match="its gradient at the start is not finite"):
        ReducedOrbitNLP(system, section, fp.sequence, p, fp.z, fp.durations, [2], rho_max=0.9,
                        objective=distance_objective(fp.z, p, [2]))


def _kt_problem(hopper) -> ReducedOrbitNLP:
    """A fresh reduced problem over the hopper's kt (its own orbit cache and counters)."""
    model, params, fp, _, _, _ = hopper
    p0 = model.vector(params)
    free = [model.system.parameter_names.index("kt")]
    return ReducedOrbitNLP(model.system, model.section, fp.sequence, p0, fp.z, fp.durations, free,
                           rho_max=RHO_MAX, objective=distance_objective(fp.z, p0, free),
                           variational_options=dict(model.solve.integrator_options))


def test_a_newton_whose_event_solves_fail_from_the_neighbours_durations_restarts_from_a_simulation(hopper, monkeypatch):
    """The map's event solves start from the durations given; from a neighbour's they can fail at a
    nearly tangential event (the robot's coulomb captures). Then the orbit is solved again from
    the durations of a simulation from the predicted point: the same orbit as a solve that never
    failed, the restart counted; if the held sequence fails again, its error is the caller's."""
    from stability.map_value import MapError

    clean, flaky = _kt_problem(hopper), _kt_problem(hopper)
    q = np.array([4.5])
    expected = clean.orbit(q)
    real = flaky.pmap.with_events
    failures = iter([True])

    def with_events(z, p, T, which):
        if next(failures, False):
            raise MapError("event stance[liftoff]: Newton did not converge in 30 iterations (stand-in)")
        return real(z, p, T, which)

    monkeypatch.setattr(flaky.pmap, "with_events", with_events)
    got = flaky.orbit(q)
    assert flaky.simulated_restarts == 1 and clean.simulated_restarts == 0
    np.testing.assert_allclose(got.z, expected.z, rtol=0, atol=1e-11)
    assert got.spectral_radius == pytest.approx(expected.spectral_radius, abs=1e-10)

    def always(z, p, T, which):
        raise MapError("stand-in: no event")

    monkeypatch.setattr(flaky.pmap, "with_events", always)
    with pytest.raises(MapError, match="stand-in: no event"):
        flaky.orbit(np.array([4.0]))
    assert flaky.simulated_restarts == 2
    assert np.all(np.isnan(flaky.values(flaky.y0 - 0.3)))


@pytest.mark.parametrize("noise, accepted", [(3e-11, True), (3e-8, False)])
def test_a_newton_that_stalls_at_the_maps_accuracy_is_accepted_below_the_floor_only(hopper, monkeypatch, noise,
                                                                                     accepted):
    """A map whose values carry noise of a few 1e-11 (the robot's 57-event period-2 orbit: Newton
    stalled at 1.2e-10) cannot reach NEWTON_TOL = 1e-11; Newton stops where a step no longer halves
    the residual, if it is below NEWTON_FLOOR, and the orbit records that residual. Noise above the
    floor is no orbit (MapError), as before."""
    from stability.map_value import MapError
    from stability.reduced import NEWTON_FLOOR, NEWTON_TOL

    clean, noisy = _kt_problem(hopper), _kt_problem(hopper)
    q = np.array([4.5])
    expected = clean.orbit(q)
    real = noisy.pmap.with_events
    calls = []

    def with_events(z, p, T, which):   # kicks of alternating sign: each Newton step meets a new one
        value, X = real(z, p, T, which)
        calls.append(None)
        kick = noise * (-1.0) ** len(calls)
        return dataclasses.replace(value, z_next=value.z_next + kick), X

    monkeypatch.setattr(noisy.pmap, "with_events", with_events)
    if not accepted:
        with pytest.raises(MapError, match="after 12 iterations"):
            noisy.orbit(q)
        return
    got = noisy.orbit(q)
    assert NEWTON_TOL < got.residual <= NEWTON_FLOOR and got.newton_iterations < 12
    np.testing.assert_allclose(got.z, expected.z, rtol=0, atol=100 * noise)


def test_the_spectral_gap_counts_a_complex_pair_once():
    c, s = np.cos(0.3), np.sin(0.3)
    J = np.zeros((3, 3))
    J[:2, :2] = 0.6 * np.array([[c, -s], [s, c]])      # a pair at modulus 0.6
    J[2, 2] = 0.5
    assert spectral_gap(J) == pytest.approx(0.1, abs=1e-12)
    assert spectral_gap(np.diag([0.5, -0.5])) == pytest.approx(0.0, abs=1e-15)   # two real ones meet
    assert spectral_gap([[0.4]]) == np.inf


def test_reduced_and_full_nlps_reach_the_same_hopper_optimum_through_the_command(capsys, tmp_path):
    argv = ["optimize", "hopper", "--set", "kt=5", "--set", "c=11.9", "--free", "kt",
            "--max-spectral-radius", str(RHO_MAX), "--quiet", "--json"]
    results = {}
    for nlp in ("full", "reduced"):
        code = main([*argv, "--nlp", nlp, "--out", str(tmp_path / nlp)])
        out, _ = capsys.readouterr()
        assert code == 0
        results[nlp] = json.loads(out)
    full, reduced = results["full"], results["reduced"]
    assert reduced["nlp"]["used"] == "reduced" and full["nlp"]["used"] == "full"
    assert reduced["second_derivatives"]["used"] == "fd" and "central differences" in reduced["second_derivatives"]["description"]
    assert reduced["free"][0]["optimum"] == pytest.approx(full["free"][0]["optimum"], rel=1e-7)
    assert reduced["verification"]["verified"] and reduced["constraint_gradient_check"]["max_rel_err"] < 1e-6
    check = reduced["constraint_gradient_check"]
    assert check["step"] == 1e-5 and check["route"] == "reduced: differences at 10x the step"
    report = (tmp_path / "reduced" / "report.md").read_text()
    assert "Reduced gradients" in report and "Verified optimum" in report


def test_a_period_two_command_on_the_hopper_is_its_period_one_optimum_with_rho_squared(capsys, tmp_path):
    """``--period 2`` on the hopper's period-1 orbit: P^2's spectral radius is rho^2, so rho_max
    0.75^2 has the --period 1 problem's optimum (both NLPs: the full one holds the two-return
    sequence as well), the report says the orbit is period 2, and the checks ran on P^2."""
    argv = ["optimize", "hopper", "--set", "kt=5", "--set", "c=11.9", "--free", "kt", "--quiet", "--json"]
    results = {}
    for name, extra in (("one", ["--max-spectral-radius", str(RHO_MAX)]),
                        ("two", ["--max-spectral-radius", str(RHO_MAX**2), "--period", "2"]),
                        ("two_full", ["--max-spectral-radius", str(RHO_MAX**2), "--period", "2", "--nlp", "full"])):
        assert main([*argv, *extra, "--out", str(tmp_path / name)]) == 0
        results[name] = json.loads(capsys.readouterr()[0])
    one, two, full = results["one"], results["two"], results["two_full"]
    assert two["period_returns"] == 2 and one["period_returns"] == 1
    assert two["mode_sequence"] == f"{one['mode_sequence']} -> {one['mode_sequence']}"
    assert two["free"][0]["optimum"] == pytest.approx(one["free"][0]["optimum"], rel=1e-7)
    assert full["free"][0]["optimum"] == pytest.approx(one["free"][0]["optimum"], rel=1e-7)
    for r in (two, full):
        assert r["spectral_radius_optimum"] == pytest.approx(RHO_MAX**2, abs=1e-7)
        assert r["verification"]["verified"] and r["verification"]["simulation"]["returns_per_period"] == 2
        assert r["verification"]["spectral_radius"] == pytest.approx(RHO_MAX**2, abs=1e-7)
        assert r["verification"]["from_start_pose"]["reaches_orbit"]
    report = (tmp_path / "two" / "report.md").read_text()
    assert "A period-2 orbit (`--period 2`): a fixed point of P^2" in report and "--returns 2" in report


@pytest.mark.parametrize("extra, needle", [
    (["--nlp", "reduced", "--spectral-constraint", "jury"], "--spectral-constraint jury"),
    (["--nlp", "reduced", "--second-derivatives", "exact"], "--second-derivatives exact"),
    (["--nlp", "full", "--follow-sequences", "1"], "--follow-sequences 1"),
    (["--objective", "heat"], "are the robot's"),
    (["--nlp", "reduced", "--follow-sequences", "-1"], "--follow-sequences must be"),
    (["--period", "0"], "--period must be an integer >= 1"),
])
def test_full_nlp_options_with_the_reduced_one_exit_2(capsys, tmp_path, extra, needle):
    code = main(["optimize", "hopper", "--set", "kt=5", "--set", "c=11.9", "--free", "kt", *extra, "--out", str(tmp_path)])
    _, err = capsys.readouterr()
    assert code == 2 and needle in err and "Traceback" not in err


def test_a_numeric_objective_reaches_the_expressions_optimum_and_only_the_reduced_nlp_takes_it():
    """The apex height as a NumPy function of (z, p) instead of a CasADi expression: the same
    optimum b_c on impact -> apex; the full NLP refuses it, naming it."""
    from stability.optimize import OrbitNLP
    from toy_systems import kicked_ball_with_sensor

    system, section = kicked_ball_with_sensor()
    p = np.array([G, E, 1.2, H, KAPPA])
    fp = fixed_point(system, section, p, [0.3], t_max=5.0, check=False)
    numeric = Objective("height", "minus the apex height (m)", numeric=lambda z, p: -float(z[0]))
    problem = ReducedOrbitNLP(system, section, fp.sequence, p, fp.z, fp.durations, [2], rho_max=0.9,
                              objective=numeric, bounds=[(0.0, 3.0)])
    opt = optimize_reduced(problem)
    assert opt.parameters[2] == pytest.approx((1 - E) * np.sqrt(2 * G * H), rel=1e-8)
    assert opt.objective == pytest.approx(-H, rel=1e-8) and opt.objective_start == pytest.approx(-fp.z[0])
    with pytest.raises(ValueError, match="'height' is numeric"):
        OrbitNLP(system, section, fp.sequence, p, fp.z, fp.durations, [2], rho_max=0.9, objective=numeric)
    with pytest.raises(ValueError, match="not both or neither"):
        Objective("x", "neither")
    nan = Objective("nan", "no value", numeric=lambda z, p: float("nan"))
    with pytest.raises(ValueError, match="'nan' is nan at the start"):
        ReducedOrbitNLP(system, section, fp.sequence, p, fp.z, fp.durations, [2], rho_max=0.9, objective=nan)


def test_a_numeric_function_gives_casadi_its_own_jacobian():
    """``stability.numeric_function.NumericFunction``: CasADi's Jacobian of the graph is the one
    given (a deliberately wrong one shows through, so CasADi does not differentiate by itself),
    and the value passes through unchanged."""
    import casadi as ca

    from stability.numeric_function import NumericFunction

    value = lambda x: np.array([x[0] * x[1], np.sin(x[0]), x[1] ** 3])    # noqa: E731
    given = lambda x: np.array([[x[1], x[0]], [np.cos(x[0]), 0.0], [0.0, 3 * x[1] ** 2]]) + 0.5  # noqa: E731
    f = NumericFunction("f", 2, 3, value, given)
    x = ca.MX.sym("x", 2)
    jac = ca.Function("j", [x], [ca.jacobian(f(x), x)])
    x0 = np.array([0.3, -1.2])
    np.testing.assert_array_equal(np.array(ca.Function("v", [x], [f(x)])(x0)).ravel(), value(x0))
    np.testing.assert_array_equal(np.array(jac(x0)), given(x0))


def _apex_problem(constraints, objective=None, b=1.2):
    """The sensor ball on impact -> apex (apex h(b) = (b / (1 - e))^2 / 2g, closed form) with
    numeric constraints; maximise the apex unless told otherwise."""
    from toy_systems import kicked_ball_with_sensor

    system, section = kicked_ball_with_sensor()
    p = np.array([G, E, b, H, KAPPA])
    fp = fixed_point(system, section, p, [0.3], t_max=5.0, check=False)
    goal = objective or Objective("height", "minus the apex height (m)", lambda z, p: -z[0])
    return ReducedOrbitNLP(system, section, fp.sequence, p, fp.z, fp.durations, [2], rho_max=0.9,
                           objective=goal, bounds=[(0.0, 3.0)], constraints=constraints)


def test_a_numeric_inequality_bounds_the_reduced_optimum_at_its_closed_form():
    """A cap on the apex (0.4 m, below the sensor's 0.5 m) stops the highest-apex solve at the kick
    whose closed-form apex is the cap; the cap binds, not the sensor; its multiplier is the
    objective's slope there (d(-h)/db over d(g)/db, both closed forms)."""
    from stability.optimize import NumericConstraint

    cap = NumericConstraint("apex_cap[h <= 0.4 m]", "(0.4 m - h) / 0.4 m", lambda z, p: (0.4 - z[0]) / 0.4)
    opt = optimize_reduced(_apex_problem([cap]))
    b_cap = (1 - E) * np.sqrt(2 * G * 0.4)
    assert opt.feasible and opt.parameters[2] == pytest.approx(b_cap, rel=1e-8)
    assert opt.z[0] == pytest.approx(0.4, rel=1e-8)
    assert opt.binding == ["apex_cap[h <= 0.4 m]"]
    # the log's objective is unscaled: the start's apex (this objective has a slope, so a scale != 1)
    assert opt.iterations[0]["objective"] == pytest.approx(opt.objective_start, rel=1e-12)
    (rec,) = [c for c in opt.constraints if c["name"].startswith("apex_cap")]
    assert rec["kind"] == "inequality >= 0" and rec["active"]
    # d(-h)/db = -b / ((1 - e)^2 g) and dg/db = -(dh/db) / 0.4: the multiplier is their ratio
    slope_f, slope_g = -b_cap / ((1 - E) ** 2 * G), b_cap / ((1 - E) ** 2 * G) / 0.4
    assert abs(rec["multiplier"]) == pytest.approx(abs(slope_f / slope_g), rel=1e-4)


def test_a_numeric_equality_holds_at_the_optimum_whatever_the_objective():
    """An equality h = 0.3 m fixes the kick at its closed form, whether the objective pushes the
    apex up or stays at the start."""
    from stability.optimize import NumericConstraint

    fix = NumericConstraint("apex[h = 0.3 m]", "(h - 0.3 m) / 0.3 m", lambda z, p: (z[0] - 0.3) / 0.3, equality=True)
    b_fix = (1 - E) * np.sqrt(2 * G * 0.3)
    for goal in (None, Objective("kick", "the kick squared", lambda z, p: p[2] ** 2)):
        problem = _apex_problem([fix], goal)
        assert list(problem.equality) == [False] * (len(problem.equality) - 1) + [True]
        assert problem.ubg[-1] == 0.0 == problem.lbg[-1]
        opt = optimize_reduced(problem)
        assert opt.feasible and opt.parameters[2] == pytest.approx(b_fix, rel=1e-8)
        assert opt.constraints[-1]["kind"] == "equality" and abs(opt.constraints[-1]["value"]) < 1e-8   # FEASIBILITY_TOL


def test_numeric_constraints_are_checked_and_carried_across_a_switch():
    """A constraint with no value at the start is refused, naming it; the constraints are kept on
    the next sequence's problem; ``refuse_sequence`` stops a switch into a refused sequence and
    the record says why."""
    from stability.optimize import NumericConstraint

    nan = NumericConstraint("nothing", "no value", lambda z, p: float("nan"))
    with pytest.raises(ValueError, match=r"'nothing' is nan at the start \(b = 1.2\)"):
        _apex_problem([nan])
    with pytest.raises(ValueError, match="NumericConstraint items"):
        _apex_problem([lambda z, p: 0.0])
    with pytest.raises(ValueError, match="needs a name"):
        NumericConstraint(" ", "x", lambda z, p: 0.0)
    loose = NumericConstraint("apex_cap[h <= 2 m]", "(2 m - h) / 2 m", lambda z, p: (2.0 - z[0]) / 2.0)
    opt, switches, last = optimize_following_sequences(_apex_problem([loose]), t_max=5.0)
    assert "sensor" in str(last.sequence) and last.constraints == (loose,)
    assert last.constraint_names[-1] == "apex_cap[h <= 2 m]"
    refuse = lambda seq: "it passes the sensor" if "sensor" in str(seq) else None    # noqa: E731
    opt, switches, last = optimize_following_sequences(_apex_problem([loose]), t_max=5.0, refuse_sequence=refuse)
    (sw,) = switches
    assert not sw["switched"] and sw["reason"] == "the sequence past the edge is refused: it passes the sensor"
    assert "sensor" in sw["to"] and str(last.sequence) == "air[impact] -> air[apex]"
    assert opt.parameters[2] == pytest.approx((1 - E) * np.sqrt(2 * G * H), rel=1e-8)


def test_the_robots_constraint_options_are_refused_for_another_model(capsys, tmp_path):
    code = main(["optimize", "hopper", "--set", "kt=5", "--set", "c=11.9", "--free", "kt", "--speed-min", "0.1",
                 "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "--speed-min: the robot's contact, hardware and speed constraints; hopper has none" in err


def test_an_edge_margin_keeps_the_optimum_off_the_sequence_edge():
    """With ``edge_margin`` m the highest apex on impact -> apex stops short of the sensor: the
    sensor guard's value at the apex keeps the fraction m of its start value, H - h = m (H - h0),
    so h = H - m (H - h0) and b from the closed form h = (b / (1 - e))^2 / 2g. Following the
    sequences then crosses the real edge (not the margin) and goes on to b's bound."""
    problem = _highest_apex_problem()
    h0 = problem.z0[0]
    margin = 0.2
    held = ReducedOrbitNLP(problem.system, problem.section, problem.sequence, problem.p0, problem.z0,
                           problem.durations0, problem.free, rho_max=0.9, objective=problem.objective,
                           bounds=problem.bounds, edge_margin=margin)
    opt = optimize_reduced(held)
    h = H - margin * (H - h0)
    assert opt.feasible and opt.z[0] == pytest.approx(h, rel=1e-8)
    assert opt.parameters[2] == pytest.approx((1 - E) * np.sqrt(2 * G * h), rel=1e-8)
    assert opt.binding == ["unfired[air[apex]: sensor]"]
    opt, switches, last = optimize_following_sequences(held, t_max=5.0)
    assert switches[0]["switched"] and last.edge_margin == margin
    assert opt.parameters[2] == pytest.approx(3.0, rel=1e-8)
    for step in (0.0, float("nan"), -1e-5):
        with pytest.raises(ValueError, match=f"fd_step must be a finite number > 0, got {step}"):
            ReducedOrbitNLP(problem.system, problem.section, problem.sequence, problem.p0, problem.z0,
                            problem.durations0, problem.free, rho_max=0.9, objective=problem.objective, fd_step=step)
    with pytest.raises(ValueError, match=r"edge_margin must be a number in \[0, 1\), got 1"):
        ReducedOrbitNLP(problem.system, problem.section, problem.sequence, problem.p0, problem.z0,
                        problem.durations0, problem.free, rho_max=0.9, objective=problem.objective, edge_margin=1)


def test_the_edge_margin_through_the_command(capsys, tmp_path):
    """``--edge-margin``: the hopper's reduced optimum is the same (no edge binds there), the
    result records the margin; the full NLP refuses it, naming it."""
    base = ["optimize", "hopper", "--set", "kt=5", "--set", "c=11.9", "--free", "kt", "--max-spectral-radius", "0.75",
            "--quiet"]
    code = main(base + ["--nlp", "reduced", "--edge-margin", "0.1", "--out", str(tmp_path / "r")])
    capsys.readouterr()
    result = json.loads((tmp_path / "r" / "result.json").read_text())
    assert code == 0 and result["edge_margin"] == 0.1
    assert result["parameters_optimum"]["kt"] == pytest.approx(2.75469031, rel=1e-7)
    assert "kept at 0.1 of their start values" in (tmp_path / "r" / "report.md").read_text()
    code = main(base + ["--nlp", "full", "--edge-margin", "0.1", "--out", str(tmp_path / "f")])
    assert code == 2 and "--edge-margin 0.1: the reduced NLP's" in capsys.readouterr().err


def _least_kick_from_the_sensor_side(rho_max):
    """The sensor ball from b = 2 on impact -> sensor -> apex: the least kick in [0, 3], rho <= rho_max."""
    from toy_systems import kicked_ball_with_sensor

    system, section = kicked_ball_with_sensor()
    p = np.array([G, E, 2.0, H, KAPPA])
    fp = fixed_point(system, section, p, [0.8], t_max=5.0, check=False)
    kick = Objective("kick", "the kick (m/s)", lambda z, p: p[2])
    return ReducedOrbitNLP(system, section, fp.sequence, p, fp.z, fp.durations, [2], rho_max=rho_max,
                           objective=kick, bounds=[(0.0, 3.0)]), fp


def test_following_crosses_a_graze_where_the_solve_stops_without_a_value_and_keeps_the_better_side():
    """From the sensor side (b = 2, impact -> sensor -> apex), the least kick with rho <= 0.45: the
    sensor branch's multiplier falls toward kappa^2 e = 0.32 at the graze b_c, so the solve runs
    into the graze, where IPOPT's trial steps have no orbit (Invalid_Number_Detected) a hair
    above b_c. The edge nearest its limit is crossed there, with one-sided differences (the other
    side has no value); past it, on impact -> apex, rho = e = 0.5 > 0.45 everywhere, so that solve
    is infeasible, and the first solve's point (feasible, at the graze) is the one kept."""
    problem, fp = _least_kick_from_the_sensor_side(0.45)
    b_c = (1 - E) * np.sqrt(2 * G * H)
    lines = []
    opt, switches, last = optimize_following_sequences(problem, t_max=5.0, log=lines.append)
    (sw,) = switches
    assert sw["switched"] and sw["to"] == "air[impact] -> air[apex]" and sw["past"]["b"] < b_c < sw["at"]["b"]
    # the three edge constraints of the graze tie; the first of them is crossed
    assert sw["constraint"] == "positive_duration[air[apex]]"
    assert set(opt.near_active) == {"positive_duration[air[apex]]", "transversal[air[sensor]]",
                                    "unfired[air[sensor]: apex]"}
    assert sw["spectral_radius_before"] == pytest.approx(KAPPA**2 * E, abs=1e-5)
    assert sw["spectral_radius_after"] == pytest.approx(E, abs=1e-12)
    assert opt.cost["solves"] == 2 and opt.cost["kept_solve"] == 0 and last is problem   # the sensor side's
    assert opt.feasible and opt.parameters[2] == pytest.approx(b_c, rel=1e-5) and opt.parameters[2] > b_c
    assert opt.objective == pytest.approx(opt.cost["solve_objectives"][0]) and opt.objective_start == 2.0
    assert sum(line.startswith("kept solve 1 of 2") for line in lines) == 1


def test_the_reduced_solves_log_cost_and_options_are_its_own(hopper):
    """The iteration log starts at the start's objective (unscaled), the cost counts this solve's
    Newton solves and plausible times, IPOPT's options reach it, and at the start every
    sequence-edge row is 1 (each scaled by its start value)."""
    model, params, fp, problem, opt, lines = hopper
    assert opt.iterations[0]["objective"] == pytest.approx(opt.objective_start, rel=1e-12)
    assert opt.certificate["spectral_gap"] == np.inf and opt.certificate["newton_iterations"] <= 3   # one multiplier
    assert 0 < opt.cost["map_seconds"] < opt.cost["wall_s"] < 120
    before = problem.newton_solves
    short = optimize_reduced(problem, ipopt_options={"max_iter": 1})
    assert short.status == "Maximum_Iterations_Exceeded" and short.cost["iterations"] == 1
    assert short.cost["newton_solves"] == problem.newton_solves - before
    g = problem.values_of(problem.orbit(problem.q0))[1]
    n = len(problem.sequence.transitions)
    np.testing.assert_allclose(g[1:1 + 2 * n + len(problem.unfired)], 1.0, rtol=1e-12)


def test_two_free_parameters_reach_the_full_nlps_optimum(capsys, tmp_path):
    """The hopper with kt and c free (distance, rho <= 0.75): the reduced NLP's optimum is the full
    NLP's (exact second derivatives), to 1e-6 in each parameter."""
    argv = ["optimize", "hopper", "--set", "kt=5", "--set", "c=11.9", "--free", "kt", "c", "--max-spectral-radius",
            "0.75", "--json", "--quiet"]
    results = {}
    for nlp in ("full", "reduced"):
        assert main([*argv, "--nlp", nlp, "--out", str(tmp_path / nlp)]) == 0
        results[nlp] = json.loads(capsys.readouterr().out)
    for a, b in zip(results["full"]["free"], results["reduced"]["free"]):
        assert a["name"] == b["name"] and b["optimum"] == pytest.approx(a["optimum"], rel=1e-6)
        assert b["optimum"] != pytest.approx(b["start"], rel=1e-3)        # both moved
    assert results["reduced"]["spectral_radius_optimum"] == pytest.approx(0.75, abs=1e-7)


def test_an_edges_gradient_is_one_sided_where_one_difference_point_has_no_value():
    """``_edge_gradient``: central differences where both points have values, else the one-sided
    difference toward the side that has one (exact for a quadratic: 2 v + 1 + h forward)."""
    from stability.reduced import _edge_gradient

    class Edge:
        fd_step = 1e-3

        def values(self, v):
            x = float(np.asarray(v).reshape(-1)[0])
            return np.array([0.0, 7.0, x * x + x if 0 <= x <= 1 else np.nan])    # (objective, g_0, g_1)

    edge = Edge()
    assert _edge_gradient(edge, np.array([0.5]), 1) == pytest.approx([2 * 0.5 + 1], rel=1e-12)
    assert _edge_gradient(edge, np.array([5e-4]), 1) == pytest.approx([2 * 5e-4 + 1 + 1e-3], rel=1e-12)
    assert _edge_gradient(edge, np.array([1 - 5e-4]), 1) == pytest.approx([2 * (1 - 5e-4) + 1 - 1e-3], rel=1e-12)


def test_a_solved_problem_with_an_edge_near_but_not_binding_is_not_switched():
    """A cap 1 mm below the sensor binds the highest apex: the sensor's unfired row is near its
    limit (0.005 of its start value) but not active, and IPOPT solved the problem, so following
    makes no switch."""
    from stability.optimize import NumericConstraint

    cap = NumericConstraint("apex_cap[h <= 0.499 m]", "(0.499 m - h) / 0.499 m", lambda z, p: (0.499 - z[0]) / 0.499)
    opt, switches, last = optimize_following_sequences(_apex_problem([cap]), t_max=5.0)
    assert opt.status == "Solve_Succeeded" and opt.binding == ["apex_cap[h <= 0.499 m]"]
    assert "unfired[air[apex]: sensor]" in opt.near_active
    assert switches == [] and opt.z[0] == pytest.approx(0.499, rel=1e-7)


def test_where_no_solve_is_feasible_the_last_one_is_returned():
    """From the sensor side with rho <= 0.1, below both branches' multipliers (at least 0.32 and
    0.5): the first solve runs into the graze infeasible, the switch is made, the second is
    infeasible too, and the result is the last solve's, infeasible, naming the spectral radius."""
    problem, _ = _least_kick_from_the_sensor_side(0.1)
    opt, switches, last = optimize_following_sequences(problem, t_max=5.0, max_switches=1)
    assert len(switches) == 1 and switches[0]["switched"] and not switches[0]["feasible_before"]
    assert opt.cost["solves"] == 2 and opt.cost["kept_solve"] == 1 and last is not problem
    assert not opt.feasible and any(name.startswith("spectral_radius") for name in opt.binding)


def test_an_active_lower_bound_holds_the_reduced_optimum():
    """The least kick on impact -> apex (rho = e for every kick) with b >= 0.5: the bound is where
    it stops, named as active (the bound's scaling into the NLP's variables is checked)."""
    problem = _apex_problem([], Objective("kick", "the kick (m/s)", lambda z, p: p[2]))
    problem.bounds = [(0.5, 3.0)]
    opt = optimize_reduced(problem)
    # IPOPT relaxes bounds by 1e-8 relative (its bound_relax_factor)
    assert opt.feasible and opt.parameters[2] == pytest.approx(0.5, rel=1e-7)
    assert opt.binding == ["bound[b >= 0.5]"] and opt.z[0] == pytest.approx((0.5 / (1 - E)) ** 2 / (2 * G), rel=1e-7)


def _ricker_cycle(r):
    """The Ricker census map's period-2 orbit in closed form (toy_systems.ricker_census): (x1, x2),
    x1 the larger, and the multiplier of P^2."""
    total = 2 * np.log(r)
    x1 = brentq(lambda x: 2 * np.log(x / (total - x)) - (2 * x - total), total / 2 + 1e-9, total - 1e-9, xtol=1e-14)
    x2 = total - x1
    return x1, x2, (1 - x1) * (1 - x2)


def test_a_period_two_orbit_is_optimised_on_p_squared_and_verified_at_its_own_phase():
    """The Ricker census past its period doubling: maximising r from r = 10 (multiplier of P^2
    -0.1747) with rho(P^2) <= 0.5 stops where the closed-form 2-cycle's multiplier is -0.5, held
    on the two-return sequence. The check finds the orbit again on P^2 (the period-1 fixed point
    there, ln r, has multiplier 1 - ln r ~ -1.4: a check on P would fail), simulates whole
    periods and reads every second return: the deviation from the phase-0 point converges at
    the multiplier's rate per period, |lambda|^(1/2) per return."""
    from toy_systems import ricker_census

    from stability import section_returns, verify_optimum

    system, section = ricker_census()
    x1, _, lam0 = _ricker_cycle(10.0)
    fp = fixed_point(system, section, [10.0], [x1 + 0.05], returns=2, check=False)
    assert section_returns(fp.sequence, section) == 2 and fp.z[0] == pytest.approx(x1, abs=1e-10)
    assert fp.multipliers[0].value.real == pytest.approx(lam0, abs=1e-9)
    fecundity = Objective("fecundity", "minus r", lambda z, p: -p[0])
    problem = ReducedOrbitNLP(system, section, fp.sequence, fp.parameters, fp.z, fp.durations, [0], rho_max=0.5,
                              objective=fecundity, bounds=[(8.0, 12.0)])
    assert problem.returns == 2
    opt = optimize_reduced(problem)
    r_c = brentq(lambda r: _ricker_cycle(r)[2] + 0.5, 10.0, 12.0, xtol=1e-13)
    assert opt.feasible and opt.parameters[0] == pytest.approx(r_c, rel=1e-8)
    assert opt.z[0] == pytest.approx(_ricker_cycle(r_c)[0], rel=1e-8)
    assert opt.binding[0].startswith("spectral_radius") and opt.spectral_radius == pytest.approx(0.5, abs=1e-7)
    check = verify_optimum(system, section, opt, problem.sequence, fp.z, rho_max=0.5, returns=61)
    sim = check["simulation"]
    assert check["verified"] and check["sequence_held"] and check["spectral_radius"] == pytest.approx(0.5, abs=1e-7)
    # 61 returns asked: 31 periods, more than the 1e-6 / d0 at 0.5 a period needs (plus 10)
    d0 = abs(fp.z[0] - check["z"][0])
    assert np.ceil(np.log(1e-6 / d0) / np.log(check["spectral_radius"])) + 10 < 31
    assert sim["returns_per_period"] == 2 and sim["returns"] == 62
    assert sim["reached"] == sim["returns"] and sim["converged"] and sim["last_deviation"] <= 1e-6
    assert sim["fitted_rate_per_period"] == pytest.approx(0.5, rel=1e-3)
    assert sim["fitted_rate_per_return"] == pytest.approx(np.sqrt(0.5), rel=1e-3)
    with pytest.raises(ValueError, match="does not end on the section"):
        section_returns(type(fp.sequence)(fp.sequence.transitions[:0]), section)


def test_following_a_period_two_problem_finds_the_two_return_orbit_past_the_edge():
    """The sensor ball's highest-apex problem held as a period-2 orbit (P^2 of its period-1 one,
    rho_max 0.81 = 0.9^2): the switch past the sensor's edge finds the orbit on P^2 again, two
    returns of impact -> sensor -> apex, and the solve ends at the bound with the closed form's
    apex and the multiplier squared."""
    from toy_systems import kicked_ball_with_sensor

    system, section = kicked_ball_with_sensor()
    p = np.array([G, E, 1.2, H, KAPPA])
    fp = fixed_point(system, section, p, [0.3], t_max=5.0, check=False, returns=2)
    height = Objective("height", "minus the apex height (m)", lambda z, p: -z[0])
    problem = ReducedOrbitNLP(system, section, fp.sequence, p, fp.z, fp.durations, [2], rho_max=0.81,
                              objective=height, bounds=[(0.0, 3.0)])
    opt, switches, last = optimize_following_sequences(problem, t_max=5.0)
    h3, lam3 = _sensor_branch(3.0)
    assert [sw["switched"] for sw in switches] == [True] and last.returns == 2
    assert str(last.sequence) == " -> ".join(["air[impact] -> air[sensor] -> air[apex]"] * 2)
    assert opt.feasible and opt.parameters[2] == pytest.approx(3.0, rel=1e-8)
    assert opt.z[0] == pytest.approx(h3, rel=1e-8) and opt.spectral_radius == pytest.approx(lam3**2, rel=1e-8)
    assert switches[0]["spectral_radius_before"] == pytest.approx(E**2, abs=1e-9)
