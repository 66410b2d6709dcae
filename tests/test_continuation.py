"""Continuation of fixed points: closed-form maps, the hopper in kt, the SLIP in touchdown angle.

The synthetic systems are "clocked maps": the state (u, s) flows with u
constant and s' = 1 until the guard s = 1 + 0.1 u_0^2 fires, whose reset is
u -> f(u, lam), s -> 0.  The Poincaré map is then exactly f, so its fixed
points, folds and period doublings are known in closed form, while the map
still goes through the engine's rootfinders (a state-dependent event time).
"""
import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from stability import RISING, Guard, HybridSystem, Mode, Section, Variable, fixed_point
from stability.continuation import continuation, events_between_points
from stability.floquet import Multiplier


def clocked_map(f, nz: int, parameters: tuple[str, ...], extra_guards=()) -> tuple[HybridSystem, Section]:
    def field(x, p):
        return ca.vertcat(*([0.0] * nz), 1.0)

    def flow(x0, t, p):
        return ca.vertcat(x0[:nz], x0[nz] + t)

    def reset(x, p):
        return ca.vertcat(f(x[:nz], p), 0.0)

    guards = (Guard("tick", lambda x, p: x[nz] - 1.0 - 0.1 * x[0] ** 2, RISING, next_mode="run", reset=reset),)
    run = Mode("run", field, guards + tuple(extra_guards), flow=flow)
    states = tuple(Variable(f"u{i}") for i in range(nz)) + (Variable("s", "s"),)
    system = HybridSystem("clocked", states, tuple(Variable(n) for n in parameters), {"run": run})
    section = Section("run", "tick", tuple(Variable(f"u{i}") for i in range(nz)),
                      lift=lambda z, p: ca.vertcat(z, 0.0), project=lambda x, p: x[:nz])
    return system, section


def fold_pd_system(extra_guards=()):
    """P(u) = u + lam - u^2: fixed points u = +-sqrt(lam), multiplier 1 - 2u.

    Fold at lam = 0 (u = 0, multiplier +1); on the upper branch the multiplier
    reaches -1 at u = 1, lam = 1 (period doubling)."""
    return clocked_map(lambda u, p: u + p[0] - u ** 2, 1, ("lam", "b"), extra_guards)


def test_fold_and_period_doubling_of_a_closed_form_map():
    system, section = fold_pd_system()
    p = np.array([0.5, 0.0])
    fp = fixed_point(system, section, p, [0.7], t_max=5.0, check=False)
    assert fp.z[0] == pytest.approx(math.sqrt(0.5), abs=1e-12)

    down = continuation(system, section, p, "lam", fp, bounds=(-1.0, 2.0), step=0.05, direction=-1, t_max=5.0)
    folds = down.events_of("fold")
    assert len(folds) == 1 and "bound" in down.stop_reason
    assert [e.kind for e in down.events] == ["fold"]      # det(J - I) changes sign at a fold too: no branch point
    assert folds[0].value == pytest.approx(0.0, abs=1e-9)
    assert folds[0].z[0] == pytest.approx(0.0, abs=1e-6)
    assert folds[0].multiplier == pytest.approx(1.0, abs=1e-6)
    assert folds[0].stability == "lost"          # stable upper branch -> unstable lower branch
    assert not down.events_of("period_doubling")
    # around the fold onto the lower branch, up to the bound lam = 2
    assert down.points[-1].parameter == pytest.approx(2.0, abs=1e-12)
    for pt in down.points:
        branch = math.sqrt(max(pt.parameter, 0.0))
        assert min(abs(pt.z[0] - branch), abs(pt.z[0] + branch)) < 1e-9
        assert pt.multipliers[0].value.real == pytest.approx(1 - 2 * pt.z[0], abs=1e-9)
    assert down.points[-1].z[0] == pytest.approx(-math.sqrt(2.0), abs=1e-9)

    up = continuation(system, section, p, "lam", fp, bounds=(-1.0, 2.0), step=0.05, direction=+1, t_max=5.0)
    pds = up.events_of("period_doubling")
    assert len(pds) == 1 and not up.events_of("fold")
    assert pds[0].value == pytest.approx(1.0, abs=1e-9)
    assert pds[0].multiplier == pytest.approx(-1.0, abs=1e-8)
    assert pds[0].stability == "lost"
    assert pds[0].unstable_before == 0 and pds[0].unstable_after == 1
    js = pds[0].as_dict()
    assert js["multiplier"]["abs"] == pytest.approx(1.0, abs=1e-8)


