"""A fast robot regression in the default suite: the three-legged Minitaur's vertical pronking
orbit on the pinned ground at the defaults (k_st = 6.5), checked by an independent route.

tripedal's route: Newton on the variational map (CasADi SX transcription of the rigid-body
dynamics, the engine's DOP853 integration of the variational equations, exact Jacobian), started
from the stored orbit point (``data/pinned_vertical_orbit.json``, a regression pin made by
``find_orbit``; it only saves the 20-hop settling run). The independent route: the SciPy +
Pinocchio baseline (``studies.benchmarks.baselines.scipy_robot``: Pinocchio's own ABA, constraint
and impulse dynamics, solve_ivp terminal events), its map at the same point and its central
finite-difference Jacobian (step 1e-5, rtol = atol = 1e-12, 41 hops). Only the controller is
shared.

Tolerances (measured Dec 2026): the two maps agree to 2.1e-9 at z* (a trunk rate; positions to
3e-13) and the multipliers to 1.4e-8 (the baseline's central differences,
studies.benchmarks.robot_map); the asserts allow 1e-8 on the map, 1e-9 s on the period and 1e-6
on the multipliers, the README's "within 1e-6". A wrong sign, a
missing Coriolis term or a wrong impact set moves them by 1e-4 or more. The whole file runs in
the VM (no compiler) in about a minute on 2 cores.

The momentum balances of this ground's trajectory CSV are checked by
tests/minitaur/test_trajectory_csv.py (the ``pinned`` fixture). The energy balance that the cost
of transport and the anchoring study report for an orbit (the joints' net work per hop = the
kinetic energy the touchdowns take) is asserted on this orbit by the last test.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from robots.registry import get_model
from stability import fixed_point
from stability.checks import match_multipliers
from stability.compiled import policy_override
from stability.floquet import floquet_multipliers
from stability.system import numeric_section

STORED = json.loads((Path(__file__).parent / "data" / "pinned_vertical_orbit.json").read_text())
FD_STEP, RTOL, ATOL = 1e-5, 1e-12, 1e-12


@pytest.fixture(scope="module")
def orbit():
    model = get_model("minitaur", gait="tripedal-vertical", calibration="voltage", contact="pinned")
    params = model.resolve({})
    p = model.vector(params)
    with policy_override("never"):    # the VM: the same numbers, no compiler needed in the suite
        fp = fixed_point(model.system, model.section, p, STORED["z"], integrator=model.solve.integrator,
                         integrator_options=dict(model.solve.integrator_options), check=False,
                         t_max=model.max_period, tol=model.solve.newton_tol)
    return model, params, p, fp


@pytest.fixture(scope="module")
def baseline(orbit):
    from studies.benchmarks.baselines import scipy_robot as sr
    model, params, p, fp = orbit
    robot = sr.get_robot("tripedal-vertical", "voltage")
    pv = robot.parameter_vector(params)
    sec = numeric_section(model.system, model.section)
    hops = []

    def base_map(z):
        res = robot.simulate(np.asarray(sec.lift(z, p)).reshape(-1), pv, hops=1, t_max=model.max_period,
                             rtol=RTOL, atol=ATOL)
        assert res["status"] == "stopped", res["reason"]
        hops.append(res)
        return np.asarray(sec.project(res["apex_state"], p)).reshape(-1)

    z_base = base_map(fp.z)
    nz = fp.z.size
    J_fd = np.empty((nz, nz))
    for j in range(nz):
        e = np.zeros(nz)
        e[j] = FD_STEP
        J_fd[:, j] = (base_map(fp.z + e) - base_map(fp.z - e)) / (2 * FD_STEP)
    return z_base, J_fd, hops


def test_newton_from_the_stored_point_stays_on_it(orbit):
    model, _, _, fp = orbit
    assert [f"{t.mode}[{t.guard}]" for t in fp.sequence] == STORED["sequence"]
    assert fp.residual < 1e-10
    assert np.abs(fp.z - np.array(STORED["z"])).max() < 1e-9            # regression pin
    assert fp.period == pytest.approx(STORED["period_s"], abs=1e-9)      # regression pin


def test_map_and_period_match_the_scipy_pinocchio_baseline(orbit, baseline):
    _, _, _, fp = orbit
    z_base, _, hops = baseline
    assert np.abs(z_base - fp.z).max() < 1e-8          # the baseline's map has the same fixed point
    base_events = [(m, g) for _, m, g in hops[0]["events"]]
    assert base_events == [(t.mode, t.guard) for t in fp.sequence]
    assert hops[0]["events"][-1][0] == pytest.approx(fp.period, abs=1e-9)


def test_multipliers_match_the_baselines_finite_differences(orbit, baseline):
    """The stable spectrum (slowest multiplier -0.6625, README) from the exact Jacobian against
    the eigenvalues of the baseline's central-difference Jacobian; the 12 impact zeros (three toes
    pinned) are not compared, central differences give them as ~1e-6 noise."""
    _, _, _, fp = orbit
    _, J_fd, _ = baseline
    exact = [m.value for m in fp.multipliers if not m.impact_zero]
    assert len(exact) == 8 and sum(m.impact_zero for m in fp.multipliers) == 12
    pairs = match_multipliers(exact, [m.value for m in floquet_multipliers(J_fd)])
    assert max(q["abs_diff"] for q in pairs) < 1e-6, pairs
    slowest = fp.multipliers[0].value
    assert abs(slowest.imag) < 1e-12 and slowest.real == pytest.approx(-0.6625028520, abs=1e-9)
    assert fp.stable


#: |W - L| / L on this orbit, W the joints' net work per hop (Simpson's rule segment by segment on
#: the sampled tau . v), L the kinetic energy its three plastic touchdowns take (Pinocchio's
#: kinetic energy before and after each impact). Measured (Dec 2026): 4.73e-4 with the 200
#: samples per segment that ``studies.analysis.robot_cycle`` uses for the studies (the stored
#: anchor study has the same 4.73e-4 at k_st = 6.5), 4.9e-6 with 800 (-6.0e-5 with 400): the rest
#: is quadrature error, most of it in the legs' fast transients. The trapezoidal rule leaves
#: 3.9e-3, a dropped touchdown 0.16 to 1.75.
BALANCE_REL = 1e-3          # the studies' sampling; the slow study tests use the same bound
BALANCE_REL_FINE = 2e-5     # 800 samples per segment


def _imbalance(energetics: dict) -> float:
    work, loss = energetics["net_joint_work_per_hop_J"], energetics["impact_loss_per_hop_J"]
    return abs(work - loss) / loss


def test_cost_of_transport_energy_balance_closes_on_the_orbit(orbit):
    """``studies.analysis.cost_of_transport.energetics`` on the sampled orbit: on a periodic orbit
    of the pinned ground (the toes do no work, gravity returns what it takes) the joints' net work
    per hop equals the kinetic energy the plastic touchdowns dissipate. Two routes that share no
    code: the controller's joint power integrated over the period, and Pinocchio's kinetic energy
    at the impacts; the orbit's return of its mechanical energy is checked by a third (Pinocchio's
    kinetic + potential energy at the period's ends). The README's cot section says the balance
    holds to 1e-4; with the studies' 200 samples per segment it holds here to 4.7e-4 (see
    BALANCE_REL), to 4.9e-6 with 800. Broken samples fail it: a dropped touchdown loss, a
    stance segment's power left out. About 3 s beside the orbit fixture."""
    from dataclasses import replace

    from robots.minitaur.diagnostics import mechanical_energy
    from robots.minitaur.hybrid import hybrid_of
    from stability import first_return
    from studies.analysis.cost_of_transport import energetics
    from studies.analysis.robot_cycle import CYCLE_POINTS, sample_orbit

    model, params, p, fp = orbit
    h = hybrid_of(model)
    with policy_override("never"):
        samples = sample_orbit(model, params, fp.z)
        fine = sample_orbit(model, params, fp.z, points=4 * CYCLE_POINTS)
        traj = first_return(model.system, model.section, fp.z, p, t_max=model.max_period)
    # a periodic orbit: its mechanical energy returns (the balance has no dE term)
    returned = mechanical_energy(h, traj.segments[-1].x[-1]) - mechanical_energy(h, traj.segments[0].x[0])
    assert abs(returned) < 1e-9
    assert samples.period == pytest.approx(fp.period, abs=1e-9)
    # three touchdowns (RB, LB, LF), each dissipating: the balance means something on this ground
    assert len(samples.impact_losses_J) == 3 and min(samples.impact_losses_J) > 0.01
    e, e_fine = energetics(samples, params, h), energetics(fine, params, h)
    print(f"\nW = {e['net_joint_work_per_hop_J']:.9f} J, L = {e['impact_loss_per_hop_J']:.9f} J: "
          f"imbalance {_imbalance(e):.2e} (200 samples per segment), {_imbalance(e_fine):.2e} (800)")
    assert e["impact_loss_per_hop_J"] == pytest.approx(e_fine["impact_loss_per_hop_J"], rel=1e-12)
    assert _imbalance(e) < BALANCE_REL
    assert _imbalance(e_fine) < BALANCE_REL_FINE
    assert e["energy_balance_rel_err"] == pytest.approx(_imbalance(e), rel=1e-12) and e["energy_balance_closes"]
    # broken samples do not close
    dropped = replace(samples, impact_losses_J=samples.impact_losses_J[1:])
    broken = energetics(dropped, params, h)
    assert _imbalance(broken) > 100 * BALANCE_REL and not broken["energy_balance_closes"]
    stance = samples.segment == samples.segment[np.argmax(samples.any_stance)]
    unpowered = replace(samples, mechanical_power=np.where(stance, 0.0, samples.mechanical_power))
    assert _imbalance(energetics(unpowered, params, h)) > 100 * BALANCE_REL


