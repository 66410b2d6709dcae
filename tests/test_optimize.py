"""stability.optimize and ``tripedal optimize``: the nearest gait with spectral radius <= rho_max.

The independent route: the hopper's multiplier is a smooth increasing function of its gain kt
along the orbit family (c = 11.9), so the one-parameter problem's nearest stable gain is the root
of |lambda(kt)| = rho_max, found by brentq on the multiplier of the ordinary fixed point (Newton
on the variational route, no NLP). IPOPT must land on it."""
import dataclasses
import json

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import brentq

from robots.registry import get_model
from stability import fixed_point
from stability.optimize import (
    Objective,
    OrbitNLP,
    constraint_gradient_check,
    distance_objective,
    jury_conditions,
    optimize_orbit,
    spectral_radius_from_jury,
    verify_optimum,
)
from studies.cli import main
from studies.jobs.optimize import optimize_study
from studies.jobs.orbit import find_orbit

RHO_MAX = 0.75
START = {"kt": 5.0, "c": 11.9}


def test_jury_conditions_hold_exactly_when_the_spectral_radius_is_within_rho_max():
    rng = np.random.default_rng(1)
    for n in (1, 2):
        for _ in range(1500):
            J = rng.normal(scale=0.8, size=(n, n))
            rho = float(np.abs(np.linalg.eigvals(J)).max())
            rho_max = float(rng.uniform(0.3, 1.5))
            if abs(rho - rho_max) < 1e-9:
                continue
            values = jury_conditions(J, rho_max)
            assert (min(values) >= 0) == (rho <= rho_max), (J, rho_max)
            assert spectral_radius_from_jury(values, rho_max) == pytest.approx(rho, rel=1e-9, abs=1e-12)
            symbolic = np.array(ca.DM(jury_conditions(ca.DM(J), rho_max))).reshape(-1)
            np.testing.assert_allclose(symbolic, values, rtol=1e-14, atol=1e-14)
    # on the boundary each condition says what is there: a real multiplier at +rho, at -rho, a complex pair
    assert jury_conditions(np.diag([0.5, 0.2]), 0.5)[1] == pytest.approx(0.0, abs=1e-15)
    assert jury_conditions(np.diag([-0.5, 0.2]), 0.5)[2] == pytest.approx(0.0, abs=1e-15)
    assert jury_conditions(0.5 * np.array([[0.0, -1.0], [1.0, 0.0]]), 0.5)[0] == pytest.approx(0.0, abs=1e-15)
    with pytest.raises(ValueError, match="3 coordinates"):
        jury_conditions(np.eye(3), 1.0)


@pytest.fixture(scope="module")
def hopper_problem():
    model = get_model("hopper")
    params = model.resolve(START)
    fp = find_orbit(model, params, check=False)
    p0 = model.vector(params)
    free = [model.system.parameter_names.index("kt")]
    nlp = OrbitNLP(model.system, model.section, fp.sequence, p0, fp.z, fp.durations, free, rho_max=RHO_MAX,
                   objective=distance_objective(fp.z, p0, free), bounds=[(0.0, np.inf)])
    lines = []
    opt = optimize_orbit(nlp, log=lines.append)
    return model, params, fp, nlp, opt, lines


def _multiplier_minus_rho(model, params, fp, kt):
    p = model.vector({**params, "kt": kt})
    orbit = fixed_point(model.system, model.section, p, fp.z, integrator=model.solve.integrator,
                        integrator_options=dict(model.solve.integrator_options), check=False)
    return orbit.max_abs_multiplier - RHO_MAX


def test_the_nearest_stable_gain_is_the_root_of_the_multiplier(hopper_problem):
    model, params, fp, _, opt, lines = hopper_problem
    assert fp.max_abs_multiplier > RHO_MAX                      # the start violates the constraint
    kt_root = brentq(lambda kt: _multiplier_minus_rho(model, params, fp, kt), 2.0, 5.0, xtol=1e-12)
    kt_opt = opt.parameters[model.system.parameter_names.index("kt")]
    assert opt.feasible and opt.status == "Solve_Succeeded"
    assert kt_opt == pytest.approx(kt_root, rel=1e-7)           # measured: 4e-9 apart
    assert opt.residual < 1e-10
    assert opt.spectral_radius == pytest.approx(RHO_MAX, abs=1e-8)
    # one progress line per iteration, the last at the optimum
    assert len(lines) == len(opt.iterations) >= 2 and "rho 0.750000" in lines[-1]


