"""URDF and MJCF exports (robots/minitaur/export.py) against the in-code Pinocchio model.

Coordinates. Pinocchio's free flyer: q = (p, quaternion x y z w), v = (v_B, w_B), the trunk's linear
and angular velocity both in the trunk frame. MuJoCo's free joint: qpos = (p, quaternion w x y z),
qvel = (R v_B, w_B): the linear velocity in the world frame. The leg coordinates are the same in
all three models (mapped by joint name: Pinocchio's URDF parser orders sibling joints by name).
With T = blockdiag(R, I3, I) (orthogonal) and v_mj = T v_pin:

* kinetic energy 1/2 v_mj^T M_mj v_mj = 1/2 v_pin^T M_pin v_pin  =>  M_mj = T M_pin T^T;
* power tau_mj . v_mj = tau_pin . v_pin                           =>  tau_mj = T tau_pin;
* a_mj = d/dt (T v_pin) = T a_pin + Tdot v_pin, Tdot v_pin = (R (w_B x v_B), 0, 0), so
  M_mj a_mj + b_mj = T (M_pin a_pin + b_pin) gives
      b_mj = T (b_pin - M_pin c),   c = T^T Tdot v_pin = (w_B x v_B, 0, 0);
  at zero velocity: g_mj = T g_pin.
"""
import os
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from robots.minitaur import export as ex

try:  # the MJCF half needs the optional `mujoco` extra; the URDF half runs without it
    import mujoco
except ImportError:  # pragma: no cover
    mujoco = None
from robots.minitaur import pinocchio_model as builder
from robots.minitaur.mass_properties import trunk_inertia
from robots.minitaur.parameters import load_parameters

PARAMS = load_parameters()
LEGS = ("LF", "LB", "RF", "RB")
MISSING = (None,) + LEGS
RTOL = 1e-9
N_STATES = 10
needs_mujoco = pytest.mark.skipif(mujoco is None, reason="MuJoCo not installed (pip install .[mujoco])")


def rel(a, b) -> float:
    """max |a - b| / max |b| (element-wise, the scale of the reference)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def random_states(model, seed):
    """N_STATES random (q, v) of the in-code model: inside the joint limits, trunk 5-6 m high (no contact)."""
    rng = np.random.default_rng(seed)
    states = []
    for _ in range(N_STATES):
        q = pin.randomConfiguration(model)
        q[:3] = rng.uniform(-1.0, 1.0, 3) + [0.0, 0.0, 5.5]
        quat = rng.normal(size=4)
        q[3:7] = quat / np.linalg.norm(quat)
        for j in range(2, model.njoints):  # keep the extensions strictly inside their limits
            i = model.joints[j].idx_q
            lo, hi = model.lowerPositionLimit[i], model.upperPositionLimit[i]
            q[i] = rng.uniform(lo + 0.01 * (hi - lo), hi - 0.01 * (hi - lo))
        v = rng.normal(scale=2.0, size=model.nv)
        states.append((q, v))
    return states


# --- URDF --------------------------------------------------------------------------------------

def urdf_model(tmp_path, missing):
    path = ex.write_export("urdf", tmp_path / f"minitaur_{missing}.urdf", PARAMS, missing)
    model = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    model.gravity = pin.Motion(np.array([0.0, 0.0, -PARAMS.gravity_m_s2]), np.zeros(3))  # URDF has no gravity
    return model


def index_maps(code, other):
    """(q indices, v indices) of ``other`` for the in-code model's coordinates, joints by name."""
    iq, iv = list(range(7)), list(range(6))
    for j in range(2, code.njoints):
        jo = other.joints[other.getJointId(code.names[j])]
        iq.append(jo.idx_q)
        iv.append(jo.idx_v)
    return np.array(iq), np.array(iv)


@pytest.fixture(scope="module", params=[None, "LB"], ids=["four_legs", "missing_LB"])
def urdf_pair(request, tmp_path_factory):
    missing = request.param
    return builder.build_model(PARAMS, missing), urdf_model(tmp_path_factory.mktemp("urdf"), missing), missing


