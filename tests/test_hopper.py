"""The AD vertical hopper against closed forms, Liouville's formula and an independent SciPy code."""
import math


import numpy as np
import pytest

from robots.registry import get_model
from stability import first_return, liouville_multiplier, poincare_map
from studies.benchmarks.baselines.scipy_templates import hopper_fixed_point, hopper_return_map
from studies.jobs.orbit import find_all_orbits, find_orbit

MODEL = get_model("hopper")

#: What the README prints for `tripedal fixed-point hopper --set kt=3 --set c=11.9` (section
#: "A short tour"): the orbit's digits and its checks. The asserts below allow at most 10x the
#: printed check values (round-off: their last digits depend on the machine, the README says).
README_KT3 = {"chi": "0.07347577048", "apex_height": "0.2534757705", "period": "0.5082608633",
              "multiplier": "0.75714253", "residual": 4.12e-13, "jacobian_fd": 9.66e-11,
              "multipliers_fd": 9.66e-11, "saltation": 3.27e-13, "map_vs_simulation": 1.61e-12}
#: chi printed to 11 decimals: +-5e-12 m on 0.0735 m, 6.8e-11 relative; the period to 10: 1e-10.
README_CHI_REL, README_PERIOD_REL = 1e-10, 1e-10
#: 10x the README's Jacobian-vs-FD agreement of the multipliers (9.66e-11).
MULTIPLIER_ABS = 10 * README_KT3["multipliers_fd"]
#: CVODES runs at rtol = atol = 1e-12; over a stance of ~1e3 steps its global error is ~1e-10,
#: so closed-form comparisons of integrated segments use 1e-9 (ballistic ones 1e-12).
INTEGRATED = 1e-9


def params(**kw):
    return MODEL.resolve({"kt": kw.pop("kt", 0.0), **kw})


def map_at(z, **kw):
    prm = params(**kw)
    p = MODEL.vector(prm)
    traj = first_return(MODEL.system, MODEL.section, [z], p)
    pmap = poincare_map(MODEL.system, MODEL.section, traj.sequence())
    return pmap.with_jacobian([z], p, traj.durations()), prm


def test_undamped_unforced_stance_is_half_a_period():
    # kt = 0, c = 0, no stance gravity: chi'' = -omega^2 chi, stance lasts pi/omega, the map is the identity
    value, prm = map_at(0.12, c=0.0, stance_gravity="false")
    omega = math.sqrt(prm["k"] / prm["mass"])
    assert value.durations[1] == pytest.approx(math.pi / omega, rel=INTEGRATED)
    assert value.z_next[0] == pytest.approx(0.12, rel=INTEGRATED)
    assert value.jacobian[0, 0] == pytest.approx(1.0, abs=1e-9)


def test_undamped_unforced_stance_with_gravity_closed_form():
    # chi = A (cos wt - 1) - B sin wt, A = g/w^2, B = v/w: the next zero is t = 2 (pi - atan(v w / g)) / w
    z = 0.05
    value, prm = map_at(z, c=0.0)
    g, omega = prm["gravity"], math.sqrt(prm["k"] / prm["mass"])
    v = math.sqrt(2 * g * z)
    assert value.durations[0] == pytest.approx(math.sqrt(2 * z / g), rel=1e-12)   # ballistic
    assert value.durations[1] == pytest.approx(2 * (math.pi - math.atan(v * omega / g)) / omega, rel=INTEGRATED)
    assert value.z_next[0] == pytest.approx(z, rel=INTEGRATED)  # conservative


@pytest.mark.parametrize("c", [3.2, 11.9])
def test_damped_oscillator_liftoff_speed_ratio(c):
    # kt = 0, no stance gravity: v_lo / v_td = exp(-beta pi / sqrt(1 - beta^2)); apex ratio is its square,
    # and since the map is linear in the apex height, so is its Jacobian.
    value, prm = map_at(0.2, c=c, stance_gravity="false")
    omega = math.sqrt(prm["k"] / prm["mass"])
    beta = c / (2 * prm["mass"] * omega)
    ratio = math.exp(-beta * math.pi / math.sqrt(1 - beta**2))
    assert value.durations[1] == pytest.approx(math.pi / (omega * math.sqrt(1 - beta**2)), rel=INTEGRATED)
    assert value.z_next[0] == pytest.approx(0.2 * ratio**2, rel=INTEGRATED)
    assert value.jacobian[0, 0] == pytest.approx(ratio**2, rel=INTEGRATED)


