"""Touchdown impact (robots.contact.impact): closed forms, energy, Gauss-Moreau QP, pinned limit.

Tolerances: the enumeration solves small linear systems exactly, so residuals are round-off
(< 1e-12 in the units of the quantities: N s, m/s, J). The SLSQP primal QP is an iterative
solver run at ftol 1e-15: agreement 1e-6 m/s (measured 5e-7); the NNLS dual (Lawson-Hanson active set, exact)
agrees to 1e-11 m/s. pin.impulseDynamics with 1e-14 tolerances: 1e-10 m/s.
"""
import numpy as np
import pinocchio as pin
import pytest
import scipy.optimize as so

from contact_states import LEGS, impose_toe_velocities, robot, standing_configuration
from robots.contact import LEAVE, SLIDE, STICK, touchdown_impact
from robots.contact.pinocchio_terms import contact_terms

N_STATES = 12
TOUCHDOWN = {(0, 2): -1.0, (1, 2): 0.0, (2, 2): 0.0, (1, 0): 0.0, (1, 1): 0.0, (2, 0): 0.0, (2, 1): 0.0}


@pytest.fixture(scope="module")
def touchdowns():
    """Random touchdowns of LF with LB and RB already down, at rest (stick) or sliding."""
    model, fids = robot()
    data = model.createData()
    rng = np.random.default_rng(7)
    out = []
    for n in range(N_STATES):
        q = standing_configuration(model, fids, rng)
        targets = dict(TOUCHDOWN)
        if n % 3 == 1:  # the rear toes slide fore-aft
            targets[(1, 0)], targets[(2, 0)] = rng.normal(0, 0.2, 2)
        if n % 3 == 2:  # RB separating
            targets[(2, 2)] = 0.05
        v = impose_toe_velocities(model, fids, q, rng.normal(0, 0.5, model.nv), targets)
        out.append((q, v, contact_terms(model, data, q, v, fids)))
    return model, fids, out


def point_mass():
    return 2.0 * np.eye(3), np.array([[0.0, 0.0, 1.0]]), np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


@pytest.mark.parametrize("rule", ["pre", "post"])
def test_point_mass_closed_form(rule):
    M, Jn, Jt = point_mass()
    # Sliding through: P_n = m |v_n|, P_t = -mu P_n v_t/|v_t|.
    r = touchdown_impact(M, Jn, Jt, np.array([1.0, 0.5, -2.0]), 0.5, slip_rule=rule)
    assert r.kind == "unique" and r.labels == (SLIDE,)
    vt = np.array([1.0, 0.5])
    np.testing.assert_allclose(r.P_n, [4.0], atol=1e-14)
    np.testing.assert_allclose(r.P_t[0], -0.5 * 4.0 * vt / np.linalg.norm(vt), atol=1e-14)
    np.testing.assert_allclose(r.v_plus[:2], vt * (1 - 0.5 * 4.0 / 2.0 / np.linalg.norm(vt)), atol=1e-14)
    # Slow slip: stopped inside the cone.
    r = touchdown_impact(M, Jn, Jt, np.array([0.1, 0.05, -2.0]), 0.5, slip_rule=rule)
    assert r.labels == (STICK,)
    np.testing.assert_allclose(r.v_plus, 0.0, atol=1e-14)
    np.testing.assert_allclose(r.P_t[0], [-0.2, -0.1], atol=1e-14)
    # a toe that sticks (or leaves, below) has no slip direction: NaN, not its pre-impact heading
    assert np.isnan(r.solutions[0].slip_directions).all()
    # Moving up: leaves with no impulse.
    r = touchdown_impact(M, Jn, Jt, np.array([0.1, 0.05, 0.3]), 0.5, slip_rule=rule)
    assert r.labels == (LEAVE,) and np.all(r.P_n == 0)
    assert np.isnan(r.solutions[0].slip_directions).all()
    # Frictionless, straight down: stops with no tangential impulse (no slip angle to solve for).
    r = touchdown_impact(M, Jn, Jt, np.array([0.0, 0.0, -2.0]), 0.0, slip_rule=rule)
    assert r.kind == "unique" and r.labels == (SLIDE,)
    np.testing.assert_allclose(r.v_plus, 0.0, atol=1e-14)
    np.testing.assert_allclose(r.P_n, [4.0], atol=1e-14)
    np.testing.assert_allclose(r.P_t, 0.0, atol=1e-14)


