"""The rigid one-sided Coulomb ground (``contact = coulomb``, robots.minitaur.coulomb), checked on
the first hop of the vertical gait dropped from its start pose (2 cm, at rest): the three toes
land together, slide from rest (slip0), take the plain slip law at ONSET_SPEED (slid), are
captured (stick, and one turning back: reverse), slip again, lift off; every kind of contact
event happens in it.

Independent routes: Pinocchio's kinetic energy and toe velocities at the events, the momentum
balances of the trajectory CSV (the same checks as tests/minitaur/test_trajectory_csv.py, from
the CSV alone), and Coulomb's law row by row.

Tolerances: sticking toes move at most STICK_TOL = 1e-8 m/s (the capture impulse and the impact
stop them exactly; what remains is integration drift, ~1e-11) and their force stays in the cone
to 1e-9 relative; sliding toes carry mu F_z against their slip to 1e-6 relative (the slip
direction's regularisation eta = 1e-7 m/s at slip speeds >= 1 mm/s gives <= 5e-9); normal forces
>= -1e-6 N (the force level picks the set, liftoff fires at 0); momentum balances as
test_trajectory_csv.py (1e-3 m g).
"""
from __future__ import annotations

import csv
import math

import numpy as np
import pinocchio as pin
import pytest

from robots.minitaur import coulomb
from robots.minitaur.diagnostics import kinetic_energy
from robots.minitaur.hybrid import hybrid_of
from robots.minitaur.modes import mode_sets
from robots.minitaur.pinocchio_model import toe_frame_ids
from robots.registry import get_model
from stability.simulate import simulate
from stability.system import numeric_section
from studies.jobs.simulate import run_simulation
from tests.minitaur.test_trajectory_csv import Run, balance_residuals, vec

SETTINGS = {"stance_compression": 0.0065}
POINTS = 400
STICK_TOL = 1e-8          #: m/s
CONE_RTOL = 1e-9
SLIP_RTOL = 1e-6
PULL_TOL = 1e-6           #: N


