"""Stein's formulation of the spectral-radius constraint (stability.optimize, any section dimension).

Independent routes: on the hopper (1 coordinate) and the monopod (2) Jury's conditions, which are
exact, and brentq on the ordinary multiplier; on a 3-coordinate toy (tests/toy_systems.py,
``damped_linear_kicks``) the multipliers in closed form, e^-d a e^(+-i theta) and e^-d k, and the
Stein solution S of the closed-form Jacobian from SciPy, without the NLP. Stein's optimum is
strictly inside the circle, by an amount eps sets (stability/optimize.py's docstring): for one
coordinate exactly rho = rho_max sqrt(1 - eps^2); in general tr S(J / rho_max) = nz / eps^2, which
puts rho between rho_max sqrt(1 - eps^2 kappa^2) and rho_max sqrt(1 - eps^2 / nz)."""
import json
import math

import numpy as np
import pytest
from scipy.linalg import solve_discrete_lyapunov
from scipy.optimize import brentq

from robots.registry import get_model
from stability import fixed_point
from stability.optimize import (
    STEIN_EPS,
    OrbitNLP,
    constraint_gradient_check,
    distance_objective,
    optimize_orbit,
    stein_residuals,
    verify_optimum,
)
from studies.cli import main
from studies.jobs.optimize import optimize_study
from studies.jobs.orbit import find_orbit

RHO_MAX = 0.75
START = {"kt": 5.0, "c": 11.9}


@pytest.fixture(scope="module")
def hopper():
    model = get_model("hopper")
    params = model.resolve(START)
    fp = find_orbit(model, params, check=False)
    p0 = model.vector(params)
    kt = model.system.parameter_names.index("kt")

    def solve(formulation, **options):
        nlp = OrbitNLP(model.system, model.section, fp.sequence, p0, fp.z, fp.durations, [kt], rho_max=RHO_MAX,
                       objective=distance_objective(fp.z, p0, [kt]), bounds=[(0.0, np.inf)],
                       spectral_constraint=formulation, **options)
        return optimize_orbit(nlp)

    def multiplier(k):
        p = model.vector({**params, "kt": k})
        return fixed_point(model.system, model.section, p, fp.z, integrator=model.solve.integrator,
                           integrator_options=dict(model.solve.integrator_options), check=False).max_abs_multiplier

    return model, fp, kt, solve, multiplier


def test_one_coordinate_stein_sits_at_rho_max_sqrt_1_minus_eps2_and_agrees_with_jury(hopper):
    """For nz = 1 Stein's constraint is exactly |lambda| <= rho_max sqrt(1 - eps^2) (X = 1, m^2 = 1
    - lambda^2 / rho_max^2 >= eps^2). At eps = 0.05 that is 0.74906, a root brentq finds on the
    ordinary multiplier 1e-3 away in kt from Jury's: a wrong scale of eps (eps instead of eps^2,
    or eps ignored) fails it. At the default eps the shift, rho_max eps^2 / 2 = 4e-9 in rho, is
    below IPOPT's tolerance, so Stein and Jury give the same kt to 1e-7."""
    model, fp, kt, solve, multiplier = hopper
    eps = 0.05
    wide = solve("stein", stein_eps=eps)
    target = RHO_MAX * math.sqrt(1 - eps**2)
    root = brentq(lambda k: multiplier(k) - target, 2.0, 5.0, xtol=1e-12)
    assert wide.feasible and wide.formulation == "stein"
    assert wide.parameters[kt] == pytest.approx(root, rel=1e-8)
    assert wide.spectral_radius == pytest.approx(target, abs=1e-9)

    jury, stein = solve("jury"), solve("stein")
    assert jury.formulation == "jury" and stein.formulation == "stein"
    assert abs(wide.parameters[kt] - jury.parameters[kt]) > 1e-3          # eps does move it
    assert stein.parameters[kt] == pytest.approx(jury.parameters[kt], rel=1e-7)
    # strict: inside the circle, by no more than eps allows
    assert RHO_MAX * math.sqrt(1 - STEIN_EPS**2) - 1e-10 <= stein.spectral_radius < RHO_MAX
    assert stein.binding == [("spectral_radius[Stein: the certified radius <= rho_max; nearest the circle: a real "
                              "multiplier at +rho_max (lambda = 0.749999997)]")]
    check = verify_optimum(model.system, model.section, stein, fp.sequence, fp.z, rho_max=RHO_MAX,
                           integrator=model.solve.integrator, integrator_options=dict(model.solve.integrator_options))
    assert check["verified"] and check["spectral_radius"] < RHO_MAX


