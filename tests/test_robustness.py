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
    assert not ext.monotone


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
