"""The MuJoCo cross-check: state conversion, the same controller, a short run against tripedal, the CLI."""
import json
import math

import numpy as np
import pinocchio as pin
import pytest

mujoco = pytest.importorskip("mujoco")

from robots.minitaur import mujoco_sim as ms  # noqa: E402
from robots.minitaur.hybrid import hybrid_of  # noqa: E402
from robots.registry import get_model  # noqa: E402
from stability import simulate  # noqa: E402
from studies.cli import main  # noqa: E402
from studies.jobs.crosscheck import CrosscheckError, format_crosscheck, run_crosscheck  # noqa: E402
from studies.store import json_text  # noqa: E402


@pytest.fixture(scope="module")
def robot():
    model = get_model("minitaur", gait="tripedal-vertical", contact="pinned")
    h = hybrid_of(model)
    mj = ms.load_model(h)
    return model, h, mj, ms.StateMap(h.pin_model, mj)


def random_state(h, rng):
    q = pin.randomConfiguration(h.pin_model, h.pin_model.lowerPositionLimit.clip(-1, 1),
                                h.pin_model.upperPositionLimit.clip(-1, 1))
    q[:3] = rng.normal(size=3)
    q[3:7] = rng.normal(size=4)
    q[3:7] /= np.linalg.norm(q[3:7])
    return q, rng.normal(size=h.nv)


def test_state_conversion_round_trips(robot):
    _, h, mj, smap = robot
    rng = np.random.default_rng(3)
    for _ in range(20):
        q, v = random_state(h, rng)
        qpos, qvel = smap.to_mujoco(q, v)
        q2, v2 = smap.to_pinocchio(qpos, qvel)
        np.testing.assert_allclose(q2, q, rtol=0, atol=1e-15)
        np.testing.assert_allclose(v2, v, rtol=0, atol=1e-14)
        qpos2, qvel2 = smap.to_mujoco(q2, v2)
        np.testing.assert_allclose(qpos2, qpos, rtol=0, atol=1e-15)
        np.testing.assert_allclose(qvel2, qvel, rtol=0, atol=1e-14)


def test_pure_trunk_rotation_known_case(robot):
    _, h, mj, smap = robot
    half = math.radians(90.0) / 2            # trunk yawed by +90 deg: trunk x = world y
    q = np.zeros(h.nq)
    q[3:7] = (0.0, 0.0, math.sin(half), math.cos(half))   # Pinocchio x y z w
    v = np.zeros(h.nv)
    v[:3] = (1.0, 0.0, 0.0)                  # forward in the trunk frame
    v[3:6] = (0.3, -0.2, 0.5)                # angular velocity, trunk frame
    qpos, qvel = smap.to_mujoco(q, v)
    np.testing.assert_allclose(qpos[3:7], (math.cos(half), 0.0, 0.0, math.sin(half)), atol=1e-15)   # w x y z
    np.testing.assert_allclose(qvel[:3], (0.0, 1.0, 0.0), atol=1e-15)      # world frame: rotated
    np.testing.assert_array_equal(qvel[3:6], v[3:6])                        # body frame: the same numbers


def test_mujoco_kinematics_of_the_converted_state(robot):
    """MuJoCo's own trunk velocity, toe positions, CoM and CoM velocity of the converted state
    are Pinocchio's (the CoM velocity is the apex condition)."""
    _, h, mj, smap = robot
    md, pd = mujoco.MjData(mj), h.pin_model.createData()
    rng = np.random.default_rng(5)
    velocity = np.zeros(6)
    for _ in range(10):
        q, v = random_state(h, rng)
        md.qpos[:], md.qvel[:] = smap.to_mujoco(q, v)
        mujoco.mj_forward(mj, md)
        mujoco.mj_subtreeVel(mj, md)
        rot = pin.Quaternion(q[3:7]).toRotationMatrix()
        mujoco.mj_objectVelocity(mj, md, mujoco.mjtObj.mjOBJ_BODY, mj.body("trunk").id, velocity, 0)
        np.testing.assert_allclose(velocity[3:], rot @ v[:3], atol=1e-12)    # (rot, lin), world axes
        np.testing.assert_allclose(velocity[:3], rot @ v[3:6], atol=1e-12)
        pin.framesForwardKinematics(h.pin_model, pd, q)
        for leg in h.legs:
            np.testing.assert_allclose(md.site_xpos[mj.site(f"{leg}_toe").id],
                                       pd.oMf[h.pin_model.getFrameId(f"{leg}_toe")].translation, atol=1e-12)
        com = pin.centerOfMass(h.pin_model, pd, q, v)
        trunk = mj.body("trunk").id
        np.testing.assert_allclose(md.subtree_com[trunk], com, atol=1e-12)
        np.testing.assert_allclose(md.subtree_linvel[trunk], pd.vcom[0], atol=1e-12)