def test_two_coordinates_the_monopod_stein_agrees_with_jury():
    """The monopod (tests/test_optimize.py: rho 27.7 -> 20 at touchdown_angle 0.408396 rad) by both
    routes. Stein's optimum is inside the circle by at most rho_max eps^2 kappa^2 (kappa the
    condition number of J's eigenvectors, computed at the optimum), and the angles agree to that
    shift over |d rho / d angle| (about 25 per rad): 1e-7 rad covers it. A Stein constraint that
    ignored the second multiplier, or bounded something other than rho, would land elsewhere."""
    model = get_model("monopod")
    params = model.resolve({"kt": 3.0, "c": 11.9})
    fp = find_orbit(model, params, check=False)
    jury = optimize_study(model, params, free=["touchdown_angle"], rho_max=20.0, spectral_constraint="jury",
                          orbit=fp, returns=10)
    stein = optimize_study(model, params, free=["touchdown_angle"], rho_max=20.0, spectral_constraint="stein",
                           orbit=fp, returns=10)
    assert jury["spectral_constraint"]["used"] == "jury" and stein["spectral_constraint"]["used"] == "stein"
    assert stein["feasible"] and stein["verification"]["verified"]
    assert stein["free"][0]["optimum"] == pytest.approx(jury["free"][0]["optimum"], abs=1e-7)
    rho = stein["verification"]["spectral_radius"]
    cert = stein["spectral_constraint"]["stein_certificate"]
    X = np.array(cert["X"])
    assert np.linalg.eigvalsh(X).min() > 0 and cert["stein_residual_max_abs"] < 1e-9
    z = np.array(list(stein["section_optimum"].values()))
    p = model.vector(stein["parameters_optimum"])
    orbit = fixed_point(model.system, model.section, p, z, check=False)
    kappa = np.linalg.cond(np.linalg.eig(orbit.jacobian)[1])
    assert 0 < 20.0 - rho <= 20.0 * STEIN_EPS**2 * kappa**2
    assert "a real multiplier at +rho_max" in stein["binding"][0]
    assert stein["constraint_gradient_check"]["max_rel_err"] < 1e-6


# -- three coordinates: the damped, linearly kicked toy (closed-form multipliers) ----------------
D0, A0, THETA, K0, C, B = 0.05, 0.9, 0.6, 0.85, 2.0, 1.0
RHO_TOY = 0.7


def _R(a=A0, k=K0):
    return np.array([[a * math.cos(THETA), -a * math.sin(THETA), C], [a * math.sin(THETA), a * math.cos(THETA), 0.0],
                     [0.0, 0.0, k]])


def _trace_S(d, a=A0, k=K0):
    """tr S of the closed-form A = e^-d R / rho_max (S - A^T S A = I), by SciPy, no NLP."""
    A = math.exp(-d) * _R(a, k) / RHO_TOY
    return float(np.trace(solve_discrete_lyapunov(A.T, np.eye(3))))


@pytest.fixture(scope="module")
def toy():
    from toy_systems import damped_linear_kicks

    system, section = damped_linear_kicks()
    p = np.array([D0, A0, THETA, K0, C, B])
    fp = fixed_point(system, section, p, [1.0, 1.0, 1.0], t_max=5.0, check=False)

    def solve(free, formulation="auto"):
        nlp = OrbitNLP(system, section, fp.sequence, p, fp.z, fp.durations, free, rho_max=RHO_TOY,
                       objective=distance_objective(fp.z, p, free, state_weight=0.0),
                       spectral_constraint=formulation)
        return nlp, optimize_orbit(nlp)

    return system, section, p, fp, solve


