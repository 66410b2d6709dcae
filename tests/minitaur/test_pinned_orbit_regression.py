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
tests/minitaur/test_trajectory_csv.py (the ``pinned`` fixture).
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