def box_on_toe(offset=(0.15, 0.0, -0.05)):
    """A free rigid box (Pinocchio free flyer) and its toe at ``offset`` from the centre of mass."""
    model = pin.Model()
    j = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "box")
    model.appendBodyToJoint(j, pin.Inertia(3.0, np.zeros(3), np.diag([0.02, 0.05, 0.06])), pin.SE3.Identity())
    f = model.addFrame(pin.Frame("toe", j, 0, pin.SE3(np.eye(3), np.array(offset)), pin.FrameType.OP_FRAME))
    return model, f


def test_zero_tangential_velocity_rule():
    """Toe at zero tangential speed whose sticking impulse is outside the cone: slides along it."""
    model, f = box_on_toe()
    q = pin.neutral(model)
    v = np.array([0.0, 0.0, -1.0, 0.0, 0.0, 0.0])
    t = contact_terms(model, model.createData(), q, v, [f])
    stuck = touchdown_impact(t.M, t.J_n, t.J_t, v, np.inf)
    ratio = np.linalg.norm(stuck.P_t[0]) / stuck.P_n[0]
    assert ratio > 0.1  # the sticking impulse has a tangential part
    r = touchdown_impact(t.M, t.J_n, t.J_t, v, 0.5 * ratio)
    assert r.kind == "unique" and r.labels == (SLIDE,)
    s = r.solutions[0].slip_directions[0]
    np.testing.assert_allclose(s, -stuck.P_t[0] / np.linalg.norm(stuck.P_t[0]), atol=1e-12)
    assert max(r.residuals.values()) < 1e-12
    # Inside the cone it sticks.
    assert touchdown_impact(t.M, t.J_n, t.J_t, v, 2.0 * ratio).labels == (STICK,)
    # The law is homogeneous of degree 1 in v-: at a twentieth of the speed (impulses ~0.1 N s,
    # below 1, where a cone test mu / P_n instead of mu P_n would differ) the labels and
    # direction are the same and the impulses a twentieth.
    slow = touchdown_impact(t.M, t.J_n, t.J_t, 0.05 * v, 0.5 * ratio)
    assert slow.P_n[0] < 1.0 and slow.kind == "unique" and slow.labels == (SLIDE,)
    np.testing.assert_allclose(slow.solutions[0].slip_directions[0], s, atol=1e-12)
    np.testing.assert_allclose(slow.P_n, 0.05 * r.P_n, rtol=1e-12)
    np.testing.assert_allclose(slow.v_plus, 0.05 * r.v_plus, atol=1e-13)


def test_a_mostly_tangential_sticking_impulse_slides_below_its_ratio():
    """A toe far out on a long lever (0.5 m out, 0.1 m down): stopping it at touchdown takes a
    tangential impulse 1.875 x the normal one. At mu = 0.75 x that ratio (> 1) it slides along the
    sticking impulse with |P_t| = mu P_n; the cone test compares |P_t| with mu P_n, whatever the
    size of a tangential component (a test against mu P_t,x would call it inside)."""
    model, f = box_on_toe((-0.5, 0.0, -0.1))
    q = pin.neutral(model)
    v = np.array([0.0, 0.0, -1.0, 0.0, 0.0, 0.0])
    t = contact_terms(model, model.createData(), q, v, [f])
    stuck = touchdown_impact(t.M, t.J_n, t.J_t, v, np.inf)
    ratio = np.linalg.norm(stuck.P_t[0]) / stuck.P_n[0]
    assert ratio == pytest.approx(1.875, rel=1e-9) and stuck.P_t[0][0] > 0
    mu = 0.75 * ratio
    r = touchdown_impact(t.M, t.J_n, t.J_t, v, mu)
    assert r.kind == "unique" and r.labels == (SLIDE,)
    np.testing.assert_allclose(r.solutions[0].slip_directions[0], -stuck.P_t[0] / np.linalg.norm(stuck.P_t[0]),
                               atol=1e-12)
    assert np.linalg.norm(r.P_t[0]) == pytest.approx(mu * r.P_n[0], rel=1e-12)
    assert max(r.residuals.values()) < 1e-12