def test_ctrl_is_tau_of_the_actuated_joints_by_name(robot):
    _, h, mj, smap = robot
    tau = np.arange(h.nv, dtype=float)
    ctrl = smap.ctrl(tau)
    for a in range(mj.nu):
        name = mj.joint(mj.actuator_trnid[a, 0]).name
        assert ctrl[a] == tau[h.pin_model.joints[h.pin_model.getJointId(name)].idx_v]


def test_flight_under_the_controller_matches_tripedal(robot):
    """No contact: the same rigid bodies and the same controller, so MuJoCo's Euler-type steps
    converge to tripedal's CVODES flight at first order (5e-4 s steps: 1e-4 m and 2e-3 m/s here)."""
    model, h, mj, smap = robot
    params = model.resolve({})
    p = model.vector(params)
    x0 = ms.lifted_start(model, params)
    x0[h.nq:] += np.random.default_rng(0).normal(scale=0.3, size=h.nv)    # so that every term acts
    duration = 0.04                          # s, the toes stay above the floor
    traj = simulate(model.system, x0, p, "flight", t_max=duration)
    assert traj.status == "time_limit"
    reference = traj.segments[-1].x[-1]
    md, tau = mujoco.MjData(mj), ms.controller_functions(h)[()]
    md.qpos[:], md.qvel[:] = smap.to_mujoco(x0[:h.nq], x0[h.nq:])
    while md.time < duration - 0.5 * mj.opt.timestep:
        mujoco.mj_step1(mj, md)
        assert md.ncon == 0
        md.ctrl[:] = smap.ctrl(tau(*smap.to_pinocchio(md.qpos, md.qvel), p))
        mujoco.mj_step2(mj, md)
    q, v = smap.to_pinocchio(md.qpos, md.qvel)
    assert np.max(np.abs(q - reference[:h.nq])) < 3e-4
    assert np.max(np.abs(v - reference[h.nq:])) < 5e-3


def test_settings_are_checked_and_named():
    with pytest.raises(ms.MujocoSimError, match="timestep_s"):
        ms.MujocoSettings(timestep_s=-1e-3)
    with pytest.raises(ms.MujocoSimError, match="solref"):
        ms.MujocoSettings(solref=(0.001,))
    with pytest.raises(ms.MujocoSimError, match="damping ratio"):
        ms.MujocoSettings(solref=(0.001, -1.0))
    model = get_model("minitaur", gait="tripedal-vertical", contact="pinned")
    with pytest.raises(CrosscheckError, match="engine"):
        run_crosscheck(model, model.resolve({}), 2, engine="bullet")
    with pytest.raises(CrosscheckError, match="stiffness"):
        run_crosscheck(model, model.resolve({}), 2, stiffness=1.0)


def test_a_short_run_hops_like_tripedal():
    """Three hops from the same start: no fall on either side, the first (simultaneous)
    touchdown agrees, apex heights within 1 cm (measured: <= 5.6 mm; the contact models differ,
    see the crosscheck job) and periods within 25 % (measured: <= 19 %)."""
    model = get_model("minitaur", gait="tripedal-vertical", contact="pinned")
    result = run_crosscheck(model, model.resolve({}), 3)
    assert result["hops_compared"] == 3 and result["falls"] == {"tripedal": None, "mujoco": None}
    assert result["start_state_max_abs_diff"] == 0.0
    assert result["apex_height_max_abs_diff_m"] < 0.01
    assert result["period_max_rel_diff"] < 0.25
    first = result["per_hop"][0]
    assert first["tripedal"]["touchdown_order"] == first["mujoco"]["touchdown_order"] == [["LB", "LF", "RB"]]
    for key in ("timestep_s", "solref", "solimp", "toe_radius_m", "friction", "cone", "condim", "options",
                "settled", "target"):
        assert key in result
    assert result["cone"] == "elliptic" and result["condim"] == 3 and result["friction"] == 0.8
    assert result["controller_stance_rule"]["rule"] == "contact" and result["controller_stance_rule"]["as_tripedal"]
    assert all(row["tripedal"]["touchdowns"] == row["tripedal"]["stance_entries"] for row in result["per_hop"])
    assert json.loads(json_text(result))["hops_compared"] == 3
    assert "target" in format_crosscheck(result)


