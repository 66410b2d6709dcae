"""stability.robustness: the largest perturbation an orbit survives, against a closed form.

On the kicked ball in the chart z = sqrt(h) the return map is exactly linear, z' = e z + c, so a
perturbation s after N returns is e^N s: it survives (within tol of the orbit) exactly while
s <= tol / e^N, and the bisection must find that size."""
import math

import casadi as ca
import numpy as np
import pytest

from stability import Section, Variable, basin_extent, fixed_point
from stability.robustness import trial
from toy_systems import kicked_ball

G = 9.81


def _sqrt_chart_ball():
    system, _ = kicked_ball()
    section = Section("air", "apex", (Variable("z", "m^0.5"),), lambda z, p: ca.vertcat(z[0] ** 2, 0.0),
                      lambda x, p: ca.sqrt(x[0]), removed=("flow direction (apex)",))
    return system, section


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_the_largest_surviving_kick_is_tol_over_e_to_the_n(sign):
    system, section = _sqrt_chart_ball()
    e, b, returns, tol = 0.5, 1.5, 5, 1e-3
    p = [G, e, b]
    z_star = b / math.sqrt(2 * G) / (1 - e)
    fp = fixed_point(system, section, p, [z_star + 0.1], check=False)
    assert fp.z[0] == pytest.approx(z_star, rel=1e-12)
    exact = tol / e**returns   # 0.032 in sqrt(m)
    ext = basin_extent(system, section, p, fp.z, [sign], max_size=0.1, bisections=12, returns=returns, tol=tol)
    assert ext.smallest_failing is not None and ext.monotone
    assert ext.largest_surviving <= exact <= ext.smallest_failing
    assert ext.smallest_failing - ext.largest_surviving == pytest.approx(0.1 / 2**12, rel=1e-9)
    # every recorded trial: survived exactly when below the closed form, with deviation e^N s
    for t in ext.trials:
        assert t.survived == (t.size <= exact)
        assert t.deviation == pytest.approx(e**returns * t.size, rel=1e-6, abs=1e-12)
    assert [t.size for t in ext.trials] == sorted(t.size for t in ext.trials)


def test_a_size_that_survives_whole_range_and_a_failure_are_reported():
    system, section = _sqrt_chart_ball()
    e, b = 0.5, 1.5
    p = [G, e, b]
    z_star = b / math.sqrt(2 * G) / (1 - e)
    ext = basin_extent(system, section, p, [z_star], [1.0], max_size=1e-3, returns=5, tol=1e-3, confirm=0)
    assert ext.largest_surviving == 1e-3 and ext.smallest_failing is None and len(ext.trials) == 1
    # a start below the ground (h < 0 has no chart point: z^2 >= 0, so a run from z = 0 stops at
    # once): the trial does not survive and says why instead of raising
    t = trial(system, section, p, [z_star], [1.0], -z_star, returns=3)
    assert not t.survived and t.reason and t.returns < 3
    assert t.as_dict()["deviation"] is None
    with pytest.raises(ValueError, match="max_size"):
        basin_extent(system, section, p, [z_star], [1.0], max_size=0.0)
    with pytest.raises(ValueError, match="direction is zero"):
        trial(system, section, p, [z_star], [0.0], 0.1)
    with pytest.raises(ValueError, match="returns"):
        trial(system, section, p, [z_star], [1.0], 0.1, returns=0)


def test_a_basin_that_is_not_star_shaped_is_flagged():
    """The monotonicity check: a fake trial rule with a failing gap below the answer."""
    import stability.robustness as rb

    def fake(system, section, p, z_star, d, size, **kw):
        ok = size <= 0.5 and not (0.15 < size < 0.2)
        return rb.Trial(size, ok, 1, 0.0 if ok else np.inf, "" if ok else "fake")
    real = rb.trial
    rb.trial = fake
    try:
        system, section = _sqrt_chart_ball()
        ext = basin_extent(system, section, [G, 0.5, 1.5], [1.0], [1.0], max_size=1.0, bisections=6, confirm=5)
    finally:
        rb.trial = real
    assert 0.48 < ext.largest_surviving <= 0.5 < ext.smallest_failing
    assert ext.monotone is False


