"""The Minitaur in MuJoCo under the project's own controller: an independent cross-check.

The robot is the MJCF of :func:`robots.minitaur.export.export_mjcf` (written from the same
Pinocchio model, loaded from the string), the contact is MuJoCo's (soft, frictional, unilateral:
toe spheres on a plane, elliptic cone, condim 3), the controller is the project's (the SAME
CasADi expressions, ``MinitaurRobot.controller``, one ``casadi.Function`` (q, v, p) -> tau per
stance set, evaluated numerically at every MuJoCo step with ``ctrl`` = tau of the actuated
joints: the motors have gear 1, so ctrl is the generalized force). Nothing of the project's
contact model (pinned, no-slip, bilateral toes; plastic impacts) is used.

Coordinates (:class:`StateMap`): Pinocchio's free flyer q = (p, quaternion x y z w, legs),
v = (linear and angular velocity in the trunk frame, leg rates); MuJoCo's free joint
qpos = (p, quaternion w x y z, legs), qvel = (linear velocity in the WORLD frame, angular velocity
in the trunk frame, leg rates). So v_lin_mj = R v_lin_pin, the angular velocities are equal, and
the leg coordinates are the same numbers (joints matched by name).

Controller stance per leg (the controller's switch; MuJoCo's contact knows nothing of it). The
rule follows the tripedal model's (:func:`controller_stance_rule`; ``stance_rule=`` of
:func:`simulate_mujoco` overrides it, for studies):

* ``"contact"`` (the robot built with ``contact = pinned``, whose stance set is its contact set):
  enter stance when MuJoCo reports the leg's toe geom in contact with the floor (a contact in
  ``d.contact``, i.e. penetration >= 0: margin and gap are 0) and the leg is *armed*; leave
  stance when the contact is lost (reason "contact lost": tripedal's liftoff by normal force,
  whose MuJoCo counterpart is the toe leaving the floor), or when the extension is back at the
  rest length while extending, r >= rho and r' > 0 (reason "extension at rest length", as
  tripedal's ``liftoff_extension`` guard); a leg that left stance by extension while its toe
  still touches is disarmed until the contact is lost (so it cannot re-enter stance at once and
  chatter); legs start armed.
* ``"compression"`` (``contact = compliant``: the sensed switch of :mod:`robots.minitaur.modes`,
  the same parameter): enter stance when the compression reaches the threshold,
  rho - r >= ``stance_compression``; leave when r >= rho while r' > 0 (reason "extension at rest
  length"). Hysteresis, and the contact flag is never read: a toe may touch with the leg in
  flight control, and a leg may be in stance with its toe in the air.

The toes' ground contacts are recorded apart from the controller's switch, under either rule:
``toe_touchdowns`` (contact onsets, every re-contact counted) and ``toe_liftoffs`` (contact
losses, with the contact's duration [s] and normal impulse [N s]), against ``stance_entries``
and ``stance_exits`` (time, leg, reason) of the controller.

Each step: ``mj_step1`` (kinematics, contacts, velocities of the current state), the stance
update, the failure checks, the apex check, ctrl = tau(q, v, p) of the stance set, ``mj_step2``
(constraint forces and the ``implicitfast`` integration).

Per hop (apex to apex, the start is an apex as in tripedal's simulation) it records the apex:
the whole-robot CoM's vertical velocity (MuJoCo's ``subtree_linvel`` of the trunk, every body is
its descendant) crossing zero downward while no leg is in stance and no toe touches, located by
linear interpolation between the two steps (time, CoM height, trunk x, y, roll, pitch, yaw: ZYX
angles of :func:`robots.minitaur.diagnostics.rpy`); the toe touchdowns and liftoffs, the stance
entries and exits; the toes' slip (the horizontal speed of the toe sphere's material point at the contact
point, integrated over each contact), the deepest penetration and the largest friction ratio
|f_t| / f_n at a normal force of at least 5 % of the weight.

Falls, the same conditions as tripedal's failure guards, evaluated on MuJoCo's state: the trunk
box's lowest corner at z <= 0 (``trunk_ground``), a 5-bar knee at z <= 0 (``knee_ground``),
|roll| or |pitch| beyond the ``tip_over_limit`` parameter (``roll_limit``, ``pitch_limit``), an
extension outside the 5-bar's reach [l2 - l1, l2 + l1] (``leg_range``); also a non-finite state
or controller output (``not_finite``). A fall records its time, reason, the hop it happened in
(apexes reached + 1) and the trunk's roll, pitch and yaw then. Heights are from z = 0, where the toe centres touch (the
floor plane sits at z = -toe_radius).
"""
from __future__ import annotations

