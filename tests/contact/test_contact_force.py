"""Force-level contact set (robots.contact.force): closed forms and guards.

A box of mass m on one toe straight below its centre of mass, level, sliding with velocity
direction v_hat: lambda_n = m g, lambda_t = -mu m g v_hat (the toe's normal acceleration does
not depend on the angular acceleration for a toe below the centre of mass).
"""
import numpy as np
import pytest
import pinocchio as pin

from robots.contact import LEAVE, SLIDE, STICK, contact_forces
from robots.contact.pinocchio_terms import contact_terms
from test_contact_impact import box_on_toe

G0 = 9.81


def _box(offset=(0.0, 0.0, -0.05)):
    model, f = box_on_toe(offset)
    model.gravity = pin.Motion(np.array([0.0, 0.0, -G0]), np.zeros(3))
    q = pin.neutral(model)
    q[2] = 0.05
    return model, f, q


def test_sliding_box_closed_form():
    model, f, q = _box()
    v = np.array([0.3, -0.4, 0.0, 0.0, 0.0, 0.0])
    t = contact_terms(model, model.createData(), q, v, [f])
    r = contact_forces(t.M, t.h, np.zeros(6), t.J_n, t.J_t, t.drift_n, t.drift_t, v, 0.6)
    assert r.kind == "unique" and r.labels == (SLIDE,)
    np.testing.assert_allclose(r.lam_n, [3.0 * G0], rtol=1e-13)
    np.testing.assert_allclose(r.lam_t[0], -0.6 * 3.0 * G0 * np.array([0.6, -0.8]), rtol=1e-13)
    assert max(r.residuals.values()) < 1e-12