def test_natural_parameter_continuation_stops_at_the_fold_and_finds_the_flip():
    system, section = fold_pd_system()
    p = np.array([0.5, 0.0])
    fp = fixed_point(system, section, p, [0.7], t_max=5.0, check=False)
    down = continuation(system, section, p, "lam", fp, bounds=(-1.0, 2.0), step=0.05, direction=-1,
                        method="natural", t_max=5.0)
    assert "min_step" in down.stop_reason
    assert 0.0 < down.points[-1].parameter < 1e-3          # got close to the fold, cannot pass it
    up = continuation(system, section, p, "lam", fp, bounds=(-1.0, 1.5), step=0.05, direction=+1,
                      method="natural", t_max=5.0)
    assert up.points[-1].parameter == pytest.approx(1.5)
    (pd,) = up.events_of("period_doubling")
    assert pd.value == pytest.approx(1.0, abs=1e-9)
    for pt in up.points:
        assert pt.z[0] == pytest.approx(math.sqrt(pt.parameter), abs=1e-10)


def test_neimark_sacker_of_a_rotating_map():
    """u -> w + (1 + lam) R(1 rad) (u - w) + 0.1 (u - w)_0^2 e_0, w = (lam, lam^2).

    Fixed point w(lam), multipliers (1 + lam) e^{+-i}: a complex pair leaves the
    unit circle at lam = 0."""
    th = 1.0

    def f(u, p):
        lam = p[0]
        d0, d1 = u[0] - lam, u[1] - lam ** 2
        r = 1 + lam
        return ca.vertcat(lam + r * (math.cos(th) * d0 - math.sin(th) * d1) + 0.1 * d0 ** 2,
                          lam ** 2 + r * (math.sin(th) * d0 + math.cos(th) * d1))

    system, section = clocked_map(f, 2, ("lam",))
    p = np.array([-0.3])
    fp = fixed_point(system, section, p, [-0.25, 0.1], t_max=5.0, check=False)
    np.testing.assert_allclose(fp.z, [-0.3, 0.09], atol=1e-12)
    br = continuation(system, section, p, "lam", fp, bounds=(-0.3, 0.3), step=0.05, t_max=5.0)
    (ns,) = br.events_of("neimark_sacker")
    assert ns.value == pytest.approx(0.0, abs=1e-9)
    assert abs(ns.multiplier) == pytest.approx(1.0, abs=1e-9)
    assert np.angle(ns.multiplier) == pytest.approx(th, abs=1e-8)
    assert ns.stability == "lost" and ns.unstable_after == 2
    assert [e.kind for e in br.events] == ["neimark_sacker"]
    for pt in br.points:
        np.testing.assert_allclose(pt.z, [pt.parameter, pt.parameter ** 2], atol=1e-10)


def test_a_mode_sequence_change_stops_the_branch():
    """A second guard s = b fires before the tick once 1 + 0.1 lam > b (u^2 = lam on the upper branch)."""
    kick = Guard("kick", lambda x, p: x[1] - p[1], RISING, next_mode="run")
    system, section = fold_pd_system(extra_guards=(kick,))
    p = np.array([0.5, 1.15])                           # change at lam = 1.5
    fp = fixed_point(system, section, p, [0.7], t_max=5.0, check=False)
    br = continuation(system, section, p, "lam", fp, bounds=(0.0, 3.0), step=0.1, t_max=5.0)
    kinds = [e.kind for e in br.events]
    assert kinds == ["period_doubling", "sequence_change"]
    change = br.events[-1]
    assert change.value == pytest.approx(1.5, abs=1e-6)
    assert "kick" in change.to_sequence and "mode sequence changed" in br.stop_reason
    assert br.points[-1].parameter < 1.5