def test_the_robots_optimisation_objectives_on_the_orbit(orbit):
    """``tripedal optimize minitaur --objective heat|power|speed|cot`` (studies.analysis.orbit_objectives):
    each a number of the sampled period at the trial point's parameter vector. Joule heat against
    R sum I^2 of the sampled motor currents (the controller's heat output against its current
    output), power = heat + the mean positive joint power, speed from the period's forward drift;
    cot refused on this vertical pronk, naming the speed. About 10 s beside the orbit fixture."""
    from robots.minitaur.actuators import actuator_from_parameters
    from robots.minitaur.hybrid import hybrid_of
    from studies.analysis.orbit_objectives import robot_energetics, robot_objectives
    from studies.analysis.robot_cycle import sample_orbit, time_average

    model, params, p, fp = orbit
    builders = robot_objectives()
    assert set(builders) == {"heat", "power", "cot", "speed"}
    with policy_override("never"):
        heat = builders["heat"](model, params, fp, [0])
        value = heat.numeric(fp.z, p)
        samples = sample_orbit(model, params, fp.z)
        e = robot_energetics(model, params, fp.z, p)
        with pytest.raises(ValueError, match="needs a fore-aft speed"):
            builders["cot"](model, params, fp, [0])
        speed = builders["speed"](model, params, fp, [0]).numeric(fp.z, p)
        power = builders["power"](model, params, fp, [0]).numeric(fp.z, p)
    R = actuator_from_parameters(hybrid_of(model).params).resistance_ohm
    squares = sum((samples.currents[leg] ** 2).sum(axis=1) for leg in samples.legs)
    assert value == pytest.approx(R * time_average(samples, squares), rel=1e-9) and value > 0
    assert power == pytest.approx(value + e["positive_mechanical_power_W"], rel=1e-12)
    assert speed == pytest.approx(-abs(samples.forward_per_hop) / samples.period, rel=1e-9)
    assert abs(speed) < 0.02           # the vertical pronk: mm per hop
    # the vector p, not the params mapping, sets the trial point: a softer kst, another heat
    softer = p.copy()
    softer[model.system.parameter_names.index("kst")] *= 0.9
    with policy_override("never"):
        fp2 = fixed_point(model.system, model.section, softer, fp.z, integrator=model.solve.integrator,
                          integrator_options=dict(model.solve.integrator_options), check=False,
                          t_max=model.max_period, tol=model.solve.newton_tol)
        assert abs(heat.numeric(fp2.z, softer) - value) > 1.0