def test_stance_rule_follows_the_model():
    pinned = get_model("minitaur", gait="tripedal-vertical", contact="pinned")
    compliant = get_model("minitaur", gait="tripedal-vertical", contact="compliant")
    rule = ms.controller_stance_rule(hybrid_of(pinned), pinned.resolve({}))
    assert rule["rule"] == "contact" and rule["stance_compression_m"] is None
    params = compliant.resolve({"stance_compression": 0.005})
    rule = ms.controller_stance_rule(hybrid_of(compliant), params)
    assert rule["rule"] == "compression" and rule["stance_compression_m"] == 0.005 and rule["as_tripedal"]
    assert not ms.controller_stance_rule(hybrid_of(compliant), params, "contact")["as_tripedal"]
    with pytest.raises(ms.MujocoSimError, match="stance_rule"):
        ms.controller_stance_rule(hybrid_of(compliant), params, "flag")
    with pytest.raises(ms.MujocoSimError, match="stance_compression"):
        ms.controller_stance_rule(hybrid_of(compliant), params, stance_compression=-1.0)


def test_sensed_stance_never_reads_the_contact_flag():
    """Under the compression rule a threshold no landing reaches keeps every leg in flight
    control although the toes land (MuJoCo only, a fraction of a second)."""
    model = get_model("minitaur", gait="tripedal-vertical", contact="compliant")
    params = model.resolve({"stance_compression": 0.05})
    result = ms.simulate_mujoco(hybrid_of(model), ms.lifted_start(model, params), params, 1, t_max=0.15)
    assert result["controller_stance_rule"]["rule"] == "compression"
    assert result["stance_entries"] == [] and result["stance_exits"] == []
    assert {td["leg"] for td in result["toe_touchdowns"]} == {"LF", "LB", "RB"}


def test_a_short_compliant_run_uses_the_sensed_rule_and_agrees_at_first_apex():
    """Compliant ground, stance_compression = 6.5 mm (tripedal's compliant robot hops 4 times
    there): MuJoCo runs the same sensed rule, and the first apex agrees within 5 mm (measured:
    1.7 mm) and its roll and pitch within 5 deg (measured: 3.2 and 0.3 deg); both sides count
    their toe touchdowns (tripedal's touchdown events, MuJoCo's contact onsets, which chatter)
    apart from the controller's stance entries."""
    model = get_model("minitaur", gait="tripedal-vertical", contact="compliant")
    result = run_crosscheck(model, model.resolve({"stance_compression": 0.0065}), 2)
    rule = result["controller_stance_rule"]
    assert rule["rule"] == "compression" and rule["stance_compression_m"] == 0.0065 and rule["as_tripedal"]
    assert result["options"]["contact"] == "compliant" and result["hops_compared"] == 2
    first = result["per_hop"][0]
    tri, mj = first["tripedal"], first["mujoco"]
    assert abs(tri["apex_height_m"] - mj["apex_height_m"]) < 0.005
    assert abs(tri["roll_rad"] - mj["roll_rad"]) < math.radians(5.0)
    assert abs(tri["pitch_rad"] - mj["pitch_rad"]) < math.radians(5.0)
    for side in (tri, mj):
        assert side["touchdowns"] >= 3 and 1 <= side["stance_entries"] <= 3
    assert tri["touchdown_order"] == mj["touchdown_order"] == [["LB", "LF", "RB"]]
    assert "compression" in format_crosscheck(result)


@pytest.mark.parametrize("argv, needle", [
    (["--engine", "bullet"], "--engine"),
    (["--hops", "0"], "--hops"),
    (["--timestep", "-0.001"], "--timestep"),
    (["--solref", "0.001", "-1"], "--solref"),
    (["--gait", "no-such-gait"], "no-such-gait"),
])
def test_cli_bad_input_exits_2_with_one_line(capsys, argv, needle):
    code = main(["crosscheck", "minitaur", *argv])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert needle in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_cli_crosscheck_is_for_the_robot_only(capsys):
    assert main(["crosscheck", "hopper", "--set", "kt=3"]) == 2
    assert "minitaur" in capsys.readouterr().err