def test_the_toys_multipliers_are_the_closed_forms(toy):
    """The toy itself: Newton's multipliers are e^-d times R's eigenvalues (a e^(+-i theta), k) and
    the orbit is (I - e^-d R)^-1 (b, 0, b); R is non-normal (c = 2), kappa(V) = 7.8."""
    _, _, _, fp, _ = toy
    lam = sorted(np.linalg.eigvals(math.exp(-D0) * _R()), key=lambda v: (v.real, v.imag))
    got = sorted([m.value for m in fp.multipliers], key=lambda v: (v.real, v.imag))
    np.testing.assert_allclose(got, lam, atol=1e-9)
    np.testing.assert_allclose(fp.z, np.linalg.solve(np.eye(3) - math.exp(-D0) * _R(), [B, 0, B]), rtol=1e-9)
    assert fp.max_abs_multiplier > RHO_TOY


def test_three_coordinates_the_nearest_decay_rate_is_the_closed_forms(toy):
    """Free d (1/s): rho = e^-d a, so the ordinary multipliers put the boundary at d* = ln(a /
    rho_max). Stein's exact optimum is where tr S(e^-d R / rho_max) = 3 / eps^2 (brentq on SciPy's
    Stein solution of the closed-form Jacobian): IPOPT must land on that to 1e-8, and it must lie
    above d* by between -ln(1 - eps^2 / 3) / 2 and -ln(1 - eps^2 kappa^2) / 2 (the docstring's
    bounds). Fails if the Stein residuals use J instead of J / rho_max, or if the start's X
    collapses (the degenerate certificates an earlier free M M^T gave on this very toy)."""
    system, section, _, fp, solve = toy
    nlp, opt = solve([0])
    assert nlp.formulation == "stein"                       # auto, for three coordinates
    assert opt.feasible and opt.status == "Solve_Succeeded"
    d_star = math.log(A0 / RHO_TOY)
    d_stein = brentq(lambda d: _trace_S(d) - 3 / STEIN_EPS**2, d_star + 1e-12, d_star + 1e-3, xtol=1e-14)
    kappa = np.linalg.cond(np.linalg.eig(_R())[1])
    assert opt.parameters[0] == pytest.approx(d_stein, abs=1e-8)
    assert -0.5 * math.log(1 - STEIN_EPS**2 / 3) <= d_stein - d_star <= -0.5 * math.log(1 - STEIN_EPS**2 * kappa**2)
    assert opt.parameters[0] == pytest.approx(d_star, abs=1e-7)
    assert "a complex pair at |lambda| = rho_max" in opt.binding[0] and "real" not in opt.binding[0]
    check = verify_optimum(system, section, opt, fp.sequence, fp.z, rho_max=RHO_TOY, t_max=5.0, integrator="cvodes")
    assert check["verified"] and 0 < RHO_TOY - check["spectral_radius"] < 1e-7


def test_three_coordinates_two_free_gains_bring_the_pair_and_the_real_multiplier_to_the_circle(toy):
    """Free a and k (d fixed): rho = e^-d max(a, k) and the distance is relative, so the nearest
    point is a = k = rho_max e^d (closed form), where a complex pair and a real multiplier reach
    the circle together: the binding report names both. Stein's shift, at most rho_max eps^2
    kappa^2 / 2 in rho, allows 1e-6 relative in a and k."""
    _, _, _, _, solve = toy
    _, opt = solve([1, 3])
    target = RHO_TOY * math.exp(D0)
    assert opt.feasible
    assert opt.parameters[1] == pytest.approx(target, rel=1e-6) and opt.parameters[3] == pytest.approx(target, rel=1e-6)
    assert opt.parameters[1] <= target and opt.parameters[3] <= target
    name = opt.binding[0]
    assert "a real multiplier at +rho_max" in name and "a complex pair at |lambda| = rho_max" in name


