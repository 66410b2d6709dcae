"""The fixed-angle planar SLIP against the Seyfarth et al. (2002) benchmark.

Reference fixed points and multipliers were computed by a separate SciPy
implementation (studies/baselines/scipy_templates.py, slip_fixed_points) at
mass 80 kg, k 20 kN/m, L0 1 m, E/m = 22.31 J/kg.
"""
import math

import casadi as ca
import numpy as np
import pytest

from robots.model import ParameterError
from robots.templates import slip
from stability import FailureEvent, NoFixedPoint, first_return, fixed_point, fixed_points, simulate

MODEL = slip.model()

#: touchdown angle (deg) -> [(apex height m, multiplier)] from the SciPy baseline.
REFERENCE = {
    66.0: [],
    67.0: [(0.9595687073, 0.4414051), (1.2143579102, 1.4372264)],
    68.0: [(0.9402671444, -0.1613076), (1.3376863814, 1.6869676)],
    69.0: [(0.9373717174, -1.2131382), (1.4382695080, 1.8755300)],
}


def params(**overrides):
    return MODEL.resolve(overrides)


def all_fixed_points(alpha):
    par = params(touchdown_angle=alpha)
    return fixed_points(MODEL.system, MODEL.section, MODEL.vector(par), MODEL.search_range(par), samples=40)


@pytest.fixture(scope="module")
def slip_points():
    return {alpha: all_fixed_points(alpha) for alpha in REFERENCE}


def test_energy_is_conserved_along_stance():
    par = params()
    p = MODEL.vector(par)
    x0 = [0.0, 1.0, math.sqrt(2 * (par["energy"] - par["gravity"] * 1.0)), 0.0, 0.0]
    traj = simulate(MODEL.system, x0, p, "flight", t_max=5.0, stop_at=("stance", "liftoff"), start_guard="apex",
                    max_step=2e-3)
    assert traj.status == "stopped"
    assert [s.mode for s in traj.segments] == ["flight", "stance"]
    xs = ca.SX.sym("x", 5)
    ps = ca.SX.sym("p", 6)
    E = ca.Function("E", [xs, ps], [slip.specific_energy(xs, ps)])
    stance = traj.segments[1].x
    assert len(stance) > 20
    drift = max(abs(float(E(x, p)) - par["energy"]) for x in stance) / par["energy"]
    assert drift < 1e-8
    # the leg really was compressed (this was a stance, not a graze)
    r = np.hypot(stance[:, 0] - stance[:, 4], stance[:, 1])
    assert par["leg_length"] - r.min() > 0.05
    diag = slip.diagnostics(first_return(MODEL.system, MODEL.section, [1.0], p), par)
    assert abs(diag["energy_drift_at_liftoff_rel"]) < 1e-8


@pytest.mark.parametrize("alpha", sorted(REFERENCE))
def test_fixed_points_match_the_scipy_reference(slip_points, alpha):
    found = slip_points[alpha]
    ref = REFERENCE[alpha]
    assert len(found) == len(ref), [fp.z for fp in found]
    for fp, (y, lam) in zip(found, ref):
        assert fp.z[0] == pytest.approx(y, abs=1e-7)
        assert len(fp.multipliers) == 1
        assert fp.multipliers[0].value.real == pytest.approx(lam, abs=1e-6)
        assert fp.stable == (abs(lam) < 1)
        assert str(fp.sequence) == "flight[touchdown] -> stance[liftoff] -> flight[apex]"


def test_window_structure_at_the_benchmark_angles(slip_points):
    # 67 deg: fold pair (one stable, one unstable); 68: stable with a negative multiplier;
    # 69: the lower point has lost stability through -1 (flip).
    lo67, hi67 = slip_points[67.0]
    assert lo67.stable and not hi67.stable and 0 < lo67.multipliers[0].value.real < 1
    lo68, hi68 = slip_points[68.0]
    assert lo68.stable and -1 < lo68.multipliers[0].value.real < 0 and hi68.multipliers[0].value.real > 1
    lo69, _ = slip_points[69.0]
    assert lo69.multipliers[0].value.real < -1 and not lo69.stable


def test_baseline_module_directly():
    from studies.benchmarks.baselines.scipy_templates import slip_fixed_points

    ref = slip_fixed_points({"touchdown_angle": 68.0}, samples=30)
    par = params(touchdown_angle=68.0)
    ours = fixed_point(MODEL.system, MODEL.section, MODEL.vector(par), MODEL.initial_guess(par))
    assert len(ref) == 2
    assert ours.z[0] == pytest.approx(ref[0]["y"], abs=1e-7)
    assert ours.multipliers[0].value.real == pytest.approx(ref[0]["multiplier"], abs=1e-5)
    assert ours.period == pytest.approx(ref[0]["period"], abs=1e-8)