import itertools
import math
import time
from dataclasses import asdict, dataclass
from typing import Mapping, Sequence

import casadi as ca
import numpy as np

from robots.minitaur import export as ex
from robots.minitaur.diagnostics import rpy
from robots.minitaur.pinocchio_model import leg_indices
from stability.system import FastFunction

#: Fraction of the robot's weight above which a contact's friction ratio |f_t| / f_n is recorded
#: (near touchdown and liftoff f_n passes through 0 and the ratio means nothing).
FRICTION_RATIO_LOAD = 0.05
#: The controller's stance rules (module docstring): by MuJoCo's toe contact, or sensed compression.
STANCE_RULES = ("contact", "compression")


class MujocoSimError(ValueError):
    """A bad setting of the MuJoCo simulation; the message names it and its value."""


def _mujoco():
    try:
        import mujoco
    except ImportError as exc:  # an optional dependency (pip install tripedal[mujoco])
        raise MujocoSimError(f"the MuJoCo cross-check needs the mujoco package (pip install -e '.[mujoco]'): "
                             f"{exc}") from None
    return mujoco


@dataclass(frozen=True)
class MujocoSettings:
    """What MuJoCo is told, all passed to :func:`robots.minitaur.export.export_mjcf` (defaults and
    their reasons there): timestep [s], solref (time constant [s], damping ratio [1]), solimp
    (dmin, dmax, width [m], midpoint, power), toe sphere radius [m], friction coefficient mu [1]
    (sliding; the torsional and rolling ones are the exporter's 0.005 and 0.0001)."""

    timestep_s: float = ex.DEFAULT_TIMESTEP_S
    solref: tuple[float, float] = ex.DEFAULT_SOLREF
    solimp: tuple[float, float, float, float, float] = ex.DEFAULT_SOLIMP
    toe_radius_m: float = ex.DEFAULT_TOE_RADIUS_M
    friction: float = ex.DEFAULT_FRICTION

    def __post_init__(self):
        for name in ("timestep_s", "toe_radius_m", "friction"):
            _check_positive(name, getattr(self, name), "")
        for name, size in (("solref", 2), ("solimp", 5)):
            values = getattr(self, name)
            try:
                values = tuple(float(x) for x in values)
            except (TypeError, ValueError):
                raise MujocoSimError(f"{name} = {values!r} must be {size} numbers") from None
            if len(values) != size:
                raise MujocoSimError(f"{name} = {values!r} must be {size} numbers")
            object.__setattr__(self, name, values)
        # solref as (time constant [s], damping ratio [1]): MuJoCo reads negative numbers as
        # (-stiffness, -damping), another parametrisation, so both must be > 0 here.
        _check_positive("solref time constant", self.solref[0], " s")
        _check_positive("solref damping ratio", self.solref[1], "")

    def report(self) -> dict:
        """The settings as a report states them (plus what the MJCF fixes: cone, condim, integrator)."""
        out = asdict(self)
        out["solref"], out["solimp"] = list(self.solref), list(self.solimp)
        return {**out, "cone": "elliptic", "condim": 3, "integrator": "implicitfast"}


def _check_positive(name: str, value, unit: str) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise MujocoSimError(f"{name} = {value!r}{unit} must be a finite number > 0")


def lifted_start(model, params: Mapping[str, float]) -> np.ndarray:
    """The full Pinocchio state x = (q, v) a simulation of ``model`` starts from: its start point
    (section coordinates) lifted by its section, as the simulate job does."""
    sec, p = model.section, model.vector(params)
    zs, ps = ca.SX.sym("z", sec.nz), ca.SX.sym("p", model.system.np)
    lift = ca.Function("lift", [zs, ps], [sec.lift(zs, ps)])
    return np.asarray(lift(model.start_point(params), p), float).reshape(-1)