@pytest.mark.slow
def test_mujoco_stiff_contact_reproduces_the_rigid_coulomb_orbit():
    """Issue 11's target on the one orbit the rigid Coulomb ground has (mu = 3.0, S = 6.5 mm:
    README, "The ground"): MuJoCo, stiffened toward rigid (solref 0.5 ms, timestep 0.25 ms), pronks
    20 hops from the same start under the same controller and settles on the same orbit: apex
    heights within 5 mm and periods within 3 % over the settled hops (measured Dec 21 2026: 0.081
    mm and 0.46 %), the touchdown order the same in every hop (RB, then LB, then LF), roll and
    pitch at apex within 0.01 rad (0.5 and 1.0 mrad). At MuJoCo's default softness (1 ms) the
    order of LB and LF flips from hop 3 on and MuJoCo settles on a period-2 pattern (5.8 mm,
    9.4 %): the agreement comes with the stiffness, as it must if both model the same rigid
    limit. About 140 s (tripedal's 20 coulomb hops in the VM, the suite's policy)."""
    model = get_model("minitaur")
    params = model.resolve({"friction": 3.0, "stance_compression": 0.0065})
    result = run_crosscheck(model, params, 20, solref=(0.0005, 1.0), timestep_s=0.00025)
    assert result["hops_reached"] == {"tripedal": 20, "mujoco": 20}
    assert result["falls"] == {"tripedal": None, "mujoco": None}
    settled = result["settled"]
    assert settled["apex_height_max_abs_diff_m"] < 0.005 and settled["period_max_rel_diff"] < 0.03
    assert result["target"]["met"]
    # what the two engines achieve here, with a margin of about 6x and 3x: a drift of either
    # model by a fraction of the bound shows
    assert settled["apex_height_max_abs_diff_m"] < 5e-4 and settled["period_max_rel_diff"] < 0.015
    assert result["touchdown_order_agrees"] == 20
    assert settled["roll_max_abs_diff_rad"] < 0.01 and settled["pitch_max_abs_diff_rad"] < 0.01
    assert result["tripedal"]["contact"]["max_friction_utilisation"] <= 1 + 1e-9
    assert result["tripedal"]["contact"]["min_normal_force_N"] >= -1e-9


@pytest.mark.slow
def test_mujoco_stiff_contact_against_the_rigid_coulomb_pronk_at_the_default_friction():
    """Issue 11's target at the default mu = 0.8 (S = 6.5 mm): MuJoCo stiffened toward rigid
    (solref 0.5 ms, timestep 0.25 ms) against the rigid Coulomb ground, from the same start under
    the same controller. Measured Dec 22 2026 after the slide from rest stopped needing an
    impulse (robots/minitaur/coulomb.py, slip0): no fall in either; the same touchdown order in
    all 20 hops; apex heights within 1.1 mm hop by hop (0.20 mm over hops 11-20), periods within
    1.09 % (0.32 %), both settling on the same period-2 pronk (0.2531 / 0.2404 s against 0.2524 /
    0.2403 s, apex 0.1830 / 0.1848 against 0.1832 / 0.1849 m), both drifting backwards (-0.125 m/s).
    Under the onset kick (until that day) the periods differed by up to 6.5 %, the touchdown order
    in 2 hops, and the rigid model was near period 3. A model that fell, reordered a touchdown,
    drifted in height or period, or lost the period-2 pattern would fail. About 190 s."""
    model = get_model("minitaur")
    params = model.resolve({"friction": 0.8, "stance_compression": 0.0065})
    result = run_crosscheck(model, params, 20, solref=(0.0005, 1.0), timestep_s=0.00025)
    assert result["hops_reached"] == {"tripedal": 20, "mujoco": 20}
    assert result["falls"] == {"tripedal": None, "mujoco": None}
    assert result["touchdown_order_agrees"] == 20
    assert result["apex_height_max_abs_diff_m"] < 0.002 and result["period_max_rel_diff"] < 0.02
    assert result["settled"]["apex_height_max_abs_diff_m"] < 5e-4 and result["settled"]["period_max_rel_diff"] < 0.01
    mean = result["mean"]
    assert abs(mean["period_s"]["tripedal"] / mean["period_s"]["engine"] - 1) < 0.005
    assert mean["fore_aft_speed_m_s"]["tripedal"] < -0.05 and mean["fore_aft_speed_m_s"]["engine"] < -0.05
    for engine in ("tripedal", "mujoco"):      # both settle on period 2
        periods = [h[engine]["period_s"] for h in result["per_hop"][10:]]
        assert max(abs(a - b) for a, b in zip(periods[2:], periods[:-2])) < 2e-3, engine
        assert abs(periods[-1] - periods[-2]) > 5e-3, engine
    contact = result["tripedal"]["contact"]
    assert contact["max_friction_utilisation"] <= 1 + 1e-9 and contact["min_normal_force_N"] >= -1e-9
