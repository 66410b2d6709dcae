"""The engine on small systems whose answers are known in closed form."""
import math

import casadi as ca
import numpy as np
import pytest

from stability import (EITHER, FALLING, RISING, Guard, GuardNotReached, HybridSystem, Mode, NoFixedPoint,
                       Section, TooManyEvents, Variable, first_return, fixed_point, floquet_multipliers,
                       poincare_map, simulate)
from stability.floquet import finite_difference_jacobian, saltation_jacobian
from toy_systems import kicked_ball, line

G = 9.81


def run_line(speed, guard):
    system = line(speed, [guard])
    return simulate(system, [0.0], [0.0], "run", t_max=5.0, stop_at=("run", guard.name))


@pytest.mark.parametrize("speed, direction, fires", [
    (+1.0, RISING, True), (+1.0, FALLING, False), (+1.0, EITHER, True),
    (-1.0, FALLING, True), (-1.0, RISING, False), (-1.0, EITHER, True),
])
def test_guard_directions(speed, direction, fires):
    # x' = speed from 0; the guard x - 0.5 speed crosses at t = 0.5 s in the direction of motion
    guard = Guard("cross", lambda x, p: x[0] - 0.5 * speed, direction, next_mode="done")
    traj = run_line(speed, guard)
    if fires:
        assert traj.status == "stopped"
        assert traj.events[0].time == pytest.approx(0.5, abs=1e-12)
    else:
        assert traj.status == "time_limit" and not traj.events


def test_several_guards_fire_in_time_order():
    # three guards of one mode crossing 1e-7 s apart, listed out of order
    gs = [Guard(f"g{i}", (lambda x, p, c=c: x[0] - c), RISING, next_mode="done")
          for i, c in ((2, 1.0 + 2e-7), (0, 1.0), (1, 1.0 + 1e-7))]
    traj = simulate(line(1.0, gs), [0.0], [0.0], "run", t_max=5.0)
    assert traj.events[0].guard == "g0"
    assert traj.events[0].time == pytest.approx(1.0, abs=1e-12)


def test_simultaneous_crossing_fires_both_and_is_marked():
    # a guard of the next mode is already zero and moving in its firing direction
    system = HybridSystem("two", (Variable("x"),), (Variable("d"),), {
        "a": Mode("a", lambda x, p: ca.vertcat(1.0 + 0 * p[0]),
                  (Guard("first", lambda x, p: x[0] - 1.0, RISING, next_mode="b"),)),
        "b": Mode("b", lambda x, p: ca.vertcat(1.0 + 0 * p[0]),
                  (Guard("second", lambda x, p: x[0] - 1.0, RISING, next_mode="c"),)),
        "c": Mode("c", lambda x, p: ca.vertcat(0 * x[0]), ()),
    })
    traj = simulate(system, [0.0], [0.0], "a", t_max=3.0, stop_at=("b", "second"))
    assert [e.guard for e in traj.events] == ["first", "second"]
    assert traj.events[1].time == pytest.approx(traj.events[0].time, abs=1e-12)
    assert traj.events[0].simultaneous


def test_event_cap_raises_clearly():
    # a ball with restitution 0.5 and no kick: infinitely many impacts in finite time (Zeno)
    system, _ = kicked_ball()
    with pytest.raises(TooManyEvents, match="max_events = 30"):
        simulate(system, [1.0, 0.0], [G, 0.5, 0.0], "air", t_max=10.0, max_events=30)


def test_guard_never_reached_is_a_clear_error():
    system, section = kicked_ball()
    # g < 0: the ball rises forever, the apex is never reached again
    with pytest.raises(GuardNotReached, match="not reached again within t_max = 2.0 s"):
        first_return(system, section, [1.0], [-G, 0.5, 1.0], t_max=2.0)


def test_failure_guard_stops_with_reason():
    guard = Guard("wall", lambda x, p: x[0] - 1.0, RISING, failure="hit the wall")
    traj = simulate(line(1.0, [guard]), [0.0], [0.0], "run", t_max=5.0)
    assert traj.status == "failure" and traj.reason == "hit the wall"


