"""Quasi-static poses, static stability margins, the start procedure and the resting height."""
import numpy as np
import pinocchio as pin
import pytest

from robots.minitaur.gaits import leg_roles, load_gait
from robots.minitaur.pinocchio_model import LEG_NAMES, build_model
from robots.minitaur.parameters import load_parameters
from robots.minitaur import statics as st

PARAMS = load_parameters()
MODELS = {leg: build_model(PARAMS, leg) for leg in (None, *LEG_NAMES)}


def _pose(gait, sign=1.0, which="touchdown_angle_rad", lengths=None):
    angles = {leg: sign * a for leg, a in getattr(gait, which).items()}
    lengths = dict(gait.rest_length_m) if lengths is None else lengths
    return st.static_pose(MODELS[gait.missing_leg], PARAMS, angles, lengths, gait.legs)


def _normal_forces(pose):
    """Static normal forces of three toes from force and moment balance (independent of the margin)."""
    toes = np.array([pose.toe_positions[leg] for leg in pose.stance_legs])
    a = np.vstack([np.ones(3), toes[:, 0] - pose.com[0], toes[:, 1] - pose.com[1]])
    return np.linalg.solve(a, [1.0, 0.0, 0.0])


def test_toes_touch_the_ground_and_the_pose_is_consistent():
    for name in ("tripedal-vertical", "tripedal-fore-aft"):
        for which in ("touchdown_angle_rad", "liftoff_angle_rad"):
            pose = _pose(load_gait(name), which=which)
            for leg in pose.stance_legs:
                assert abs(pose.toe_positions[leg][2]) < 1e-10
            assert pose.residual_m < 1e-10
            assert pose.clearance_m > 0.05  # the retracted toe stays clear of the ground
            np.testing.assert_allclose(pose.com_projection, pose.com[:2])
            assert pose.margin_m == st.support_margin(pose)


def test_vertical_pose_sign_convention():
    """The table's pose with theta > 0 = toe forward (the model's convention) and with the opposite sign.

    Both are statically stable in this model: the shortened diagonal leg (0.138 m) tilts the body
    toward it and gives most of the margin. The angles' own contribution decides the sign: with the
    rest lengths equalised, only the model's convention keeps the CoM inside the triangle.
    """
    gait = load_gait("tripedal-vertical")
    model_sign, opposite = _pose(gait, +1.0).margin_m, _pose(gait, -1.0).margin_m
    assert model_sign == pytest.approx(0.0403, abs=5e-4) and opposite == pytest.approx(0.0324, abs=5e-4)
    assert model_sign > opposite > 0.0
    equal = {leg: 0.18 for leg in gait.legs}
    angles_only, angles_only_opposite = _pose(gait, +1.0, lengths=equal).margin_m, _pose(gait, -1.0, lengths=equal).margin_m
    assert angles_only > 0.005 and angles_only_opposite < -0.005
    assert min(_normal_forces(_pose(gait, +1.0, lengths=equal))) > 0.0
    assert min(_normal_forces(_pose(gait, -1.0, lengths=equal))) < 0.0  # would tip over


def test_fore_aft_pose_is_statically_stable():
    gait = load_gait("tripedal-fore-aft")
    for which in ("touchdown_angle_rad", "liftoff_angle_rad"):
        pose = _pose(gait, which=which)
        assert pose.margin_m > 0.02
        assert min(_normal_forces(pose)) > 0.0


@pytest.mark.parametrize("name", ["tripedal-vertical", "tripedal-fore-aft"])
@pytest.mark.parametrize("missing", ["LF", "LB", "RB", "RF"])
def test_symmetry_mapped_pose_is_statically_stable_for_every_missing_leg(name, missing):
    reference = _pose(load_gait(name))
    gait = load_gait(name, missing)
    pose = _pose(gait)
    assert pose.margin_m > 0.0 and min(_normal_forces(pose)) > 0.0
    assert pose.margin_m == pytest.approx(reference.margin_m, abs=1e-9)  # exact mirror of the paper's pose
    diagonal = next(leg for leg, role in leg_roles(missing).items() if role == "diagonal")
    assert gait.rest_length_m[diagonal] == min(gait.rest_length_m.values())
    # the body tilts down toward the shortened diagonal leg: its hip is the lowest of the four
    rotation = pin.Quaternion(pose.q[3:7]).toRotationMatrix()
    signs = {"LF": (1, 1), "LB": (-1, 1), "RF": (1, -1), "RB": (-1, -1)}
    hip_z = {leg: pose.q[2] + rotation[2] @ np.array([sx * PARAMS.hip_x_m, sy * PARAMS.hip_y_m, 0.0])
             for leg, (sx, sy) in signs.items()}
    assert min(hip_z, key=hip_z.get) == diagonal
    # vertical gait: keeping the angle signs under a front-back mirror would be the wrong rule
    # (the angles' own contribution, rest lengths equalised, turns negative)
    if name == "tripedal-vertical" and missing in ("LB", "RB"):
        equal = {leg: 0.18 for leg in gait.legs}
        assert _pose(gait, +1.0, lengths=equal).margin_m > 0.005
        assert _pose(gait, -1.0, lengths=equal).margin_m < -0.005