def test_the_robustness_command_on_the_hopper(tmp_path, capsys):
    """``tripedal robustness hopper``: exit 0, the JSON (orbit, settings, per perturbation and sign
    the bracket and every trial), the figure; the bracket is consistent with its own trials and
    bad input is exit 2 naming it."""
    import json

    from studies.cli import main
    out = tmp_path / "rob"
    argv = ["robustness", "hopper", "--set", "kt=5.5", "--set", "c=11.9", "--max", "chi=2", "--bisections", "5",
            "--returns", "20", "--out", str(out), "--quiet", "--json"]
    assert main(argv) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["orbit"]["stable"] and result["settings"]["returns"] == 20
    assert [(r["name"], r["sign"]) for r in result["perturbations"]] == [("chi", 1), ("chi", -1)]
    for r in result["perturbations"]:
        ok = [t["size"] for t in r["trials"] if t["survived"]]
        bad = [t["size"] for t in r["trials"] if not t["survived"]]
        assert r["largest_surviving"] == max(ok) and r["smallest_failing"] == min(bad)
        assert r["smallest_failing"] - r["largest_surviving"] == pytest.approx(2.0 / 2**5)
    # at these sizes the decay is nearly linear, s |lambda|^N: the limit is near tol / |lambda|^N
    # (0.110 here), inside both brackets; the small trials decay by |lambda|^N to 5 %
    lam = result["orbit"]["max_abs_multiplier"]
    for r in result["perturbations"]:
        assert r["largest_surviving"] <= 1e-3 / lam**20 <= r["smallest_failing"]
        small = min(r["trials"], key=lambda t: t["size"])
        assert small["deviation"] == pytest.approx(small["size"] * lam**20, rel=0.05)
    assert (out / "robustness.json").exists() and (out / "robustness.png").stat().st_size > 0
    for bad_args, message in ((["--perturb", "nope"], "unknown perturbation 'nope'"),
                              (["--max", "chi=-1"], "expected a positive size"),
                              (["--max", "chi"], "NAME=SIZE"), (["--returns", "0"], "--returns")):
        argv = ["robustness", "hopper", "--set", "kt=5.5", "--set", "c=11.9", "--out", str(out), *bad_args]
        assert main(argv) == 2
        assert message in capsys.readouterr().err


def test_a_direction_of_any_length_scales_the_size():
    """The trial starts at z* + s d: with |d| = 2 the closed-form limit halves (tol / e^N / 2)."""
    system, section = _sqrt_chart_ball()
    e, b, returns, tol = 0.5, 1.5, 4, 1e-3
    p = [G, e, b]
    z_star = b / math.sqrt(2 * G) / (1 - e)
    ext = basin_extent(system, section, p, [z_star], [2.0], max_size=0.05, bisections=10, returns=returns,
                       tol=tol, confirm=0)
    assert ext.largest_surviving <= tol / e**returns / 2 <= ext.smallest_failing


class _Run:
    """A stand-in for ``section_points`` (monkeypatched into stability.robustness): returns the
    given section points or raises the given error, and records what it was asked."""

    def __init__(self, zs=None, error=None, status="stopped", reason=""):
        self.zs, self.error, self.status, self.reason, self.calls = zs, error, status, reason, []

    def __call__(self, system, section, z0, p, count, **kw):
        self.calls.append((np.array(z0), count, kw))
        if self.error is not None:
            raise self.error
        from types import SimpleNamespace
        return np.atleast_2d(self.zs), SimpleNamespace(status=self.status, reason=self.reason)


