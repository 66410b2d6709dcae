"""The robot's vector-field Jacobians by implicit differentiation (robots.minitaur.derivatives)
against CasADi's Jacobian of the vector field itself (through its LDL and Delassus solves): two
routes to the same derivative, compared at random states, parameters varied too. They agree to
round-off: triple stance, ten random states, median 5e-15 and worst 1.1e-13 relative, and some
draws of this test reach ~1e-12 (the three toes' Delassus solve is ill-conditioned there; the
assert allows 1e-11). A missing term (the slip direction's dependence on the velocity,
the friction coefficient in W, the drift's velocity dependence, the torques' dependence on the
state) shows up at 1e-3 or more."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from robots.minitaur.hybrid import hybrid_of
from robots.registry import get_model
from stability.system import numeric_section

TOL = 1e-11   # relative to the largest entry


def _compare(model, mode_names, seed=0, trials=3):
    system = model.system
    params = model.resolve({"friction": 0.9} if "friction" in system.parameter_names else {})
    p0 = model.vector(params)
    x0 = numeric_section(system, model.section).lift(model.start_point(params), p0)
    rng = np.random.default_rng(seed)
    x, p = system.symbols()
    checked = 0
    for name in mode_names:
        mode = system.modes[name]
        assert mode.jacobian is not None, name
        f = mode.vector_field(x, p)
        ours = ca.Function("ours", [x, p], list(mode.jacobian(x, p)))
        ref = ca.Function("ref", [x, p], [ca.jacobian(f, x), ca.jacobian(f, p)])
        compared = 0
        for _ in range(20):
            xx = x0 + 0.02 * rng.standard_normal(x0.size)
            pp = p0 * (1 + 0.05 * rng.standard_normal(p0.size))
            pairs = [(np.asarray(a), np.asarray(b)) for a, b in zip(ours(xx, pp), ref(xx, pp))]
            if not all(np.all(np.isfinite(b)) for _, b in pairs):
                continue   # CasADi's own Jacobian is NaN there (0 * inf in a branch not taken)
            for a, b in pairs:
                assert np.abs(a - b).max() <= TOL * max(1.0, np.abs(b).max()), name
            compared += 1
            if compared == trials:
                break
        assert compared == trials, f"{name}: only {compared} states with a finite reference"
        checked += 1
    return checked


def test_pinned_modes_jacobians_match_casadis():
    model = get_model("minitaur", contact="pinned")
    names = [n for n, m in model.system.modes.items() if m.jacobian is not None]
    assert {"flight", "LF+LB+RB", "LB+RB", "RB"} <= set(names)
    assert _compare(model, names) == len(names)


def test_coulomb_modes_with_sliding_toes_match_casadis():
    """Sticking and slipping toes mixed (the slip direction depends on q and v, the friction
    force on mu), one toe slipping alone, and flight."""
    model = get_model("minitaur", contact="coulomb")
    names = ["LF:stick+LB:slip+RB:stick/LF+LB+RB", "LF:slip+LB:slip+RB:slip/LF+RB", "RB:slip/swing",
             "LB:stick+RB:stick/LB+RB", "flight"]
    assert _compare(model, names) == len(names)


def test_redundant_contact_sets_keep_casadis_jacobian():
    """Where the sticking rows are redundant (the proximal solve), the implicit route's
    Delassus matrix is singular: such modes carry no jacobian and the engine differentiates the
    vector field itself."""
    from robots.minitaur import derivatives
    model = get_model("minitaur", gait="quadrupedal-fore-aft", contact="pinned")
    h = hybrid_of(model).robot
    # the seven sets holding both front or both rear toes (their lateral rows are redundant)
    assert sum(mode.jacobian is None for mode in model.system.modes.values()) == 7
    for name, mode in model.system.modes.items():
        stance = tuple(l for l in h.legs if l in name.split("+"))
        assert (mode.jacobian is None) == (not derivatives.covered(h, stance)), name