@pytest.mark.parametrize("rule", ["pre", "post"])
@pytest.mark.parametrize("mu", [0.0, 0.3, 0.8, 1.5, np.inf])
def test_energy_and_residuals_on_the_robot(touchdowns, mu, rule):
    _, _, states = touchdowns
    kinds = []
    for _, v, t in states:
        r = touchdown_impact(t.M, t.J_n, t.J_t, v, mu, slip_rule=rule)
        kinds.append(r.kind)
        if r.kind == "none":
            continue
        for sol in r.solutions:
            assert sol.kinetic_energy <= r.kinetic_energy_before * (1 + 1e-12)
        res = r.residuals
        assert res["energy_gain"] < 1e-12
        assert max(v for k, v in res.items() if k != "energy_gain") < 1e-12, res
    # "none" (reported, never hidden) happens with the pre-impact rule (see the impact module
    # docstring) and at mu = inf: one-sided normal + no slip is not a convex problem and can have
    # no consistent labelling (Pinocchio's NCP at mu = 1e6 does not converge there either).
    assert rule == "pre" or np.isinf(mu) or "none" not in kinds, kinds
    print(f"\nmu={mu} rule={rule}: kinds {dict((k, kinds.count(k)) for k in set(kinds))}")


def _gauss_moreau_slsqp(M, Jn, v_minus):
    fun = lambda x: 0.5 * (x - v_minus) @ M @ (x - v_minus)  # noqa: E731
    jac = lambda x: M @ (x - v_minus)  # noqa: E731
    res = so.minimize(fun, v_minus, jac=jac, method="SLSQP", constraints=[{"type": "ineq", "fun": lambda x: Jn @ x, "jac": lambda x: Jn}], options={"ftol": 1e-15, "maxiter": 500})
    return res.x


def _gauss_moreau_nnls(M, Jn, v_minus):
    """Dual: min 1/2 P^T G P + P^T J_n v-, P >= 0, as NNLS on the Cholesky factor of G."""
    Minv_JT = np.linalg.solve(M, Jn.T)
    G = Jn @ Minv_JT
    L = np.linalg.cholesky(G)
    P, _ = so.nnls(L.T, -np.linalg.solve(L, Jn @ v_minus))
    return v_minus + Minv_JT @ P


def test_frictionless_equals_gauss_moreau_qp(touchdowns):
    _, _, states = touchdowns
    worst_slsqp = worst_nnls = 0.0
    for _, v, t in states:
        r = touchdown_impact(t.M, t.J_n, t.J_t, v, 0.0)
        assert r.kind == "unique"
        worst_slsqp = max(worst_slsqp, np.max(np.abs(r.v_plus - _gauss_moreau_slsqp(t.M, t.J_n, v))))
        worst_nnls = max(worst_nnls, np.max(np.abs(r.v_plus - _gauss_moreau_nnls(t.M, t.J_n, v))))
    print(f"\nfrictionless vs Gauss-Moreau: SLSQP {worst_slsqp:.1e} m/s, NNLS dual {worst_nnls:.1e} m/s")
    assert worst_slsqp < 1e-6 and worst_nnls < 1e-11


