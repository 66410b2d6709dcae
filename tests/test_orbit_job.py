"""The fixed-point job's own logic around the engine: what it says when Newton fails after a
settling run (studies.jobs.orbit.settled_period_hint)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from robots.registry import get_model
from stability import NoFixedPoint
from studies.jobs import orbit


def _cycle(period, hops, spread, noise, seed=0):
    """Section points of a motion settled to a period-``period`` cycle of ``spread`` between its
    points, with ``noise`` of jitter (3 coordinates)."""
    rng = np.random.default_rng(seed)
    base = rng.normal(size=(period, 3)) * spread
    return np.array([base[n % period] + noise * rng.normal(size=3) for n in range(hops)])


@pytest.mark.parametrize("period", [2, 3, 4])
def test_a_settled_cycle_of_several_returns_is_named(period):
    hint = orbit.settled_period_hint(_cycle(period, 20, 1e-2, 1e-6), 1)
    assert hint is not None and hint.endswith(f"try --returns {period}")
    assert f"repeats every {period} returns" in hint


def test_no_hint_for_a_period_one_motion_nor_for_a_drift():
    assert orbit.settled_period_hint(_cycle(1, 20, 1e-2, 1e-6), 1) is None
    drift = np.linspace(0.0, 1.0, 20)[:, None] * np.ones((1, 3))    # not settled: no k repeats better
    assert orbit.settled_period_hint(drift, 1) is None
    # what was asked is what the run repeats: nothing to add
    assert orbit.settled_period_hint(_cycle(3, 20, 1e-2, 1e-6), 3) is None


def test_a_cycle_is_named_only_if_it_repeats_clearly_better():
    # a period-2 pattern whose jitter is as large as its spread: no claim
    assert orbit.settled_period_hint(_cycle(2, 20, 1e-4, 1e-4), 1) is None
    # too few returns to see a period-4 cycle twice: only what can be told is listed
    hint = orbit.settled_period_hint(_cycle(2, 6, 1e-2, 1e-7), 1)
    assert hint is not None and "k = 3" not in hint and hint.endswith("try --returns 2")
    assert orbit.settled_period_hint(_cycle(2, 2, 1e-2, 1e-7), 1) is None


def test_newton_failing_after_a_settled_cycle_says_which_map_to_try(monkeypatch):
    """The wiring in find_orbit: the engine's failure message, then the hint (a settled period-3
    motion, Newton on P failing)."""
    model = get_model("hopper")
    settling = dataclasses.replace(model, solve=dataclasses.replace(model.solve, settle_returns=20))
    points = _cycle(3, 20, 1e-2, 1e-7)[:, :settling.section.nz] + 0.07

    def failing(*args, **kwargs):
        raise NoFixedPoint("Newton line search failed (|P(z)-z| = 3.000e-02)", 3e-2)

    monkeypatch.setattr(orbit, "settle", lambda m, params: (points, 0.0))
    monkeypatch.setattr(orbit, "fixed_point", failing)
    with pytest.raises(NoFixedPoint, match=r"^Newton line search failed .*; the settling run repeats every 3 "
                                           r"returns .*try --returns 3$") as info:
        orbit.find_orbit(settling, settling.resolve({"kt": 3.0, "c": 11.9}))
    assert info.value.residual == 3e-2