def test_a_transcritical_branch_point_of_a_harvested_population():
    """The census map of ``toy_systems.harvested_logistic`` (logistic growth over a year, the
    fraction kappa kept at the harvest) has, in closed form, an extinct branch u = 0 with
    multiplier kappa e^lam and a surviving branch u* = lam (kappa e^lam - 1) / (e^lam - 1) with
    multiplier 1 / (kappa e^lam), crossing at lam* = -ln kappa (= ln 2): a transcritical branch
    point, det(J - I) changing sign on each branch while lam keeps increasing along it (no fold).
    The year's flow is integrated by CVODES, not evaluated from the closed form.

    Extinct branch: located by Brent on det(J - I) along the chord; its error is Brent's xtol
    (1e-10 of a chord 0.225 long in lam: 2e-11) plus the multiplier's integration error (1.3e-11
    measured at the points): measured 1.2e-11, asserted 1e-9. Reporting this crossing as a
    "fold" (the kinds swapped in ``_events_between``) fails here; a fold also reported as a
    branch point (``and not fold`` dropped) fails the fold test above. Surviving branch (u* < 0
    below lam*, a population only above it): at a
    branch point [J - I, dP/dlam] = 0, so the corrector orthogonal to the chord is singular there
    and, near it, lands on the crossing extinct branch; Brent gives up and the event is placed by
    linear interpolation of det(J - I) between the two branch points (located False; 5.3e-4 from
    lam* at step 0.1, 1.7e-2 at step 0.3). It is checked against that interpolation of the closed
    form, and against lam* if it is ever located."""
    from toy_systems import harvested_logistic

    system, section = harvested_logistic()
    kappa = 0.5
    lam_star = -math.log(kappa)

    def surviving(lam):
        return lam * (kappa * math.exp(lam) - 1) / (math.exp(lam) - 1)

    p = np.array([0.3, kappa])
    extinct = continuation(system, section, p, "lam", fixed_point(system, section, p, [0.0], t_max=5.0, check=False),
                           bounds=(0.3, 1.1), step=0.1, t_max=5.0)
    assert "bound" in extinct.stop_reason and extinct.points[-1].parameter == pytest.approx(1.1)
    (bp,) = extinct.events
    assert bp.kind == "branch_point" and bp.located
    print(f"\nextinct branch: branch point at {bp.value!r} (ln 2 {bp.value - lam_star:+.1e}), "
          f"multiplier {bp.multiplier.real!r}")
    assert bp.value == pytest.approx(lam_star, abs=1e-9)
    assert bp.multiplier == pytest.approx(1.0, abs=1e-9) and bp.z[0] == 0.0
    assert bp.stability == "lost" and (bp.unstable_before, bp.unstable_after) == (0, 1)
    for pt in extinct.points:          # on the closed form, and lam increasing all along: no fold
        assert pt.z[0] == 0.0 and abs(pt.tangent[-1]) > 0.99
        assert pt.multipliers[0].value.real == pytest.approx(kappa * math.exp(pt.parameter), abs=1e-10)
    # the sweep's test between two neighbouring points cannot tell a fold from a branch point
    a, b = next((a, b) for a, b in zip(extinct.points, extinct.points[1:]) if a.parameter < lam_star < b.parameter)
    (swept,) = events_between_points("lam", a.parameter, a.multipliers, b.parameter, b.multipliers)
    assert swept.kind == "branch_point_or_fold" and not swept.located
    f_a, f_b = (kappa * math.exp(pt.parameter) - 1 for pt in (a, b))       # det(J - I) in closed form
    assert swept.value == pytest.approx(a.parameter + f_a / (f_a - f_b) * (b.parameter - a.parameter), abs=1e-9)

    lam0 = 0.3
    fp = fixed_point(system, section, p, [surviving(lam0)], t_max=5.0, check=False)
    alive = continuation(system, section, p, "lam", fp, bounds=(0.3, 1.1), step=0.1, t_max=5.0)
    for pt in alive.points:            # followed, not switched to the extinct branch
        assert pt.z[0] == pytest.approx(surviving(pt.parameter), abs=1e-8)
    (bp,) = alive.events
    assert bp.kind == "branch_point" and bp.stability == "gained"
    assert (bp.unstable_before, bp.unstable_after) == (1, 0)
    lo, hi = bp.bracket
    f_lo, f_hi = (math.exp(lam_star - lam) - 1 for lam in (lo, hi))        # det(J - I) in closed form
    secant = lo + f_lo / (f_lo - f_hi) * (hi - lo)
    print(f"surviving branch: branch point at {bp.value!r} (located {bp.located}; secant {secant!r})")
    if bp.located:
        assert bp.value == pytest.approx(lam_star, abs=1e-9)
    else:   # interpolated from the ends' det(J - I), their multipliers 2.5e-9 off: 2.6e-9 from the secant
        assert bp.value == pytest.approx(secant, abs=1e-8)