def test_the_robots_contact_and_hardware_constraints_on_the_orbit(orbit):
    """``tripedal optimize minitaur``'s constraints (studies.analysis.orbit_constraints) at the
    orbit, against independent routes: the toe forces and touchdown impulses they read close the
    period's vertical momentum balance (integral of sum F_n + the impacts' momentum jumps, from
    Pinocchio's CoM velocity, = m g T: the ground carries the weight on average), and each toe
    impulse set sums to its impact's jump; the normal-force and friction values are the minima of
    those forces; the static margin is the statics' start procedure's for the gait's table
    (40.3 mm, robots.minitaur.statics); reach and current from the sampled extensions and currents.
    The pinned ground fails the contact ones here: the ground pulls (min F_n -0.55 m g) and the
    toes need mu ~ 49 (utilisation 61 at mu 0.8); the currents pass 60 A."""
    import pinocchio as pin
    from scipy.integrate import simpson

    from robots.minitaur.diagnostics import NORMAL_FORCE_FLOOR, normalised_q
    from robots.minitaur.hybrid import hybrid_of
    from robots.minitaur.modes import mode_sets
    from robots.minitaur.statics import start_procedure
    from studies.analysis.orbit_constraints import robot_constraints
    from studies.analysis.orbit_objectives import period_facts
    from studies.analysis.robot_cycle import orbit_period

    model, params, p, fp = orbit
    h = hybrid_of(model)
    m, g = h.params.total_mass_kg, h.params.gravity_m_s2
    with policy_override("never"):
        cons = {c.name.split("[")[0]: c for c in robot_constraints(model, params, speed_min=0.05)}
        values = {k: c.value(fp.z, p) for k, c in cons.items()}
        facts = period_facts(model, params, fp.z, p)
        traj = orbit_period(model, params, fp.z)
        assert period_facts(model, params, fp.z, p) is facts       # one simulation for all of them
        forces, integral, f_min, util = [], 0.0, np.inf, 0.0
        for seg in traj.segments:
            stance = mode_sets(seg.mode)[0]
            if not stance:
                continue
            fn = h.mode_outputs(seg.mode)
            lam = np.array([h.unpack_outputs(seg.mode, fn(x, p))["lambda"][leg] for x in seg.x for leg in stance])
            lam = lam.reshape(len(seg.t), len(stance), 3)
            integral += simpson(lam[:, :, 2].sum(axis=1), x=seg.t)
            f_min = min(f_min, lam[:, :, 2].min())
            loaded = lam[:, :, 2] >= NORMAL_FORCE_FLOOR * m * g
            util = max(util, (np.hypot(lam[:, :, 0], lam[:, :, 1])[loaded] / lam[:, :, 2][loaded]).max(initial=0.0))
        data = h.pin_model.createData()

        def momentum_z(x):
            pin.centerOfMass(h.pin_model, data, normalised_q(h, x), np.asarray(x[h.nq:]))
            return m * float(data.vcom[0][2])

        jumps, impulse_min = 0.0, np.inf
        for e in traj.events:
            if e.guard.startswith("touchdown_"):
                jump = momentum_z(e.state_after) - momentum_z(e.state_before)
                legs_after = mode_sets(e.next_mode)[0]
                _, imp = h.impulse_function(legs_after)(e.state_before[: h.nq], e.state_before[h.nq:])
                normal = np.asarray(imp).reshape(-1)[2::3]
                assert normal.sum() == pytest.approx(jump, rel=1e-9)     # the impulses are the momentum jump
                jumps += jump
                impulse_min = min(impulse_min, normal.min())
    T = traj.t[-1] - traj.t[0]
    assert integral + jumps == pytest.approx(m * g * T, rel=3e-7)     # measured 2.9e-8 (Simpson, 200 samples)
    assert values["normal_force"] == pytest.approx(f_min / (m * g), rel=1e-12)
    assert values["normal_force"] == pytest.approx(-0.5488, abs=1e-3)
    assert values["normal_impulse"] == pytest.approx(impulse_min / m, rel=1e-9) and values["normal_impulse"] < 0
    assert values["friction"] == pytest.approx(0.9 - util / params["friction"], rel=1e-12)
    assert values["friction"] < -50
    tables = start_procedure(h.pin_model, h.params, h.gait)[-1]
    assert values["static_margin"] == pytest.approx(tables["margin_m"] / 0.01, rel=1e-9)
    assert values["static_margin"] == pytest.approx(4.03, abs=0.01)
    s = facts["samples"]
    r = np.concatenate([s.extension[leg] for leg in s.legs])
    assert values["reach"] == pytest.approx(min(r.min() - 0.1, 0.3 - r.max()) / 0.01, rel=1e-9) and values["reach"] > 0
    i_max = max(np.abs(s.currents[leg]).max() for leg in s.legs)
    assert values["current"] == pytest.approx((60 - i_max) / 60, rel=1e-12) and i_max > 60
    assert values["speed"] == pytest.approx((abs(s.forward_per_hop) / s.period - 0.05) / 0.05, rel=1e-9)
    assert not cons["speed"].equality and values["speed"] < 0