def test_ballistic_flight_closed_form():
    system, _ = kicked_ball()
    h0 = 0.7
    traj = simulate(system, [h0, 0.0], [G, 0.8, 0.0], "air", t_max=5.0, stop_at=("air", "impact"),
                    start_guard="apex")
    t_impact = math.sqrt(2 * h0 / G)
    assert traj.events[0].time == pytest.approx(t_impact, rel=1e-12)
    assert traj.events[0].state_before[1] == pytest.approx(-G * t_impact, rel=1e-10)
    assert traj.events[0].state_after[1] == pytest.approx(0.8 * G * t_impact, rel=1e-10)


@pytest.mark.parametrize("e, b", [(0.5, 2.0), (0.8, 1.0), (0.0, 3.0), (1e-6, 2.0)])
def test_kicked_ball_fixed_point_and_multiplier_closed_form(e, b):
    """The multiplier is exactly e; e = 0 (plastic) is an impact zero, e = 1e-6 (nearly plastic)
    is a genuine multiplier, not one (the impact-zero threshold is 1e-8 relative)."""
    system, section = kicked_ball()
    p = [G, e, b]
    fp = fixed_point(system, section, p, [0.5])
    s_star = b / (1 - e)
    assert fp.z[0] == pytest.approx(s_star**2 / (2 * G), rel=1e-11)
    assert fp.period == pytest.approx(2 * s_star / G, rel=1e-11)
    (mult,) = fp.multipliers
    assert mult.value.real == pytest.approx(e, abs=1e-10)
    assert mult.impact_zero == (e == 0.0)
    assert fp.checks["jacobian_fd_max_rel_err"] < 1e-8
    assert fp.checks["jacobian_saltation_max_rel_err"] < 1e-10


def test_jacobian_off_the_fixed_point_matches_closed_form_fd_and_saltation():
    system, section = kicked_ball()
    e, b, h = 0.6, 1.5, 0.3
    p = [G, e, b]
    traj = first_return(system, section, [h], p)
    pmap = poincare_map(system, section, traj.sequence())
    value = pmap.with_jacobian([h], p, traj.durations())
    s = math.sqrt(2 * G * h)
    assert value.z_next[0] == pytest.approx((e * s + b) ** 2 / (2 * G), rel=1e-12)
    exact = e * (e * s + b) / s
    assert value.jacobian[0, 0] == pytest.approx(exact, rel=1e-11)
    assert finite_difference_jacobian(pmap, [h], p, value.durations)[0, 0] == pytest.approx(exact, rel=1e-8)
    assert saltation_jacobian(pmap, [h], p, value.durations)[0, 0] == pytest.approx(exact, rel=1e-11)


def test_multipliers_sorted_and_impact_zeros_marked():
    J = np.diag([0.2, -0.9, 1e-14, 0.5])
    mults = floquet_multipliers(J)
    assert [round(m.modulus, 6) for m in mults] == [0.9, 0.5, 0.2, 0.0]
    assert [m.impact_zero for m in mults] == [False, False, False, True]


def test_no_fixed_point_reports_residual():
    system, section = kicked_ball()
    # no kick: the bounce decays, P(h) = e^2 h has only h = 0, which is not a bounce
    with pytest.raises(NoFixedPoint) as info:
        fixed_point(system, section, [G, 0.5, 0.0], [1.0], max_iter=8)
    # Newton reaches h = 0, the ball at rest: rejected as degenerate or as an orbit that does not return
    assert "degenerate orbit" in str(info.value) or "does not return" in str(info.value)


def test_bad_inputs_name_the_problem():
    system, section = kicked_ball()
    with pytest.raises(ValueError, match="non-finite"):
        fixed_point(system, section, [G, 0.5, float("nan")], [1.0])
    with pytest.raises(ValueError, match="expected 3 values"):
        fixed_point(system, section, [G, 0.5], [1.0])
    with pytest.raises(ValueError, match="direction"):
        Guard("g", lambda x, p: x[0], 2, next_mode="a")