def load_model(h, settings: MujocoSettings = MujocoSettings()):
    """The MuJoCo model of robot ``h`` (its parameter file and missing leg) with ``settings``;
    ExportError (a ValueError naming the setting) for a bad one."""
    mujoco = _mujoco()
    xml = ex.export_mjcf(h.params, h.gait.missing_leg, friction=settings.friction, timestep=settings.timestep_s,
                         toe_radius=settings.toe_radius_m, solref=settings.solref, solimp=settings.solimp)
    return mujoco.MjModel.from_xml_string(xml)


class StateMap:
    """Pinocchio (q, v) <-> MuJoCo (qpos, qvel) for one pin.Model and its exported MjModel
    (joints matched by name; see the module docstring), and tau -> ctrl."""

    def __init__(self, pin_model, mj_model):
        mujoco = _mujoco()
        if mj_model.jnt_type[0] != mujoco.mjtJoint.mjJNT_FREE or pin_model.joints[1].shortname() != "JointModelFreeFlyer":
            raise MujocoSimError("the first joint of both models must be the trunk's free joint")
        if (mj_model.nq, mj_model.nv) != (pin_model.nq, pin_model.nv):
            raise MujocoSimError(f"MuJoCo (nq, nv) = {(mj_model.nq, mj_model.nv)}, Pinocchio {(pin_model.nq, pin_model.nv)}")
        iq, iv = [], []
        for j in range(2, pin_model.njoints):
            jid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, pin_model.names[j])
            if jid < 0:
                raise MujocoSimError(f"joint {pin_model.names[j]!r} is not in the MuJoCo model")
            iq.append(mj_model.jnt_qposadr[jid])
            iv.append(mj_model.jnt_dofadr[jid])
        self.nq, self.nv = pin_model.nq, pin_model.nv
        self.qpos_index = np.array(iq, dtype=int)   # MuJoCo qpos index of Pinocchio q[7:]
        self.qvel_index = np.array(iv, dtype=int)   # MuJoCo qvel index of Pinocchio v[6:]
        dof_to_v = {int(d): 6 + k for k, d in enumerate(iv)}
        # Pinocchio v index of each actuator's joint (gear 1: ctrl[a] = tau[v index])
        self.ctrl_from = np.array([dof_to_v[int(mj_model.jnt_dofadr[mj_model.actuator_trnid[a, 0]])]
                                   for a in range(mj_model.nu)], dtype=int)

    def to_mujoco(self, q, v) -> tuple[np.ndarray, np.ndarray]:
        """(qpos, qvel) of the Pinocchio state (q, v); the quaternion is copied, not normalised."""
        q, v = np.asarray(q, float), np.asarray(v, float)
        x, y, z, w = q[3:7]
        qpos, qvel = np.empty(self.nq), np.empty(self.nv)
        qpos[:3], qpos[3:7] = q[:3], (w, x, y, z)
        qpos[self.qpos_index] = q[7:]
        qvel[:3] = _rotation_xyzw(q[3:7]) @ v[:3]
        qvel[3:6] = v[3:6]
        qvel[self.qvel_index] = v[6:]
        return qpos, qvel

    def to_pinocchio(self, qpos, qvel) -> tuple[np.ndarray, np.ndarray]:
        """(q, v) of the MuJoCo state (qpos, qvel); the inverse of :meth:`to_mujoco`."""
        qpos, qvel = np.asarray(qpos, float), np.asarray(qvel, float)
        w, x, y, z = qpos[3:7]
        q, v = np.empty(self.nq), np.empty(self.nv)
        q[:3], q[3:7] = qpos[:3], (x, y, z, w)
        q[7:] = qpos[self.qpos_index]
        v[:3] = _rotation_xyzw(q[3:7]).T @ qvel[:3]
        v[3:6] = qvel[3:6]
        v[6:] = qvel[self.qvel_index]
        return q, v

    def ctrl(self, tau) -> np.ndarray:
        """MuJoCo ``ctrl`` (one motor per actuated joint, gear 1) of the generalized force tau (nv)."""
        return np.asarray(tau, float)[self.ctrl_from]


