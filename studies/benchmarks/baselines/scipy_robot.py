"""Plain SciPy + Pinocchio baseline for one simulated hop of the three-legged Minitaur.

The robot hop written the way a researcher writes it first, as the benchmark baseline for and an
independent cross-check of tripedal's event-driven simulation (``stability.simulate`` on the
CasADi transcription of the model, ``robots.minitaur.hybrid``):

* every mode (contact set) is integrated by ``scipy.integrate.solve_ivp`` (DOP853, the same
  rtol = 1e-10 / atol = 1e-12 as tripedal's ``simulate``) with one terminal event per guard of
  the mode, its ``direction`` set (touchdown, liftoff by force, apex and failures falling;
  liftoff by extension rising);
* the rigid-body dynamics are **Pinocchio's own numeric calls** on the same ``pin.Model``:
  ``pin.aba`` in flight, ``pin.constraintDynamics`` with one ``RigidConstraintModel``
  (CONTACT_3D, LOCAL_WORLD_ALIGNED) per stance toe (exact KKT solve: mu = 0, one iteration),
  ``data.lambda_c`` being the ground's force on the toes, and ``pin.impulseDynamics`` (restitution
  0) for the plastic touchdowns of the new contact set. tripedal evaluates its own SX
  transcription of ABA / CRBA / RNEA (``robots.minitaur.casadi_dynamics``) instead: these are
  independent implementations of the same mechanics;
* the configuration rate is written out: base position rate R(quat) v_lin, quaternion rate
  0.5 quat * (omega, 0) (Hamilton product, Pinocchio's (x, y, z, w) order), joints q' = v;
* the guards are the same quantities computed numerically with Pinocchio: toe height and
  velocity (``forwardKinematics`` + frame placement / velocity / classical acceleration, world
  axes), with the same lift-off margin as the model (``TOUCHDOWN_LOOKAHEAD``,
  ``LANDING_SPEED``); normal force = z component of ``lambda_c``; extension minus rest length;
  CoM vertical velocity (``pin.centerOfMass(model, data, q, v)``); the failure geometry
  (trunk box corner, 5-bar knees, roll / pitch, leg range) in NumPy.

What is *shared* with tripedal, on purpose: the controller. Its torque tau(q, v, p) is tripedal's
own control law (``MinitaurHybrid.controller``, the SX of ``robots.minitaur.controller`` with the
voltage or template calibration) turned into one numeric CasADi function per mode and evaluated
through CasADi's buffer interface. Both codes therefore apply the same control law; the
comparison is of the rigid-body dynamics, the guards and the integration/event loop.

Event rules (the minimum a correct hop needs, the same as tripedal's):

* at the start of a mode, a guard already within ``ZERO_BAND`` of zero and moving its firing way
  fires at once (a zero-duration segment): this is how the coplanar toes of the start pose land
  together, one after the other in leg order. (A solve_ivp event only fires on a sign change,
  and a toe left at -1e-17 m would otherwise sink through the ground unseen.)
* the apex guard is left out of a flight that starts on an apex (the start state, or after an
  apex): in flight the CoM's vertical acceleration is -g, so the apex cannot fire again there.
* several terminal events in one solver step: the earliest fires (solve_ivp's rule), ties (equal
  to round-off, e.g. coplanar toes) broken by guard order.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp

from robots.minitaur.hybrid import build_hybrid
from robots.minitaur.modes import LANDING_SPEED, TOUCHDOWN_LOOKAHEAD, mode_name, smooth_positive
from robots.minitaur.pinocchio_model import leg_indices
from robots.minitaur.robot import DEFAULT_GAIT
from stability.system import FastFunction

__all__ = ["ScipyRobot", "simulate_hop", "get_robot", "start_state", "ZERO_BAND", "TIE_TIME"]

ZERO_BAND = 1e-9    #: |g| below this at the start of a mode counts as "on the guard" (tripedal's value)
TIE_TIME = 1e-12    #: s, terminal events this close count as one instant; the first in guard order fires
FALLING, RISING = -1.0, 1.0


@dataclass
class _Guard:
    name: str
    direction: float
    next_mode: str | None = None
    failure: str | None = None


@dataclass
class _Mode:
    name: str
    stance: tuple[str, ...]
    guards: list[_Guard]
    data: pin.Data
    contact_models: object = None
    contact_datas: object = None
    torque: FastFunction = None
    toes_swing: list[tuple[str, int]] = field(default_factory=list)


class ScipyRobot:
    """The robot's pieces for the baseline: Pinocchio model, per-mode contact models, controllers."""

    def __init__(self, gait: str = DEFAULT_GAIT, calibration: str = "voltage"):
        t0 = time.perf_counter()
        self.hybrid = h = build_hybrid(gait, calibration, contact="pinned")
        self.model = h.pin_model
        self.params = h.params
        self.legs = h.legs
        self.nq, self.nv = self.model.nq, self.model.nv
        self.parameter_names = h.parameter_names
        self.defaults = {p.name: p.default for p in h.parameters}
        self.idx = {leg: leg_indices(self.model, leg) for leg in self.legs}
        self.toe = {leg: self.model.getFrameId(f"{leg}_toe") for leg in self.legs}
        self.kin = self.model.createData()
        self.settings = pin.ProximalSettings(1e-14, 1e-14, 0.0, 1)  # mu = 0, 1 iteration: exact KKT solve
        self.modes: dict[str, _Mode] = {}
        qs, vs, ps = ca.SX.sym("q", self.nq), ca.SX.sym("v", self.nv), ca.SX.sym("p", len(self.parameter_names))
        import itertools
        for k in range(len(self.legs) + 1):
            for stance in itertools.combinations(self.legs, k):
                name = mode_name(stance)
                tau = h.controller(qs, vs, stance, ps).tau
                torque = FastFunction(ca.Function(f"tau_{name.replace('+', '_')}", [qs, vs, ps], [ca.densify(tau)]))
                mode = _Mode(name, stance, self._guards(stance), self.model.createData(), torque=torque)
                if stance:
                    mode.contact_models = self._contact_models(stance)
                    mode.contact_datas = pin.StdVec_RigidConstraintData()
                    for cm in mode.contact_models:
                        mode.contact_datas.append(cm.createData())
                    pin.initConstraintDynamics(self.model, mode.data, mode.contact_models, mode.contact_datas)
                self.modes[name] = mode
        # impact data: one per contact set (the new set of a touchdown)
        self.impacts = {}
        for name, mode in self.modes.items():
            if mode.stance:
                data = self.model.createData()
                cds = pin.StdVec_RigidConstraintData()
                for cm in mode.contact_models:
                    cds.append(cm.createData())
                pin.initConstraintDynamics(self.model, data, mode.contact_models, cds)
                self.impacts[name] = (data, mode.contact_models, cds)
        self.build_time = time.perf_counter() - t0
        self.n_rhs = self.n_dynamics = 0

    # -- model pieces ---------------------------------------------------------------------------
    def _contact_models(self, stance):
        models = pin.StdVec_RigidConstraintModel()
        for leg in stance:
            frame = self.model.frames[self.toe[leg]]
            models.append(pin.RigidConstraintModel(pin.ContactType.CONTACT_3D, self.model, frame.parentJoint,
                                                   frame.placement, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED))
        return models

    def _guards(self, stance):
        guards = []
        for leg in self.legs:
            if leg not in stance:
                new = tuple(l for l in self.legs if l in stance or l == leg)
                guards.append(_Guard(f"touchdown_{leg}", FALLING, mode_name(new)))
        for leg in stance:
            rest = mode_name(tuple(l for l in stance if l != leg))
            guards.append(_Guard(f"liftoff_force_{leg}", FALLING, rest))
            guards.append(_Guard(f"liftoff_extension_{leg}", RISING, rest))
        guards += [
            _Guard("trunk_ground", FALLING, failure="the trunk touched the ground"),
            _Guard("knee_ground", FALLING, failure="a 5-bar knee touched the ground"),
            _Guard("roll_limit", FALLING, failure="tip-over: |roll| exceeded tip_over_limit"),
            _Guard("pitch_limit", FALLING, failure="tip-over: |pitch| exceeded tip_over_limit"),
            _Guard("leg_range", FALLING, failure="a leg extension left the 5-bar's reach"),
        ]
        if not stance:
            guards.append(_Guard("apex", FALLING, "flight"))
        return guards

    def parameter_vector(self, params=None) -> np.ndarray:
        values = dict(self.defaults)
        unknown = set(params or {}) - set(values)
        if unknown:
            raise KeyError(f"unknown parameters {sorted(unknown)}; known: {self.parameter_names}")
        values.update(params or {})
        return np.array([float(values[n]) for n in self.parameter_names])

    # -- dynamics ---------------------------------------------------------------------------------
    @staticmethod
    def rotation(quat):
        x, y, z, w = quat
        return np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])

    def configuration_rate(self, q, v):
        """q' = (R(quat) v_lin, 0.5 quat * (omega, 0), joint rates), written out in scalars.

        (np.cross costs ~30 us a call, more than pin.aba; scalars keep the baseline honest.)
        """
        x, y, z, w = q[3], q[4], q[5], q[6]
        vx, vy, vz, wx, wy, wz = v[0], v[1], v[2], v[3], v[4], v[5]
        out = np.empty(self.nq)
        out[0] = (1 - 2 * (y * y + z * z)) * vx + 2 * (x * y - z * w) * vy + 2 * (x * z + y * w) * vz
        out[1] = 2 * (x * y + z * w) * vx + (1 - 2 * (x * x + z * z)) * vy + 2 * (y * z - x * w) * vz
        out[2] = 2 * (x * z - y * w) * vx + 2 * (y * z + x * w) * vy + (1 - 2 * (x * x + y * y)) * vz
        # Hamilton product (x, y, z, w) * (wx, wy, wz, 0) / 2: w omega + qv x omega, -qv . omega
        out[3] = 0.5 * (w * wx + y * wz - z * wy)
        out[4] = 0.5 * (w * wy + z * wx - x * wz)
        out[5] = 0.5 * (w * wz + x * wy - y * wx)
        out[6] = -0.5 * (x * wx + y * wy + z * wz)
        out[7:] = v[6:]
        return out

    def dynamics(self, mode: _Mode, q, v, p):
        """(a, lambda_c or None, tau): Pinocchio's ABA in flight, constraintDynamics in stance."""
        self.n_dynamics += 1
        tau = mode.torque(q, v, p)
        if not mode.stance:
            return pin.aba(self.model, mode.data, q, v, tau).copy(), None, tau
        a = pin.constraintDynamics(self.model, mode.data, q, v, tau, mode.contact_models, mode.contact_datas,
                                   self.settings).copy()
        return a, mode.data.lambda_c.copy(), tau

    def rhs(self, mode: _Mode, y, p):
        self.n_rhs += 1
        q, v = y[:self.nq], y[self.nq:]
        a, _, _ = self.dynamics(mode, q, v, p)
        return np.concatenate([self.configuration_rate(q, v), a])

    def contact_force(self, stance, x, p) -> np.ndarray:
        """lambda_c (3 per stance toe, world axes, leg order) at x under the controller of ``stance``."""
        mode = self.modes[mode_name(tuple(l for l in self.legs if l in stance))]
        return self.dynamics(mode, x[:self.nq], x[self.nq:], p)[1]

    def impact(self, new_mode: str, x) -> np.ndarray:
        """Plastic impact of the new contact set (every toe of it ends at zero velocity)."""
        data, models, datas = self.impacts[new_mode]
        q, v = x[:self.nq], x[self.nq:]
        v_plus = pin.impulseDynamics(self.model, data, q, v, models, datas, 0.0, self.settings)
        return np.concatenate([q, v_plus])

    # -- guards -----------------------------------------------------------------------------------
    def guard_values(self, mode: _Mode, y, p) -> dict[str, float]:
        """Every guard of ``mode`` at state y (numeric Pinocchio kinematics)."""
        model, data = self.model, self.kin
        q, v = y[:self.nq], y[self.nq:]
        # the mode's acceleration is needed for the normal forces (stance) and for the touchdown
        # margin of a toe not falling faster than LANDING_SPEED (just lifted off); else skipped
        a = lam = None
        if mode.stance:
            a, lam, _ = self.dynamics(mode, q, v, p)
        pin.forwardKinematics(model, data, q, v)
        out = {}
        with_acc = False
        for leg in self.legs:
            if leg in mode.stance:
                continue
            fid = self.toe[leg]
            z = pin.updateFramePlacement(model, data, fid).translation[2]
            vel = pin.getFrameVelocity(model, data, fid, pin.LOCAL_WORLD_ALIGNED).linear[2]
            rising = min(max(1.0 + vel / LANDING_SPEED, 0.0), 1.0)
            margin = 0.0
            if rising > 0.0:
                if not with_acc:
                    if a is None:
                        a = self.dynamics(mode, q, v, p)[0]
                    pin.forwardKinematics(model, data, q, v, a)
                    with_acc = True
                acc = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED).linear[2]
                margin = 0.5 * TOUCHDOWN_LOOKAHEAD**2 * smooth_positive(acc) * rising
            out[f"touchdown_{leg}"] = z + margin
        for j, leg in enumerate(mode.stance):
            out[f"liftoff_force_{leg}"] = lam[3 * j + 2]
            out[f"liftoff_extension_{leg}"] = q[self.idx[leg].q_extension] - p[self.parameter_names.index(f"rest_length_{leg}")]
        rot = self.rotation(q[3:7])
        half = 0.5 * np.asarray(self.params.trunk_box_size_m)
        out["trunk_ground"] = q[2] - float(np.abs(rot[2]) @ half)
        out["knee_ground"] = min(self.knee_heights(q, rot))
        tip = p[self.parameter_names.index("tip_over_limit")]
        out["roll_limit"] = rot[2, 2] / math.hypot(rot[2, 1], rot[2, 2]) - math.cos(tip)
        out["pitch_limit"] = math.sin(tip) ** 2 - rot[2, 0] ** 2
        lo, hi = self.params.min_extension_m, self.params.max_extension_m
        out["leg_range"] = min(min(q[self.idx[leg].q_extension] - lo, hi - q[self.idx[leg].q_extension])
                               for leg in self.legs)
        if not mode.stance:
            pin.centerOfMass(model, data, q, v)
            out["apex"] = data.vcom[0][2]
        return out

    def knee_heights(self, q, rot):
        l1, l2 = self.params.upper_link_length_m, self.params.lower_link_length_m
        out = []
        for leg in self.legs:
            i = self.idx[leg]
            theta, r = q[i.q_angle], q[i.q_extension]
            m = math.acos(min(max((l2**2 - l1**2 - r**2) / (2.0 * l1 * r), -1.0), 1.0))
            sx, sy = (1.0 if leg[1] == "F" else -1.0), (1.0 if leg[0] == "L" else -1.0)
            hip = np.array([sx * self.params.hip_x_m, sy * self.params.hip_y_m, self.params.hip_z_m])
            for phi in (theta + m, theta - m):
                knee = hip + np.array([-l1 * math.sin(phi), 0.0, l1 * math.cos(phi)])
                out.append(q[2] + rot[2] @ knee)
        return out

    def guard_rate(self, mode: _Mode, name: str, y, p, step: float = 1e-7) -> float:
        """d g / dt along the mode's flow (central difference in time)."""
        f = self.rhs(mode, y, p)
        return (self.guard_values(mode, y + step * f, p)[name] - self.guard_values(mode, y - step * f, p)[name]) / (2 * step)

    # -- simulation --------------------------------------------------------------------------------
    def simulate(self, x0, p, *, hops: int = 1, t_max: float = 2.0, rtol: float = 1e-10, atol: float = 1e-12,
                 max_step: float = np.inf, max_events: int = 200) -> dict:
        """From x0 (flight, on an apex) until ``hops`` apexes after a stance, a failure or t_max."""
        self.n_rhs = self.n_dynamics = 0
        x, t, mode_name_ = np.asarray(x0, dtype=float).copy(), 0.0, "flight"
        events, apexes, stanced = [], [], False
        apex_armed = False   # the start is an apex
        n_steps = 0
        status, reason = "time_limit", f"t_max = {t_max} s reached"
        while True:
            mode = self.modes[mode_name_]
            guards = [g for g in mode.guards if g.name != "apex" or apex_armed]
            fired, x_event, t_event = None, None, t
            values = self.guard_values(mode, x, p)
            for g in guards:   # on a guard at the mode's start and moving its way: fires at once
                if abs(values[g.name]) <= ZERO_BAND and g.direction * self.guard_rate(mode, g.name, x, p) > 0.0:
                    fired, x_event = g, x.copy()
                    break
            if fired is None:
                cache = {}

                def value(y, name, cache=cache, mode=mode):
                    key = y.tobytes()
                    if key not in cache:
                        cache.clear()
                        cache[key] = self.guard_values(mode, y, p)
                    return cache[key][name]

                def make_event(g):
                    def event(_t, y):
                        return value(y, g.name)
                    event.terminal, event.direction = True, g.direction
                    return event

                sol = solve_ivp(lambda _t, y: self.rhs(mode, y, p), (t, t_max), x, method="DOP853", rtol=rtol,
                                atol=atol, max_step=max_step, events=[make_event(g) for g in guards])
                n_steps += len(sol.t) - 1
                if sol.status == -1:
                    raise RuntimeError(f"solve_ivp failed in mode {mode_name_} at t = {sol.t[-1]:.6g} s: {sol.message}")
                if sol.status == 0:
                    break
                hits = [(float(te[-1]), k) for k, te in enumerate(sol.t_events) if te.size]
                t_first = min(tt for tt, _ in hits)
                k = min(k for tt, k in hits if tt <= t_first + TIE_TIME)
                fired, t_event, x_event = guards[k], float(sol.t_events[k][-1]), sol.y_events[k][-1].copy()
            if fired.name.startswith("touchdown_"):
                x_after = self.impact(fired.next_mode, x_event)
            else:
                x_after = x_event.copy()
            events.append((t_event, mode_name_, fired.name))
            if len(events) > max_events:
                raise RuntimeError(f"more than {max_events} events by t = {t_event:.6g} s")
            if fired.failure:
                status, reason, x = "failure", fired.failure, x_event
                t = t_event
                break
            if mode.stance:
                stanced = True
            if fired.name == "apex":
                apexes.append((t_event, x_event))
                if stanced and len(apexes) >= hops:
                    status, reason, x, t = "stopped", f"{hops} apex(es) reached", x_event, t_event
                    break
            apex_armed = fired.name != "apex" and fired.next_mode == "flight"
            mode_name_, x, t = fired.next_mode, x_after, t_event
        return {
            "events": events, "status": status, "reason": reason,
            "apex_state": apexes[-1][1] if apexes else None, "apex_time": apexes[-1][0] if apexes else None,
            "apexes": apexes, "final_state": x, "final_time": t,
            "n_rhs_calls": self.n_rhs, "n_dynamics_calls": self.n_dynamics, "n_steps": n_steps,
        }