def test_sequence_change_during_newton_is_reported_and_followed():
    from scipy.optimize import brentq

    from toy_systems import kicked_ball_with_sensor

    system, section = kicked_ball_with_sensor()
    g, e, b, H, kappa = G, 0.5, 2.0, 0.6, 0.95
    p = [g, e, b, H, kappa]
    # the seed (0.3 m) is below H, so its sequence has no sensor event; the seeded map's fixed
    # point (b/(1-e))^2/2g = 0.815 m is above H, where the flow does take the sensor event
    fp = fixed_point(system, section, p, [0.3])
    assert [t.guard for t in fp.sequence] == ["impact", "sensor", "apex"]
    assert any("mode sequence changed" in n for n in fp.notes)

    def apex_map(h):
        s_lo = e * math.sqrt(2 * g * h) + b
        return H + kappa**2 * (s_lo**2 - 2 * g * H) / (2 * g)

    h_star = brentq(lambda h: apex_map(h) - h, H, 5.0, xtol=1e-15)
    assert fp.z[0] == pytest.approx(h_star, rel=1e-11)
    s = math.sqrt(2 * g * h_star)
    assert fp.multipliers[0].value.real == pytest.approx(kappa**2 * e * (e * s + b) / s, rel=1e-10)


def test_a_mode_that_stops_advancing_is_a_named_failure(monkeypatch):
    """x' = -1e9 (x - 1): explicit steps of ~1e-9 s, so 1 s of it never ends in practice; past
    MAX_STEPS_PER_MODE solver steps the run stops with a failure naming the mode and the stall."""
    import importlib

    from stability import SimulationError, simulate

    monkeypatch.setattr(importlib.import_module("stability.simulate"), "MAX_STEPS_PER_MODE", 2000)
    stiff = HybridSystem("stiff", (Variable("x"),), (Variable("k"),),
                         {"relax": Mode("relax", lambda x, p: ca.vertcat(-p[0] * (x[0] - 1.0)), ())})
    with pytest.raises(SimulationError, match=r"stalled in mode 'relax': 2000 solver steps from t = 0 s"):
        simulate(stiff, np.array([0.0]), np.array([1e9]), "relax", t_max=1.0)
    # the same system, not stiff, integrates to the end well within the cap
    traj = simulate(stiff, np.array([0.0]), np.array([1.0]), "relax", t_max=1.0)
    assert traj.segments[-1].t[-1] == pytest.approx(1.0) and abs(traj.final_state[0] - (1 - math.exp(-1))) < 1e-8


@pytest.mark.parametrize("method", ["DOP853", "scipy-DOP853"])
@pytest.mark.parametrize("height", [1e-14, 0.0, -1e-14])
def test_a_guard_that_starts_on_zero_moving_away_fires_when_it_comes_back(height, method):
    """A toe an impact has just sent up at 1 mm/s and pulled back at 700 m/s^2 (as a light shin
    of the rigid Coulomb robot is), on a body whose other coordinate (c = 1 m, at rest) makes the
    solver's first step 1.4 ms long, as the robot's quaternion and trunk do: the toe's height
    starts within rounding of zero and returns through it after 2 v / a = 2.9 us, 0.7 nm up,
    inside the first sub-interval. It must land there whatever the sign of its rounding at the
    start. Before, a start of -1e-14 (no sign change between any two samples) was missed and the
    toe went through the ground."""
    speed, pull = 1e-3, 700.0
    bounce = Mode("bounce", lambda x, p: ca.vertcat(x[1], -p[0] + 0 * x[0], 0 * x[2]), (
        Guard("ground", lambda x, p: x[0], FALLING, next_mode="rest"),))
    rest = Mode("rest", lambda x, p: ca.vertcat(0 * x[0], 0 * x[1], 0 * x[2]), ())
    system = HybridSystem("toe", (Variable("z", "m"), Variable("v", "m/s"), Variable("c", "m")),
                          (Variable("a", "m/s^2"),), {"bounce": bounce, "rest": rest})
    traj = simulate(system, [height, speed, 1.0], [pull], "bounce", t_max=1.0, method=method, atol=1e-6)
    assert [(e.mode, e.guard) for e in traj.events] == [("bounce", "ground")]
    # the root of height + v t - a t^2 / 2 = 0 after the rise
    t_land = (speed + math.sqrt(speed**2 + 2 * pull * height)) / pull
    assert traj.events[0].time == pytest.approx(t_land, rel=1e-9)
    assert abs(traj.events[0].state_before[0]) < 1e-15