def test_the_spectral_radius_constraint_is_the_one_that_binds(hopper_problem):
    _, _, _, _, opt, _ = hopper_problem
    assert opt.binding == ["spectral_radius[the multiplier at +rho_max]"]
    by_name = {c["name"]: c for c in opt.constraints}
    jury = by_name["spectral_radius[the multiplier at +rho_max]"]
    assert jury["active"] and jury["multiplier"] > 1e-3 and abs(jury["value"]) < 1e-8
    # the held sequence's own constraints are slack: no segment vanishes, no event grazes
    assert all(not c["active"] and c["value"] > 0.1 for c in opt.constraints
               if c["name"].startswith(("positive_duration", "transversal")))
    assert not any(b["active"] for b in opt.bounds)


def test_the_optimum_verifies_by_the_ordinary_multipliers_and_by_simulation(hopper_problem):
    model, _, fp, _, opt, _ = hopper_problem
    check = verify_optimum(model.system, model.section, opt, fp.sequence, fp.z, rho_max=RHO_MAX,
                           integrator=model.solve.integrator, integrator_options=dict(model.solve.integrator_options))
    assert check["verified"] and check["sequence_held"]
    assert check["spectral_radius"] <= RHO_MAX * (1 + 1e-7)
    assert check["spectral_radius"] == pytest.approx(RHO_MAX, abs=1e-8)       # on the boundary, not inside
    assert check["z_vs_nlp_max_abs"] < 1e-10
    assert check["checks"]["jacobian_fd_max_rel_err"] < 1e-6
    sim = check["simulation"]
    assert sim["converged"] and sim["first_deviation"] > 0.1           # from the start's apex, 0.2 m away
    assert sim["fitted_rate_per_return"] == pytest.approx(RHO_MAX, abs=1e-3)


def test_the_exact_second_derivatives_agree_with_differences_of_the_other_routes_jacobians(hopper_problem):
    model, _, _, nlp, opt, _ = hopper_problem
    y = nlp.encode(opt.z, opt.parameters[nlp.free])
    opts = dict(model.solve.integrator_options)
    coarse = constraint_gradient_check(nlp, y, step=1e-4, integrator_options=opts)
    fine = constraint_gradient_check(nlp, y, step=1e-5, integrator_options=opts)
    assert fine["max_rel_err"] < 1e-7 and coarse["max_rel_err"] < 1e-6
    assert np.abs(fine["exact"]).min() > 1e-2           # nonzero entries, so the comparison says something
    np.testing.assert_allclose(coarse["exact"], fine["exact"])