def test_urdf_structure_matches_the_in_code_model(urdf_pair):
    code, urdf, missing = urdf_pair
    assert (urdf.nq, urdf.nv, urdf.njoints) == (code.nq, code.nv, code.njoints)
    assert sorted(urdf.names[2:]) == sorted(code.names[2:])
    # Pinocchio's URDF parser visits sibling joints in name order (urdfdom's std::map), not file order:
    # the legs come out LB, LF, RB, RF (in-code LF, LB, RF, RB). Everything below maps by name.
    assert list(urdf.names[2:]) == sorted(code.names[2:], key=lambda n: (n[:2], n[3:] != "angle"))
    assert urdf.joints[1].shortname() == "JointModelFreeFlyer"
    iq, iv = index_maps(code, urdf)
    for j in range(2, code.njoints):
        ju = urdf.getJointId(code.names[j])
        assert urdf.names[urdf.parents[ju]] == (code.names[code.parents[j]] if code.parents[j] != 1 else "root_joint")
        assert urdf.joints[ju].shortname() == code.joints[j].shortname()
        np.testing.assert_array_equal(urdf.joints[ju].extract().axis, code.joints[j].extract().axis)
        assert urdf.jointPlacements[ju].isApprox(code.jointPlacements[j], 1e-15)
        assert urdf.inertias[ju].isApprox(code.inertias[j], 1e-15)
    np.testing.assert_array_equal(urdf.lowerPositionLimit[iq[7:]], code.lowerPositionLimit[7:])
    np.testing.assert_array_equal(urdf.upperPositionLimit[iq[7:]], code.upperPositionLimit[7:])
    np.testing.assert_array_equal(urdf.effortLimit[iv[6:]], code.effortLimit[6:])
    # The welded leg's fixed links are merged back into the trunk, as the builder merges them.
    assert urdf.inertias[1].isApprox(code.inertias[1], 1e-12)
    assert pin.computeTotalMass(urdf) == pytest.approx(pin.computeTotalMass(code), rel=1e-15)
    for name in [f"{leg}_toe" for leg in LEGS] + ["height_marker"]:
        assert urdf.existFrame(name), name


def test_urdf_dynamics_match_at_random_states(urdf_pair):
    code, urdf, missing = urdf_pair
    cd, ud = code.createData(), urdf.createData()
    iq, iv = index_maps(code, urdf)
    worst = {"M": 0.0, "g": 0.0, "b": 0.0, "toe": 0.0}
    for q, v in random_states(code, seed=1):
        qu, vu = np.zeros(urdf.nq), np.zeros(urdf.nv)
        qu[iq], vu[iv] = q, v
        Mc = pin.crba(code, cd, q)
        Mc = np.triu(Mc) + np.triu(Mc, 1).T
        Mu = pin.crba(urdf, ud, qu)
        Mu = (np.triu(Mu) + np.triu(Mu, 1).T)[np.ix_(iv, iv)]
        worst["M"] = max(worst["M"], rel(Mu, Mc))
        zero = np.zeros(code.nv)
        worst["g"] = max(worst["g"], rel(pin.rnea(urdf, ud, qu, np.zeros(urdf.nv), np.zeros(urdf.nv))[iv],
                                         pin.rnea(code, cd, q, zero, zero)))
        worst["b"] = max(worst["b"], rel(pin.nonLinearEffects(urdf, ud, qu, vu)[iv], pin.nonLinearEffects(code, cd, q, v)))
        pin.framesForwardKinematics(code, cd, q)
        pin.framesForwardKinematics(urdf, ud, qu)
        for leg in LEGS:
            a = ud.oMf[urdf.getFrameId(f"{leg}_toe")].translation
            b = cd.oMf[code.getFrameId(f"{leg}_toe")].translation
            worst["toe"] = max(worst["toe"], float(np.max(np.abs(a - b))))
    print(f"URDF ({missing}) worst relative differences: {worst}")
    assert worst["M"] < RTOL and worst["g"] < RTOL and worst["b"] < RTOL
    assert worst["toe"] < 1e-12


