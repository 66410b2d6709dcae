"""Force-level contact set (robots.contact.force): closed forms and guards.

A box of mass m on one toe straight below its centre of mass, level, sliding with velocity
direction v_hat: lambda_n = m g, lambda_t = -mu m g v_hat (the toe's normal acceleration does
not depend on the angular acceleration for a toe below the centre of mass).
"""
import numpy as np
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