def test_sticking_box_guards_and_liftoff():
    model, f, q = _box()
    v = np.zeros(6)
    t = contact_terms(model, model.createData(), q, v, [f])
    push = np.array([5.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # a horizontal force on the trunk [N] (trunk frame = world here)
    r = contact_forces(t.M, t.h, push, t.J_n, t.J_t, t.drift_n, t.drift_t, v, 0.6)
    assert r.labels == (STICK,)
    # The box pivots about the toe: lambda_t = -F / (1 + m h^2 / I_yy), h = 0.05 m, I_yy = 0.05.
    lam_t = -5.0 / (1.0 + 3.0 * 0.05**2 / 0.05)
    np.testing.assert_allclose(r.lam_t[0], [lam_t, 0.0], atol=1e-12)
    np.testing.assert_allclose(r.stick_slip_guard, [0.36 * (3 * G0) ** 2 - lam_t**2], rtol=1e-12)
    np.testing.assert_allclose(r.liftoff_guard, [3 * G0], rtol=1e-12)
    # Past the cone: slip onset along the sticking force.
    r = contact_forces(t.M, t.h, 10 * push, t.J_n, t.J_t, t.drift_n, t.drift_t, v, 0.6)
    assert r.labels == (SLIDE,)
    np.testing.assert_allclose(r.lam_t[0], [-0.6 * 3 * G0, 0.0], atol=1e-12)
    # Pulled up harder than gravity: leaves.
    lift = np.array([0.0, 0.0, 40.0, 0.0, 0.0, 0.0])
    r = contact_forces(t.M, t.h, lift, t.J_n, t.J_t, t.drift_n, t.drift_t, v, 0.6)
    assert r.labels == (LEAVE,)


def test_stick_preference_picks_only_a_dominant_sticking_set():
    from types import SimpleNamespace as S

    from robots.contact._core import stick_preferred

    def sols(*labellings, continuum=False):
        return [S(labels=lab, continuum=continuum) for lab in labellings]

    # the robot's case: LB may stick or slide, LF sticks and RB slides in both
    assert stick_preferred(sols((STICK, SLIDE, SLIDE), (STICK, STICK, SLIDE))) == 1
    assert stick_preferred(sols((SLIDE, SLIDE), (STICK, SLIDE), (STICK, STICK))) == 2
    # not nested (one toe or the other sticks): undecided
    assert stick_preferred(sols((STICK, SLIDE), (SLIDE, STICK))) is None
    # the solutions differ in which toes stay (Painleve's contact-or-leave): undecided
    assert stick_preferred(sols((STICK, LEAVE), (STICK, SLIDE))) is None
    assert stick_preferred(sols((LEAVE,), (STICK,))) is None
    # a continuum of motions, or a single solution: nothing to pick
    assert stick_preferred(sols((STICK,), (SLIDE,), continuum=True)) is None
    assert stick_preferred(sols((STICK,))) is None


def test_a_toe_whose_stick_slip_guard_fired_slides_at_the_cone_boundary():
    """The sticking box pushed so that its sticking force lies exactly on the cone (mu =
    |lambda_t| / lambda_n): "stick" holds to the tolerance and the onset test (outside the cone)
    does not, so the force level alone keeps it sticking and the stick -> slip guard would fire
    again at once (measured on the robot: 840 identity events). With ``slide_only`` (the guard
    fired) the toe slides along its sticking force with the full friction, which at the boundary
    is the sticking force itself: the acceleration is continuous. Catches slide_only ignored, or
    the onset test applied to it."""
    model, f, q = _box()
    v = np.zeros(6)
    t = contact_terms(model, model.createData(), q, v, [f])
    push = np.array([5.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    stuck = contact_forces(t.M, t.h, push, t.J_n, t.J_t, t.drift_n, t.drift_t, v, 0.6)
    mu = float(np.hypot(*stuck.lam_t[0]) / stuck.lam_n[0])
    at_cone = contact_forces(t.M, t.h, push, t.J_n, t.J_t, t.drift_n, t.drift_t, v, mu)
    assert at_cone.labels == (STICK,)
    fired = contact_forces(t.M, t.h, push, t.J_n, t.J_t, t.drift_n, t.drift_t, v, mu, slide_only=(0,))
    assert fired.kind == "unique" and fired.labels == (SLIDE,)
    np.testing.assert_allclose(fired.lam_t[0], stuck.lam_t[0], rtol=1e-12)
    np.testing.assert_allclose(fired.a, stuck.a, rtol=1e-12, atol=1e-12)
    # well inside the cone the guard cannot have fired: sliding, the toe would accelerate against
    # its slip, and the pressed box cannot leave, so nothing is consistent (named, not picked)
    inside = contact_forces(t.M, t.h, push, t.J_n, t.J_t, t.drift_n, t.drift_t, v, 2 * mu, slide_only=(0,))
    assert inside.kind == "inconsistent"


def test_a_toe_sliding_by_its_own_law_slides_along_the_given_direction_at_any_speed():
    """``slide_directions``: a toe that slides by a law of its own (the slip-from-rest law of
    robots.minitaur.coulomb) slides along the given direction even at zero speed, where the
    plain rule would call it at rest and let it stick. The box at rest, pushed inside its cone:
    it would stick; given the direction (0.6, -0.8) it slides with lambda_n = m g and
    lambda_t = -mu m g (0.6, -0.8) (the closed form of the sliding box). Catches the direction
    ignored (stick, or the onset rule's direction) or its sign flipped."""
    model, f, q = _box()
    v = np.zeros(6)
    t = contact_terms(model, model.createData(), q, v, [f])
    push = np.array([5.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert contact_forces(t.M, t.h, push, t.J_n, t.J_t, t.drift_n, t.drift_t, v, 0.6).labels == (STICK,)
    r = contact_forces(t.M, t.h, push, t.J_n, t.J_t, t.drift_n, t.drift_t, v, 0.6,
                       slide_directions={0: np.array([0.6, -0.8]) * 2.0})
    assert r.kind == "unique" and r.labels == (SLIDE,)
    np.testing.assert_allclose(r.lam_n, [3.0 * G0], rtol=1e-13)
    np.testing.assert_allclose(r.lam_t[0], -0.6 * 3.0 * G0 * np.array([0.6, -0.8]), rtol=1e-13)


# -- closed forms on abstract contact problems (survivors of the contact mutation run, Dec 24 2026) --
#
# One toe whose contact rows (n, t_x, t_y) are the generalised velocities themselves (J = I), so
# the Delassus matrix G = J M^-1 J^T is M^-1, chosen; no bias and no torque (a_free = 0), and the
# drift c = (c_n, 0, 0) is the toe's free normal acceleration. Sliding along +x with friction
# lambda_x = -mu lambda_n, the normal acceleration is sigma_n = (G_nn - mu G_nx) lambda_n + c_n:
# with G_nx = 0.9 and mu > 1/0.9 its coefficient is negative (Painleve): a toe pulled off the ground
# (c_n > 0) may leave or slide with lambda_n = c_n / (mu G_nx - G_nn), and a toe pressed into it
# (c_n < 0) has no consistent state.

PAINLEVE_G = np.array([[1.0, 0.9, 0.0], [0.9, 1.0, 0.0], [0.0, 0.0, 1.0]])
J_N, J_T = np.eye(3)[:1], np.eye(3)[1:]


def _painleve(mu, c_n, v=(0.0, 1.0, 0.0), **kw):
    return contact_forces(np.linalg.inv(PAINLEVE_G), np.zeros(3), np.zeros(3), J_N, J_T, [c_n], [0.0, 0.0],
                          np.array(v), mu, **kw)


def test_a_toe_sliding_along_x_alone_obeys_the_closed_form():
    """Sliding purely along x (no y component: a speed computed from one tangential component
    would call it at rest) with mu = 0.5: lambda_n = 1 / (1 - 0.45), lambda_x = -0.5 lambda_n,
    a = G lambda; pulled off instead (c_n = +1) it leaves, with every residual exactly 0."""
    r = _painleve(0.5, -1.0)
    lam_n = 1.0 / 0.55
    assert r.kind == "unique" and r.labels == (SLIDE,)
    np.testing.assert_allclose(r.lam_n, [lam_n], rtol=1e-14)
    np.testing.assert_allclose(r.lam_t[0], [-0.5 * lam_n, 0.0], rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(r.a, PAINLEVE_G @ [lam_n, -0.5 * lam_n, 0.0], rtol=1e-13)
    np.testing.assert_allclose(r.solutions[0].slip_directions[0], [1.0, 0.0])
    assert set(r.residuals) == {"normal_complementarity", "negative_force", "penetration", "cone",
                                "stick_slip", "slide_direction"}
    assert max(r.residuals.values()) < 1e-14
    up = _painleve(0.5, 1.0)
    assert up.kind == "unique" and up.labels == (LEAVE,)
    np.testing.assert_array_equal(up.lam_n, [0.0])
    np.testing.assert_allclose(up.a, 0.0, atol=0.0)
    assert up.residuals == {k: 0.0 for k in r.residuals}   # sigma_n = +1: no penetration


def test_painleve_indeterminacy_and_inconsistency_are_named_not_picked():
    """mu = 2 (mu G_nx = 1.8 > G_nn): pulled off, two motions (leave; slide with lambda_n = 1.25)
    are both consistent: "non_unique", with both listed; pressed in, none: "inconsistent"."""
    r = _painleve(2.0, 1.0)
    assert r.kind == "non_unique" and r.a is None and r.labels is None
    assert sorted(s.labels for s in r.solutions) == [(LEAVE,), (SLIDE,)]
    slide = next(s for s in r.solutions if s.labels == (SLIDE,))
    np.testing.assert_allclose(slide.lam_n, [1.25], rtol=1e-14)
    np.testing.assert_allclose(slide.lam_t[0], [-2.5, 0.0], rtol=1e-14, atol=1e-15)
    leave = next(s for s in r.solutions if s.labels == (LEAVE,))
    np.testing.assert_allclose(leave.a, 0.0, atol=0.0)
    assert np.isnan(leave.slip_directions).all()    # a leaving toe has no slip direction, moving or not
    pressed = _painleve(2.0, -1.0)
    assert pressed.kind == "inconsistent" and pressed.solutions == []


def test_force_residuals_measure_each_violation_of_the_law():
    """``force_residuals`` as a checker, on states that break the law in known amounts (the
    Painleve toe, c_n = -1, mu = 0.5): each residual is its closed form."""
    from robots.contact._core import DelassusProblem, stack_rows
    from robots.contact.force import ForceSolution, force_residuals

    c = np.array([-1.0, 0.0, 0.0])
    problem = DelassusProblem(np.linalg.inv(PAINLEVE_G), stack_rows(J_N, J_T), c, np.array([0.5]))

    def residuals(labels, lam, s=(np.nan, np.nan)):
        lam = np.asarray(lam, dtype=float)
        sol = ForceSolution(labels=labels, a=np.zeros(3), lam_n=lam[:1], lam_t=lam[None, 1:],
                            slip_directions=np.array([s]), mu=problem.mu)
        return force_residuals(problem, sol, c)

    # sticking with lambda = (2, 3, 0): sigma = G lambda + c = (3.7, 4.8, 0); |lambda_t| - mu lambda_n = 2
    r = residuals((STICK,), [2.0, 3.0, 0.0])
    assert r["normal_complementarity"] == pytest.approx(2.0 * 3.7, rel=1e-14)
    assert r["cone"] == pytest.approx(2.0, rel=1e-14)
    assert r["stick_slip"] == pytest.approx(4.8, rel=1e-14)
    assert r["negative_force"] == 0.0 and r["penetration"] == 0.0 and r["slide_direction"] == 0.0
    # pulling (lambda_n = -1) while sliding along +x with no friction: sigma_n = -2
    r = residuals((SLIDE,), [-1.0, 0.0, 0.0], s=(1.0, 0.0))
    assert r["negative_force"] == 1.0 and r["penetration"] == pytest.approx(2.0, rel=1e-14)
    assert r["slide_direction"] == pytest.approx(0.5, rel=1e-14)       # |0 + 0.5 (-1) (1, 0)|
    assert r["normal_complementarity"] == pytest.approx(2.0, rel=1e-14)
    # leaving with a tangential force and no normal one: sigma = (-1 + 0.9, 1, 0)
    r = residuals((LEAVE,), [0.0, 1.0, 0.0])
    assert r["penetration"] == pytest.approx(0.1, rel=1e-12) and r["normal_complementarity"] == 0.0
    assert r["cone"] == 1.0


@pytest.mark.parametrize("mu", [0.0, 1.0])
def test_a_pushed_box_with_friction_zero_or_one(mu):
    """The box of ``test_sticking_box_guards_and_liftoff`` pushed with 20 N: with mu = 1 its
    sticking force (|lambda_t| = 20 / 1.15 = 17.4 N < m g = 29.4 N) lies in the cone: it sticks;
    frictionless, it slides with lambda = (m g, 0, 0) and accelerates at F / m."""
    model, f, q = _box()
    v = np.zeros(6)
    t = contact_terms(model, model.createData(), q, v, [f])
    push = np.array([20.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    r = contact_forces(t.M, t.h, push, t.J_n, t.J_t, t.drift_n, t.drift_t, v, mu)
    assert r.kind == "unique"
    if mu == 1.0:
        assert r.labels == (STICK,)
        np.testing.assert_allclose(r.lam_t[0], [-20.0 / (1.0 + 3.0 * 0.05**2 / 0.05), 0.0], atol=1e-12)
    else:
        assert r.labels == (SLIDE,)
        np.testing.assert_allclose(r.lam_t[0], [0.0, 0.0], atol=0.0)
        assert r.a[0] == pytest.approx(20.0 / 3.0, rel=1e-13)
    np.testing.assert_allclose(r.lam_n, [3.0 * G0], rtol=1e-13)


def test_coincident_toes_share_the_load_by_a_shift_in_the_null_space():
    """Two toes at one point (identical rows) under a point mass m = 2 kg pushed sideways with
    F = 0.3 m g, friction 0.1 and 1.0. The minimum-norm sticking forces split evenly and put toe
    0 outside its cone (0.15 m g > 0.1 x 0.5 m g); shifted within the forces' null space, both toes
    can stick (e.g. (0.5, 0.05) and (0.5, 0.25) m g). Holding still (a = 0) is one motion, whichever
    labelling carries it: toe 1 alone, both sticking (redundant), or toe 0 sliding beside a
    sticking toe 1. Without the shift the both-sticking labelling is lost. The other motion is
    the grazing leave that identical rows allow: toe 0 slides alone and toe 1 "leaves" at zero
    normal acceleration, a_x = (F - 0.1 m g) / m. Rigid Coulomb contact does not choose between
    them, so neither is picked."""
    m, F = 2.0, 0.3 * 2.0 * G0
    J = np.vstack([np.eye(3), np.eye(3)])
    r = contact_forces(m * np.eye(3), np.array([0.0, 0.0, m * G0]), np.array([F, 0.0, 0.0]),
                       J[[2, 5]], J[[0, 1, 3, 4]], np.zeros(2), np.zeros(4), np.zeros(3), [0.1, 1.0])
    assert r.kind == "non_unique" and len(r.solutions) == 2
    still = next(s for s in r.solutions if s.labels == (LEAVE, STICK))
    np.testing.assert_allclose(still.a, 0.0, atol=1e-12)
    np.testing.assert_allclose(still.lam_n, [0.0, m * G0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(still.lam_t, [[0.0, 0.0], [-F, 0.0]], rtol=1e-12, atol=1e-12)
    assert set(still.equivalent_labels) == {(LEAVE, STICK), (STICK, STICK), (SLIDE, STICK)}
    assert still.redundant and not still.continuum
    glide = next(s for s in r.solutions if s.labels == (SLIDE, LEAVE))
    np.testing.assert_allclose(glide.a, [(F - 0.1 * m * G0) / m, 0.0, 0.0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(glide.lam_n, [m * G0, 0.0], rtol=1e-12)


def test_coincident_toes_that_cannot_hold_the_push_both_slide():
    """The point mass on two coincident toes pushed with F = 0.3 m g, both with mu = 0.1: the
    cones together hold at most 0.1 m g, so no force distribution lets either toe stick (the
    both-sticking labelling is redundant, and no null-space shift meets its cones). The toes
    slide along the push: a_x = (F - 0.1 m g) / m, lambda_n summing to m g, a unique motion."""
    m, F = 2.0, 0.3 * 2.0 * G0
    J = np.vstack([np.eye(3), np.eye(3)])
    r = contact_forces(m * np.eye(3), np.array([0.0, 0.0, m * G0]), np.array([F, 0.0, 0.0]),
                       J[[2, 5]], J[[0, 1, 3, 4]], np.zeros(2), np.zeros(4), np.zeros(3), [0.1, 0.1])
    assert all(STICK not in s.labels for s in r.solutions)
    assert len(r.solutions) == 1, [s.equivalent_labels for s in r.solutions]
    s = r.solutions[0]
    np.testing.assert_allclose(s.a, [(F - 0.1 * m * G0) / m, 0.0, 0.0], rtol=1e-12, atol=1e-12)
    assert s.lam_n.sum() == pytest.approx(m * G0, rel=1e-12)
    np.testing.assert_allclose(s.lam_t.sum(axis=0), [-0.1 * m * G0, 0.0], rtol=1e-12, atol=1e-12)


def test_a_toe_with_a_given_direction_beside_a_toe_sliding_by_its_speed():
    """Two independent toes (G = I): toe 0 at rest slides along its given direction (0, -1), toe
    1 slides along its velocity (+y); both pressed with c_n = -1, mu = 0.4: lambda_n = 1 each,
    lambda_t = -0.4 x each direction."""
    J = np.eye(6)
    r = contact_forces(np.eye(6), np.zeros(6), np.zeros(6), J[[0, 3]], J[[1, 2, 4, 5]], [-1.0, -1.0],
                       np.zeros(4), np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.7]), 0.4,
                       slide_directions={0: np.array([0.0, -3.0])})
    assert r.kind == "unique" and r.labels == (SLIDE, SLIDE)
    np.testing.assert_allclose(r.lam_n, [1.0, 1.0], rtol=1e-14)
    np.testing.assert_allclose(r.lam_t, [[0.0, 0.4], [0.0, -0.4]], atol=1e-15)


def test_the_label_vocabulary_is_the_public_one():
    """The labels are written to trajectory CSVs and JSON reports and read back by name."""
    from robots.contact._core import LABELS
    assert (LEAVE, STICK, SLIDE) == LABELS == ("leave", "stick", "slide")


@pytest.mark.parametrize("mu, needle", [(-0.1, "friction coefficients"), (np.nan, "friction coefficients"),
                                        ([0.5, -1.0], "friction coefficients")])
def test_a_bad_friction_coefficient_is_named(mu, needle):
    J = np.eye(6)
    with pytest.raises(ValueError, match=needle):
        contact_forces(np.eye(6), np.zeros(6), np.zeros(6), J[[0, 3]], J[[1, 2, 4, 5]], [-1.0, -1.0],
                       np.zeros(4), np.zeros(6), mu)


def test_bad_shapes_name_the_expected_ones():
    J = np.eye(6)
    with pytest.raises(ValueError, match=r"J_t has shape \(3, 6\); expected \(2k, nv\) = \(4, 6\)"):
        contact_forces(np.eye(6), np.zeros(6), np.zeros(6), J[[0, 3]], J[[1, 2, 4]], [-1.0, -1.0],
                       np.zeros(4), np.zeros(6), 0.5)
    with pytest.raises(ValueError, match="tangential vector of size 3; expected 2k = 4"):
        contact_forces(np.eye(6), np.zeros(6), np.zeros(6), J[[0, 3]], J[[1, 2, 4, 5]], [-1.0, -1.0],
                       np.zeros(3), np.zeros(6), 0.5)


def test_at_painleves_critical_friction_sliding_admits_a_continuum_of_forces():
    """G_nx = 0.5, mu = 2: sigma_n = (1 - mu G_nx) lambda_n + c_n has a zero coefficient exactly.
    Pulled off (c_n = 0), sliding holds with any lambda_n >= 0, a continuum of motions beside the
    leave: named, not picked. Pressed in (c_n = -1), no lambda_n meets it: inconsistent."""
    G = np.array([[1.0, 0.5, 0.0], [0.5, 1.0, 0.0], [0.0, 0.0, 1.0]])

    def solve(c_n):
        return contact_forces(np.linalg.inv(G), np.zeros(3), np.zeros(3), J_N, J_T, [c_n], [0.0, 0.0],
                              np.array([0.0, 1.0, 0.0]), 2.0)

    r = solve(0.0)
    assert r.kind == "non_unique" and r.a is None
    assert any(s.continuum for s in r.solutions)
    assert all(np.all(np.isfinite(s.lam_n)) for s in r.solutions)
    assert solve(-1.0).kind == "inconsistent"


# -- units: the contact set does not depend on the unit of mass --
#
# Measuring mass in another unit (kg -> kg / s) multiplies M, h and tau by s and leaves a_free,
# c and the accelerations as they were; the Delassus matrix G = J M^-1 J^T becomes G / s and every
# force s lambda. So the labels, the accelerations and lambda / s may not change. This catches a
# tolerance or a rank cut that is absolute where it should be relative to the problem's size
# (e.g. ``_RCOND / S[0]`` for ``_RCOND * S[0]``, ``tol / f_scale`` for ``tol * f_scale``): at
# s = 1e9 the Delassus matrix is of size 1e-9, at s = 1e-9 of size 1e9.

def _unit_cases():
    model, f, q = _box()
    t = contact_terms(model, model.createData(), q, np.zeros(6), [f])
    moving = contact_terms(model, model.createData(), q, np.array([0.3, -0.4, 0.0, 0.0, 0.0, 0.0]), [f])
    push = np.array([5.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    box = lambda tt, tau, v, mu, **kw: (tt.M, tt.h, tau, tt.J_n, tt.J_t, tt.drift_n, tt.drift_t, v, mu, kw)  # noqa: E731
    m, F = 2.0, 0.3 * 2.0 * G0
    J2 = np.vstack([np.eye(3), np.eye(3)])
    J6 = np.eye(6)
    pain = lambda G, c_n, mu: (np.linalg.inv(G), np.zeros(3), np.zeros(3), J_N, J_T, [c_n], [0.0, 0.0],  # noqa: E731
                               np.array([0.0, 1.0, 0.0]), mu, {})
    return {
        "box sliding": box(moving, np.zeros(6), np.array([0.3, -0.4, 0.0, 0.0, 0.0, 0.0]), 0.6),
        "box sticking": box(t, push, np.zeros(6), 0.6),
        "box slip onset": box(t, 10 * push, np.zeros(6), 0.6),
        "box lifted": box(t, np.array([0.0, 0.0, 40.0, 0.0, 0.0, 0.0]), np.zeros(6), 0.6),
        "box at the cone, guard fired": box(t, push, np.zeros(6), 0.34 / 0.345 * 0.5, slide_only=(0,)),
        "box given a direction": box(t, push, np.zeros(6), 0.6, slide_directions={0: np.array([0.6, -0.8])}),
        "coincident toes (redundant)": (m * np.eye(3), np.array([0.0, 0.0, m * G0]), np.array([F, 0.0, 0.0]),
                                        J2[[2, 5]], J2[[0, 1, 3, 4]], np.zeros(2), np.zeros(4), np.zeros(3),
                                        [0.1, 1.0], {}),
        "two toes, given and sliding": (np.eye(6), np.zeros(6), np.zeros(6), J6[[0, 3]], J6[[1, 2, 4, 5]],
                                        [-1.0, -1.0], np.zeros(4), np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.7]), 0.4,
                                        {"slide_directions": {0: np.array([0.0, -3.0])}}),
        "Painleve, sliding along x": pain(PAINLEVE_G, -1.0, 0.5),
        "Painleve, two motions": pain(PAINLEVE_G, 1.0, 2.0),
        "Painleve, inconsistent": pain(PAINLEVE_G, -1.0, 2.0),
        "Painleve, a continuum": pain(np.array([[1.0, 0.5, 0.0], [0.5, 1.0, 0.0], [0.0, 0.0, 1.0]]), 0.0, 2.0),
    }


def _summary(r, s):
    """What may not depend on the unit of mass: kinds, labels, accelerations, forces / s."""
    def one(x):
        return (x.labels, sorted(x.equivalent_labels), x.redundant, x.continuum)
    out = {"kind": r.kind, "labels": r.labels, "solutions": sorted((one(x) for x in r.solutions), key=str)}
    if r.kind == "unique":
        out["a"], out["lam_n"], out["lam_t"] = r.a, r.lam_n / s, r.lam_t / s
    return out


@pytest.mark.parametrize("case", list(_unit_cases()))
@pytest.mark.parametrize("s", [1e-9, 1e9])
def test_the_contact_set_does_not_depend_on_the_unit_of_mass(case, s):
    M, h, tau, J_n, J_t, d_n, d_t, v, mu, kw = _unit_cases()[case]
    ref = _summary(contact_forces(M, h, tau, J_n, J_t, d_n, d_t, v, mu, **kw), 1.0)
    got = _summary(contact_forces(s * M, s * np.asarray(h), s * np.asarray(tau), J_n, J_t, d_n, d_t, v, mu, **kw), s)
    assert got["kind"] == ref["kind"] and got["labels"] == ref["labels"]
    assert got["solutions"] == ref["solutions"]
    for key in ("a", "lam_n", "lam_t"):
        if key in ref:
            scale = max(float(np.max(np.abs(ref[key]))), 1.0)
            np.testing.assert_allclose(got[key], ref[key], rtol=1e-9, atol=1e-9 * scale, err_msg=key)


def test_a_sliding_toe_without_friction_limit_is_named_alone():
    """mu = inf on both toes, toe 1 sliding: the error names toe 1, not every no-slip toe."""
    J = np.eye(6)
    with pytest.raises(ValueError, match=r"toes \[1\] slide"):
        contact_forces(np.eye(6), np.zeros(6), np.zeros(6), J[[0, 3]], J[[1, 2, 4, 5]], [-1.0, -1.0],
                       np.zeros(4), np.array([0.0, 0.0, 0.0, 0.0, 0.7, 0.0]), np.inf)


# -- the building blocks of robots.contact._core, by hand --

def test_the_smooth_cone_margin_is_its_formula_and_the_normal_value_without_a_friction_limit():
    """mu lambda_n - sqrt(|lambda_t|^2 + eps^2) + eps with eps = 1e-9 scale: at scale 2e9 (eps =
    2) the smoothing is visible: lambda = (10, 3, 4), mu 0.8 gives 8 - sqrt(29) + 2; with no
    tangential part exactly mu lambda_n; mu = inf gives lambda_n, whatever lambda_t."""
    from robots.contact._core import smooth_cone_margin

    lam = np.array([[10.0, 3.0, 4.0], [10.0, 0.0, 0.0], [7.0, 3.0, 4.0]])
    m = smooth_cone_margin(lam, np.array([0.8, 0.8, np.inf]), 2e9)
    np.testing.assert_allclose(m, [8.0 - np.sqrt(29.0) + 2.0, 8.0, 7.0], rtol=1e-15)
    # at scale 1, eps^2 is below rounding and the margin is the plain one + eps
    np.testing.assert_allclose(smooth_cone_margin(lam[:1], np.array([0.8]), 1.0), [3.0 + 1e-9], rtol=1e-15)


@pytest.mark.parametrize("labels, lam, sigma, mu, holds", [
    ((LEAVE,), [0.0, 0.0, 0.0], [-2e-9, 0.0, 0.0], [0.5], False),      # a leaving toe penetrating
    ((LEAVE,), [0.0, 0.0, 0.0], [-0.5e-9, 0.0, 0.0], [0.5], True),     # within the rate tolerance
    ((SLIDE,), [-2e-9, 0.0, 0.0], [0.0, 0.0, 0.0], [0.5], False),      # a pulling toe
    ((STICK,), [1.0, 0.3, 0.4], [0.0, 0.0, 0.0], [0.5], True),         # on the cone
    ((STICK,), [1.0, 0.3, 0.4 + 2e-9], [0.0, 0.0, 0.0], [0.5], False),  # just outside it
    ((STICK,), [0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [np.inf], False),     # no-slip friction without a normal force, along x
    ((STICK,), [0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [np.inf], False),     # ... along y
    ((STICK,), [1.0, 5.0, 0.0], [0.0, 0.0, 0.0], [np.inf], True),      # no-slip friction with one
    # exactly at each tolerance the condition still holds ("to the tolerance" is inclusive)
    ((LEAVE,), [0.0, 0.0, 0.0], [-1e-9, 0.0, 0.0], [0.5], True),
    ((SLIDE,), [-1e-9, 0.0, 0.0], [0.0, 0.0, 0.0], [0.5], True),
    ((STICK,), [1.0, 0.5 * 1.0 + 1e-9, 0.0], [0.0, 0.0, 0.0], [0.5], True),
    ((STICK,), [0.0, 1e-9, 0.0], [0.0, 0.0, 0.0], [np.inf], True),     # tangential part at the tolerance
    ((STICK,), [1e-9, 1.0, 0.0], [0.0, 0.0, 0.0], [np.inf], False),    # normal part at the tolerance: none
])
def test_labels_hold_checks_sign_and_cone_to_the_tolerance(labels, lam, sigma, mu, holds):
    from robots.contact._core import labels_hold

    assert labels_hold(labels, np.array([lam]), np.array([sigma]), np.array(mu), 1e-9, 1e-9) is holds


def test_the_null_space_shift_keeps_the_motion_and_the_equations_and_meets_every_margin():
    """The coincident toes of ``test_coincident_toes_share_the_load_by_a_shift_in_the_null_space``,
    both sticking: the minimum-norm forces split evenly and leave toe 0's cone; the shift keeps
    dv and sigma = G lambda + c = 0 (both toes at rest), stays "redundant", and puts every margin
    (normal forces, smooth cone margins) at >= 0. A shift bounded far below the needed size finds
    none."""
    from robots.contact._core import DelassusProblem, smooth_cone_margin, stack_rows

    m, F = 2.0, 0.3 * 2.0 * G0
    J = np.vstack([np.eye(3), np.eye(3)])
    Jn, Jt = J[[2, 5]], J[[0, 1, 3, 4]]
    M = m * np.eye(3)
    a_free = np.linalg.solve(M, np.array([F, 0.0, -m * G0]))
    Jall = stack_rows(Jn, Jt)
    mu = np.array([0.1, 1.0])
    problem = DelassusProblem(M, Jall, Jall @ a_free, mu)
    sol = problem.solve((STICK, STICK), (None, None))
    assert sol.redundant and not sol.continuum
    scale = m * G0

    def margins(lam):
        return np.concatenate([lam[:, 0], smooth_cone_margin(lam, mu, scale)])

    assert margins(sol.lam).min() < 0            # toe 0 outside its cone
    shifted = problem.shift_in_null_space(sol, margins, scale)
    assert shifted is not None and shifted.redundant and shifted.labels == (STICK, STICK)
    assert margins(shifted.lam).min() >= 0
    np.testing.assert_allclose(shifted.dv, sol.dv, atol=1e-12 * np.abs(a_free).max())
    np.testing.assert_allclose(shifted.sigma, 0.0, atol=1e-12 * G0)
    np.testing.assert_allclose(shifted.lam.sum(axis=0), [m * G0, -F, 0.0], rtol=1e-12, atol=1e-12)
    assert problem.shift_in_null_space(sol, margins, scale, bound=1e-6) is None


@pytest.mark.parametrize("case", list(_unit_cases()))
@pytest.mark.parametrize("s", [1e-6, 1e6])
def test_the_contact_set_does_not_depend_on_the_unit_of_time(case, s):
    """Time in another unit (seconds -> seconds * T, s = 1 / T^2): velocities times sqrt(s), and
    accelerations, the bias h (gravity, Coriolis), the torques and the drifts J-dot v times s; M
    stays. Then the labels stay and a and lambda become s a and s lambda. Catches a tolerance on
    accelerations that is absolute where it should be relative (e.g. ``tol / max(c_scale, ...)``
    for ``tol * max(...)``). Sliding speeds stay far above slip_speed_tol (1e-9 m/s)."""
    M, h, tau, J_n, J_t, d_n, d_t, v, mu, kw = _unit_cases()[case]
    ref = contact_forces(M, h, tau, J_n, J_t, d_n, d_t, v, mu, **kw)
    got = contact_forces(M, s * np.asarray(h), s * np.asarray(tau), J_n, J_t, s * np.asarray(d_n), s * np.asarray(d_t),
                         np.sqrt(s) * np.asarray(v), mu, **kw)
    r, g = _summary(ref, 1.0), _summary(got, s)
    assert g["kind"] == r["kind"] and g["labels"] == r["labels"] and g["solutions"] == r["solutions"]
    if ref.kind == "unique":
        for key, x, y in (("a", ref.a, got.a / s), ("lam_n", ref.lam_n, got.lam_n / s), ("lam_t", ref.lam_t, got.lam_t / s)):
            scale = max(float(np.max(np.abs(x))), 1.0)
            np.testing.assert_allclose(y, x, rtol=1e-9, atol=1e-9 * scale, err_msg=key)