def test_urdf_splits_the_welded_leg_out_of_the_trunk():
    text = ex.export_urdf(PARAMS, "RF")
    assert '<joint name="RF_thigh_weld" type="fixed">' in text and '<joint name="RF_shin_weld" type="fixed">' in text
    assert "RF_angle" not in text and "RF_extension" not in text
    # the trunk link alone carries the trunk's own parts (mass_properties.trunk_inertia): the split
    # of the builder's merged trunk inertia is exact
    link = ET.fromstring(text).find("link[@name='trunk']/inertial")
    i = {k: float(x) for k, x in link.find("inertia").attrib.items()}
    written = pin.Inertia(float(link.find("mass").get("value")),
                          np.array([float(x) for x in link.find("origin").get("xyz").split()]),
                          np.array([[i["ixx"], i["ixy"], i["ixz"]], [i["ixy"], i["iyy"], i["iyz"]], [i["ixz"], i["iyz"], i["izz"]]]))
    trunk = trunk_inertia(PARAMS)
    assert written.mass == pytest.approx(trunk.mass, rel=1e-15)
    assert rel(written.matrix(), trunk.matrix()) < 1e-14


# --- MJCF --------------------------------------------------------------------------------------

def mj_maps(code, mj):
    """(qpos indices, dof indices) of the MuJoCo model for the in-code model's joints (by name)."""
    iq, iv = [], []
    for j in range(2, code.njoints):
        jid = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, code.names[j])
        assert jid >= 0, code.names[j]
        iq.append(mj.jnt_qposadr[jid])
        iv.append(mj.jnt_dofadr[jid])
    return np.array(iq), np.array(iv)


def full_mass_matrix(mj, md):
    """Dense M after mj_forward (mj_fullM's signature changed in MuJoCo 4)."""
    M = np.zeros((mj.nv, mj.nv))
    try:
        mujoco.mj_fullM(mj, md, M)  # MuJoCo >= 4: (m, d, dst)
    except TypeError:
        mujoco.mj_fullM(mj, M, md.qM)  # MuJoCo 3.x: (m, dst, M)
    return M


def to_mujoco(code, q, v, iq, iv):
    """qpos, qvel and T (v_mj = T v_pin) from the in-code model's (q, v)."""
    R = pin.Quaternion(q[3:7]).toRotationMatrix()  # q[3:7] = (x, y, z, w), Eigen's coeffs order
    qpos, qvel = np.zeros(len(q)), np.zeros(len(v))
    qpos[:3], qpos[3] = q[:3], q[6]
    qpos[4:7] = q[3:6]
    qpos[iq] = q[7:]
    T = np.zeros((len(v), len(v)))
    T[:3, :3], T[3:6, 3:6] = R, np.eye(3)
    T[iv, np.arange(6, len(v))] = 1.0
    qvel[:] = T @ v
    return qpos, qvel, T


@pytest.fixture(scope="module", params=[None, "LB"], ids=["four_legs", "missing_LB"])
def mjcf_pair(request):
    missing = request.param
    mj = mujoco.MjModel.from_xml_string(ex.export_mjcf(PARAMS, missing))
    return builder.build_model(PARAMS, missing), mj, missing