@pytest.mark.parametrize("method", ["DOP853", "scipy-DOP853"])
@pytest.mark.parametrize("height", [0.0, -1e-16])
def test_a_short_excursion_from_zero_is_found_late_in_a_run(height, method):
    """The toe of the test above sent up at only 44 um/s, so it re-lands 2 v / a = 0.13 us
    later, and the mode starts at t = 15 s (after a 15 s wait mode): the rigid Coulomb robot's
    toes at hop 61 of the default-friction run, where two toes left by a third's impact fired
    their touchdowns in turn, for ever, at one instant. The excursion's peak was searched by
    bounded Brent in absolute time, whose tolerance sqrt(eps) |t| = 2.2e-7 s at t = 15 s exceeds
    the excursion: it was not found, and the guard fired at its start (dt = 0) with the toe still
    rising. Now the search runs in the time since the mode's start."""
    speed, pull, wait = 4.4e-5, 700.0, 15.0
    hold = Mode("hold", lambda x, p: ca.vertcat(0 * x[0], 0 * x[1], 0 * x[2], 1 + 0 * x[3]), (
        Guard("go", lambda x, p: x[3] - wait, RISING, next_mode="bounce"),))
    bounce = Mode("bounce", lambda x, p: ca.vertcat(x[1], -p[0] + 0 * x[0], 0 * x[2], 1 + 0 * x[3]), (
        Guard("ground", lambda x, p: x[0], FALLING, next_mode="rest"),))
    rest = Mode("rest", lambda x, p: ca.vertcat(0 * x[0], 0 * x[1], 0 * x[2], 0 * x[3]), ())
    system = HybridSystem("late toe", (Variable("z", "m"), Variable("v", "m/s"), Variable("c", "m"),
                                       Variable("clock", "s")),
                          (Variable("a", "m/s^2"),), {"hold": hold, "bounce": bounce, "rest": rest})
    traj = simulate(system, [height, speed, 1.0, 0.0], [pull], "hold", t_max=20.0, method=method, atol=1e-6)
    assert [(e.mode, e.guard) for e in traj.events] == [("hold", "go"), ("bounce", "ground")]
    start = traj.events[0].time
    assert start == pytest.approx(wait, abs=1e-12)
    t_land = (speed + math.sqrt(speed**2 + 2 * pull * height)) / pull
    assert traj.events[1].time - start == pytest.approx(t_land, rel=1e-6)
    assert traj.events[1].state_before[1] == pytest.approx(-math.sqrt(speed**2 + 2 * pull * height), rel=1e-6)  # falling


def test_a_level_crossed_and_recrossed_within_one_step_is_found():
    """40 balls thrown up (integrated, not closed form, so the solver takes steps of up to 50 ms
    on this quadratic flow) through a level 20 ms below their apex: the level is crossed upward
    and back within 20 ms, less than one step, and every crossing must fire at its closed-form
    time v0/g - 0.01 s (the README: a guard crossed twice within a step is not missed). Sampled
    at the step end points only, 26 of the 40 were missed (measured; with SUBSAMPLES = 1)."""
    half = 0.01   # s, half the time spent above the level
    missed = []
    for v0 in np.linspace(3.0, 6.0, 40):
        level = v0**2 / (2 * G) - 0.5 * G * half**2
        up = Mode("up", lambda x, p: ca.vertcat(x[1], -p[0] + 0 * x[0]), (
            Guard("level", lambda x, p, h=level: x[0] - h, RISING, next_mode="done"),))
        done = Mode("done", lambda x, p: ca.vertcat(0 * x[0], 0 * x[1]), ())
        system = HybridSystem("throw", (Variable("z", "m"), Variable("v", "m/s")), (Variable("g", "m/s^2"),),
                              {"up": up, "done": done})
        traj = simulate(system, [0.0, v0], [G], "up", t_max=2.0, stop_at=("up", "level"))
        if traj.status != "stopped" or abs(traj.events[0].time - (v0 / G - half)) > 1e-9:
            missed.append(float(v0))
    assert missed == []


