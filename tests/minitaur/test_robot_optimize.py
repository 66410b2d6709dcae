"""The robot's gait optimisation (slow: about 3 minutes compiled, longer in the VM): the pinned
vertical orbit at k_st = 6.5 (rho 0.6625), free kst, rho <= 0.6, the reduced NLP with sequence
following (``tripedal optimize minitaur --contact pinned --free kst --max-spectral-radius 0.6
--follow-sequences 2``, README).

Independent routes: the engine's own Newton (``fixed_point``, simulation seeded, with its
cross-checks) at the optimum's parameters and a hair on either side, which must find rho = 0.6
on the far side's sequence (LF lifting off by extension) and rho > 0.6 / < 0.6 around it; and
Newton continuation along kst (Dec 24 2026, no NLP), whose brentq root on that sequence was
kst = 5.6130190478 (a regression pin beside the check)."""
import json
from pathlib import Path

import numpy as np
import pytest

from robots.registry import get_model
from stability import fixed_point
from stability.optimize import distance_objective
from stability.reduced import ReducedOrbitNLP, optimize_following_sequences, optimize_reduced

pytestmark = pytest.mark.slow

STORED = json.loads((Path(__file__).parent / "data" / "pinned_vertical_orbit.json").read_text())
RHO_MAX = 0.6
ROOT_PIN = 5.6130190478     # brentq on Newton's rho(kst), the extension sequence


@pytest.fixture(scope="module")
def start():
    model = get_model("minitaur", gait="tripedal-vertical", calibration="voltage", contact="pinned")
    params = model.resolve({})
    p = model.vector(params)
    fp = fixed_point(model.system, model.section, p, STORED["z"], integrator=model.solve.integrator,
                     integrator_options=dict(model.solve.integrator_options), check=False,
                     t_max=model.max_period, tol=model.solve.newton_tol)
    free = [model.system.parameter_names.index("kst")]
    return model, p, fp, free


def _problem(model, p, fp, free):
    return ReducedOrbitNLP(model.system, model.section, fp.sequence, p, fp.z, fp.durations, free, rho_max=RHO_MAX,
                           objective=distance_objective(fp.z, p, free, state_weight=0.0),
                           bounds=[(0.0, np.inf)], variational_options=dict(model.solve.integrator_options))


def _newton(model, p, z):
    return fixed_point(model.system, model.section, p, z, integrator=model.solve.integrator,
                       integrator_options=dict(model.solve.integrator_options), check=True,
                       t_max=model.max_period, tol=model.solve.newton_tol)


def test_held_the_solve_stops_where_lf_would_lift_off_by_extension(start):
    model, p, fp, free = start
    assert "LF[liftoff_force_LF]" in str(fp.sequence)
    opt = optimize_reduced(_problem(model, p, fp, free))
    assert not opt.feasible
    assert "unfired[LF[liftoff_force_LF]: liftoff_extension_LF]" in opt.binding
    kst = opt.parameters[free[0]]
    assert 6.0 < kst < 6.1                   # Newton continuation: the change lies between 6.0 and 6.1
    # past the edge the flow's own orbit takes the other liftoff
    past = p.copy()
    past[free[0]] = kst - 0.01
    assert "LF[liftoff_extension_LF]" in str(_newton(model, past, opt.z).sequence)


def test_followed_the_optimum_is_newtons_root_of_rho_on_the_next_sequence(start):
    model, p, fp, free = start
    opt, switches, last = optimize_following_sequences(_problem(model, p, fp, free), max_switches=2,
                                                       t_max=model.max_period,
                                                       integrator=model.solve.integrator,
                                                       integrator_options=dict(model.solve.integrator_options))
    (sw,) = switches
    assert sw["switched"] and sw["constraint"] == "unfired[LF[liftoff_force_LF]: liftoff_extension_LF]"
    assert "LF[liftoff_extension_LF]" in sw["to"] and sw["spectral_radius_after"] > sw["spectral_radius_before"]
    kst = opt.parameters[free[0]]
    assert opt.feasible and kst == pytest.approx(ROOT_PIN, rel=1e-7)
    # the engine's Newton at the optimum, with its cross-checks: rho = rho_max there, on that sequence
    orbit = _newton(model, opt.parameters, opt.z)
    assert orbit.sequence == last.sequence
    assert orbit.max_abs_multiplier == pytest.approx(RHO_MAX, abs=1e-7)
    assert orbit.checks["jacobian_fd_max_rel_err"] < 1e-5
    # and it is the boundary: rho grows with kst there
    for dk, side in ((+1e-3, 1), (-1e-3, -1)):
        q = opt.parameters.copy()
        q[free[0]] = kst + dk
        assert side * (_newton(model, q, opt.z).max_abs_multiplier - RHO_MAX) > 0