def _rotation_xyzw(quat) -> np.ndarray:
    """Rotation matrix of the quaternion (x, y, z, w), normalised first."""
    x, y, z, w = np.asarray(quat, float) / np.linalg.norm(quat)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def controller_functions(h) -> dict[tuple[str, ...], FastFunction]:
    """One numeric (q, v, p) -> tau (nv) per stance set of ``h.legs`` (legs in model order), from
    ``h.controller`` (the expressions tripedal's modes use)."""
    q, v, p = ca.SX.sym("q", h.nq), ca.SX.sym("v", h.nv), ca.SX.sym("p", len(h.parameters))
    out = {}
    for k in range(len(h.legs) + 1):
        for stance in itertools.combinations(h.legs, k):
            tau = ca.densify(h.controller(q, v, stance, p).tau)
            out[stance] = FastFunction(ca.Function(f"tau_{'_'.join(stance) or 'flight'}", [q, v, p], [tau]))
    return out


def _knee_function(h) -> FastFunction:
    q = ca.SX.sym("q", h.nq)
    return FastFunction(ca.Function("knee_heights", [q], [ca.vertcat(*h.knee_heights(q))]))


def _fall(h, q: np.ndarray, knees: FastFunction, tip_over: float) -> str | None:
    """The first failure condition ``q`` meets (module docstring), or None."""
    if not np.all(np.isfinite(q)):
        return "not_finite"
    rot = _rotation_xyzw(q[3:7])
    half = 0.5 * np.asarray(h.params.trunk_box_size_m)
    if q[2] - float(np.abs(rot[2]) @ half) <= 0.0:
        return "trunk_ground"
    if float(np.min(knees(q))) <= 0.0:
        return "knee_ground"
    roll, pitch, _ = rpy(q[3:7])
    if abs(roll) > tip_over:
        return "roll_limit"
    if abs(pitch) > tip_over:
        return "pitch_limit"
    lo, hi = h.params.min_extension_m, h.params.max_extension_m
    for leg in h.legs:
        r = q[leg_indices(h.pin_model, leg).q_extension]
        if not lo <= r <= hi:
            return "leg_range"
    return None


#: tripedal contact models whose controller senses stance from leg compression (robots.minitaur.modes)
SENSED_CONTACTS = ("compliant", "coulomb")


def controller_stance_rule(h, params: Mapping[str, float], rule: str | None = None,
                           stance_compression: float | None = None) -> dict:
    """The controller's stance rule MuJoCo runs robot ``h`` under (module docstring), as a report
    states it: ``rule`` (default: the tripedal model's, ``"compression"`` for ``contact =
    compliant`` or ``coulomb``, ``"contact"`` for ``pinned``), its enter and leave conditions and, for
    ``"compression"``, the threshold [m] (default: ``params["stance_compression"]``, else the
    robot's default)."""
    model_contact = getattr(h, "contact", "pinned")
    if rule is None:
        rule = "compression" if model_contact in SENSED_CONTACTS else "contact"
    if rule not in STANCE_RULES:
        raise MujocoSimError(f"stance_rule = {rule!r}: expected one of {', '.join(STANCE_RULES)}")
    leave = "r >= rho while r' > 0 (extension at rest length)"
    if rule == "contact":
        return {"rule": "contact", "enter": "MuJoCo reports the toe in contact (leg armed)",
                "leave": f"contact lost, or {leave}; a leg leaving by extension on the ground is disarmed "
                         f"until its contact is lost", "stance_compression_m": None,
                "model_contact": model_contact, "as_tripedal": model_contact not in SENSED_CONTACTS}
    if stance_compression is None:
        from robots.minitaur.robot import STANCE_COMPRESSION
        stance_compression = params.get("stance_compression", STANCE_COMPRESSION)
    _check_positive("stance_compression", stance_compression, " m")
    sc = float(stance_compression)
    return {"rule": "compression", "enter": f"rho - r >= stance_compression = {sc:g} m", "leave": leave,
            "stance_compression_m": sc, "model_contact": model_contact, "as_tripedal": model_contact in SENSED_CONTACTS}