@needs_mujoco
def test_mjcf_structure(mjcf_pair):
    code, mj, missing = mjcf_pair
    assert (mj.nq, mj.nv, mj.nu) == (code.nq, code.nv, code.nv - 6)
    assert mj.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    assert mj.body_mass.sum() == pytest.approx(pin.computeTotalMass(code), rel=1e-15)
    assert mj.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert mj.opt.timestep == ex.DEFAULT_TIMESTEP_S
    assert not mj.dof_armature.any() and not mj.dof_damping.any() and not mj.dof_frictionloss.any()
    assert not mj.jnt_stiffness.any()
    iq, iv = mj_maps(code, mj)
    np.testing.assert_array_equal(iv, np.arange(6, code.nv))  # same dof order as the in-code model
    for j in range(2, code.njoints):
        jid = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, code.names[j])
        kind = mujoco.mjtJoint.mjJNT_HINGE if "Revolute" in code.joints[j].shortname() else mujoco.mjtJoint.mjJNT_SLIDE
        assert mj.jnt_type[jid] == kind and mj.jnt_limited[jid]
        np.testing.assert_array_equal(mj.jnt_axis[jid], code.joints[j].extract().axis)
        i = code.joints[j].idx_q
        np.testing.assert_array_equal(mj.jnt_range[jid], [code.lowerPositionLimit[i], code.upperPositionLimit[i]])
        act = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_ACTUATOR, code.names[j])
        assert mj.actuator_trnid[act, 0] == jid and mj.actuator_gear[act, 0] == 1.0 and not mj.actuator_ctrllimited[act]
    # contacts: only active toe spheres (contype 1) against the floor (conaffinity 1)
    toes = {f"{leg}_toe" for leg in builder.active_legs(code)}
    for g in range(mj.ngeom):
        name = mj.geom(g).name
        if name in toes:
            assert (mj.geom_type[g], mj.geom_contype[g], mj.geom_conaffinity[g], mj.geom_condim[g]) == (mujoco.mjtGeom.mjGEOM_SPHERE, 1, 0, 3)
            assert mj.geom_friction[g, 0] == 0.8
            np.testing.assert_array_equal(mj.geom_solref[g], ex.DEFAULT_SOLREF)
            np.testing.assert_array_equal(mj.geom_solimp[g], ex.DEFAULT_SOLIMP)
        elif name == "floor":
            assert (mj.geom_type[g], mj.geom_contype[g], mj.geom_conaffinity[g]) == (mujoco.mjtGeom.mjGEOM_PLANE, 0, 1)
        else:
            assert (mj.geom_contype[g], mj.geom_conaffinity[g]) == (0, 0), name
    assert sum(mj.geom(g).name in toes for g in range(mj.ngeom)) == len(toes)
    box = mj.geom("trunk_box")
    np.testing.assert_allclose(box.size, 0.5 * np.array(PARAMS.trunk_box_size_m), rtol=0, atol=0)
    if missing is not None:  # the welded leg: bodies without joints, its toe a site, not a contact
        for part in ("thigh", "shin"):
            body = mj.body(f"{missing}_{part}")
            assert body.jntnum[0] == 0 and body.parentid[0] == mj.body("trunk").id
        assert mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_SITE, f"{missing}_toe") >= 0