def test_template_form_scaling_law():
    # Without stance gravity chi -> kt u leaves the stance equation invariant (the AD angle is scale
    # free), so v_lo = kt phi(v_td / kt): chi* scales as kt^2 and the multiplier does not depend on kt.
    a = find_orbit(MODEL, params(kt=2.0, c=11.9, stance_gravity="false"))
    b = find_orbit(MODEL, params(kt=5.0, c=11.9, stance_gravity="false"))
    assert b.z[0] / a.z[0] == pytest.approx(6.25, rel=1e-9)
    assert b.multipliers[0].value.real == pytest.approx(a.multipliers[0].value.real, abs=1e-9)


@pytest.mark.parametrize("kt, c, gravity", [(2.0, 11.9, "true"), (5.5, 11.9, "true"), (3.0, 11.9, "false"),
                                            (2.0, 3.2, "true")])
def test_liouville_formula_gives_the_multiplier(kt, c, gravity):
    # planar flow: lambda = exp(integral of div f) (identity resets, continuous velocity: det S = 1)
    prm = params(kt=kt, c=c, stance_gravity=gravity)
    fp = find_orbit(MODEL, prm)
    pmap = poincare_map(MODEL.system, MODEL.section, fp.sequence)
    # measured: 3.9e-12 to 2.4e-11 relative over the four cases (was asserted to 1e-8)
    assert liouville_multiplier(pmap, fp.z, fp.parameters, fp.durations) == pytest.approx(
        fp.multipliers[0].value.real, abs=MULTIPLIER_ABS)


def _baseline_multiplier(chi, baseline_params, rel_step=3e-3):
    """dP/dchi of the SciPy baseline's map (rtol 1e-13) by Richardson-extrapolated central
    differences, steps rel_step chi and half that: truncation O(h^4), integration noise / h small.
    (The baseline's own multiplier, one central difference of step 1e-6, is off by 5e-11 to
    1.7e-8 here: its integration noise over the step.) Measured against tripedal: <= 7.8e-12."""
    def P(x):
        return hopper_return_map(x, baseline_params, rtol=1e-13, atol=1e-15)["chi_next"]

    h = rel_step * chi
    d1 = (P(chi + h) - P(chi - h)) / (2 * h)
    d2 = (P(chi + h / 2) - P(chi - h / 2)) / h
    return (4 * d2 - d1) / 3


@pytest.mark.parametrize("kt, c, gravity", [(3.0, 11.9, True), (2.0, 11.9, True), (7.5, 11.9, True),
                                            (4.0, 11.9, False), (3.0, 3.2, True)])
def test_agrees_with_independent_scipy_implementation(kt, c, gravity):
    """The fixed point, period and multiplier against the SciPy baseline (solve_ivp stance,
    closed-form flight, fsolve), to the README's printed precision (kt = 3, c = 11.9 is the
    README's orbit). Measured (Dec 2026) over the five cases: chi 1.8e-12 to 2.7e-11 relative,
    period 4e-14 to 1.1e-11 relative, multiplier <= 7.8e-12 (Richardson on the baseline's map).
    The old tolerances (1e-8 relative, 2e-7) let the templates' integrator run at 1e-9 unseen."""
    prm = params(kt=kt, c=c, stance_gravity=str(gravity).lower())
    fp = find_orbit(MODEL, prm)
    base_params = {"kt": kt, "c": c, "stance_gravity": gravity}
    ref = hopper_fixed_point(base_params, chi_guess=float(fp.z[0]) * 1.05, rtol=1e-12, atol=1e-14)
    assert fp.z[0] == pytest.approx(ref["chi"], rel=README_CHI_REL)
    assert fp.period == pytest.approx(ref["period"], rel=README_PERIOD_REL)
    assert fp.multipliers[0].value.real == pytest.approx(_baseline_multiplier(ref["chi"], base_params),
                                                         abs=MULTIPLIER_ABS)


def test_the_readmes_fixed_point_digits():
    """Regression pins: the digits the README prints for kt = 3, c = 11.9 (the independent
    check of the same orbit is the kt = 3 case of the SciPy test above)."""
    prm = params(kt=3.0, c=11.9)
    fp = find_orbit(MODEL, prm)
    assert f"{fp.z[0]:.11f}" == README_KT3["chi"]
    assert f"{MODEL.apex_height(fp.z, prm):.10f}" == README_KT3["apex_height"]
    assert f"{fp.period:.10f}" == README_KT3["period"]
    assert f"{fp.multipliers[0].value.real:.8f}" == README_KT3["multiplier"]