def test_the_stein_certificate_holds_at_the_optimum_and_is_the_unique_one(toy):
    """At the optimum: X = L L^T positive definite, the residuals ~0, m at eps, s at 1; recomputed
    with the Jacobian of the *other* route (the variational one, Newton at the optimum) the
    residuals of s^2 X - A^T X A = m^2 I stay ~0; and X equals m^2 S, S SciPy's Stein solution for
    that Jacobian (the certificate is unique, as the docstring claims). The gradient of the
    residuals agrees with central differences of the variational route's Jacobians."""
    system, section, _, _, solve = toy
    nlp, opt = solve([0])
    cert = opt.certificate
    assert cert["X_min_eigenvalue"] > 0 and np.all(np.linalg.eigvalsh(cert["X"]) > 0)
    assert cert["stein_residual_max_abs"] < 1e-10
    assert cert["m"] == pytest.approx(STEIN_EPS, rel=1e-4) and cert["certified_radius"] == pytest.approx(RHO_TOY, rel=1e-8)
    other = fixed_point(system, section, opt.parameters, opt.z, t_max=5.0, integrator="variational", check=False)
    L, m, s = nlp.stein_factors(opt.y)
    assert np.abs(stein_residuals(other.jacobian, L, m, s, RHO_TOY)).max() < 1e-8
    # S ~ 1 / (1 - rho^2 / rho_max^2) ~ eps^-2: a relative change delta of J moves it by ~2 delta / eps^2,
    # so uniqueness is checked with the NLP's own J (the two routes' J differ by ~1e-12: 1e-4 in S)
    S = solve_discrete_lyapunov((opt.jacobian / (s * RHO_TOY)).T, np.eye(3)) / s**2
    np.testing.assert_allclose(cert["X"], m**2 * 0.5 * (S + S.T), rtol=1e-6, atol=1e-9)   # SciPy's S: 1e-10 asymmetric
    grad = constraint_gradient_check(nlp, opt.y)
    assert grad["max_rel_err"] < 1e-6 and np.abs(grad["exact"]).max() > 1e-2


def test_jury_is_refused_above_two_coordinates_before_anything_is_built(toy, monkeypatch):
    """'jury' on three coordinates is a ValueError naming it and the dimension, raised before the
    map is built (poincare_map is not called); a bad name is refused the same way."""
    import stability.optimize as module

    system, section, p, fp, _ = toy
    monkeypatch.setattr(module, "poincare_map", lambda *a, **k: pytest.fail("the map was built"))
    for choice, needle in (("jury", "3 coordinates"), ("stien", "'stien'")):
        with pytest.raises(ValueError, match=needle):
            OrbitNLP(system, section, fp.sequence, p, fp.z, fp.durations, [0], rho_max=RHO_TOY,
                     objective=distance_objective(fp.z, p, [0]), spectral_constraint=choice)


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("value", ["nosuch", "Jury", ""])
def test_a_bad_spectral_constraint_exits_2_naming_it_before_the_model_is_built(capsys, tmp_path, monkeypatch, value):
    """One line naming the value; the model is never built (studies.cli._model would fail the test)."""
    from studies import cli

    monkeypatch.setattr(cli, "_model", lambda *a, **k: pytest.fail("the model was built"))
    code, out, err = run(capsys, "optimize", "hopper", "--set", "kt=5", "--free", "kt",
                         "--spectral-constraint", value, "--out", str(tmp_path))
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and f"--spectral-constraint {value!r}" in lines[0] and "Traceback" not in err
    assert not (tmp_path / "result.json").exists()


def test_the_command_records_the_formulation(capsys, tmp_path):
    """--spectral-constraint stein on the hopper: result.json and report.md say which was asked
    for and which was used, with Stein's certificate; auto on the hopper records jury."""
    code, _, _ = run(capsys, "optimize", "hopper", "--set", "kt=5", "--set", "c=11.9", "--free", "kt",
                     "--max-spectral-radius", str(RHO_MAX), "--spectral-constraint", "stein", "--returns", "10",
                     "--quiet", "--out", str(tmp_path / "stein"))
    assert code == 0
    result = json.loads((tmp_path / "stein" / "result.json").read_text())
    assert result["spectral_constraint"]["requested"] == "stein" and result["spectral_constraint"]["used"] == "stein"
    assert result["spectral_constraint"]["stein_certificate"]["stein_residual_max_abs"] < 1e-9
    assert result["verification"]["spectral_radius"] < RHO_MAX
    report = (tmp_path / "stein" / "report.md").read_text()
    assert "`--spectral-constraint stein`: Stein's formulation" in report and "Stein's certificate at the optimum" in report
    result = optimize_study(get_model("hopper"), get_model("hopper").resolve(START), free=["kt"], rho_max=RHO_MAX,
                            returns=5)
    assert result["spectral_constraint"] == {**result["spectral_constraint"], "requested": "auto", "used": "jury",
                                             "stein_certificate": None}