def test_second_derivatives_by_differences_of_exact_jacobians_reach_the_same_optimum(hopper_problem):
    """``second_derivatives="fd"`` (the robot's route: central differences of the variational
    route's exact Jacobians, the fixed-point rows exact) against the exact CasADi second
    derivatives: the same optimum to 1e-8 (measured 1e-12 apart), the same binding constraint,
    and its gradient checked against differences of the CVODES route's Jacobians. A callback
    whose duration guesses follow the iterates lands on another crossing: kt = 4.79, rho 0.54."""
    model, params, fp, exact_nlp, exact, _ = hopper_problem
    p0, free = exact_nlp.p0, exact_nlp.free
    nlp = OrbitNLP(model.system, model.section, fp.sequence, p0, fp.z, fp.durations, free, rho_max=RHO_MAX,
                   objective=distance_objective(fp.z, p0, free), bounds=[(0.0, np.inf)], second_derivatives="fd")
    assert (nlp.second_derivatives, exact_nlp.second_derivatives) == ("fd", "exact")   # auto: exact for 2 states
    assert nlp.numeric_map is not None and exact_nlp.numeric_map is None
    # the graph's values and constraint Jacobian agree with the exact route's (the z rows exactly)
    for dy in (0.0, 0.01, -0.3):
        y = exact_nlp.y0 + dy
        jg = [np.array(ca.Function("jg", [n.nlp["x"]], [ca.jacobian(n.nlp["g"], n.nlp["x"])])(y)) for n in (nlp, exact_nlp)]
        np.testing.assert_allclose(jg[0], jg[1], rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(jg[0][0], jg[1][0], rtol=1e-8)   # dP/d(z, kt): exact in both (two integrators: 2e-10 apart)
    opt = optimize_orbit(nlp)
    assert opt.status == "Solve_Succeeded" and opt.feasible
    assert opt.parameters[free] == pytest.approx(exact.parameters[free], rel=1e-8)
    assert opt.spectral_radius == pytest.approx(RHO_MAX, abs=1e-8)
    assert opt.binding == exact.binding
    check = constraint_gradient_check(nlp, opt.y)
    assert check["route"] == "cvodes" and check["max_rel_err"] < 1e-6           # measured 1.7e-7
    assert nlp.numeric_map.evaluations["jacobians"] >= 2


def test_second_derivative_options_are_checked():
    from stability.optimize import resolve_second_derivatives
    assert resolve_second_derivatives("auto", 8) == "exact" and resolve_second_derivatives("auto", 25) == "fd"
    assert resolve_second_derivatives("exact", 25) == "exact" and resolve_second_derivatives("fd", 2) == "fd"
    with pytest.raises(ValueError, match="second_derivatives = 'approx'"):
        resolve_second_derivatives("approx", 2)


def test_a_model_objective_plugs_in_and_reaches_the_same_boundary_from_the_stable_side(hopper_problem):
    """Maximising the apex height (an objective of z alone) from kt = 2 (stable): the apex grows
    with kt, so the optimum is the largest kt with |lambda| <= rho_max, the same root."""
    model, params, _, _, opt_near, _ = hopper_problem
    apex = dataclasses.replace(model, objectives={
        "apex": lambda m, pr, fp, free: Objective("apex", "minus the apex deflection chi (m)", lambda z, p: -z[0])})
    result = optimize_study(apex, {**params, "kt": 2.0}, free=["kt"], rho_max=RHO_MAX, objective="apex")
    assert result["spectral_radius_start"] < RHO_MAX and result["feasible"]
    kt_near = opt_near.parameters[model.system.parameter_names.index("kt")]
    assert result["free"][0]["optimum"] == pytest.approx(kt_near, rel=1e-7)
    assert result["verification"]["verified"]


def test_slip_the_nearest_self_stable_angle_has_its_multiplier_at_minus_rho_max():
    """SLIP at 69.5 deg is past its period doubling (lambda = -2.27); the multiplier rises through
    -1 at 68.85 deg, so the nearest angle with rho <= 0.9 is the root of lambda(alpha) = -0.9."""
    model = get_model("slip")
    params = model.resolve({"touchdown_angle": 69.5})
    result = optimize_study(model, params, free=["touchdown_angle"], rho_max=0.9)
    fp = find_orbit(model, params, check=False)

    def lam(alpha):
        p = model.vector({**params, "touchdown_angle": alpha})
        orbit = fixed_point(model.system, model.section, p, fp.z, integrator=model.solve.integrator,
                            integrator_options=dict(model.solve.integrator_options), check=False)
        return orbit.multipliers[0].value.real + 0.9

    root = brentq(lam, 68.0, 69.5, xtol=1e-11)
    assert result["feasible"] and result["verification"]["verified"]
    assert result["free"][0]["optimum"] == pytest.approx(root, abs=1e-6)
    assert result["binding"] == ["spectral_radius[the multiplier at -rho_max]"]
    assert result["multipliers_optimum"][0]["re"] == pytest.approx(-0.9, abs=1e-6)


def test_two_section_coordinates_the_monopod_reaches_its_real_multiplier_at_rho_max():
    """The 2-D route (Jury's stability triangle): the monopod's fore-aft orbit is unstable (27.7 at
    touchdown_angle 0.1 rad, falling with the angle); the nearest angle with rho <= 20 is where
    its largest multiplier is 20 (brentq on Newton's multiplier; IPOPT's z only seeds Newton)."""
    model = get_model("monopod")
    params = model.resolve({"kt": 3.0, "c": 11.9})
    result = optimize_study(model, params, free=["touchdown_angle"], rho_max=20.0)
    z_opt = list(result["section_optimum"].values())

    def lam(theta):
        p = model.vector({**params, "touchdown_angle": theta})
        return fixed_point(model.system, model.section, p, z_opt, check=False).max_abs_multiplier - 20.0

    root = brentq(lam, 0.38, 0.42, xtol=1e-12)
    assert result["feasible"] and result["verification"]["verified"]
    assert result["free"][0]["optimum"] == pytest.approx(root, abs=1e-8)        # measured: 6e-10
    assert result["binding"] == ["spectral_radius[a real multiplier at +rho_max]"]
    assert not result["verification"]["simulation"]["convergence_expected"]      # rho 20 repels


def test_a_small_move_still_names_the_active_constraint():
    """SLIP from 67.5 deg (lambda = 0.163) to rho <= 0.1 moves 0.1 deg: the distance is ~1e-6, so
    IPOPT's barrier leaves the active Jury condition a slack of ~2e-6, above ACTIVE_TOL; its
    multiplier says it is active."""
    model = get_model("slip")
    params = model.resolve({"touchdown_angle": 67.5})
    p = model.vector(params)
    fp = find_orbit(model, params, check=False)
    free = [model.system.parameter_names.index("touchdown_angle")]
    opt = optimize_orbit(OrbitNLP(model.system, model.section, fp.sequence, p, fp.z, fp.durations, free,
                                  rho_max=0.1, objective=distance_objective(fp.z, p, free)))
    assert opt.feasible and opt.spectral_radius == pytest.approx(0.1, abs=1e-6)
    assert opt.binding == ["spectral_radius[the multiplier at +rho_max]"]


def test_a_start_that_already_satisfies_the_constraint_stays_put():
    model = get_model("hopper")
    result = optimize_study(model, model.resolve({"kt": 2.0, "c": 11.9}), free=["kt", "c"], rho_max=0.8, returns=10)
    assert result["feasible"] and result["binding"] == []
    for f in result["free"]:
        assert f["optimum"] == pytest.approx(f["start"], rel=1e-7)
    assert result["objective"]["optimum"] < 1e-12


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("extra, needle", [
    (["--free", "zz"], "zz"),
    (["--free", "kt", "--max-spectral-radius", "nan"], "--max-spectral-radius"),
    (["--free", "kt", "--max-spectral-radius", "0"], "--max-spectral-radius"),
    (["--free", "kt", "--max-spectral-radius", "-0.5"], "--max-spectral-radius"),
    (["--free", "kt", "--objective", "cot"], "'cot'"),
    (["--free", "kt", "--objective", "nosuch"], "'nosuch'"),
    (["--free", "stance_gravity"], "stance_gravity"),
    (["--free", "kt", "kt"], "kt"),
    (["--free", "kt", "--bound", "kt=6:7"], "kt"),
    (["--free", "kt", "--bound", "c=1:2"], "c"),
    (["--free", "kt", "--bound", "kt=3"], "NAME=LO:HI"),
    (["--free", "kt", "--returns", "0"], "--returns"),
])
def test_bad_input_exits_2_with_one_line_naming_it(capsys, tmp_path, extra, needle):
    code, out, err = run(capsys, "optimize", "hopper", "--set", "kt=5", "--set", "c=11.9", *extra,
                         "--out", str(tmp_path))
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in err
    assert not (tmp_path / "result.json").exists()


def test_a_start_that_cannot_be_evaluated_exits_3_in_one_line(capsys, tmp_path, monkeypatch):
    """A start whose difference points have no orbit (the robot's period-2 orbit, Dec 24 2026)
    is not an internal error: exit 3, one line that says IPOPT cannot start there and why."""
    from stability import StartNotEvaluable
    from studies.jobs import optimize as job

    def refuse(*args, **kwargs):
        raise StartNotEvaluable("objective 'heat': its gradient at the start is not finite (...)")

    monkeypatch.setattr(job, "run_optimize", refuse)
    code, out, err = run(capsys, "optimize", "hopper", "--set", "kt=5", "--set", "c=11.9", "--free", "kt",
                         "--quiet", "--out", str(tmp_path))
    last = err.strip().splitlines()[-1]
    assert code == 3 and out == "" and "Traceback" not in err and "internal error" not in err
    assert last.startswith("tripedal: optimize: cannot start from this orbit:") and "'heat'" in last


def test_an_infeasible_problem_exits_3_naming_the_constraint_that_binds(capsys, tmp_path):
    """With kt >= 4 the smallest multiplier reachable is |lambda(4)| = 0.776 > 0.75."""
    code, _, err = run(capsys, "optimize", "hopper", "--set", "kt=5", "--set", "c=11.9", "--free", "kt",
                       "--bound", "kt=4:", "--max-spectral-radius", str(RHO_MAX), "--quiet", "--out", str(tmp_path))
    assert code == 3
    last = err.strip().splitlines()[-1]
    assert "infeasible" in last and "spectral_radius[the multiplier at +rho_max]" in last and "bound[kt >= 4]" in last
    result = json.loads((tmp_path / "result.json").read_text())
    assert not result["feasible"] and result["verification"] is None
    assert result["free"][0]["optimum"] == pytest.approx(4.0, abs=1e-6) and result["free"][0]["bound_active"] == "lower"
    assert result["spectral_radius_optimum"] == pytest.approx(0.7760154, abs=1e-6)   # the multiplier at kt = 4
    assert "No verified optimum" in (tmp_path / "report.md").read_text()


def test_the_command_writes_report_and_json(capsys, tmp_path):
    code, out, err = run(capsys, "optimize", "hopper", "--set", "kt=5", "--set", "c=11.9", "--free", "kt",
                         "--max-spectral-radius", str(RHO_MAX), "--json", "--out", str(tmp_path))
    assert code == 0
    result = json.loads(out)
    stored = json.loads((tmp_path / "result.json").read_text())
    assert stored["free"] == result["free"] and stored["command"].startswith("tripedal") and result["feasible"]
    assert result["spectral_radius_start"] > RHO_MAX >= result["verification"]["spectral_radius"] - 1e-9
    assert result["free"][0]["name"] == "kt" and result["free"][0]["change"] < 0
    assert sum("tripedal: optimize: iter" in line for line in err.splitlines()) == len(result["iterations"])
    report = (tmp_path / "report.md").read_text()
    assert "Verified optimum" in report and "| kt (m/s^2) | 5 |" in report
    # 50 hops from the model's start pose at the optimum: they reach the orbit, at its rate
    pose = result["verification"]["from_start_pose"]
    assert pose["hops"] == pose["reached"] == 50 and pose["reaches_orbit"] and pose["last_deviation"] < 1e-6
    assert pose["last_deviation"] <= pose["first_deviation"] * RHO_MAX ** 45
    assert "50 of 50 hops from the start pose" in report and "(reaches the orbit" in report


# -- the held mode sequence: the kicked ball with a sensor (tests/toy_systems.py) -----------------
G, E, H, KAPPA = 9.81, 0.5, 0.5, 0.8


def _sensor_branch(b):
    """Closed form on impact -> sensor -> apex (tests/test_continuation.py): apex h, multiplier."""
    A, B, C = 1 - KAPPA**2 * E**2, -2 * KAPPA**2 * E * b, -(KAPPA**2 * b**2 + 2 * G * H * (1 - KAPPA**2))
    s = (-B + np.sqrt(B * B - 4 * A * C)) / (2 * A)
    return s**2 / (2 * G), KAPPA**2 * E * (E * s + b) / s


@pytest.fixture(scope="module")
def sensor_ball():
    from toy_systems import kicked_ball_with_sensor

    system, section = kicked_ball_with_sensor()
    p = np.array([G, E, 2.0, H, KAPPA])
    fp = fixed_point(system, section, p, [0.8], t_max=5.0, check=False)
    assert "sensor" in str(fp.sequence)
    return system, section, p, fp


def _solve_sensor(sensor_ball, rho_max, unfired=True):
    system, section, p, fp = sensor_ball
    nlp = OrbitNLP(system, section, fp.sequence, p, fp.z, fp.durations, [2], rho_max=rho_max,
                   objective=distance_objective(fp.z, p, [2]), unfired_constraints=unfired)
    return optimize_orbit(nlp, max_iter=60)


def test_on_the_sensor_branch_the_nearest_kick_is_the_closed_forms_root(sensor_ball):
    """The multiplier on the sensor branch, kappa^2 e (e s + b) / s, grows with the kick b (0.3397
    at b = 2): the nearest b with rho <= 0.33 is the closed form's root."""
    opt = _solve_sensor(sensor_ball, 0.33)
    b_root = brentq(lambda b: _sensor_branch(b)[1] - 0.33, 1.6, 2.0, xtol=1e-13)
    assert opt.feasible and opt.parameters[2] == pytest.approx(b_root, rel=1e-8)
    assert opt.z[0] == pytest.approx(_sensor_branch(b_root)[0], rel=1e-8)
    assert opt.binding == ["spectral_radius[the multiplier at +rho_max]"] and opt.near_active == []


def test_a_solve_that_would_change_the_sequence_names_the_sequence_constraints(sensor_ball):
    """rho <= 0.3 is below the branch's infimum kappa^2 e = 0.32, reached where the apex grazes
    the sensor (b_c = (1 - e) sqrt(2 g H)): past it the sequence would lose its sensor event. IPOPT
    ends there infeasible, and the sensor's transversality and the last segment's duration are
    the constraints named (active or near their limits), the impact's are not. (Without the
    unfired-side constraints: the apex guard's at the sensor, v >= 0, is this toy's sensor
    transversality again, and with it IPOPT's restoration stalls at another point after 60
    iterations, 0.07 from the limits, outside NEAR_TOL. Where an infeasible run stops is IPOPT's.)"""
    opt = _solve_sensor(sensor_ball, 0.3, unfired=False)
    b_c = (1 - E) * np.sqrt(2 * G * H)
    assert not opt.feasible and "spectral_radius[the multiplier at +rho_max]" in opt.binding
    assert opt.parameters[2] == pytest.approx(b_c, abs=1e-2)
    held = {"transversal[air[sensor]]", "positive_duration[air[apex]]"}
    assert held <= set(opt.binding) | set(opt.near_active)
    assert not any(n.startswith(("transversal[air[impact]", "positive_duration[air[impact]"))
                   for n in opt.binding + opt.near_active)
    assert opt.spectral_radius > 0.3


def test_a_guard_outside_the_held_sequence_bounds_the_optimum_where_it_would_fire_first(sensor_ball):
    """On impact -> apex (apex below the sensor H), maximising the apex height over the kick b
    pushes the apex up to H, where the sensor would fire first and the sequence would change:
    b_c = (1 - e) sqrt(2 g H), apex H (closed form). The sensor is outside the held sequence, so
    only its unfired-side constraint at the apex segment's end stops IPOPT there; without it
    IPOPT runs to b's bound along a map that the flow does not take."""
    system, section, _, _ = sensor_ball
    p = np.array([G, E, 1.2, H, KAPPA])
    fp = fixed_point(system, section, p, [0.3], t_max=5.0, check=False)
    assert str(fp.sequence) == "air[impact] -> air[apex]"
    height = Objective("height", "minus the apex height (m)", lambda z, p: -z[0])
    b_c = (1 - E) * np.sqrt(2 * G * H)
    results = {}
    for unfired in (True, False):
        nlp = OrbitNLP(system, section, fp.sequence, p, fp.z, fp.durations, [2], rho_max=0.9, objective=height,
                       bounds=[(0.0, 3.0)], unfired_constraints=unfired)
        results[unfired] = (nlp, optimize_orbit(nlp, max_iter=100))
    nlp, opt = results[True]
    # the sensor's side at both segment ends (negative below H), the impact's at the apex (h > 0);
    # the apex guard after the apex and the impact guard at the impact are on their fired sides
    assert [n for n in nlp.constraint_names if n.startswith("unfired")] == [
        "unfired[air[impact]: sensor]", "unfired[air[apex]: impact]", "unfired[air[apex]: sensor]"]
    assert opt.feasible and opt.parameters[2] == pytest.approx(b_c, rel=1e-8)
    assert opt.z[0] == pytest.approx(H, rel=1e-8)
    assert opt.binding == ["unfired[air[apex]: sensor]"]
    _, blind = results[False]
    assert blind.binding == ["bound[b <= 3]"] and blind.z[0] > H


def test_a_model_with_a_gait_file_gets_its_optimum_written_as_one(tmp_path):
    """run_optimize writes DIR/gait.toml through Model.gait_file (the robot's: a gait file that
    rebuilds the model, tests/minitaur/test_minitaur_gaits.py) with the optimum's parameters and
    whether it verified; a model without one gets none."""
    from studies.jobs.optimize import run_optimize

    model = get_model("hopper")
    calls = []
    stub = dataclasses.replace(model, gait_file=lambda params, source, description: (
        calls.append((dict(params), source, description)) or "written\n"))
    params = model.resolve(START)
    result, files = run_optimize(stub, params, tmp_path / "with", command="tripedal optimize hopper", free=["kt"],
                                 rho_max=RHO_MAX)
    assert (tmp_path / "with" / "gait.toml").read_text() == "written\n" and len(files) == 3
    (written, source, description), = calls
    assert written == result["parameters_optimum"] and written["kt"] == result["free"][0]["optimum"]
    assert source.startswith("tripedal optimize (verified)") and description.startswith("Optimum")
    run_optimize(model, params, tmp_path / "without", free=["kt"], rho_max=RHO_MAX)
    assert not (tmp_path / "without" / "gait.toml").exists()