def test_window_edges_by_bisection():
    from studies.benchmarks.baselines.scipy_templates import slip_fixed_point, slip_return_map

    fold = slip.fold_angle(xtol=1e-6)
    flip = slip.flip_angle(xtol=1e-6)
    assert 66.0 < fold < 67.0
    assert 68.0 < flip < 69.0
    print(f"\nSLIP self-stable window at E/m = 22.31 J/kg: fold {fold:.4f} deg, flip {flip:.4f} deg")
    # Independent route (the SciPy baseline): 0.01 deg inside the window, P(y) - y < 0 at the
    # minimum of the gap (two fixed points exist); 0.01 deg outside, > 0 (none).
    for alpha, sign in ((fold + 0.01, -1), (fold - 0.01, +1)):
        y_c, _ = slip.min_return_gap(touchdown_angle=alpha)
        gap = slip_return_map(y_c, {"touchdown_angle": alpha})["y_next"] - y_c
        assert sign * gap > 1e-5
    # and the baseline's finite-difference multiplier crosses -1 there
    for alpha, sign in ((flip - 0.01, +1), (flip + 0.01, -1)):
        fp = slip_fixed_point({"touchdown_angle": alpha}, 0.94)
        assert sign * (fp["multiplier"] + 1.0) > 1e-3


#: The baseline's integration tolerances for the window's ends (its default is 1e-10 / 1e-12).
BASELINE_RTOL, BASELINE_ATOL = 1e-12, 1e-14


def _baseline_min_gap(alpha: float, samples: int = 24) -> float:
    """min over y of P(y) - y on the SciPy baseline's map at touchdown angle ``alpha`` (deg):
    its own scan of the admissible apex heights, then a bounded Brent search around the scan's
    lowest point. Nothing of tripedal's map or its min_return_gap is used."""
    from scipy.optimize import minimize_scalar
    from studies.benchmarks.baselines.scipy_templates import slip_params, slip_return_map

    p = slip_params(touchdown_angle=alpha)

    def gap(y):
        return slip_return_map(y, p, rtol=BASELINE_RTOL, atol=BASELINE_ATOL)["y_next"] - y

    ys = np.linspace(p["leg_length"] * math.sin(math.radians(alpha)) + 1e-6, p["energy"] / p["gravity"] - 1e-6,
                     samples)
    F = np.full(samples, np.nan)
    for i, y in enumerate(ys):
        try:
            F[i] = gap(y)
        except ValueError:          # no next apex (the mass is thrown backwards or falls)
            pass
    i = int(np.nanargmin(F))
    assert 0 < i < samples - 1 and np.isfinite(F[i - 1]) and np.isfinite(F[i + 1]), F
    return float(minimize_scalar(gap, bounds=(ys[i - 1], ys[i + 1]), method="bounded",
                                 options={"xatol": 1e-10}).fun)