def test_a_period_two_reading_of_the_orbit_samples_both_returns_and_agrees(orbit):
    """``tripedal optimize minitaur --period 2`` reads the robot's numbers over the whole period
    of a period-2 orbit. On the period-1 orbit read as period 2 (two returns simulated), the
    period is twice the hop's, the forward drift twice, and every average (speed, Joule heat,
    power) and extreme (the constraints) is the hop's again; a reading of one return only would
    give half the period."""
    import dataclasses

    from studies.analysis.orbit_constraints import robot_constraints
    from studies.analysis.orbit_objectives import period_facts, robot_objectives

    model, params, p, fp = orbit
    with policy_override("never"):
        one, two = period_facts(model, params, fp.z, p), period_facts(model, params, fp.z, p, 2)
        assert two is not one and sum(e.guard == "apex" for e in two["trajectory"].events) == 2
        heat_two = robot_objectives()["heat"](model, params, dataclasses.replace(fp, returns=2), [0]).numeric(fp.z, p)
        cons = [robot_constraints(model, params, returns=k, speed_min=0.05) for k in (1, 2)]
        values = [[c.value(fp.z, p) for c in group] for group in cons]
    e1, e2 = one["energetics"], two["energetics"]
    assert e2["period_s"] == pytest.approx(2 * e1["period_s"], rel=1e-9)
    assert e2["forward_per_hop_m"] == pytest.approx(2 * e1["forward_per_hop_m"], rel=1e-6)
    for key in ("fore_aft_speed_m_s", "joule_power_W", "physical_power_W"):
        assert e2[key] == pytest.approx(e1[key], rel=1e-6), key
    assert heat_two == pytest.approx(e1["joule_power_W"], rel=1e-6)
    assert values[1] == pytest.approx(values[0], rel=1e-6)