CMA_POINT = {"kst": 6.40720700511791, "software_damping": 0.2634659833343064}   # studies.benchmarks.optimize_robot
CMA_DISTANCE = 0.0015525615377422982


def test_with_the_damping_free_the_held_sides_optimum_is_kept_when_the_next_sequence_is_worse(start):
    """Free kst and software_damping: the held solve ends on the LF liftoff edge (rho = 0.6 and the
    extension guard both binding) at distance 0.00142; past the edge rho jumps to 0.614 and the
    solve there ends at 0.00229, worse. The result is the held side's (``kept_solve`` 0).

    Independent route: CMA-ES on the penalised flow orbits (the benchmark) found a feasible point
    of the held sequence, (6.4072, 0.26347), rho 0.59866, at distance 0.0015526; its orbit is
    re-found here by Newton. The kept optimum must be at least as good, and Newton at it gives rho
    = 0.6 on the held sequence."""
    model, p, fp, _ = start
    free = [model.system.parameter_names.index(n) for n in CMA_POINT]
    problem = ReducedOrbitNLP(model.system, model.section, fp.sequence, p, fp.z, fp.durations, free,
                              rho_max=RHO_MAX, objective=distance_objective(fp.z, p, free, state_weight=0.0),
                              bounds=[(0.0, np.inf)] * 2, variational_options=dict(model.solve.integrator_options))
    cma = p.copy()
    cma[free] = list(CMA_POINT.values())
    other = _newton(model, cma, fp.z)
    assert other.sequence == fp.sequence and other.max_abs_multiplier <= RHO_MAX
    v = (cma[free] - p[free]) / np.abs(p[free])
    assert 0.5 * float(v @ v) == pytest.approx(CMA_DISTANCE, rel=1e-12)
    opt, switches, last = optimize_following_sequences(problem, max_switches=2, t_max=model.max_period,
                                                       integrator=model.solve.integrator,
                                                       integrator_options=dict(model.solve.integrator_options))
    assert switches and switches[0]["switched"] and switches[0]["feasible_before"]
    assert opt.cost["kept_solve"] == 0 and len(opt.cost["solve_objectives"]) == 2
    assert opt.cost["solve_objectives"][1] > opt.cost["solve_objectives"][0]
    assert opt.feasible and opt.objective <= CMA_DISTANCE
    assert last.sequence == fp.sequence
    orbit = _newton(model, opt.parameters, opt.z)
    assert orbit.sequence == fp.sequence
    assert orbit.max_abs_multiplier == pytest.approx(RHO_MAX, abs=1e-7)


def test_under_the_contact_and_hardware_constraints_the_pinned_gait_is_infeasible_and_says_why(start, tmp_path):
    """``tripedal optimize minitaur --contact pinned --free kst --max-spectral-radius 0.6`` with the
    default constraints: the pinned ground pulls, its toes need mu ~ 49 and the motors draw 87 A,
    and no kst changes that, so the solve is infeasible (exit 3) and names them; the report has
    the constraints' table (pipes escaped) and the gait's numbers at both ends, whose start
    column is the sampled period's (studies.analysis.orbit_objectives.period_facts)."""
    from studies.analysis.orbit_objectives import period_facts
    from studies.jobs.optimize import outcome, run_optimize

    model, p, fp, free = start
    params = model.resolve({})
    result, files = run_optimize(model, params, tmp_path, free=["kst"], rho_max=RHO_MAX, orbit=fp, max_iter=30,
                                 returns=5)
    ok, line = outcome(result)
    assert not ok and not result["feasible"]
    for name in ("normal_force[min F_n >= 0]", "friction[sticking |F_t| / (mu F_n) <= 0.9]", "current[|I| <= I_max]"):
        assert name in result["binding"] and name in line
    start_values = {c["name"]: c["start"] for c in result["numeric_constraints"]}
    assert start_values["normal_force[min F_n >= 0]"] == pytest.approx(-0.5488, abs=1e-3)
    assert start_values["static_margin[touchdown pose]"] == pytest.approx(4.03, abs=0.01)
    e = period_facts(model, params, fp.z, p)["energetics"]
    assert result["gait_numbers"]["start"]["joule_power_W"] == pytest.approx(e["joule_power_W"], rel=1e-12)
    report = (tmp_path / "report.md").read_text()
    assert "| friction[sticking \\|F_t\\| / (mu F_n) <= 0.9] |" in report and "## The gait at the start" in report