@pytest.mark.parametrize("missing", ["RF", "LF", "LB", "RB"])
def test_start_procedure(missing):
    gait = load_gait("tripedal-vertical", missing)
    steps = st.start_procedure(MODELS[missing], PARAMS, gait)
    assert [s["step"] for s in steps] == ["stand_on_four_legs", "retract_missing_leg", "shift_to_three_legged_pose"]
    four, retracted, three = steps
    assert four["stance_legs"] == LEG_NAMES and four["margin_m"] > 0.09 and four["pose"].residual_m < 1e-12
    # the robot would fall onto the retracted leg (a few millimetres: set by the -0.05 rad standing angle)
    assert retracted["margin_m"] < -0.003 and not retracted["statically_stable"]
    assert missing not in retracted["stance_legs"]
    assert three["margin_m"] > 0.03 and three["statically_stable"] and three["liftoff_margin_m"] > 0.03


def test_start_procedure_for_the_intact_robot_and_mismatched_models():
    steps = st.start_procedure(MODELS[None], PARAMS, load_gait("quadrupedal-fore-aft"))
    assert len(steps) == 1 and steps[0]["margin_m"] > 0.09
    with pytest.raises(st.StaticsError, match="missing leg"):
        st.start_procedure(MODELS["LF"], PARAMS, load_gait("tripedal-vertical"))


def test_four_toes_least_squares_reports_the_residual():
    model = MODELS[None]
    angles = {leg: 0.0 for leg in LEG_NAMES}
    even = st.static_pose(model, PARAMS, angles, {leg: 0.18 for leg in LEG_NAMES}, LEG_NAMES)
    assert even.residual_m < 1e-14 and abs(even.roll_rad) < 1e-14 and abs(even.pitch_rad) < 1e-14
    uneven = st.static_pose(model, PARAMS, angles, {"LF": 0.18, "LB": 0.18, "RF": 0.18, "RB": 0.16}, LEG_NAMES)
    # one short leg: the best plane misses each toe by a quarter of the 2 cm (cos of the tilt aside)
    assert uneven.residual_m == pytest.approx(0.005, rel=0.02)
    with pytest.raises(st.StaticsError, match="need 3 or 4"):
        st.static_pose(model, PARAMS, angles, {leg: 0.18 for leg in LEG_NAMES}, ("LF", "LB"))
    with pytest.raises(st.StaticsError, match="RF"):
        st.static_pose(MODELS["RF"], PARAMS, angles, {leg: 0.18 for leg in LEG_NAMES}, ("LF", "LB", "RF"))


def test_support_margin_geometry():
    square = st.convex_hull_2d(np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0], [0.0, 0.0]]))
    assert len(square) == 4
    assert st.signed_distance_to_polygon([0.0, 0.0], square) == pytest.approx(1.0)
    assert st.signed_distance_to_polygon([0.5, 0.2], square) == pytest.approx(0.5)
    assert st.signed_distance_to_polygon([3.0, 0.0], square) == pytest.approx(-2.0)
    assert st.signed_distance_to_polygon([4.0, 5.0], square) == pytest.approx(-5.0)  # nearest: the corner


def test_resting_height_footnote():
    for missing in (None, "RF"):
        rest = st.resting_height(MODELS[missing], PARAMS, 0.18)
        assert rest["hip_height_m"] == pytest.approx(0.18, abs=1e-12)
        assert rest["marker_height_m"] == pytest.approx(0.247, abs=1e-12)
        assert rest["paper_resting_height_m"] == 0.247
        assert 0.15 < rest["com_height_m"] < 0.18  # legs hang below the hips
    lower = st.resting_height(MODELS[None], PARAMS, 0.15)
    assert lower["marker_height_m"] == pytest.approx(0.15 + 0.067)


