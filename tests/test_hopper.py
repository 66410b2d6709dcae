"""The AD vertical hopper against closed forms, Liouville's formula and an independent SciPy code."""
import math


import pytest

from robots.registry import get_model
from stability import first_return, liouville_multiplier, poincare_map
from studies.benchmarks.baselines.scipy_templates import hopper_fixed_point
from studies.jobs.orbit import find_all_orbits, find_orbit

MODEL = get_model("hopper")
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
    assert liouville_multiplier(pmap, fp.z, fp.parameters, fp.durations) == pytest.approx(
        fp.multipliers[0].value.real, rel=1e-8)


@pytest.mark.parametrize("kt, c, gravity", [(2.0, 11.9, True), (7.5, 11.9, True), (4.0, 11.9, False),
                                            (3.0, 3.2, True)])
def test_agrees_with_independent_scipy_implementation(kt, c, gravity):
    prm = params(kt=kt, c=c, stance_gravity=str(gravity).lower())
    fp = find_orbit(MODEL, prm)
    ref = hopper_fixed_point({"kt": kt, "c": c, "stance_gravity": gravity}, chi_guess=float(fp.z[0]) * 1.05,
                             rtol=1e-12, atol=1e-14)
    assert fp.z[0] == pytest.approx(ref["chi"], rel=1e-8)
    assert fp.multipliers[0].value.real == pytest.approx(ref["multiplier"], abs=2e-7)  # FD in the baseline
    assert fp.period == pytest.approx(ref["period"], rel=1e-8)


def test_fixed_point_checks_are_tight():
    fp = find_orbit(MODEL, params(kt=5.5, c=11.9))
    c = fp.checks
    assert c["residual"] < 1e-11
    assert c["jacobian_fd_max_rel_err"] < 1e-6
    assert c["jacobian_saltation_max_rel_err"] < 1e-8
    assert c["map_vs_simulation_max_abs_err"] < 1e-8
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
    assert two.z == pytest.approx(one.z, abs=1e-10)
    assert two.period == pytest.approx(2 * one.period, rel=1e-10)
    assert two.multipliers[0].value == pytest.approx(one.multipliers[0].value ** 2, abs=1e-9)
    assert two.checks["multipliers_fd_max_abs_diff"] < 1e-7 and two.checks["map_vs_simulation_max_abs_err"] < 1e-9
    from studies.cli import main
    assert main(["fixed-point", "hopper", "--set", "kt=3", "--set", "c=11.9", "--returns", "0"]) == 2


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