def test_infinite_friction_equals_pinned_impulse(touchdowns):
    model, fids, states = touchdowns
    worst, compared = 0.0, 0
    for q, v, t in states:
        r = touchdown_impact(t.M, t.J_n, t.J_t, v, np.inf)
        if r.kind == "none":
            continue
        staying = [i for i, lab in enumerate(r.labels) if lab == STICK]
        data = model.createData()
        models = pin.StdVec_RigidConstraintModel()
        for i in staying:
            fr = model.frames[fids[i]]
            models.append(pin.RigidConstraintModel(pin.ContactType.CONTACT_3D, model, fr.parentJoint, fr.placement, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED))
        datas = pin.StdVec_RigidConstraintData()
        for m in models:
            datas.append(m.createData())
        pin.initConstraintDynamics(model, data, models, datas)
        v_pin = pin.impulseDynamics(model, data, q, v, models, datas, 0.0, pin.ProximalSettings(1e-14, 1e-14, 1e-12, 50))
        worst = max(worst, np.max(np.abs(r.v_plus - v_pin)))
        compared += 1
    print(f"\nmu=inf vs pin.impulseDynamics on the staying toes: {compared} states, max |dv+| {worst:.1e} m/s")
    assert compared >= N_STATES // 2 and worst < 1e-10


def test_redundant_rows_unique_velocity():
    """Neutral pose: LB and RB have identical lateral rows; v+ unique, impulses min-norm."""
    model, fids = robot()
    from robots.minitaur import pinocchio_model as mm
    q = mm.neutral_configuration(model)
    rng = np.random.default_rng(3)
    v = impose_toe_velocities(model, fids, q, rng.normal(0, 0.3, model.nv), TOUCHDOWN)
    t = contact_terms(model, model.createData(), q, v, fids)
    for mu in (np.inf, 1.0):
        r = touchdown_impact(t.M, t.J_n, t.J_t, v, mu, slip_rule="post")
        assert r.kind == "unique", (mu, r.kind, [s.labels for s in r.solutions])
        assert max(r.residuals.values()) < 1e-12
        if r.labels.count(STICK) >= 2 and {1, 2} <= {i for i, lab in enumerate(r.labels) if lab == STICK}:
            assert r.solutions[0].redundant
            # Minimum norm: the free squeeze between LB and RB is not used.
            assert abs(r.P_t[1, 1] - r.P_t[2, 1]) < 1e-9 * max(1e-12, np.max(np.abs(r.P_t)))


def _impact_summary(r, s):
    out = {"kind": r.kind, "labels": r.labels, "solutions": sorted(str(x.labels) for x in r.solutions)}
    if r.v_plus is not None:
        out["v_plus"], out["P_n"], out["P_t"] = r.v_plus, r.P_n / s, r.P_t / s
    return out


def test_the_impact_does_not_depend_on_the_unit_of_mass(touchdowns):
    """Mass in another unit multiplies M by s: v+ and the labels stay, the impulses become s P.
    On three random touchdowns (sticking, rear toes sliding, RB separating) and the neutral pose
    (LB and RB with identical lateral rows: a redundant labelling and its null-space shift), both
    slip rules, mu 0.3 and 1.5, at s = 1e-9 and 1e9. Catches a tolerance, rank cut or SLSQP shift
    that is absolute where it should be relative (the shift's SLSQP works in units of the impulse
    scale since Dec 24 2026)."""
    model, fids, states = touchdowns
    from robots.minitaur import pinocchio_model as mm
    q = mm.neutral_configuration(model)
    v = impose_toe_velocities(model, fids, q, np.random.default_rng(3).normal(0, 0.3, model.nv), TOUCHDOWN)
    cases = [(vv, t) for _, vv, t in states[:3]] + [(v, contact_terms(model, model.createData(), q, v, fids))]
    compared = 0
    for v, t in cases:
        for rule in ("pre", "post"):
            for mu in (0.3, 1.5):
                ref = _impact_summary(touchdown_impact(t.M, t.J_n, t.J_t, v, mu, slip_rule=rule), 1.0)
                for s in (1e-9, 1e9):
                    got = _impact_summary(touchdown_impact(s * t.M, t.J_n, t.J_t, v, mu, slip_rule=rule), s)
                    assert {k: got[k] for k in ("kind", "labels", "solutions")} == \
                        {k: ref[k] for k in ("kind", "labels", "solutions")}, (rule, mu, s)
                    for key in ("v_plus", "P_n", "P_t"):
                        if key in ref:
                            size = max(float(np.max(np.abs(ref[key]))), 1e-3)
                            np.testing.assert_allclose(got[key], ref[key], rtol=1e-8, atol=1e-8 * size, err_msg=key)
                            compared += 1
    assert compared >= 3 * len(cases)