def test_the_robots_constraint_options_are_checked_before_any_orbit(orbit):
    """The options' errors name them; a toe sliding in a coulomb mode is what --allow-slip permits."""
    from types import SimpleNamespace

    from studies.analysis.orbit_constraints import CONTACT_AND_HARDWARE, refuse_slip, robot_constraints, slip_segments
    from studies.jobs.optimize import check_constraints

    model, params, _, _ = orbit
    assert check_constraints(model, "reduced", None, 0.1, False, None, None) == list(CONTACT_AND_HARDWARE)
    assert check_constraints(model, "full", ["none"], 0.1, False, None, None) == []
    with pytest.raises(ValueError, match="reduced NLP only"):
        check_constraints(model, "full", None, 0.1, False, None, None)
    with pytest.raises(ValueError, match="reduced NLP only"):
        check_constraints(model, "full", ["none"], 0.1, False, 0.2, None)
    with pytest.raises(ValueError, match="'none' stands alone"):
        check_constraints(model, "reduced", ["none", "reach"], 0.1, False, None, None)
    with pytest.raises(ValueError, match="given twice"):
        check_constraints(model, "reduced", ["reach", "reach"], 0.1, False, None, None)
    with pytest.raises(ValueError, match="--constraints grip: unknown"):
        robot_constraints(model, params, names=["grip"])
    with pytest.raises(ValueError, match=r"--friction-margin must be a number in \[0, 1\), got 1.0"):
        robot_constraints(model, params, friction_margin=1.0)
    with pytest.raises(ValueError, match="give one of the two"):
        robot_constraints(model, params, speed_min=0.1, speed=0.2)
    with pytest.raises(ValueError, match="--speed must be a finite speed > 0"):
        robot_constraints(model, params, speed=-0.1)
    (fixed,) = robot_constraints(model, params, names=[], speed=0.2)
    assert fixed.equality and fixed.name == "speed[|v| = 0.2 m/s]"
    seq = SimpleNamespace(transitions=[SimpleNamespace(mode=m) for m in (
        "flight", "LF:stick+LB:stick/LF+LB", "LF:stick+LB:slip+RB:stick/LF+LB+RB", "air/swing")])
    assert slip_segments(seq) == ["LF:stick+LB:slip+RB:stick/LF+LB+RB"]
    assert "LB:slip" in refuse_slip(seq) and "--allow-slip" in refuse_slip(seq)
    assert refuse_slip(SimpleNamespace(transitions=seq.transitions[:2])) is None
    from studies.jobs.optimize import _cell

    assert _cell("friction[sticking |F_t| / (mu F_n) <= 0.9]") == "friction[sticking \\|F_t\\| / (mu F_n) <= 0.9]"