@pytest.mark.parametrize("closed_form", [True, False])
@pytest.mark.parametrize("above_m", [-1e-9, 1e-9, 1e-7, 3e-6])
def test_a_level_grazed_at_another_event_fires(closed_form, above_m):
    """A ball thrown so that its apex (an event, the return's end) is ``above_m`` over a sensor
    level: the level is crossed and would be recrossed only after the apex, so its excursion
    lies between two guard samples and ends at the apex, where the height is largest. It must
    fire (at its closed-form time) whenever the apex is above the level, down to 1 nm, and not
    when it is below. Before the check at the event time, excursions up to ~3e-6 m were missed
    with the closed-form flight (continuation located the grazing 4e-6 off in the kick)."""
    v0 = 4.0
    level = v0**2 / (2 * G) - above_m
    flow = (lambda x, t, p: ca.vertcat(x[0] + x[1] * t - 0.5 * p[0] * t**2, x[1] - p[0] * t)) if closed_form else None
    up = Mode("up", lambda x, p: ca.vertcat(x[1], -p[0] + 0 * x[0]), (
        Guard("level", lambda x, p: x[0] - level, RISING, next_mode="after"),
        Guard("apex", lambda x, p: x[1], FALLING, next_mode="done")), flow=flow)
    after = Mode("after", lambda x, p: ca.vertcat(x[1], -p[0] + 0 * x[0]), (
        Guard("apex", lambda x, p: x[1], FALLING, next_mode="done"),), flow=flow)
    done = Mode("done", lambda x, p: ca.vertcat(0 * x[0], 0 * x[1]), ())
    system = HybridSystem("graze", (Variable("z", "m"), Variable("v", "m/s")), (Variable("g", "m/s^2"),),
                          {"up": up, "after": after, "done": done})
    traj = simulate(system, [0.0, v0], [G], "up", t_max=1.0)
    guards = [e.guard for e in traj.events]
    if above_m < 0:
        assert guards == ["apex"]
    else:
        assert guards == ["level", "apex"]
        t_level = (v0 - math.sqrt(2 * G * above_m)) / G
        assert traj.events[0].time == pytest.approx(t_level, abs=1e-9)


def test_floquet_helpers_at_their_edges():
    """Edges that the orbits of the suite never reach, found by a mutation run over
    stability/floquet.py (TESTING.md): the relative error is relative to max(1, |J_ref|); an
    impact zero is judged against 1e-8 times max(1, |J|) (a multiplier 1.7e-8 of a unit-scale
    Jacobian is genuine, one of 5e-6 is a zero when |J| = 1e3); stability is strict (a
    multiplier on the unit circle is not stable); no multipliers have spectral radius 0."""
    from stability.floquet import is_stable, max_modulus, relative_error
    assert relative_error(np.array([[1.5]]), np.array([[1.0]])) == pytest.approx(0.5, rel=1e-15)
    assert relative_error(np.array([[101.0]]), np.array([[100.0]])) == pytest.approx(0.01, rel=1e-12)
    assert [m.impact_zero for m in floquet_multipliers(np.diag([1.0, 1.7e-8]))] == [False, False]
    assert [m.impact_zero for m in floquet_multipliers(np.diag([1e3, 5e-6]))] == [False, True]
    assert not is_stable(floquet_multipliers(np.diag([1.0, 0.5])))
    assert is_stable(floquet_multipliers(np.diag([0.999, 0.5])))
    assert max_modulus([]) == 0.0


def test_closed_form_samples_are_the_flow_and_guards_at_each_time():
    """``flow_samples`` (a closed-form mode's flow and every guard at k times, one call: the
    simulation's step) against the flow and the guards evaluated point by point."""
    from stability.system import numeric
    system, _ = kicked_ball()
    num = numeric(system, "never")
    p = np.array([G, 0.8, 1.5])
    x0 = np.array([0.7, 2.1])
    taus = np.array([0.0, 0.013, 0.2, 0.45, 0.61])
    states, guards = num.flow_samples[("air", len(taus))](x0, taus, p)
    for i, tau in enumerate(taus):
        expected = np.array([x0[0] + x0[1] * tau - 0.5 * G * tau**2, x0[1] - G * tau])
        np.testing.assert_allclose(states[:, i], expected, rtol=0, atol=1e-15)
        np.testing.assert_allclose(guards[:, i], [expected[0], expected[1]], rtol=0, atol=1e-15)
    assert guards.shape == (2, len(taus))
    no_flow = numeric(line(), "never")
    assert no_flow.flow_samples[("run", 4)] is None