_ROBOTS: dict[tuple, ScipyRobot] = {}


def get_robot(gait: str = DEFAULT_GAIT, calibration: str = "voltage") -> ScipyRobot:
    """The baseline's pieces for (gait, calibration), built once per process."""
    key = (gait, calibration)
    if key not in _ROBOTS:
        _ROBOTS[key] = ScipyRobot(gait, calibration)
    return _ROBOTS[key]


def start_state(gait: str = DEFAULT_GAIT, calibration: str = "voltage", params=None) -> np.ndarray:
    """The robot's start state as tripedal's simulate job makes it (model.start_point -> section lift)."""
    from robots.registry import get_model

    model = get_model("minitaur", gait=gait, calibration=calibration, contact="pinned")
    resolved = model.resolve(params or {})
    sec, system = model.section, model.system
    zs, ps = ca.SX.sym("z", sec.nz), ca.SX.sym("p", system.np)
    lift = ca.Function("lift", [zs, ps], [sec.lift(zs, ps)])
    return np.asarray(lift(model.start_point(resolved), model.vector(resolved))).reshape(-1)


def simulate_hop(gait: str = DEFAULT_GAIT, calibration: str = "voltage", params=None, x0=None, t_max: float = 2.0,
                 rtol: float = 1e-10, atol: float = 1e-12, hops: int = 1, max_step: float = np.inf) -> dict:
    """One (or ``hops``) simulated hop(s) of the robot with solve_ivp over Pinocchio calls.

    ``params``: overrides of the model's parameters (names as ``tripedal info minitaur``);
    ``x0``: the full state (q, v) to start from in flight on an apex (default: the robot's start,
    :func:`start_state`). Stops at the ``hops``-th apex after at least one stance.
    Returns dict(events=[(time, mode, guard)], apex_state, apex_time, apexes, status, reason,
    n_rhs_calls, n_steps, final_state, final_time).
    """
    robot = get_robot(gait, calibration)
    p = robot.parameter_vector(params)
    x = start_state(gait, calibration, params) if x0 is None else np.asarray(x0, dtype=float)
    return robot.simulate(x, p, hops=hops, t_max=t_max, rtol=rtol, atol=atol, max_step=max_step)