def test_the_mixed_rule_at_zero_speed_is_the_pre_rule_and_the_result_reports_energy_and_uniqueness():
    """A toe at zero tangential speed (the box dropped straight down, its toe off the centre of
    mass): under "mixed" its only direction is the zero-speed rule's, so the impact is "pre"'s.
    The result's kinetic energy before is 0.5 v M v (closed form: 0.5 x 3 kg x (1 m/s)^2), the
    plastic impact takes energy, and ``unique`` says kind == "unique"."""
    model, f = box_on_toe()
    q = pin.neutral(model)
    v = np.array([0.0, 0.0, -1.0, 0.0, 0.0, 0.0])
    t = contact_terms(model, model.createData(), q, v, [f])
    stuck = touchdown_impact(t.M, t.J_n, t.J_t, v, np.inf)
    mu = 0.5 * np.linalg.norm(stuck.P_t[0]) / stuck.P_n[0]
    pre = touchdown_impact(t.M, t.J_n, t.J_t, v, mu, slip_rule="pre")
    mixed = touchdown_impact(t.M, t.J_n, t.J_t, v, mu, slip_rule="mixed")
    assert mixed.labels == pre.labels == (SLIDE,) and mixed.unique and pre.unique
    np.testing.assert_allclose(mixed.v_plus, pre.v_plus, atol=1e-14)
    np.testing.assert_allclose(mixed.P_t, pre.P_t, atol=1e-14)
    assert mixed.kinetic_energy_before == pytest.approx(1.5, rel=1e-14)
    assert 0 < mixed.kinetic_energy_after < mixed.kinetic_energy_before
    with pytest.raises(ValueError, match="slip_rule = 'either'"):
        touchdown_impact(t.M, t.J_n, t.J_t, v, mu, slip_rule="either")


def _box_touchdown(vx, vy):
    """The box of box_on_toe landing at 1 m/s with its toe moving (vx, vy) m/s along the ground,
    and the sticking impulse's tangential-to-normal ratio there (mu = inf)."""
    model, f = box_on_toe()
    q = pin.neutral(model)
    v = np.array([vx, vy, -1.0, 0.0, 0.0, 0.0])
    t = contact_terms(model, model.createData(), q, v, [f])
    stuck = touchdown_impact(t.M, t.J_n, t.J_t, v, np.inf)
    return t, v, stuck, np.linalg.norm(stuck.P_t[0]) / stuck.P_n[0]


def _same_velocities(a, b):
    """The two lists of post-impact velocities are one set (1e-12 m/s)."""
    return len(a) == len(b) and all(any(np.allclose(x, y, atol=1e-12) for y in b) for x in a)