@pytest.mark.parametrize("kt", [3.0, 5.5])
def test_fixed_point_checks_are_tight(kt):
    """Each check at most 10x what the README prints at kt = 3 (residual 4.12e-13, Jacobian vs
    central FD 9.66e-11, multipliers 9.66e-11, vs saltation product 3.27e-13, map vs simulation
    1.61e-12). Measured (Dec 2026): kt = 3 the README's values (saltation 3.26e-13); kt = 5.5
    2.7e-13, 1.1e-11, 1.1e-11, 6.6e-13, 5.2e-12. The old bounds were 1e-11, 1e-6, 1e-8 and 1e-8."""
    fp = find_orbit(MODEL, params(kt=kt, c=11.9))
    c = fp.checks
    print(f"\nkt = {kt}: " + ", ".join(f"{k} {c[k]:.3g}" for k in (
        "residual", "jacobian_fd_max_rel_err", "multipliers_fd_max_abs_diff", "jacobian_saltation_max_rel_err",
        "multipliers_saltation_max_abs_diff", "map_vs_simulation_max_abs_err")))
    assert c["residual"] < 10 * README_KT3["residual"]
    assert c["jacobian_fd_max_rel_err"] < 10 * README_KT3["jacobian_fd"]
    assert c["multipliers_fd_max_abs_diff"] < 10 * README_KT3["multipliers_fd"]
    assert c["jacobian_saltation_max_rel_err"] < 10 * README_KT3["saltation"]
    assert c["multipliers_saltation_max_abs_diff"] < 10 * README_KT3["saltation"]
    assert c["map_vs_simulation_max_abs_err"] < 10 * README_KT3["map_vs_simulation"]
    assert not c["piecewise_smooth"]


def test_ad_law_injects_energy_over_stance():
    # c = 0: only the AD input acts; with the four-quadrant angle it can only add energy
    value, _ = map_at(0.1, kt=1.0, c=0.0)
    assert value.z_next[0] > 0.1


def test_physical_flags():
    ok = find_orbit(MODEL, params(kt=2.0, c=11.9))
    flags = MODEL.diagnostics(ok.orbit, params(kt=2.0, c=11.9))
    assert not flags["unphysical"] and flags["min_mass_height"] > 0
    # the AD term is -mu kt at touchdown, so with small c the ground must pull at touchdown
    assert flags["ground_must_pull"] and flags["min_leg_force"] < 0
    bad = find_orbit(MODEL, params(kt=5.5, c=3.2))
    assert MODEL.diagnostics(bad.orbit, params(kt=5.5, c=3.2))["unphysical"]


def test_all_fixed_points_and_no_orbit():
    found = find_all_orbits(MODEL, params(kt=3.0, c=3.2))
    assert len(found) == 1 and found[0].stable
    assert find_all_orbits(MODEL, params(kt=0.0, c=3.2)) == []


def test_a_period_two_search_finds_the_same_orbit_with_squared_multipliers(capsys):
    """returns=2 (a fixed point of P^2, the mode sequence spanning two returns): the period-1
    orbit again, its multiplier squared, its period doubled, every cross-check passing."""
    from robots.registry import get_model
    from studies.jobs.orbit import find_orbit
    model = get_model("hopper")
    params = model.resolve({"kt": 3.0, "c": 11.9})
    one, two = find_orbit(model, params), find_orbit(model, params, returns=2)
    assert two.returns == 2 and len(two.sequence) == 2 * len(one.sequence)
    # measured: z 1.3e-12, period 3e-12 relative, multiplier 3.4e-13, FD 1.3e-10, simulation 3.4e-12;
    # bounds: the README's printed chi (5e-12) and period digits, 10x its FD and simulation checks
    assert two.z == pytest.approx(one.z, abs=5e-12)
    assert two.period == pytest.approx(2 * one.period, rel=README_PERIOD_REL)
    assert two.multipliers[0].value == pytest.approx(one.multipliers[0].value ** 2, abs=MULTIPLIER_ABS)
    assert two.checks["multipliers_fd_max_abs_diff"] < 10 * README_KT3["multipliers_fd"]
    assert two.checks["map_vs_simulation_max_abs_err"] < 10 * README_KT3["map_vs_simulation"]
    from studies.cli import main
    assert main(["fixed-point", "hopper", "--set", "kt=3", "--set", "c=11.9", "--returns", "0"]) == 2