@needs_mujoco
def test_mjcf_dynamics_match_at_random_states(mjcf_pair):
    code, mj, missing = mjcf_pair
    mj.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
    md, cd = mujoco.MjData(mj), code.createData()
    iq, iv = mj_maps(code, mj)
    worst = dict.fromkeys(["M", "g", "b", "qacc", "kinetic", "potential", "toe"], 0.0)
    rng = np.random.default_rng(7)
    for q, v in random_states(code, seed=2):
        qpos, qvel, T = to_mujoco(code, q, v, iq, iv)
        Mp = pin.crba(code, cd, q)
        Mp = np.triu(Mp) + np.triu(Mp, 1).T
        # zero velocity: mass matrix and gravity, which need no velocity transformation
        md.qpos[:], md.qvel[:], md.ctrl[:] = qpos, 0.0, 0.0
        mujoco.mj_forward(mj, md)
        assert md.nefc == 0 and md.ncon == 0  # no contact, no active limit
        M = full_mass_matrix(mj, md)
        worst["M"] = max(worst["M"], rel(M, T @ Mp @ T.T))
        zero = np.zeros(code.nv)
        worst["g"] = max(worst["g"], rel(md.qfrc_bias, T @ pin.rnea(code, cd, q, zero, zero)))
        # with velocity: bias b_mj = T (b_pin - M_pin c), c = (w x v_B, 0, 0)
        tau = np.concatenate([np.zeros(6), rng.normal(scale=3.0, size=code.nv - 6)])
        md.qvel[:], md.ctrl[:] = qvel, tau[6:]
        mujoco.mj_forward(mj, md)
        c = np.zeros(code.nv)
        c[:3] = np.cross(v[3:6], v[:3])
        b_pin = pin.nonLinearEffects(code, cd, q, v)
        worst["b"] = max(worst["b"], rel(md.qfrc_bias, T @ (b_pin - Mp @ c)))
        # independent: forward dynamics under motor torques, a_mj = T a_pin + T c
        a_pin = pin.aba(code, cd, q, v, tau)
        worst["qacc"] = max(worst["qacc"], rel(md.qacc, T @ (a_pin + c)))
        worst["kinetic"] = max(worst["kinetic"], rel(md.energy[1], pin.computeKineticEnergy(code, cd, q, v)))
        worst["potential"] = max(worst["potential"], rel(md.energy[0], pin.computePotentialEnergy(code, cd, q)))
        pin.framesForwardKinematics(code, cd, q)
        for leg in LEGS:
            site = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_SITE, f"{leg}_toe")
            d = md.site_xpos[site] - cd.oMf[code.getFrameId(f"{leg}_toe")].translation
            worst["toe"] = max(worst["toe"], float(np.max(np.abs(d))))
    print(f"MJCF ({missing}) worst relative differences: {worst}")
    assert worst["M"] < RTOL and worst["g"] < RTOL
    assert worst["b"] < RTOL and worst["qacc"] < RTOL  # velocity terms: same exact formula, same tolerance
    assert worst["kinetic"] < RTOL and worst["potential"] < RTOL
    assert worst["toe"] < 1e-12


@needs_mujoco
def test_mjcf_neutral_keyframe_stands_on_four_toes():
    mj = mujoco.MjModel.from_xml_string(ex.export_mjcf(PARAMS, None))
    md = mujoco.MjData(mj)
    mujoco.mj_resetDataKeyframe(mj, md, mj.key("neutral").id)
    ref = md.qpos[7:].copy()
    kp = np.where([mj.joint(mj.actuator_trnid[a, 0]).name.endswith("_angle") for a in range(mj.nu)], 20.0, 3000.0)
    kd = np.where(kp == 20.0, 0.5, 30.0)
    for _ in range(int(1.0 / mj.opt.timestep)):  # 1 s held by a PD on the motors
        md.ctrl[:] = kp * (ref - md.qpos[7:]) - kd * md.qvel[6:]
        mujoco.mj_step(mj, md)
    toes = [mj.site(f"{leg}_toe").id for leg in LEGS]
    assert np.all(np.isfinite(md.qpos))
    # stiff contact: the toes sink well under 0.1 mm; the robot rests (legs compressed by the PD)
    assert np.all(np.abs(md.site_xpos[toes, 2]) < 1e-4)
    assert np.max(np.abs(md.qvel)) < 1e-3
    assert md.ncon == 4


# --- every leg choice --------------------------------------------------------------------------

@needs_mujoco
@pytest.mark.parametrize("missing", MISSING, ids=[str(m) for m in MISSING])
def test_every_missing_leg_exports_the_same_mass_and_size(missing, tmp_path):
    code = builder.build_model(PARAMS, missing)
    mass = pin.computeTotalMass(code)
    assert mass == pytest.approx(PARAMS.total_mass_kg, rel=1e-12)
    urdf = urdf_model(tmp_path, missing)
    assert (urdf.nq, urdf.nv) == (code.nq, code.nv) == ((15, 14) if missing is None else (13, 12))
    assert pin.computeTotalMass(urdf) == pytest.approx(mass, rel=1e-14)
    mj = mujoco.MjModel.from_xml_string(ex.export_mjcf(PARAMS, missing))
    assert (mj.nq, mj.nv) == (code.nq, code.nv)
    assert mj.body_mass.sum() == pytest.approx(mass, rel=1e-14)
    assert sum(mj.geom(g).name.endswith("_toe") for g in range(mj.ngeom)) == (4 if missing is None else 3)