@pytest.fixture(scope="module")
def hop(tmp_path_factory):
    model = get_model("minitaur", gait="tripedal-vertical", contact="coulomb")
    params = model.resolve(SETTINGS)
    out = tmp_path_factory.mktemp("coulomb")
    result = run_simulation(model, params, hops=1, out_dir=out, dense_points=POINTS, animation=False)
    assert result["status"] == "stopped", (result["stopped"], result["events"][-3:])
    h = hybrid_of(model).robot
    with open(out / "trajectory.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    legs = [c[: -len("_contact")] for c in rows[0] if c.endswith("_contact")]
    run = Run(rows, legs, pin.computeTotalMass(h.pin_model), np.array(h.pin_model.gravity.linear), dict(params))
    # the same hop as a Trajectory, for the event checks (the system's functions are built by now)
    p = model.vector(params)
    sec = model.section
    x0 = numeric_section(model.system, sec).lift(model.start_point(params), p)
    traj = simulate(model.system, x0, p, sec.mode, t_max=model.max_period, stop_at=(sec.mode, sec.guard),
                    start_guard=sec.guard, max_events=model.solve.max_events_per_return * 2)
    assert [e.guard for e in traj.events] == [e["guard"] for e in result["events"]]
    return run, result, h, traj, params


def pinocchio_toe_velocities(h, state, legs):
    """{leg: the toe's velocity [m/s], world axes} at ``state`` by Pinocchio's own kinematics."""
    data_pin = h.pin_model.createData()
    pin.forwardKinematics(h.pin_model, data_pin, state[:h.nq], state[h.nq:])
    pin.updateFramePlacements(h.pin_model, data_pin)
    return {leg: pin.getFrameVelocity(h.pin_model, data_pin, toe_frame_ids(h.pin_model, [leg])[0],
                                      pin.LOCAL_WORLD_ALIGNED).linear for leg in legs}


def test_mode_names_round_trip():
    legs = ("LF", "LB", "RB")
    for labels, stance in [({}, ()), ({"LF": "stick"}, ()), ({}, ("LB",)), ({"LF": "slip", "RB": "stick"}, ("LF", "RB")),
                           ({"LB": "slip0"}, ("LB",))]:
        name = coulomb.mode_name(labels, stance, legs)
        assert coulomb.mode_labels(name) == (labels, stance)
        assert mode_sets(name) == (tuple(l for l in legs if l in labels), stance)
    assert coulomb.mode_name({}, (), legs) == "flight"


def test_every_kind_of_contact_event_happens(hop):
    """The hop is a real test of the rules: touchdowns, slip onsets, captures, liftoffs (catches: a
    rule never exercised because an earlier event ended the run)."""
    _, result, _, _, _ = hop
    guards = {e["guard"].split(" ")[0].split("_")[0] for e in result["events"]}
    assert {"touchdown", "slip", "stick", "slid", "reverse", "liftoff", "apex"} <= guards


def test_sticking_toes_do_not_move_and_stay_in_the_cone(hop):
    run, *_ = hop
    mu = run.params["friction"]
    n = 0
    for r in run.rows:
        for leg in run.legs:
            if r[f"{leg}_contact"] != "stick":
                continue
            n += 1
            u = vec(r, leg + "_toe_v{}_m_s")
            f = vec(r, leg + "_force_{}_N")
            assert np.abs(u).max() <= STICK_TOL, (r["time_s"], leg, u)
            assert abs(float(r[f"{leg}_toe_z_m"])) <= 1e-8
            assert f[2] >= -PULL_TOL
            assert math.hypot(f[0], f[1]) <= mu * f[2] * (1 + CONE_RTOL) + 1e-9, (r["time_s"], leg, f)
    assert n > 200


def test_sliding_toes_carry_coulomb_friction(hop):
    """From the CSV alone. Every sliding toe carries mu F_z. At slip speeds >= ONSET_SPEED the
    friction is exactly against the slip; slower, a toe that started from rest (the slip0 law, s =
    (u + eps sigma) / |u + eps sigma|) has its friction within asin(eps / (|u| - eps)) of against
    the slip once |u| > 2 eps, and never along it. Catches: the bias left on above ONSET_SPEED,
    a wrong magnitude, friction pushing the toe along its slip."""
    run, *_ = hop
    mu = run.params["friction"]
    eps = coulomb.ONSET_BLEND
    n = slow = 0
    for r in run.rows:
        for leg in run.legs:
            if r[f"{leg}_contact"] != "slip":
                continue
            u = vec(r, leg + "_toe_v{}_m_s")
            f = vec(r, leg + "_force_{}_N")
            speed = math.hypot(u[0], u[1])
            assert abs(u[2]) <= STICK_TOL and abs(float(r[f"{leg}_toe_z_m"])) <= 1e-8
            assert f[2] >= -PULL_TOL
            assert math.hypot(f[0], f[1]) == pytest.approx(mu * f[2], rel=SLIP_RTOL, abs=1e-9), (r["time_s"], leg)
            if speed >= coulomb.ONSET_SPEED * (1 + 1e-6):
                np.testing.assert_allclose(f[:2], -mu * f[2] * u[:2] / speed, rtol=SLIP_RTOL, atol=1e-9)
                n += 1
            elif speed > 2 * eps and f[2] > 1e-6:
                cos = -float(f[:2] @ u[:2]) / (math.hypot(f[0], f[1]) * speed)
                assert cos >= math.cos(math.asin(eps / (speed - eps))) - 1e-9, (r["time_s"], leg, speed, cos)
                slow += 1
    assert n > 20 and slow > 5


def test_momentum_balances_between_events(hop):
    run, *_ = hop
    lin, ang = balance_residuals(run)
    assert np.abs(lin).max() <= run.force_tol
    assert np.abs(ang).max() <= run.torque_tol


def test_impacts_dissipate_and_never_pull(hop):
    """Every touchdown: kinetic energy does not increase (Pinocchio's), normal impulses >= 0, and
    after it the toes the outcome puts in contact have zero normal velocity, sticking toes zero
    velocity (Pinocchio's frame velocities)."""
    _, result, h, traj, params = hop
    p = np.array([params[n] for n in h.parameter_names])
    data = h.pin_model.createData()
    n = 0
    for e in traj.events:
        if not e.guard.startswith("touchdown_"):
            continue
        n += 1
        assert kinetic_energy(h, e.state_after) <= kinetic_energy(h, e.state_before) * (1 + 1e-12)
        for _, imp in coulomb.event_impulses(h, e, p):
            assert imp[2] >= -1e-12
        labels, _ = coulomb.mode_labels(e.next_mode)
        q, v = e.state_after[: h.nq], e.state_after[h.nq:]
        pin.forwardKinematics(h.pin_model, data, q, v)
        pin.updateFramePlacements(h.pin_model, data)
        for leg, lab in labels.items():
            fid = toe_frame_ids(h.pin_model, [leg])[0]
            u = pin.getFrameVelocity(h.pin_model, data, fid, pin.LOCAL_WORLD_ALIGNED).linear
            assert abs(u[2]) <= 1e-9
            if lab == "stick":
                assert np.abs(u).max() <= 1e-9
    assert n >= 1


def test_report_states_the_contact_admissibility(hop):
    _, result, *_ = hop
    contact = result["physics"]["contact"]
    assert contact["model"] == "coulomb"
    assert contact["min_normal_force_N"] >= -PULL_TOL
    assert contact["min_normal_impulse_Ns"] >= -1e-12
    assert contact["max_friction_utilisation"] <= 1 + 1e-6
    assert contact["sliding"], "the toes slide on this hop"
    assert contact["max_creep_speed_m_s"] <= STICK_TOL
    assert contact["admissible"]


def test_sticking_phases_after_which_the_toe_slides_are_found_by_toe():
    """Consecutive stick segments of one toe form a phase; it is marked (for that toe only) when the
    toe slides (slip or slip0) in the segment right after; a phase ending in liftoff, in flight or
    at the end is not, nor another toe's phase at that onset."""
    from robots.minitaur.diagnostics import sticking_phases_ending_in_slip

    modes = ["flight", "LF:stick+RB:slip/LF+RB", "LF:stick+RB:stick/LF+RB", "LF:slip0+RB:stick/LF+RB",
             "LF:slip+RB:stick/LF+RB", "LF:stick+RB:stick/LF+RB", "LF:stick/LF", "flight"]
    assert sticking_phases_ending_in_slip(modes) == {(1, "LF"), (2, "LF")}
    # RB's phase (segments 2-5) ends in its liftoff, LF's second (5-6) in flight: neither marked.
    modes[3:5] = ["LF:stick+RB:slip0/LF+RB", "LF:stick+RB:slip/LF+RB"]   # RB slides after 2, LF sticks to 6
    assert sticking_phases_ending_in_slip(modes) == {(2, "RB")}
    assert sticking_phases_ending_in_slip(["LF:stick/LF", "LF:stick/LF"]) == set()


def test_the_held_friction_utilisation_leaves_out_the_phases_that_end_in_slip_only(hop):
    """From the CSV alone (the contact labels, not the events): the sticking toes' utilisation
    over the loaded samples, with and without the stick runs whose next label is slip or slip0.
    A phase ending in a continuous slip onset reaches the cone (utilisation 1); the rest is the
    constraint `tripedal optimize` holds to 1 - margin."""
    from robots.minitaur.diagnostics import NORMAL_FORCE_FLOOR

    run, result, h, _, params = hop
    contact = result["physics"]["contact"]
    floor = NORMAL_FORCE_FLOOR * run.mass * float(np.linalg.norm(run.gravity))
    mu = params["friction"]
    every, held = 0.0, 0.0
    for leg in run.legs:
        phase = []
        for r in run.rows + [None]:
            label = None if r is None else r[f"{leg}_contact"]
            if label == "stick":
                phase.append(r)
                continue
            if phase:
                ratios = [math.hypot(*vec(q, leg + "_force_{}_N")[:2]) / float(q[f"{leg}_force_z_N"])
                          for q in phase if float(q[f"{leg}_force_z_N"]) >= floor]
                top = max(ratios, default=0.0) / mu
                every = max(every, top)
                if label not in ("slip", "slip0"):
                    held = max(held, top)
            phase = []
    assert contact["max_sticking_friction_utilisation"] == pytest.approx(every, rel=1e-9)
    assert every == pytest.approx(1.0, abs=1e-6)          # a slip onset: at the cone
    assert contact["max_held_friction_utilisation"] == pytest.approx(held, rel=1e-9)
    assert held < 0.99


def test_the_robots_default_ground_is_coulomb():
    model = get_model("minitaur")
    assert model.options["contact"] == "coulomb" and model is get_model("minitaur", contact="coulomb")
    assert {"friction", "stance_compression"} <= set(model.parameter_names)
    assert model.resolve({})["friction"] == 0.8


def test_fixed_point_at_the_defaults_exits_3_naming_why(capsys):
    """At the defaults (mu = 0.8, S = 3 mm) the vertical gait pronks its 20 settling returns, but
    the motion repeats every three hops rather than every hop (README, "The ground"), so the
    period-1 Newton fails: exit 3, one line, the ground named, and the message names the settling
    run's period (measured Dec 22 and 24 2026: k = 3 repeats to 0.052, k = 1 to 0.19), telling the
    user to try ``--returns 3``. (Earlier models fell on a knee, made a Zeno execution in the first
    landing, or stopped on a slip-onset kick here; each would fail this test now.)"""
    from studies.cli import main
    assert main(["fixed-point", "minitaur"]) == 3
    out, err = capsys.readouterr()
    assert out == ""
    line = err.strip().splitlines()[-1]
    assert line.startswith("tripedal: no periodic orbit: ") and "try --returns 3" in line, line
    assert "Traceback" not in err


def numpy_force_level(h, x, p, legs, stance):
    """robots.contact.force.contact_forces over the toes ``legs`` at state x (the NumPy route)."""
    from robots.contact.force import contact_forces
    M, b, tau, J, drift, _, _ = coulomb._terms(h, stance)(x, p)
    all_legs = list(h.legs)
    d = np.asarray(drift).reshape(-1)
    J = np.asarray(J)
    return contact_forces(np.asarray(M), np.asarray(b).reshape(-1), np.asarray(tau).reshape(-1),
                          coulomb._rows(J, all_legs, legs, 2), coulomb._tangential(J, all_legs, legs),
                          np.array([d[3 * all_legs.index(l) + 2] for l in legs]),
                          np.array([d[3 * all_legs.index(l) + k] for l in legs for k in (0, 1)]),
                          x[h.nq:], float(h.parameter(p, "friction")), slip_speed_tol=coulomb.STICK_SPEED,
                          tol=coulomb.SOLVE_TOL)


def assert_slides_from_rest_as_the_force_level_says(h, after, p, name, legs):
    """The outcome's mode at its reset state has the forces of the NumPy force level at that
    state (its labels; an onset toe along minus its sticking force with the full friction), and
    the onset toes carry mu lambda_n."""
    from robots.contact._core import stick_preferred
    labels, stance = coulomb.mode_labels(name.split(" -> ")[1].split(" ")[0])
    res = numpy_force_level(h, after, p, legs, stance)
    sol = res.solutions[0] if res.kind == "unique" else res.solutions[stick_preferred(res.solutions)]
    assert sol.labels == tuple({"stick": "stick", "slip": "slide", "slip0": "slide"}[labels[l]] for l in legs)
    lam = coulomb._numeric_forces(h, labels, stance)(after, p)
    # to 1e-6 of the largest force: the rear toes squeeze each other sideways (+-190 N) through rows
    # redundant to the Delassus matrix's smallest singular value, so the two solves agree to ~1e-7
    np.testing.assert_allclose(lam, np.column_stack([sol.lam_t, sol.lam_n]), rtol=0, atol=1e-6 * np.abs(lam).max())
    mu = float(h.parameter(p, "friction"))
    eps, eta = coulomb.ONSET_BLEND, coulomb.SLIP_REGULARISATION
    for i, leg in enumerate(legs):
        if labels[leg] == "slip0":      # at rest |s| = eps / sqrt(eps^2 + eta^2) = 1 - 1.25e-7
            assert np.hypot(*lam[i, :2]) == pytest.approx(mu * lam[i, 2] * eps / np.hypot(eps, eta), rel=1e-9)
    assert coulomb._violations(h, after, p, labels, stance) == []


def test_several_consistent_outcomes_the_stick_preference_and_the_slide_from_rest():
    """A state met in a run (tests/minitaur/data): a sliding RB toe is captured, and then rigid
    Coulomb friction has two consistent force levels, LB sticking or LB sliding (RB slides from
    rest in both). Both are checked against Coulomb's law here, independently of the solver's own
    checks; the stick preference takes the one with LB sticking. RB then slides from rest (slip0,
    no impulse): checked against Pinocchio's toe velocities after the reset (every toe at rest and
    on the ground), the kinetic energy (the capture only dissipates) and the outcome mode's forces
    against the NumPy force level at the reset state. Until Dec 22 2026 the outcome needed RB's
    onset kick, whose reset state put LB outside its cone (a coupled onset LB+RB)."""
    import json
    from pathlib import Path

    from robots.contact._core import stick_preferred

    data = json.loads((Path(__file__).parent / "data" / "coulomb_nonunique_capture.json").read_text())
    model = get_model("minitaur", contact="coulomb")
    params = model.resolve(data["parameters"])
    p, x = model.vector(params), np.array(data["x"])
    h = hybrid_of(model).robot
    mu = params["friction"]
    event = next(g for g in model.system.modes[data["mode"]].guards if g.name == data["guard"])
    impl = event.choose.__self__
    x1 = coulomb._numeric_reset(h, ("base", impl.mode, impl.name, None), impl.base_reset(None))(x, p)
    stance = impl.next_stance()
    _, _, _, J, drift, _, vel = coulomb._terms(h, stance)(x1, p)
    legs = list(h.legs)
    d = np.asarray(drift).reshape(-1)
    J = np.asarray(J)
    res = numpy_force_level(h, x1, p, legs, stance)
    assert res.kind == "non_unique"
    assert sorted(s.labels for s in res.solutions) == [("stick", "slide", "slide"), ("stick", "stick", "slide")]
    u = np.asarray(vel).reshape(-1, 3)
    for s in res.solutions:
        a = s.a
        acc = (J @ a).reshape(-1, 3) + d.reshape(-1, 3)        # the toes' accelerations
        for i, lab in enumerate(s.labels):
            assert s.lam_n[i] > 1.0 and abs(acc[i, 2]) < 1e-6       # loaded, and stays on the ground
            assert np.hypot(*u[i, :2]) < coulomb.STICK_SPEED       # every toe at rest after the capture
            if lab == "stick":
                assert np.abs(acc[i, :2]).max() < 1e-6 and np.hypot(*s.lam_t[i]) <= mu * s.lam_n[i]
            else:                                                   # full friction, opposing the slip that starts
                assert np.hypot(*s.lam_t[i]) == pytest.approx(mu * s.lam_n[i], rel=1e-9)
                assert float(s.lam_t[i] @ acc[i, :2]) <= 1e-9
    assert res.solutions[stick_preferred(res.solutions)].labels == ("stick", "stick", "slide")
    name = event.choose(x, p)
    assert name == "stick_RB -> LF:stick+LB:stick+RB:slip0/LF onset RB stick-preferred"
    after = coulomb._numeric_reset(h, ("branch", impl.mode, name), impl.branch(name).reset)(x, p)
    toes = pinocchio_toe_velocities(h, after, legs)
    assert max(np.abs(toes[leg]).max() for leg in legs) < 1e-9
    assert kinetic_energy(h, after) <= kinetic_energy(h, x)
    assert_slides_from_rest_as_the_force_level_says(h, after, p, name, legs)


@pytest.mark.slow
def test_coulomb_map_jacobian_matches_finite_differences_and_saltation():
    """One hop of the rigid Coulomb robot from a tilted start (no simultaneous touchdown): 25
    segments through frictional impacts, slip onsets, captures (slip -> stick by the stated
    rule), liftoffs and the sensed stance switches. The exact Jacobian against central
    differences and against the saltation product, the map against the simulation. Measured
    (Dec 2026, mu = 1.5): FD 7.9e-7, saltation 8.1e-11, map vs simulation 5.6e-9; ~10 minutes
    (building the 25 modes' integrators is most of it)."""
    from robots.minitaur.hybrid import ROBOT_INTEGRATOR
    from stability.floquet import finite_difference_jacobian, relative_error, saltation_jacobian
    from stability.orbit import first_return, simulated_map
    from stability.poincare import poincare_map
    model = get_model("minitaur", contact="coulomb")
    params = model.resolve({**SETTINGS, "friction": 1.5})
    p = model.vector(params)
    z = model.start_point(params).copy()
    names = model.section.coordinate_names
    z[names.index("tilt_x")] += 0.02
    z[names.index("tilt_y")] += 0.015
    z[names.index("z")] += 0.005
    traj = first_return(model.system, model.section, z, p, t_max=2.0, max_events=80)
    assert not any(e.simultaneous for e in traj.events)
    kinds = {e.guard.split(" ")[0].split("_")[0] for e in traj.events}
    print(sorted(kinds), sum("slip0" in e.mode for e in traj.events), "events in slip0 modes")
    assert {"touchdown", "slip", "stick", "liftoff", "stance", "swing"} <= kinds
    pmap = poincare_map(model.system, model.section, traj.sequence(), integrator_options=ROBOT_INTEGRATOR)
    T = traj.durations()
    value = pmap.with_jacobian(z, p, T)
    z_sim, _ = simulated_map(model.system, model.section, z, p, t_max=2.0, max_events=80)
    assert np.abs(value.z_next - z_sim).max() < 1e-7
    assert relative_error(value.jacobian, finite_difference_jacobian(pmap, z, p, T, 1e-6)) < 5e-6
    assert relative_error(value.jacobian, saltation_jacobian(pmap, z, p, T)) < 1e-8


def test_a_toe_sliding_from_rest_beside_sliding_toes_needs_no_impulse():
    """A stored state (``data/coulomb_slowed_slides.json``: the mu = 3 orbit pushed 0.94 N s
    backwards, at RB's touchdown): the impact makes LB slide from rest while LF and RB slide on.
    Outcome: LB slides from rest (slip0), LF and RB slip. Checked: after the reset LB is at rest
    and LF, RB slide faster than the capture speed (their capture guards start on their
    non-firing side), every toe on the ground (Pinocchio's toe velocities); the impact
    dissipates; the outcome mode's forces are the NumPy force level's at the reset state. Until
    Dec 22 2026 LB got an onset kick to 2 mm/s, which left LF and RB at 0.12 and 0.46 mm/s, made
    RB slide from rest too, and the coupled kick LB+RB would have changed the kinetic energy by
    10.5 mJ through the rear toes' nearly redundant sideways rows: a named failure."""
    import json
    from pathlib import Path

    data = json.loads((Path(__file__).parent / "data" / "coulomb_slowed_slides.json").read_text())
    model = get_model("minitaur", contact="coulomb")
    params = model.resolve(data["parameters"])
    p, x = model.vector(params), np.array(data["x"])
    h = hybrid_of(model).robot
    event = next(g for g in model.system.modes[data["mode"]].guards if g.name == data["guard"])
    impl = event.choose.__self__
    name = event.choose(x, p)
    assert name == "touchdown_RB [LF=slide,LB=slide0,RB=slide] -> LF:slip+LB:slip0+RB:slip/LF+RB onset LB"
    after = coulomb._numeric_reset(h, ("branch", impl.mode, name), impl.branch(name).reset)(x, p)
    u = pinocchio_toe_velocities(h, after, ("LF", "LB", "RB"))
    assert np.abs(u["LB"]).max() < 1e-9
    assert min(np.hypot(*u[leg][:2]) for leg in ("LF", "RB")) > coulomb.STICK_SPEED
    assert max(abs(u[leg][2]) for leg in ("LF", "LB", "RB")) < 1e-9      # every toe on the ground
    assert kinetic_energy(h, after) < kinetic_energy(h, x)
    assert_slides_from_rest_as_the_force_level_says(h, after, p, name, ["LF", "LB", "RB"])


def test_nearly_coincident_front_toes_have_one_motion():
    """A stored state (``data/coulomb_front_pair.json``: the quadrupedal fore-aft gait at mu =
    0.8, S = 3 mm, RF's touchdown in the first hop): RF lands while LF sticks, the impact leaves
    LF at zero normal speed, and the force level over LF and RF finds both sticking. The two
    front toes are 0.22 um apart in the sagittal projection, so their sideways rows are
    redundant to within the Delassus matrix's smallest singular value 1.2e-13 (of 18): the rank
    cut counts that direction as redundant, and the force level must then have one motion
    (until Dec 22 2026 the continuum test, at 1e-8 relative where such a direction moves the
    motion by ~sqrt(1.2e-13 / 18) ~ 1e-7, called it a continuum, and the run stopped on "1
    distinct consistent accelerations that the stick preference does not decide"). Checked:
    the outcome, both toes at rest after the reset (Pinocchio's toe velocities), no toe pulled
    and both inside their cones."""
    import json
    from pathlib import Path

    data = json.loads((Path(__file__).parent / "data" / "coulomb_front_pair.json").read_text())
    model = get_model("minitaur", gait=data["gait"], contact="coulomb")
    params = model.resolve(data["parameters"])
    p, x = model.vector(params), np.array(data["x"])
    h = hybrid_of(model).robot
    event = next(g for g in model.system.modes[data["mode"]].guards if g.name == data["guard"])
    name = event.choose(x, p)
    assert name == "touchdown_RF [LF=leave,RF=stick] -> LF:stick+RF:stick/swing"
    impl = event.choose.__self__
    after = coulomb._numeric_reset(h, ("branch", impl.mode, name), impl.branch(name).reset)(x, p)
    for leg, u in pinocchio_toe_velocities(h, after, ("LF", "RF")).items():
        assert np.abs(u).max() < 1e-9, leg
    labels, stance = coulomb.mode_labels(name.split(" -> ")[1])
    assert coulomb._violations(h, after, p, labels, stance) == []


def test_toes_leaving_with_zero_acceleration_are_seen_rising():
    """A stored state (``data/coulomb_front_pair_liftoff.json``: the quadrupedal fore-aft gait at
    mu = 0.8, just after RF's liftoff in the first hop): the front pair LF, RF, both slipping,
    lost their normal forces together and left at z = 0 with zero velocity and zero free
    acceleration (to round-off), so they rise by their jerk alone. Until Dec 22 2026 the
    touchdown guard's lift-off margin had a plain max(z'', 0), of zero slope there: the guards'
    rates were round-off, and LF and RF fired zero-impulse touchdowns in turn for ever at that
    instant (the run stopped on TooManyEvents). Checked: both touchdown guards start on zero and
    rising; the flight from there has no touchdown (the controller's swing switches come first,
    at +0.9 ms); the front toes are then above the ground and rising (Pinocchio's kinematics)."""
    import json
    from pathlib import Path

    data = json.loads((Path(__file__).parent / "data" / "coulomb_front_pair_liftoff.json").read_text())
    model = get_model("minitaur", gait=data["gait"], contact="coulomb")
    params = model.resolve(data["parameters"])
    p, x = model.vector(params), np.array(data["x"])
    h = hybrid_of(model).robot
    from stability.system import numeric
    num = numeric(model.system)
    mode = model.system.modes[data["mode"]]
    f = num.vector_fields[data["mode"]](x, p)
    values = dict(zip([g.name for g in mode.guards], num.mode_guards[data["mode"]](x, p)))
    for leg in ("LF", "RF"):
        name = f"touchdown_{leg}"
        assert abs(values[name]) < 1e-9
        assert float(num.guard_gradients[(data["mode"], name)](x, p) @ f) > 1e-9
    traj = simulate(model.system, x, p, data["mode"], t_max=2e-3, max_events=10)
    assert traj.events and not any(e.guard.startswith("touchdown") for e in traj.events)
    assert traj.events[0].guard.startswith("swing_RF ") and traj.events[0].time > 5e-4   # t = 0 at the state
    end = traj.events[0].state_before
    data_pin = h.pin_model.createData()
    pin.forwardKinematics(h.pin_model, data_pin, end[:h.nq], end[h.nq:])
    pin.updateFramePlacements(h.pin_model, data_pin)
    for leg in ("LF", "RF"):
        fid = toe_frame_ids(h.pin_model, [leg])[0]
        assert data_pin.oMf[fid].translation[2] > 0.0, leg
        assert pin.getFrameVelocity(h.pin_model, data_pin, fid, pin.LOCAL_WORLD_ALIGNED).linear[2] > 0.0, leg


@pytest.mark.slow
def test_the_period_one_pronk_at_mu_3_on_the_default_threshold():
    """The README's stable period-1 orbit of the vertical gait on the rigid Coulomb ground at the
    default threshold S = 3 mm and mu = 3.0 (`tripedal fixed-point minitaur --set friction=3.0`
    finds it from the start pose in 16 Newton iterations; stored: ``data/coulomb_mu3_orbit.json``).
    Newton from the stored orbit point moved by 1e-6 in every coordinate. Measured Dec 22 2026:
    residual 7.5e-12; multipliers 0.24768 +- 0.63787i (|.| 0.68427), 0.11807 (pair), 0.0584;
    period 0.25836 s; a 25-hop simulation off the orbit decays by 0.24782 + 0.63788i a hop (an
    independent route: no Jacobian); central differences 8.2e-7, the saltation product 2.0e-6
    (2.1e-5 in this test's first run), map vs simulation 2.1e-9; admissible (normal forces >= 2.7 N, friction within the cone to
    2e-13), 29 contact events a hop. A wrong slip0 law, reset or event, or an unstable orbit,
    would fail. About 15 minutes on a loaded machine (its run: FD 4.2e-6, saltation 2.1e-5,
    multipliers 2.7e-5, residual 9.2e-12)."""
    import json
    from pathlib import Path

    from studies.jobs.orbit import find_orbit, orbit_report

    data = json.loads((Path(__file__).parent / "data" / "coulomb_mu3_orbit.json").read_text())
    model = get_model("minitaur", contact="coulomb")
    params = model.resolve(data["parameters"])
    z_star = np.array([data["z"][k] for k in model.section.coordinate_names])
    fp = find_orbit(model, params, guess=z_star + 1e-6, returns=1)
    assert fp.returns == 1 and fp.checks["residual"] < 1e-10
    assert np.abs(fp.z - z_star).max() < 1e-8
    lead = fp.multipliers[0].value
    assert abs(lead) == pytest.approx(0.68427, abs=5e-5) and abs(lead.imag) == pytest.approx(0.63787, abs=5e-5)
    assert abs(fp.multipliers[2].value) == pytest.approx(0.11807, abs=5e-5)
    decay = complex(fp.checks["decay"]["slowest_component_ratio_median_hops_1_15"])
    assert min(abs(decay - lead), abs(decay - lead.conjugate())) < 1e-3
    assert fp.checks["jacobian_fd_max_rel_err"] < 1e-5 and fp.checks["multipliers_fd_max_abs_diff"] < 1e-5
    # the saltation product integrates the variational equation with SciPy through the stiff
    # slip0 segments: 2.0e-6 from the command, 2.1e-5 from here (measured), hence 1e-4
    assert fp.checks["jacobian_saltation_max_rel_err"] < 1e-4
    assert fp.checks["multipliers_saltation_max_abs_diff"] < 1e-4
    assert fp.checks["map_vs_simulation_max_abs_err"] < 1e-7
    assert fp.period == pytest.approx(0.25836, abs=1e-5)
    print({k: fp.checks[k] for k in ("residual", "jacobian_fd_max_rel_err", "jacobian_saltation_max_rel_err",
                                     "multipliers_saltation_max_abs_diff", "map_vs_simulation_max_abs_err")})
    report = orbit_report(model, params, fp)
    contact = report["physics"]["contact"]
    assert contact["admissible"] and contact["min_normal_force_N"] > 1.0
    assert contact["max_friction_utilisation"] < 1 + 1e-9