def test_events_between_sweep_points():
    a = [Multiplier(complex(-0.9, 0.0))]
    b = [Multiplier(complex(-1.1, 0.0))]
    (e,) = events_between_points("x", 1.0, a, 2.0, b)
    assert e.kind == "period_doubling" and e.value == pytest.approx(1.5)
    assert e.stability == "lost"
    assert events_between_points("x", 1.0, a, 2.0, a) == []


def test_hopper_continuation_in_kt_matches_independent_fixed_points():
    from robots.registry import get_model

    m = get_model("hopper")
    params = m.resolve({"kt": 2.0, "c": 11.9})
    p = m.vector(params)
    route = {"integrator": m.solve.integrator, "integrator_options": m.solve.integrator_options}   # find_orbit's
    fp = fixed_point(m.system, m.section, p, m.initial_guess(params), t_max=m.max_period, check=False, **route)
    br = continuation(m.system, m.section, p, "kt", fp, bounds=(2.0, 7.5), step=0.5, t_max=m.max_period, **route)
    assert br.stop_reason.startswith("reached the bound") and br.events == []
    assert br.points[-1].parameter == 7.5
    assert br.points[-1].z[0] == pytest.approx(0.6584, abs=1e-4)
    assert br.points[-1].multipliers[0].value.real == pytest.approx(0.7998, abs=1e-4)
    assert np.all(np.diff(br.values) > 0) and len(br.points) >= 5
    from studies.jobs.orbit import find_orbit

    for pt in br.points[1::2] + [br.points[-1]]:
        ref = find_orbit(m, {**params, "kt": pt.parameter}, check=False)   # a cold, independent solve
        assert pt.z[0] == pytest.approx(ref.z[0], abs=1e-10)
        assert pt.multipliers[0].value.real == pytest.approx(ref.multipliers[0].value.real, abs=1e-9)
        assert pt.stable


SLIP = Path(__file__).resolve().parents[1] / "robots" / "templates" / "slip.py"


@pytest.mark.skipif(not SLIP.exists(), reason="the SLIP template is not there yet")
def test_slip_fold_and_period_doubling_in_touchdown_angle():
    """Known: a fold between 66 and 67 deg and a period doubling between 68 and 69 deg (E/m = 22.31)."""
    from robots.registry import get_model
    from robots.templates import slip

    m = get_model("slip")
    params = m.resolve({"touchdown_angle": 68.0})
    p = m.vector(params)
    fp = fixed_point(m.system, m.section, p, m.initial_guess(params), t_max=m.max_period, check=False)
    assert fp.stable
    down = continuation(m.system, m.section, p, "touchdown_angle", fp, bounds=(60.0, 72.0), step=0.2,
                        direction=-1, t_max=m.max_period)
    (fold,) = down.events_of("fold")
    assert 66.0 < fold.value < 67.0
    assert fold.multiplier == pytest.approx(1.0, abs=1e-6) and fold.stability == "lost"
    up = continuation(m.system, m.section, p, "touchdown_angle", fp, bounds=(60.0, 72.0), step=0.2,
                      direction=+1, t_max=m.max_period)
    (pd,) = up.events_of("period_doubling")
    assert 68.0 < pd.value < 69.0
    assert pd.multiplier == pytest.approx(-1.0, abs=1e-8)
    # independent routes in the template: the fold from the simulated return map's minimum gap,
    # the flip by Brent on lambda + 1 over independent Newton solves
    assert fold.value == pytest.approx(slip.fold_angle(), abs=1e-6)
    assert pd.value == pytest.approx(slip.flip_angle(), abs=1e-8)