def test_window_ends_agree_with_the_scipy_baseline_to_1e_4_deg():
    """The self-stable window's ends (README: "from the fold at 66.31° ... to the period doubling
    at 68.85°", and the Python API's comment "fold at 66.3055 deg") located a second time, on the
    SciPy baseline alone (solve_ivp stance, closed-form flight, fsolve, central differences):

    * the fold: Brent in the touchdown angle on min_y (P(y) - y) of the baseline's map
      (:func:`_baseline_min_gap`): two fixed points exist where the minimum is <= 0;
    * the flip: Brent in the touchdown angle on lambda + 1, lambda the baseline's central-difference
      multiplier (step 1e-6) at its fsolve fixed point, warm-started from the previous angle.

    Measured (Dec 2026): tripedal's ``slip.fold_angle()`` 66.3054952298, the baseline's
    66.3054952322 (2.4e-9 deg apart); ``slip.flip_angle()`` 68.8535987888 against 68.8535987828
    (6e-9 deg; a step of 1e-5 moves the baseline's flip by 6e-7 deg: the map's derivatives grow
    near the touchdown height, 4 mm below the fixed point). The assert allows 1e-4 deg, the
    README's fourth decimal; the old window test checks only +-0.01 deg. Caught here and not by
    it: a degrees-to-radians constant truncated to 0.017453 (both ends 1.1e-3 deg off), and
    ``min_return_gap``'s Brent bracket cut to (ys[i_min - 1], ys[i_min]) (the fold 0.044 deg off).
    About 4 s."""
    from scipy.optimize import brentq
    from studies.benchmarks.baselines.scipy_templates import slip_fixed_point

    fold_base = brentq(_baseline_min_gap, 66.0, 67.0, xtol=1e-9)
    last = [0.94]

    def lambda_plus_one(alpha):
        fp = slip_fixed_point({"touchdown_angle": alpha}, last[0], rtol=BASELINE_RTOL, atol=BASELINE_ATOL)
        last[0] = fp["y"]
        return fp["multiplier"] + 1.0

    flip_base = brentq(lambda_plus_one, 68.0, 69.0, xtol=1e-9)
    fold, flip = slip.fold_angle(), slip.flip_angle()
    print(f"\nfold: tripedal {fold:.10f}, baseline {fold_base:.10f} deg ({abs(fold - fold_base):.1e}); "
          f"flip: tripedal {flip:.10f}, baseline {flip_base:.10f} deg ({abs(flip - flip_base):.1e})")
    assert fold == pytest.approx(fold_base, abs=1e-4)
    assert flip == pytest.approx(flip_base, abs=1e-4)
    # the README's printed digits, from the independent route and from tripedal's
    for value, digits, printed in ((fold_base, 2, "66.31"), (fold_base, 4, "66.3055"), (flip_base, 2, "68.85"),
                                   (fold, 2, "66.31"), (fold, 4, "66.3055"), (flip, 2, "68.85")):
        assert f"{value:.{digits}f}" == printed


def test_backward_liftoff_is_rejected_with_a_clear_message():
    par = params(touchdown_angle=68.0)
    p = MODEL.vector(par)
    # a slow, high apex: the mass falls onto a steep leg that throws it backwards
    with pytest.raises(FailureEvent, match="forward_liftoff_velocity") as err:
        first_return(MODEL.system, MODEL.section, [2.0], p)
    assert "stance.liftoff" in str(err.value)
    x0 = [0.0, 2.0, math.sqrt(2 * (par["energy"] - par["gravity"] * 2.0)), 0.0, 0.0]
    traj = simulate(MODEL.system, x0, p, "flight", t_max=5.0, start_guard="apex")
    assert traj.status == "failure"
    assert traj.events[-1].guard == "liftoff" and traj.events[-1].state_before[2] < 0
    with pytest.raises(NoFixedPoint, match="forward_liftoff_velocity"):
        fixed_point(MODEL.system, MODEL.section, p, [2.0])


def test_jacobian_against_finite_differences_and_saltation(slip_points):
    for alpha in (67.0, 68.0, 69.0):
        for fp in slip_points[alpha]:
            assert fp.checks["jacobian_fd_max_rel_err"] < 1e-5
            assert fp.checks["jacobian_saltation_max_rel_err"] < 1e-8
            assert fp.checks["map_vs_simulation_max_abs_err"] < 1e-9
            assert fp.checks["residual"] < 1e-10
            assert not fp.checks["piecewise_smooth"]


def test_section_and_diagnostics():
    par = params()
    fp = fixed_point(MODEL.system, MODEL.section, MODEL.vector(par), MODEL.initial_guess(par))
    removed = " ".join(MODEL.section.removed)
    for word in ("flow direction", "x_foot", "cyclic", "energy"):
        assert word in removed
    d = slip.diagnostics(fp.orbit, par)
    # a symmetric fixed point: lifts off at the touchdown angle with the apex-energy speed
    assert d["liftoff_angle_deg"] == pytest.approx(68.0, abs=1e-6)
    v_lo = math.sqrt(2 * (par["energy"] - par["gravity"] * par["leg_length"] * math.sin(math.radians(68.0))))
    assert d["liftoff_speed"] == pytest.approx(v_lo, rel=1e-9)
    assert d["mean_forward_speed"] > 4.5
    (lo, hi), = MODEL.search_range(par)
    assert lo == pytest.approx(math.sin(math.radians(68.0)), abs=1e-5) and hi == pytest.approx(22.31 / 9.81, abs=1e-5)


def test_bad_parameters_are_named():
    with pytest.raises(ParameterError, match="touchdown_angle"):
        MODEL.resolve({"touchdown_angle": 95.0})
    with pytest.raises(ParameterError, match="energy"):
        MODEL.resolve({"energy": -1.0})