def test_settling_returns_seed_newton_and_decay_by_the_multiplier(capsys):
    """``tripedal fixed-point --settle N``: Newton starts from the last of N returns simulated
    from the model's start (the robot's way, for any model). From the hopper's start (chi = 0.1 m)
    8 settling returns approach the orbit with ratios 0.7535 ... 0.7564, rising toward the exact
    multiplier 0.757143 as the deviation shrinks (a map linear near its fixed point), and Newton
    from there finds the orbit of the initial-guess search (to Newton's tolerance: 3.1e-11
    measured). A bad count is exit 2, named."""
    import json

    from robots.registry import get_model
    from studies.cli import _with_settling, main
    from studies.jobs.orbit import find_orbit, settle
    base = get_model("hopper")
    params = base.resolve({"kt": 3.0, "c": 11.9})
    model = _with_settling(base, 8)
    zs, _ = settle(model, params)
    fp, ref = find_orbit(model, params), find_orbit(base, params)
    assert fp.z == pytest.approx(ref.z, abs=1e-10)
    ratios = np.abs(zs[1:, 0] - fp.z[0]) / np.abs(zs[:-1, 0] - fp.z[0])
    assert np.all(np.diff(ratios) > 0) and ratios[-1] == pytest.approx(fp.multipliers[0].value.real, abs=2e-3)
    assert fp.checks["seed_residual"] == pytest.approx(abs(zs[-1, 0] - zs[-2, 0]), rel=1e-12)
    assert main(["fixed-point", "hopper", "--set", "kt=3", "--set", "c=11.9", "--settle", "8", "--json"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["section"]["chi"] == pytest.approx(fp.z[0], abs=1e-12)
    assert "settling 8 returns from the start" in err
    assert main(["fixed-point", "hopper", "--set", "kt=3", "--settle", "-1"]) == 2
    assert "--settle must be >= 0 returns, got -1" in capsys.readouterr().err
    assert main(["fixed-point", "hopper", "--set", "kt=3", "--settle", "3", "--all"]) == 2


def test_min_leg_force_matches_the_touchdown_closed_form_and_the_momentum_balance():
    """The README's min_leg_force = -4.2311 N (kt = 3, c = 11.9) by two routes that do not use
    the diagnostics' leg-force expression: (1) at touchdown chi = 0 and chi' = -sqrt(2 g chi*),
    so x1 = 0, x2 < 0 and the AD term is -mu k_t: F_td = c sqrt(2 g chi*) - mu k_t, the minimum
    over stance (the spring and damper only add to it as the leg compresses); (2) along the
    simulated stance, mu (chi'' + g) by central differences of the velocity (Newton's law for
    the mass, with gravity in stance). A sign error in the AD term of the force makes the
    minimum -32.8069 N."""
    import numpy as np
    from stability import simulate
    from stability.system import numeric_section

    prm = params(kt=3.0, c=11.9)
    fp = find_orbit(MODEL, prm)
    flags = MODEL.diagnostics(fp.orbit, prm)
    chi_star, g, mass = fp.z[0], prm["gravity"], prm["mass"]
    f_td = prm["c"] * math.sqrt(2 * g * chi_star) - mass * prm["kt"]
    assert flags["min_leg_force"] == pytest.approx(f_td, abs=1e-9)
    assert round(flags["min_leg_force"], 4) == -4.2311          # the README's digits
    p = MODEL.vector(prm)
    x0 = numeric_section(MODEL.system, MODEL.section).lift(fp.z, p)
    traj = simulate(MODEL.system, x0, p, "flight", t_max=2.0, stop_at=("stance", "liftoff"),
                    start_guard="apex", dense_points=20001)
    seg = next(s for s in traj.segments if s.mode == "stance")
    dt = np.diff(seg.t)
    accel = (seg.x[2:, 1] - seg.x[:-2, 1]) / (dt[1:] + dt[:-1])
    newton = mass * (accel + g)                                   # the leg's force on the mass
    from robots.templates.hopper import _LEG_FORCE
    diag = np.array([float(_LEG_FORCE(x, p)) for x in seg.x[1:-1]])
    assert np.max(np.abs(newton - diag)) < 1e-5 * np.max(np.abs(diag))
    assert int(np.argmin(newton)) == 0                          # the minimum is at touchdown
    assert f_td <= newton[0] <= f_td + 0.05                       # and rising from F_td (~1900 N/s)