def simulate_mujoco(h, x0, params: Mapping[str, float], hops: int, t_max: float,
                    settings: MujocoSettings = MujocoSettings(), stance_rule: str | None = None,
                    stance_compression: float | None = None) -> dict:
    """Run robot ``h`` in MuJoCo from the Pinocchio state ``x0`` = (q, v) until ``hops`` apexes, a
    fall, or ``t_max`` [s] of simulated time, under the controller at ``params`` (the model's
    resolved parameters, names of ``h.parameter_names``) with the stance rule of
    :func:`controller_stance_rule` (the model's unless ``stance_rule`` / ``stance_compression`` say
    otherwise). See the module docstring for what is recorded; times in s, lengths in m, angles
    in rad."""
    mujoco = _mujoco()
    if isinstance(hops, bool) or not isinstance(hops, int) or hops < 1:
        raise MujocoSimError(f"hops = {hops!r} must be an integer >= 1")
    if not (isinstance(t_max, (int, float)) and math.isfinite(t_max) and t_max > 0):
        raise MujocoSimError(f"t_max = {t_max!r} must be a finite number of seconds > 0")
    rule_report = controller_stance_rule(h, params, stance_rule, stance_compression)
    rule, compression_on = rule_report["rule"], rule_report["stance_compression_m"]
    wall = time.perf_counter()
    m = load_model(h, settings)
    d = mujoco.MjData(m)
    smap = StateMap(h.pin_model, m)
    x0 = np.asarray(x0, float)
    d.qpos[:], d.qvel[:] = smap.to_mujoco(x0[: h.nq], x0[h.nq:])
    p = np.array([params[n] for n in h.parameter_names], float)
    rho = {leg: params[f"rest_length_{leg}"] for leg in h.legs}
    ext = {leg: leg_indices(h.pin_model, leg) for leg in h.legs}
    tau_of, knees = controller_functions(h), _knee_function(h)
    tip_over = float(params["tip_over_limit"])
    floor, trunk = m.geom("floor").id, m.body("trunk").id
    toe_id = {leg: m.geom(f"{leg}_toe").id for leg in h.legs}
    toe_geom = {g: leg for leg, g in toe_id.items()}
    weight = h.params.total_mass_kg * h.params.gravity_m_s2
    velocity, force = np.zeros(6), np.zeros(6)

    stance: set[str] = set()
    disarmed: set[str] = set()
    touching: set[str] = set()
    toe_touchdowns, toe_liftoffs, entries, exits, apexes, slips = [], [], [], [], [], []
    slip_now = dict.fromkeys(h.legs, 0.0)
    since, impulse = dict.fromkeys(h.legs, 0.0), dict.fromkeys(h.legs, 0.0)
    penetration, friction_ratio = 0.0, 0.0
    previous, armed, fall, steps = None, False, None, 0
    while True:
        mujoco.mj_step1(m, d)
        t = float(d.time)
        q, v = smap.to_pinocchio(d.qpos, d.qvel)
        contact = {}
        for i in range(d.ncon):
            g1, g2 = int(d.contact.geom1[i]), int(d.contact.geom2[i])
            other = g2 if g1 == floor else g1 if g2 == floor else None
            if other in toe_geom:
                contact[toe_geom[other]] = i
                penetration = max(penetration, -float(d.contact.dist[i]))
        for leg in h.legs:       # the toes' ground contact, whatever the controller does
            if leg in contact and leg not in touching:
                toe_touchdowns.append({"time": t, "leg": leg})
                since[leg], impulse[leg] = t, 0.0
            elif leg in touching and leg not in contact:
                toe_liftoffs.append({"time": t, "leg": leg, "contact_s": t - since[leg], "impulse_Ns": impulse[leg]})
        touching = set(contact)
        for leg in h.legs:       # the controller's stance switch
            r, r_dot = q[ext[leg].q_extension], v[ext[leg].v_extension]
            if leg in stance:
                if rule == "contact" and leg not in contact:
                    stance.discard(leg)
                    exits.append({"time": t, "leg": leg, "reason": "contact lost"})
                elif r >= rho[leg] and r_dot > 0.0:
                    stance.discard(leg)
                    if rule == "contact" and leg in contact:
                        disarmed.add(leg)
                    exits.append({"time": t, "leg": leg, "reason": "extension at rest length"})
            elif rule == "compression":
                if rho[leg] - r >= compression_on:
                    stance.add(leg)
                    entries.append({"time": t, "leg": leg})
            elif leg not in contact:
                disarmed.discard(leg)
            elif leg not in disarmed:
                stance.add(leg)
                entries.append({"time": t, "leg": leg})
        for leg in h.legs:   # toe slip: horizontal speed of the sphere's material point at the contact point
            if leg in contact:
                gid = toe_id[leg]
                mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_GEOM, gid, velocity, 0)
                point = velocity[3:] + np.cross(velocity[:3], d.contact.pos[contact[leg]] - d.geom_xpos[gid])
                slip_now[leg] += float(np.hypot(point[0], point[1])) * m.opt.timestep
            elif slip_now[leg] > 0.0:
                slips.append(slip_now[leg])
                slip_now[leg] = 0.0
        fall = _fall(h, q, knees, tip_over)
        if fall is not None:
            fall = _fall_record(t, fall, len(apexes), q)
            break
        mujoco.mj_subtreeVel(m, d)
        vz, com_z = float(d.subtree_linvel[trunk, 2]), float(d.subtree_com[trunk, 2])
        roll, pitch, yaw = rpy(q[3:7])
        sample = (t, vz, com_z, float(q[0]), float(q[1]), roll, pitch, yaw)
        if armed and previous is not None and previous[1] > 0.0 >= vz and not stance and not contact:
            apexes.append(_apex(previous, sample))
            if len(apexes) >= hops:
                break
        armed = armed or vz < 0.0
        previous = sample
        if t >= t_max:
            break
        tau = tau_of[tuple(leg for leg in h.legs if leg in stance)](q, v, p)
        if not np.all(np.isfinite(tau)):
            fall = _fall_record(t, "not_finite", len(apexes), q)
            break
        d.ctrl[:] = smap.ctrl(tau)
        mujoco.mj_step2(m, d)
        steps += 1
        for leg, i in contact.items():   # the forces of this step's contacts (efc_force of mj_step2)
            mujoco.mj_contactForce(m, d, i, force)
            impulse[leg] += float(force[0]) * m.opt.timestep
            if force[0] >= FRICTION_RATIO_LOAD * weight:
                friction_ratio = max(friction_ratio, float(np.hypot(force[1], force[2]) / force[0]))
    slips += [s for s in slip_now.values() if s > 0.0]
    status = "failure" if fall else ("stopped" if len(apexes) >= hops else "time_limit")
    return {
        "engine": "mujoco", "mujoco_version": mujoco.__version__, "settings": settings.report(),
        "controller_stance_rule": rule_report,
        "apexes": apexes, "toe_touchdowns": toe_touchdowns, "toe_liftoffs": toe_liftoffs,
        "stance_entries": entries, "stance_exits": exits, "fall": fall, "status": status,
        "duration_s": float(d.time), "steps": steps, "max_penetration_m": penetration,
        "max_toe_slip_m": max(slips, default=0.0), "max_friction_ratio": friction_ratio,
        "wall_time_s": time.perf_counter() - wall,
    }


def _fall_record(t: float, reason: str, apexes: int, q: np.ndarray) -> dict:
    """A fall as reported (module docstring): time, reason, hop, trunk roll/pitch/yaw [rad]."""
    angles = rpy(q[3:7]) if np.all(np.isfinite(q[3:7])) else (math.nan,) * 3
    return {"time": t, "reason": reason, "hop": apexes + 1,
            **dict(zip(("roll_rad", "pitch_rad", "yaw_rad"), map(float, angles)))}


def _apex(a: Sequence[float], b: Sequence[float]) -> dict:
    """The apex between samples a and b (vz from > 0 to <= 0), every quantity linear in time."""
    s = a[1] / (a[1] - b[1])
    yaw_b = a[7] + math.remainder(b[7] - a[7], 2 * math.pi)
    at = [ai + s * (bi - ai) for ai, bi in zip(a, (*b[:7], yaw_b))]
    keys = ("time", "vz", "com_height_m", "trunk_x_m", "trunk_y_m", "roll_rad", "pitch_rad", "yaw_rad")
    out = dict(zip(keys, at))
    out.pop("vz")
    return out