def test_homotopy_carries_a_hopper_orbit_between_two_parameter_vectors():
    """Two parameters change at once (kt and c); the end point equals a cold solve there."""
    from robots.registry import get_model
    from stability.continuation import HomotopyFailed, homotopy
    from studies.jobs.orbit import find_orbit

    m = get_model("hopper")
    a, b = m.resolve({"kt": 2.0, "c": 11.9}), m.resolve({"kt": 6.0, "c": 8.0})
    start = find_orbit(m, a, check=False)
    route = {"integrator": m.solve.integrator, "integrator_options": m.solve.integrator_options}   # find_orbit's
    fp, steps = homotopy(m.system, m.section, m.vector(a), m.vector(b), start.z, steps=4, t_max=m.max_period, **route)
    assert [s.s for s in steps if s.converged] == [0.25, 0.5, 0.75, 1.0]
    ref = find_orbit(m, b, check=False)
    assert fp.z[0] == pytest.approx(ref.z[0], abs=1e-10)
    assert fp.checks["residual"] < 1e-10          # the end point is checked
    # a target without an orbit (kt = 0: the hopper dies out) stalls and says where
    dead = m.resolve({"kt": 0.0, "c": 11.9})
    with pytest.raises(HomotopyFailed) as err:
        homotopy(m.system, m.section, m.vector(a), m.vector(dead), start.z, steps=2, min_step=1 / 16,
                 t_max=m.max_period)
    assert "stalled at s =" in str(err.value) and not err.value.steps[-1].converged
    with pytest.raises(ValueError, match="steps = 0"):
        homotopy(m.system, m.section, m.vector(a), m.vector(b), start.z, steps=0)


def test_continuation_across_a_grazing_sequence_change_matches_both_closed_forms():
    """The kicked ball with a sensor at height H (``toy_systems.kicked_ball_with_sensor``),
    continued in the kick b. Below b_c = (1 - e) sqrt(2 g H) the apex stays under H: impact ->
    apex, fixed impact speed s = b / (1 - e), multiplier e. Above it the ball rises through H
    and the sensor scales its speed by kappa: impact -> sensor -> apex, with s^2 = 2 g H (1 -
    kappa^2) + kappa^2 (e s + b)^2 and multiplier kappa^2 e (e s + b) / s (-> kappa^2 e at b_c).
    At b_c the apex grazes H: the map is continuous but its derivative jumps from e to kappa^2 e.
    ``continuation_across`` must stop the first branch there (located to 1e-8), report both
    one-sided multipliers, and follow the second sequence on its own closed form up to the bound."""
    from stability import continuation_across
    from toy_systems import kicked_ball_with_sensor

    system, section = kicked_ball_with_sensor()
    g, e, H, kappa = 9.81, 0.5, 0.5, 0.8
    b_c = (1 - e) * math.sqrt(2 * g * H)

    def above(b):   # the sensor branch: impact speed s and multiplier, in closed form
        A, B, C = 1 - kappa**2 * e**2, -2 * kappa**2 * e * b, -(kappa**2 * b**2 + 2 * g * H * (1 - kappa**2))
        s = (-B + math.sqrt(B * B - 4 * A * C)) / (2 * A)
        return s**2 / (2 * g), kappa**2 * e * (e * s + b) / s

    p = np.array([g, e, 1.2, H, kappa])
    fp = fixed_point(system, section, p, [0.3], t_max=5.0, check=False)
    pw = continuation_across(system, section, p, "b", fp, bounds=(1.0, 2.4), step=0.1, t_max=5.0)
    assert len(pw.branches) == 2 and len(pw.switches) == 1 and "bound" in pw.stop_reason
    first, second = pw.branches
    assert "sensor" not in str(first.sequence) and "sensor" in str(second.sequence)
    (switch,) = pw.switches
    assert switch.event.kind == "sequence_change" and switch.event.value == pytest.approx(b_c, abs=1e-8)
    assert switch.parameter_before <= b_c <= switch.parameter_after
    assert switch.multipliers_before[0].value.real == pytest.approx(e, abs=1e-9)
    assert switch.multipliers_after[0].value.real == pytest.approx(above(switch.parameter_after)[1], abs=1e-9)
    assert abs(switch.multipliers_after[0].value.real - kappa**2 * e) < 1e-3    # the one-sided limit
    for pt in first.points:
        assert pt.z[0] == pytest.approx((pt.parameter / (1 - e))**2 / (2 * g), rel=1e-10)
    for pt in second.points:
        h, lam = above(pt.parameter)
        assert pt.z[0] == pytest.approx(h, rel=1e-10) and pt.multipliers[0].value.real == pytest.approx(lam, abs=1e-9)
    assert second.points[-1].parameter == pytest.approx(2.4)
    d = switch.as_dict()
    assert d["event"]["kind"] == "sequence_change" and d["multipliers_before"][0]["re"] == pytest.approx(e, abs=1e-9)