@pytest.mark.parametrize("missing", LEG_NAMES)
def test_a_com_offset_moves_the_projection_not_the_pose(missing):
    """``--com-offset`` moves mass only: the quasi-static pose (toes coplanar, set by geometry) is
    the same, the CoM's ground projection moves by offset x the trunk's x axis, and the margin
    moves the way the statics say: a three-toe pose stands (margin > 0) exactly when the toes'
    normal forces from force and moment balance are all > 0, and moving the CoM away from the
    missing leg's end (rearward for a front leg) widens the margin."""
    from robots.minitaur.hybrid import with_com_offset

    gait = load_gait("tripedal-vertical", missing)
    base = _pose(gait)
    front = missing.endswith("F")
    margins = {}
    for offset in (-0.03, 0.0, 0.03):
        params = with_com_offset(PARAMS, offset) if offset else PARAMS
        model = build_model(params, missing) if offset else MODELS[missing]
        pose = st.static_pose(model, params, dict(gait.touchdown_angle_rad), dict(gait.rest_length_m), gait.legs)
        np.testing.assert_allclose(pose.q, base.q, rtol=0, atol=1e-14)
        R = pin.Quaternion(pose.q[3:7]).toRotationMatrix()
        np.testing.assert_allclose(pose.com_projection, base.com_projection + offset * R[:2, 0], rtol=0, atol=1e-13)
        margins[offset] = st.support_margin(pose)
        assert (margins[offset] > 0) == bool(np.all(_normal_forces(pose) > 0))
    away = -0.03 if front else 0.03
    assert margins[away] > margins[0.0] > margins[-away]


def test_the_com_offset_option_is_recorded_when_set_and_checked():
    from robots.minitaur.hybrid import hybrid_of
    from robots.model import ParameterError
    from robots.registry import get_model

    assert "com_offset" not in get_model("minitaur").options
    moved = get_model("minitaur", com_offset="-0.02")
    assert moved.options["com_offset"] == -0.02 and moved is get_model("minitaur", com_offset=-0.02)
    assert hybrid_of(moved).params.trunk_mass_offset_x_m == pytest.approx(-0.02 * 6.173 / 3.173, rel=1e-12)
    for bad in ("0.06", "nan", "rear"):
        with pytest.raises(ParameterError, match=r"--com-offset .*within \+-0.05 m"):
            get_model("minitaur", com_offset=bad)


def test_the_which_leg_table_has_the_mirror_symmetries_and_favours_the_light_end(capsys):
    """``tripedal info minitaur --which-leg X ...``: the mass is symmetric left-right, so LF and RF
    (LB and RB) give the same margins at every offset, and the fore-aft mirror makes a front leg
    at X a rear leg at -X (1e-12 m: two separately built, mirrored models). A rear-heavy robot
    stands better on three legs without a front one: retracting RF from four-legged standing,
    unstable at 0 (-3.77 mm), stands at -20 mm, and the touchdown pose's margin grows with it."""
    import json

    from studies.cli import main
    from studies.jobs.info import which_leg_table

    offsets = (-0.02, 0.0, 0.03)
    rows = {(r["missing_leg"], r["com_offset_m"]): r for r in which_leg_table("tripedal-fore-aft", offsets)}
    keys = ("retract_margin_m", "touchdown_margin_m", "liftoff_margin_m")
    for x in offsets:
        for a, b, y in (("LF", "RF", x), ("LB", "RB", x), ("RF", "LB", -x), ("LF", "RB", -x)):
            if (b, y) in rows:
                for k in keys:
                    assert rows[(a, x)][k] == pytest.approx(rows[(b, y)][k], abs=1e-12), (a, b, x, k)
    assert rows[("RF", 0.0)]["retract_margin_m"] == pytest.approx(-3.77e-3, abs=1e-5)
    assert rows[("RF", -0.02)]["retract_margin_m"] > 0 > rows[("RB", -0.02)]["retract_margin_m"]
    assert rows[("RF", -0.02)]["touchdown_margin_m"] > rows[("RF", 0.0)]["touchdown_margin_m"] > rows[("RF", 0.03)]["touchdown_margin_m"]
    assert main(["info", "minitaur", "--which-leg", "0", "-0.02", "--json"]) == 0
    out = json.loads(capsys.readouterr()[0])
    assert out["gait"] == "tripedal-vertical" and len(out["rows"]) == 8
    assert main(["info", "minitaur", "--which-leg", "0.07"]) == 2
    assert "--which-leg 0.07" in capsys.readouterr()[1]