def test_the_quick_no_crossing_test_never_hides_a_crossing():
    """The simulation skips a guard's pairwise crossing test when its samples cannot hold a
    crossing; on random sample columns (signs, zeros, NaN and infinities mixed) it may skip only
    where no pair crosses, in every direction."""
    from stability.simulate import _crossed, _no_crossing
    rng = np.random.default_rng(7)
    choices = np.array([-2.0, -1e-12, 0.0, 1e-12, 3.0, np.nan, np.inf, -np.inf])
    skipped = 0
    for _ in range(4000):
        n = int(rng.integers(2, 18))
        values = rng.choice(choices, size=n, p=[0.2, 0.1, 0.1, 0.1, 0.3, 0.05, 0.1, 0.05]).tolist()
        for direction in (FALLING, RISING, 0):
            crosses = any(_crossed(direction, a, b) for a, b in zip(values[:-1], values[1:]))
            if _no_crossing(direction, values):
                skipped += 1
                assert not crosses, (direction, values)
    assert skipped > 300
    # and it skips the common case, a guard far from zero on its non-firing side all step long
    assert _no_crossing(FALLING, [0.3, 0.2, 0.1, 1e-300]) and _no_crossing(RISING, [-0.3, -1e-300, -0.1])
    assert _no_crossing(0, [0.3, 0.2]) and _no_crossing(0, [-0.3, -0.2])
    assert not _no_crossing(FALLING, [0.3, 0.0]) and not _no_crossing(RISING, [-0.3, 0.0])
    # a leaving guard's start (-direction * inf) counts as its non-firing side
    assert _no_crossing(FALLING, [np.inf, 0.2]) and not _no_crossing(FALLING, [np.inf, -0.2])


def _sqrt_height_ball():
    """The kicked ball with a nonlinear section coordinate z = sqrt(h) at the apex, read back by a
    projection that also weighs the velocity: project(x) = sqrt(x_h) + 0.3 x_v (x_v = 0 on the
    section, so it is a valid chart; its Jacobian is not). The return map is exactly linear in
    it: z' = e z + b / sqrt(2 g), so dz'/dz = e everywhere."""
    system, _ = kicked_ball()
    section = Section("air", "apex", (Variable("z", "m^0.5"),), lambda z, p: ca.vertcat(z[0] ** 2, 0.0),
                      lambda x, p: ca.sqrt(x[0]) + 0.3 * x[1], removed=("flow direction (apex)",))
    return system, section


@pytest.mark.parametrize("integrator", ["cvodes", "variational"])
def test_a_nonlinear_section_chart_through_the_map_fd_and_the_saltation_product(integrator):
    """A section chart whose lift, projection and projection Jacobian are nonlinear (and whose
    projection sees the velocity, which the flow-projection at the section removes): the exact
    Jacobian, central differences and the saltation product all give e (the closed form), off the
    fixed point. With the linear charts of the other models a wrong saltation matrix at the
    section, or the projection's Jacobian taken at another event's state, cancels out."""
    system, section = _sqrt_height_ball()
    e, b, z = 0.6, 1.5, 0.7
    p = [G, e, b]
    traj = first_return(system, section, [z], p)
    pmap = poincare_map(system, section, traj.sequence(), integrator)
    value = pmap.with_jacobian([z], p, traj.durations())
    assert value.z_next[0] == pytest.approx(e * z + b / math.sqrt(2 * G), rel=1e-12)
    assert value.jacobian[0, 0] == pytest.approx(e, rel=1e-10)
    assert finite_difference_jacobian(pmap, [z], p, value.durations)[0, 0] == pytest.approx(e, rel=1e-8)
    assert saltation_jacobian(pmap, [z], p, value.durations)[0, 0] == pytest.approx(e, rel=1e-10)


@pytest.mark.parametrize("integrator", ["cvodes", "variational"])
def test_liouville_with_a_reset_whose_determinant_is_not_one(integrator):
    """Liouville's formula on the kicked ball: the flight has zero divergence, so the whole
    multiplier e comes from det S of the impact (the guard's rate jumps from v- to v+ = -v- at the
    fixed point, S = DR + (f+ - DR f-) dg / (dg f-), det S = e). The hopper's guard (chi) has det
    S = 1, so a wrong saltation term vanishes there. Non-planar models are refused."""
    from stability import liouville_multiplier
    system, section = kicked_ball()
    e, b = 0.45, 2.0
    p = [G, e, b]
    fp = fixed_point(system, section, p, [0.5], integrator=integrator, check=False)
    pmap = poincare_map(system, section, fp.sequence, integrator)
    assert liouville_multiplier(pmap, fp.z, p, fp.durations) == pytest.approx(e, rel=1e-9)
    from types import SimpleNamespace
    for nx, nz in ((5, 1), (2, 2), (3, 2)):   # e.g. the SLIP (5 states, 1-D section)
        fake = SimpleNamespace(system=SimpleNamespace(nx=nx), section=SimpleNamespace(nz=nz))
        with pytest.raises(ValueError, match="planar flow with a 1-D section"):
            liouville_multiplier(fake, [0.5], p, fp.durations)