@pytest.mark.parametrize("contact, dropped", [("pinned", set()), ("coulomb", {"normal_force", "normal_impulse"}),
                                              ("compliant", {"normal_force", "normal_impulse"})])
def test_the_one_sided_grounds_drop_the_bounds_their_laws_enforce(contact, dropped):
    """On coulomb min F_n is 0 at every liftoff and the impulses are >= 0 by the impact law
    (measured at mu 3: 6e-16 and 8.7e-7, pinned at the bound with no gradient), so those two are
    built on pinned only; each one dropped is named with its reason; the rest keep their order."""
    from studies.analysis.orbit_constraints import CONTACT_AND_HARDWARE, not_applied, robot_constraints

    model = get_model("minitaur", gait="tripedal-vertical", contact=contact)
    params = model.resolve({})
    built = [c.name.split("[")[0] for c in robot_constraints(model, params)]
    assert built == [n for n in CONTACT_AND_HARDWARE if n not in dropped]
    assert {n for n in CONTACT_AND_HARDWARE if not_applied(model, n)} == dropped
    if contact == "coulomb":
        assert "lifts off where F_n reaches 0" in not_applied(model, "normal_force")
        assert "impulses >= 0" in not_applied(model, "normal_impulse")
    if contact == "compliant":
        assert not_applied(model, "normal_impulse") == "no impacts on the compliant ground"