def test_leg_aliases_give_the_same_export():
    assert ex.export_mjcf(PARAMS, "FR") == ex.export_mjcf(PARAMS, "RF")


# --- bad requests ------------------------------------------------------------------------------

@pytest.mark.parametrize("kind, leg, options, message", [
    ("sdf", None, {}, "sdf"),
    ("urdf", "XX", {}, "XX"),
    ("mjcf", "front", {}, "front"),
    ("mjcf", None, {"solref": (0.001,)}, "solref"),
    ("mjcf", None, {"friction": -1.0}, "friction"),
])
def test_bad_requests_raise_and_leave_no_file(kind, leg, options, message, tmp_path):
    target = tmp_path / "robot.xml"
    with pytest.raises(ValueError, match=message):
        ex.write_export(kind, target, PARAMS, leg, **options)
    assert os.listdir(tmp_path) == []


def test_a_failed_export_keeps_the_previous_file(tmp_path, monkeypatch):
    target = tmp_path / "robot.urdf"
    ex.write_export("urdf", target, PARAMS, None)
    before = target.read_text()

    def broken_replace(src, dst):
        raise OSError("disk full (simulated)")

    monkeypatch.setattr(ex.os, "replace", broken_replace)
    with pytest.raises(OSError, match="simulated"):
        ex.write_export("urdf", target, PARAMS, "LB")
    assert target.read_text() == before and os.listdir(tmp_path) == ["robot.urdf"]


def test_the_cli_export_carries_the_models_friction(tmp_path, capsys):
    from studies.cli import main
    out = tmp_path / "m.xml"
    assert main(["export", "minitaur", "--format", "mjcf", "--set", "friction=1.2", "--out", str(out)]) == 0
    text = out.read_text()
    assert 'friction="1.2 ' in text and 'friction="0.8 ' not in text
    bad = tmp_path / "bad.xml"
    assert main(["export", "minitaur", "--format", "mjcf", "--set", "friction=0", "--out", str(bad)]) == 2
    assert not bad.exists() and "friction" in capsys.readouterr().err


@needs_mujoco
@pytest.mark.parametrize("offset, missing", [(-0.03, "LB"), (0.02, None)])
def test_a_com_offset_moves_the_centre_of_mass_by_itself_in_the_trunk_frame(offset, missing):
    """``--com-offset`` (robots.minitaur.hybrid.with_com_offset) moves the trunk's mass, so at any
    state the robot's centre of mass moves by exactly offset along the trunk's x axis (R e_x
    offset in the world), the mass unchanged; MuJoCo's subtree centre of mass of the exported
    MJCF (mj_forward) is Pinocchio's at the same state, and the trunk's collision box stays."""
    from robots.minitaur.hybrid import with_com_offset

    moved = with_com_offset(PARAMS, offset)
    code, base = builder.build_model(moved, missing), builder.build_model(PARAMS, missing)
    assert pin.computeTotalMass(code) == pytest.approx(pin.computeTotalMass(base), rel=1e-15)
    mj = mujoco.MjModel.from_xml_string(ex.export_mjcf(moved, missing))
    md = mujoco.MjData(mj)
    iq, iv = mj_maps(code, mj)
    for q, v in random_states(code, seed=5):
        c = pin.centerOfMass(code, code.createData(), q)
        c0 = pin.centerOfMass(base, base.createData(), q)
        R = pin.Quaternion(q[3:7]).toRotationMatrix()
        np.testing.assert_allclose(c - c0, offset * R[:, 0], rtol=0, atol=1e-14)
        md.qpos[:], md.qvel[:] = to_mujoco(code, q, v, iq, iv)[:2]
        mujoco.mj_forward(mj, md)
        np.testing.assert_allclose(md.subtree_com[mj.body("trunk").id], c, rtol=0, atol=1e-12)
    np.testing.assert_allclose(mj.geom("trunk_box").pos, 0.0, atol=0)