def test_the_mixed_rule_with_a_moving_toe_enumerates_both_directions_and_keeps_the_least_energy():
    """A toe sliding at touchdown whose sticking impulse is outside the cone: "mixed" lets it slide
    along its pre-impact velocity ("pre"'s direction) or along its sticking impulse (the
    zero-speed rule's, as "pre" gives it when the toe's speed counts as zero: slip_speed_tol
    above it). Its consistent velocities are the union of the two, with the directions each
    rule states, and it keeps the least kinetic energy (maximal dissipation):
    * toe at (0.3, 0.1) m/s, mu 0.6 x the sticking ratio: both consistent and distinct ("multiple");
    * toe at (-0.1, 0) m/s: "pre" has no consistent labelling (the slip would reverse), so
      "mixed" takes the sticking-impulse direction alone ("unique");
    * the same toe at mu 2 x the ratio (the sticking impulse inside the cone): no second
      direction, "mixed" is "pre" (the toe sticks)."""
    t, v, stuck, ratio = _box_touchdown(0.3, 0.1)
    mu = 0.6 * ratio
    pre = touchdown_impact(t.M, t.J_n, t.J_t, v, mu, slip_rule="pre")
    along = touchdown_impact(t.M, t.J_n, t.J_t, v, mu, slip_rule="pre", slip_speed_tol=10.0)
    mixed = touchdown_impact(t.M, t.J_n, t.J_t, v, mu, slip_rule="mixed")
    assert pre.unique and along.unique and not np.allclose(pre.v_plus, along.v_plus, atol=1e-6)
    assert mixed.kind == "multiple" and _same_velocities([s.v_plus for s in mixed.solutions], [pre.v_plus, along.v_plus])
    u = t.J_t @ v
    s_pre = next(s for s in mixed.solutions if np.allclose(s.v_plus, pre.v_plus, atol=1e-12)).slip_directions[0]
    s_along = next(s for s in mixed.solutions if np.allclose(s.v_plus, along.v_plus, atol=1e-12)).slip_directions[0]
    np.testing.assert_allclose(s_pre, u / np.linalg.norm(u), atol=1e-12)
    np.testing.assert_allclose(s_along, -stuck.P_t[0] / np.linalg.norm(stuck.P_t[0]), atol=1e-12)
    least = min((pre, along), key=lambda r: r.kinetic_energy_after)
    np.testing.assert_allclose(mixed.v_plus, least.v_plus, atol=1e-12)
    assert mixed.kinetic_energy_after == pytest.approx(least.kinetic_energy_after, rel=1e-12)
    assert mixed.kinetic_energy_after < max(pre.kinetic_energy_after, along.kinetic_energy_after)
    assert all(s.kinetic_energy < mixed.kinetic_energy_before for s in mixed.solutions)
    assert max(mixed.residuals.values()) < 1e-12

    t, v, stuck, ratio = _box_touchdown(-0.1, 0.0)
    pre = touchdown_impact(t.M, t.J_n, t.J_t, v, 0.6 * ratio, slip_rule="pre")
    along = touchdown_impact(t.M, t.J_n, t.J_t, v, 0.6 * ratio, slip_rule="pre", slip_speed_tol=10.0)
    mixed = touchdown_impact(t.M, t.J_n, t.J_t, v, 0.6 * ratio, slip_rule="mixed")
    assert pre.kind == "none" and pre.v_plus is None
    assert mixed.unique and mixed.labels == along.labels == (SLIDE,)
    np.testing.assert_allclose(mixed.v_plus, along.v_plus, atol=1e-12)
    np.testing.assert_allclose(mixed.P_t, along.P_t, atol=1e-12)

    t, v, stuck, ratio = _box_touchdown(0.3, 0.1)
    pre = touchdown_impact(t.M, t.J_n, t.J_t, v, 2.0 * ratio, slip_rule="pre")
    mixed = touchdown_impact(t.M, t.J_n, t.J_t, v, 2.0 * ratio, slip_rule="mixed")
    assert _same_velocities([s.v_plus for s in mixed.solutions], [s.v_plus for s in pre.solutions])
    assert mixed.labels == pre.labels and mixed.kind == pre.kind
    np.testing.assert_allclose(mixed.v_plus, pre.v_plus, atol=1e-12)