def test_how_a_trial_is_judged(monkeypatch):
    """Each outcome of the simulation, on a stand-in: survived at deviation == tol; not at more; a
    run that stopped early names its status; a SimulationError counts the returns it reached from
    the run it carries (Trial.returns) and never survives; the defaults are the issue's (30
    returns, tol 1e-3)."""
    import stability.robustness as rb
    from stability import SimulationError
    system, section = _sqrt_chart_ball()
    p = [G, 0.5, 1.5]
    run = _Run(zs=np.array([[1.0]] * 29 + [[1.0 + 0.9e-3]]))
    monkeypatch.setattr(rb, "section_points", run)
    t = trial(system, section, p, [1.0], [1.0], 0.25)                      # the defaults: 30 returns, tol 1e-3
    assert t.survived and t.reason == "" and t.deviation == pytest.approx(0.9e-3, rel=1e-9)
    assert run.calls[-1][1] == 30 and run.calls[-1][0][0] == 1.25
    run.zs = np.array([[1.0]] * 29 + [[1.0 + 1.1e-3]])
    assert not trial(system, section, p, [1.0], [1.0], 0.25).survived
    run.zs = np.array([[1.0]] * 2 + [[1.0 + 0.5e-3]])
    t = trial(system, section, p, [1.0], [1.0], 0.25, returns=3)
    assert t.survived and t.reason == "" and t.returns == 3
    run.zs = np.array([[1.0]] * 2 + [[1.0 + 2e-3]])
    t = trial(system, section, p, [1.0], [1.0], 0.25, returns=3)
    assert t.survived is False and "still 0.002 from the orbit" in t.reason
    run.zs = np.array([[1.0]] * 2 + [[1.5]])
    t = trial(system, section, p, [1.0], [1.0], 0.25, returns=3, tol=0.5)     # exactly at tol: survives
    assert t.survived is True and t.deviation == 0.5
    run.zs, run.status = np.array([[1.0]]), "time_limit"
    t = trial(system, section, p, [1.0], [1.0], 0.25, returns=3)
    assert t.survived is False and t.returns == 1 and t.reason == "time_limit after 1 of 3 returns"
    assert t.as_dict() == {"size": 0.25, "survived": False, "returns": 1, "deviation": None,
                           "reason": "time_limit after 1 of 3 returns"}
    from types import SimpleNamespace
    error = SimulationError("integration stalled")
    error.trajectory = SimpleNamespace(events=[SimpleNamespace(mode="air", guard=g)
                                               for g in ("impact", "apex", "impact", "apex", "impact")])
    run.error = error
    t = trial(system, section, p, [1.0], [1.0], 0.25, returns=1)          # one return is allowed
    assert t.survived is False and t.returns == 2 and t.reason == "SimulationError: integration stalled"
    assert math.isinf(t.deviation)
    run.error = SimulationError("no run attached")
    assert trial(system, section, p, [1.0], [1.0], 0.25).returns == 0
    with pytest.raises(ValueError, match="tol must be > 0"):
        trial(system, section, p, [1.0], [1.0], 0.25, tol=0.0)


def test_how_the_bisection_spends_its_trials(monkeypatch):
    """Trials: one at max_size, ``bisections`` more if it fails, ``confirm`` more below a positive
    answer and none if nothing survived; bisections = 0 is allowed, negative counts are not; an
    Extent's JSON form."""
    import stability.robustness as rb
    sizes = []

    def fake(system, section, p, z_star, d, size, **kw):
        sizes.append(size)
        ok = size <= 0.3
        return rb.Trial(size, ok, 1, 0.0 if ok else np.inf, "" if ok else "fake")
    monkeypatch.setattr(rb, "trial", fake)
    system, section = _sqrt_chart_ball()
    args = (system, section, [G, 0.5, 1.5], [1.0], [1.0])
    ext = basin_extent(*args, max_size=1.0, bisections=4, confirm=3)
    assert sizes == [1.0, 0.5, 0.25, 0.375, 0.3125, 0.0625, 0.125, 0.1875]
    assert (ext.largest_surviving, ext.smallest_failing, ext.monotone) == (0.25, 0.3125, True)
    sizes.clear()
    basin_extent(*args, max_size=1.0)                  # the defaults: 8 bisections, 2 confirmations
    assert len(sizes) == 1 + 8 + 2
    sizes.clear()
    ext = basin_extent(*args, max_size=1.0, bisections=0, confirm=3)
    assert sizes == [1.0] and (ext.largest_surviving, ext.smallest_failing) == (0.0, 1.0)
    sizes.clear()
    ext = basin_extent(*args, max_size=0.2, bisections=3, confirm=1)
    assert sizes == [0.2, 0.1] and ext.smallest_failing is None
    d = ext.as_dict()
    assert d["direction"] == [1.0] and d["largest_surviving"] == 0.2 and d["smallest_failing"] is None
    assert d["monotone"] is True and [t["size"] for t in d["trials"]] == [0.1, 0.2]
    sizes.clear()
    monkeypatch.setattr(rb, "trial", lambda *a, **k: rb.Trial(a[5], False, 0, np.inf, "fake"))
    ext = basin_extent(*args, max_size=1.0, bisections=2, confirm=2)
    assert len(ext.trials) == 3 and ext.largest_surviving == 0.0   # no confirmation trials at size 0
    for bad in ({"bisections": -1}, {"confirm": -1}):
        with pytest.raises(ValueError, match="bisections and confirm"):
            basin_extent(*args, max_size=1.0, **bad)