def test_finite_differences_scale_their_step_with_the_coordinate():
    """The FD step is step * max(1, |z_j|): on a linear map at |z| ~ 1e8 that step is exact, while
    an unscaled 1e-5 would be below the coordinate's resolution (its rounding ~1e-3 relative)."""
    from types import SimpleNamespace
    A = np.array([[0.5, -2.0], [1.25, 0.75]])

    class Linear:
        section = SimpleNamespace(nz=2)

        def __call__(self, z, p, durations):
            return SimpleNamespace(z_next=A @ np.asarray(z, dtype=float) + 3.0)

    J = finite_difference_jacobian(Linear(), np.array([1.0e8, -3.0e8]), None, None)
    np.testing.assert_allclose(J, A, rtol=1e-12, atol=0)


def test_the_impact_zero_threshold_is_strict():
    """|lambda| < 1e-8 max(1, |J|) is an impact zero; exactly at the threshold it is not."""
    assert [m.impact_zero for m in floquet_multipliers(np.diag([1.0, 1e-8]))] == [False, False]
    assert [m.impact_zero for m in floquet_multipliers(np.diag([1.0, 0.999e-8]))] == [False, True]


def test_a_multiplier_as_json():
    """``Multiplier.as_dict`` (every report's and study file's form): re, im, abs, and the
    impact-zero flag only where it is set."""
    from stability.floquet import Multiplier
    assert Multiplier(complex(0.3, -0.4)).as_dict() == {"re": 0.3, "im": -0.4, "abs": pytest.approx(0.5, rel=1e-15)}
    assert Multiplier(0j, impact_zero=True).as_dict() == {"re": 0.0, "im": 0.0, "abs": 0.0, "impact_zero": True}
    assert Multiplier(complex(-2.0, 0.0)).impact_zero is False and Multiplier(-2.0 + 0j).modulus == 2.0


@pytest.mark.parametrize("integrator", ["cvodes", "variational"])
def test_a_nonlinear_chart_over_three_segments(integrator):
    """The sensor ball (impact -> sensor -> apex: three segments, so the last event is not also
    the second) on the chart z = sqrt(h) whose projection sees the velocity: map, FD and
    saltation product against the closed form dz'/dz = kappa^2 v+ e sqrt(2 g) / (2 g z'),
    v+ = e sqrt(2 g) z + b, z' = sqrt(H + kappa^2 (v+^2 - 2 g H) / (2 g))."""
    from toy_systems import kicked_ball_with_sensor
    system, _ = kicked_ball_with_sensor()
    section = Section("air", "apex", (Variable("z", "m^0.5"),), lambda z, p: ca.vertcat(z[0] ** 2, 0.0),
                      lambda x, p: ca.sqrt(x[0]) + 0.3 * x[1], removed=("flow direction (apex)",))
    e, b, H, kappa, z = 0.6, 2.5, 0.1, 0.9, 0.55
    p = [G, e, b, H, kappa]
    traj = first_return(system, section, [z], p)
    assert [t.guard for t in traj.sequence()] == ["impact", "sensor", "apex"]
    pmap = poincare_map(system, section, traj.sequence(), integrator)
    value = pmap.with_jacobian([z], p, traj.durations())
    v_plus = e * math.sqrt(2 * G) * z + b
    z_next = math.sqrt(H + kappa**2 * (v_plus**2 - 2 * G * H) / (2 * G))
    exact = kappa**2 * v_plus * e * math.sqrt(2 * G) / (2 * G * z_next)
    assert value.z_next[0] == pytest.approx(z_next, rel=1e-12)
    assert value.jacobian[0, 0] == pytest.approx(exact, rel=1e-10)
    assert finite_difference_jacobian(pmap, [z], p, value.durations)[0, 0] == pytest.approx(exact, rel=1e-8)
    assert saltation_jacobian(pmap, [z], p, value.durations)[0, 0] == pytest.approx(exact, rel=1e-10)
