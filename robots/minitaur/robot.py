"""The Minitaur robot (three legs or four) as one immutable object: model, gait, controller, dynamics.

:class:`MinitaurRobot` holds the Pinocchio model, the physical parameters, the gait, the
calibration and phase convention of the controller, the active legs and the parameter table, and
builds from them the symbolic (CasADi SX) pieces every other module uses: the controller, the
closed-loop dynamics of each contact set, the vector field, toe states, centre of mass and the
failure geometry (trunk corner, knee heights). It knows nothing of modes' guards and resets
(:mod:`robots.minitaur.modes`), of the apex section (:mod:`robots.minitaur.section`) or of the
assembled hybrid system and Model (:mod:`robots.minitaur.hybrid`).

State x = (q, v): Pinocchio's configuration q (nq: trunk position [m], trunk quaternion
(x, y, z, w), then per active leg its angle theta [rad] and extension r [m]) and velocity v (nv:
trunk linear and angular velocity in the *trunk* frame, then the leg rates), nq + nv states. The
vector field uses the quaternion kinematics of ``pin.integrate`` (casadi_dynamics.integrate_sx,
M1 = M0 exp6(v dt)): p' = R(quat) v_lin, quat' = quat * (omega / 2, 0), joints q' = v. Those keep
|quat| = 1 exactly; numerically it drifts by the integrator's error only (~1e-12 per hop).

Contact models (``contact``, a build option):

* ``"pinned"`` (an idealisation): in a contact set the stance toes are pinned (no slip,
  bilateral: the contact force may turn negative, the diagnostics report it) and the rest fly;
  the controller's stance set is the contact set. ``friction`` only scores the friction the
  orbit would need.
* ``"compliant"``: every toe in contact feels the one-sided Hunt-Crossley normal force and the
  regularised Coulomb friction of :mod:`robots.minitaur.ground`, added to the controller's torques
  through the toe Jacobian (``a = aba(q, v, tau + sum_j J_j^T F_j)``); no constraint, no impact.
  The controller's stance set is its own, switched on what the robot senses (leg compression,
  with hysteresis; :mod:`robots.minitaur.modes`).
* ``"coulomb"``: rigid one-sided toes with Coulomb friction, each contact toe sticking or
  slipping; frictional impacts and the consistent contact set are solved at every event
  (:mod:`robots.minitaur.coulomb`); the controller's stance is sensed as for ``compliant``.

Redundant contacts. Without ab/adduction, toes that coincide in the trunk's sagittal projection
(the front or back pair of the quadruped standing symmetrically) give identical lateral
constraints; four toes always do. Such contact sets use the minimum-norm (proximal) contact
solve of casadi_dynamics (the undetermined lateral squeeze force is set to zero); the others the
exact direct solve. See :func:`contact_solver_for`.

Parameters: :func:`parameter_table` (the gait's scalars with units; described with the Model in
:mod:`robots.minitaur.hybrid`).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import casadi as ca
import numpy as np
import pinocchio as pin

from robots.minitaur import casadi_dynamics as cd
from robots.minitaur import casadi_spatial as sp
from robots.minitaur.controller import CALIBRATIONS, Gains, leg_controller, opening_sx
from robots.minitaur.gaits import DEFAULT, Gait, GaitError, load_gait
from robots.minitaur.ground import GROUND_DEFAULTS, toe_force
from robots.minitaur.modes import mode_sets
from robots.minitaur.parameters import MinitaurParameters, load_parameters
from robots.minitaur.pinocchio_model import active_legs, build_model, leg_indices
from robots.model import Parameter
import stability
from stability import function_cache
from stability.system import FastFunction, _identifier

DEFAULT_GAIT = "tripedal-vertical"
TIP_OVER_LIMIT = math.radians(60.0)
CONTACT_MODELS = ("pinned", "compliant", "coulomb")
#: The ground of an unspecified build: rigid one-sided toes with Coulomb friction (issue 11). What
#: the gaits do on it, at which mu, is measured in the README ("The ground"); ``pinned`` is the
#: idealisation the paper's model and every stored study of the pinned era stand on, and is asked
#: for by name.
DEFAULT_CONTACT = "coulomb"
#: The bilateral no-slip idealisation, named where a study reproduces the paper's rigid model.
IDEALISED_CONTACT = "pinned"
#: mu: the low end of the 0.8-1.5 range the Minitaur sim-to-real work randomises foot friction over
#: (Tan et al., RSS 2018; FROST's Minitaur example uses 0.6), see MINITAUR_FACTS.md
DEFAULT_FRICTION = 0.8
#: m, leg compression rho - r at which the controller of a leg enters stance (compliant ground).
#: The Minitaur senses touchdown proprioceptively, from the legs' deflection read at the motor
#: encoders (Kenneally, De & Koditschek, IEEE RA-L 2016, "Design principles for a family of
#: direct-drive legged robots": transparency makes the leg its own force sensor); it returns to
#: flight when the leg is back at its rest length while extending (compression 0): hysteresis.
STANCE_COMPRESSION = 3.0e-3


class MinitaurHybridError(ValueError):
    """A bad option of the hybrid model; the message names it and its value."""


# ----------------------------------------------------------------------------------------------
# Gaits and parameters


def _gait(gait, missing_leg):
    if isinstance(gait, Gait):
        if missing_leg is not DEFAULT and missing_leg != gait.missing_leg:
            raise MinitaurHybridError(f"gait {gait.name!r} is for missing leg {gait.missing_leg}, asked {missing_leg!r}")
        return gait
    return load_gait(gait, missing_leg)


def parameter_table(gait, legs: Sequence[str], contact: str = DEFAULT_CONTACT) -> tuple[Parameter, ...]:
    """The model's parameters, defaults from the gait (units of the gait file), then the
    ground's (``friction`` always; the compliant ground's law and the controller's stance
    threshold under ``contact="compliant"``)."""
    out = [
        Parameter("kst", "m/s^2", gait.kst, "AD gain k_st of eq. closed_loop_robot (template calibration: "
                  "an acceleration; voltage calibration: an SDK extension command)", nonnegative=True),
        Parameter("software_damping", "1", gait.software_damping, "software damping beta_s", nonnegative=True),
        Parameter("software_spring", "N/m", gait.software_spring, "software spring k_ss (omega_ss = sqrt(k_ss/mu_r))",
                  positive=True),
        Parameter("robot_mass", "kg", gait.robot_mass_kg, "mu_r in the controller (the rigid-body model's mass "
                  "is the parameter file's)", positive=True),
    ]
    for leg in legs:
        out.append(Parameter(f"rest_length_{leg}", "m", gait.rest_length_m[leg], f"rest length rho_{leg}",
                             minimum=0.1, maximum=0.3))
    for leg in legs:
        out.append(Parameter(f"touchdown_angle_{leg}", "rad", gait.touchdown_angle_rad[leg],
                             f"leg angle set point theta_td of {leg} in flight", minimum=-1.5, maximum=1.5))
    for leg in legs:
        out.append(Parameter(f"liftoff_angle_{leg}", "rad", gait.liftoff_angle_rad[leg],
                             f"leg angle set point theta_lo of {leg} in stance", minimum=-1.5, maximum=1.5))
    out += [
        Parameter("angle_p_gain", "SDK", 2.0, "SDK leg-angle P gain (paper Appendix A)", nonnegative=True),
        Parameter("angle_d_gain", "SDK", 0.03, "SDK leg-angle D gain (paper Appendix A)", nonnegative=True),
        Parameter("tip_over_limit", "rad", TIP_OVER_LIMIT, "|roll| or |pitch| beyond this is a tip-over failure",
                  positive=True, maximum=math.pi / 2),
        Parameter("friction", "1", DEFAULT_FRICTION,
                  "Coulomb friction coefficient mu of the toes (pinned contact: only scores the friction "
                  "utilisation the orbit needs)", positive=True, maximum=100.0),
    ]
    if contact == "compliant":
        out += [Parameter(name, unit, default, description, positive=True)
                for name, (default, unit, description) in GROUND_DEFAULTS.items()]
    if contact in ("compliant", "coulomb"):
        out.append(Parameter("stance_compression", "m", STANCE_COMPRESSION,
                             "leg compression rho - r at which a leg's controller enters stance",
                             positive=True, maximum=0.05))
    return _with_file_defaults(tuple(out), gait, contact)


def _with_file_defaults(table: tuple[Parameter, ...], gait, contact: str) -> tuple[Parameter, ...]:
    """The parameters with the defaults a gait file's [model.parameters] gives (its name and unit
    checked against the table: a GaitError naming the entry and the file otherwise)."""
    given = getattr(gait, "model_parameters", ())
    if not given:
        return table
    by_name = {p.name: p for p in table}
    for name, value, unit in given:
        if name not in by_name:
            raise GaitError(f"{gait.source}: 'model.parameters.{name}' is not a parameter of this model "
                            f"(contact {contact}); its parameters: {sorted(by_name)}")
        if unit != by_name[name].unit:
            raise GaitError(f"{gait.source}: 'model.parameters.{name}' has unit {unit!r}; {name} is in "
                            f"{by_name[name].unit!r}")
        by_name[name] = dataclasses.replace(by_name[name], default=value)
    return tuple(by_name[p.name] for p in table)


def gains_from_vector(p, names: Sequence[str], legs: Sequence[str]) -> Gains:
    """The controller's :class:`Gains` from the system's parameter vector (SX or numbers)."""
    at = {n: p[i] for i, n in enumerate(names)}
    return Gains(
        kst=at["kst"], software_damping=at["software_damping"], software_spring=at["software_spring"],
        robot_mass=at["robot_mass"],
        rest_length={leg: at[f"rest_length_{leg}"] for leg in legs},
        touchdown_angle={leg: at[f"touchdown_angle_{leg}"] for leg in legs},
        liftoff_angle={leg: at[f"liftoff_angle_{leg}"] for leg in legs},
        angle_p=at["angle_p_gain"], angle_d=at["angle_d_gain"],
    )


def contact_solver_for(stance: Sequence[str], gait) -> str:
    """"proximal" when two stance toes can coincide in the sagittal projection, else "auto".

    Two legs at the same end (LF/RF or LB/RB) with equal rest length and angles coincide there
    whenever they are at their set points; "auto" (casadi_dynamics) also picks proximal for any
    set that is rank deficient at a generic configuration (four toes).
    """
    for a, b in (("LF", "RF"), ("LB", "RB")):
        if a in stance and b in stance and all(
                getattr(gait, f)[a] == getattr(gait, f)[b]
                for f in ("rest_length_m", "touchdown_angle_rad", "liftoff_angle_rad")):
            return "proximal"
    return "auto"


@dataclass(frozen=True, eq=False)
class MinitaurRobot:
    """The robot for one gait and calibration, immutable, and the SX/numeric pieces built from it.

    Every field is set at construction (see :func:`build_robot`) and never changes. ``_numeric``
    is a private memo of CasADi functions (contact and impulse solves, ABA, toe kinematics, CoM,
    mode outputs) built on first use: each is a pure function of the fields, so the memo changes
    no result, only when the function is built. Equality is identity (``eq=False``): two robots
    are the same robot only if they are the same object.
    """

    pin_model: pin.Model
    params: MinitaurParameters
    gait: Gait
    calibration: str
    phase: str
    legs: tuple[str, ...]
    parameters: tuple[Parameter, ...]
    contact: str = DEFAULT_CONTACT
    _numeric: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    # -- symbolic pieces ------------------------------------------------------------------------
    @property
    def nq(self) -> int:
        return self.pin_model.nq

    @property
    def nv(self) -> int:
        return self.pin_model.nv

    @property
    def parameter_names(self) -> list[str]:
        return [p.name for p in self.parameters]

    def split(self, x):
        return x[: self.nq], x[self.nq:]

    def gains(self, p) -> Gains:
        return gains_from_vector(p, self.parameter_names, self.legs)

    def controller(self, q, v, stance, p):
        return leg_controller(self.pin_model, q, v, stance, self.gains(p), calibration=self.calibration,
                              phase=self.phase, params=self.params, angle_sign=self.gait.angle_sign,
                              angle_frame=self.gait.angle_frame)

    def contact_solver(self, legs) -> str:
        """The contact solve for toes ``legs`` held in all three directions (:func:`contact_solver_for`)."""
        return contact_solver_for(legs, self.gait)

    def contact_function(self, stance) -> ca.Function:
        return self._cached(("contact", tuple(stance)), lambda: cd.contact_dynamics_function(
            self.pin_model, stance, solver=contact_solver_for(stance, self.gait)))

    def impulse_function(self, stance) -> ca.Function:
        return self.stored(("impulse", tuple(stance)), lambda: cd.impulse_dynamics_function(
            self.pin_model, stance, solver=contact_solver_for(stance, self.gait)))

    def fingerprint(self) -> str:
        """Everything the robot's expressions are built from: its fields, the CasADi and Pinocchio
        versions and the source of ``robots`` and ``stability`` (``stability.function_cache``;
        the source's fingerprint leads, as the cache's generation)."""
        return self._cached("fingerprint", lambda: _source_fingerprint()[:16] + "-" + function_cache.fingerprint([
            self.params, self.gait, self.calibration, self.phase, self.legs, self.parameters, self.contact,
            ca.__version__, pin.__version__, _source_fingerprint()]))

    def _cached(self, key, build):
        if key not in self._numeric:
            self._numeric[key] = build()
        return self._numeric[key]

    def stored(self, key: tuple, build) -> ca.Function:
        """The CasADi function ``build()`` makes for ``key``, kept in this robot and on disk
        (``stability.function_cache``, under :meth:`fingerprint`): building the robot's SX graphs
        (an impact solve: ~0.3 s) is what a warm run would otherwise repeat."""
        return self._cached(key, lambda: function_cache.cached_function(key, build, fingerprint=self.fingerprint(),
                                                                        memo={}))

    def dynamics(self, x, p, stance):
        """(a, lambda or None, controller output) in mode ``stance``."""
        q, v = self.split(x)
        ctrl = self.controller(q, v, stance, p)
        if not stance:
            aba = self._cached("aba", lambda: cd.flight_dynamics_function(self.pin_model))
            return aba(q, v, ctrl.tau), None, ctrl
        a, lam = self.contact_function(stance)(q, v, ctrl.tau)
        return a, lam, ctrl

    def parameter(self, p, name: str):
        """The entry ``name`` of the parameter vector p."""
        return p[self.parameter_names.index(name)]

    def ground_forces(self, q, v, p):
        """(F, Q): per active leg, the compliant ground's force on its toe [N] (3 x k, world axes,
        as if the toe were in contact) and its generalised force J_j^T F_j (nv x k)."""
        def build():
            qs, vs = ca.SX.sym("q", self.nq), ca.SX.sym("v", self.nv)
            ground = ca.SX.sym("ground", 4)
            pos, vel = self.toe_state(qs, vs, self.legs)
            forces, general = [], []
            for j in range(len(self.legs)):
                f = toe_force(pos[:, j], vel[:, j], *[ground[i] for i in range(4)])
                forces.append(f)
                general.append(ca.jacobian(vel[:, j], vs).T @ f)
            return ca.Function("ground_forces", [qs, vs, ground], [ca.horzcat(*forces), ca.horzcat(*general)],
                               ["q", "v", "ground"], ["F", "Q"])
        fn = self._cached("ground_forces", build)
        ground = ca.vertcat(*[self.parameter(p, n) for n in ("friction", *GROUND_DEFAULTS)])
        return fn(q, v, ground)

    def compliant_dynamics(self, x, p, contact, stance):
        """(a, F of the ``contact`` toes (3k, world, stacked in leg order), controller output):
        the compliant ground under the toes in ``contact``, the controller in stance for ``stance``."""
        q, v = self.split(x)
        ctrl = self.controller(q, v, stance, p)
        aba = self._cached("aba", lambda: cd.flight_dynamics_function(self.pin_model))
        if not contact:
            return aba(q, v, ctrl.tau), ca.SX.zeros(0, 1), ctrl
        forces, general = self.ground_forces(q, v, p)
        cols = [self.legs.index(leg) for leg in contact]
        tau = ctrl.tau + sum(general[:, j] for j in cols)
        return aba(q, v, tau), ca.vertcat(*[forces[:, j] for j in cols]), ctrl

    def mode_dynamics(self, x, p, mode: str):
        """(a, contact forces (3 per contact toe) or None, controller output) in the mode named ``mode``."""
        contact, stance = mode_sets(mode)
        if self.contact == "compliant":
            return self.compliant_dynamics(x, p, contact, stance)
        if self.contact == "coulomb":
            from robots.minitaur import coulomb
            return coulomb.dynamics(self, x, p, *coulomb.mode_labels(mode))
        return self.dynamics(x, p, contact)

    def configuration_rate(self, q, v):
        """q' from (q, v): p' = R v_lin, quat' = quat (x) (omega/2, 0), joints q' = v."""
        quat = q[3:7]
        rot = sp.quaternion_to_rotation(quat)
        quat_dot = 0.5 * sp.quaternion_product(quat, ca.vertcat(v[3:6], 0.0))
        return ca.vertcat(rot @ v[0:3], quat_dot, v[6:])

    def vector_field(self, x, p, stance):
        q, v = self.split(x)
        a, _, _ = self.dynamics(x, p, stance)
        return ca.vertcat(self.configuration_rate(q, v), a)

    def vector_field_jacobians(self, x, p, stance):
        """(df/dx, df/dp) of :meth:`vector_field` by implicit differentiation of the equations of
        motion (:mod:`robots.minitaur.derivatives`; modes it does not cover, see its ``covered``,
        keep CasADi's Jacobian)."""
        from robots.minitaur import derivatives
        a, lam, ctrl = self.dynamics(x, p, stance)
        return derivatives.vector_field_jacobians(self, x, p, a, lam, ctrl.tau, stick=stance)

    def compliant_vector_field(self, x, p, contact, stance):
        q, v = self.split(x)
        a, _, _ = self.compliant_dynamics(x, p, contact, stance)
        return ca.vertcat(self.configuration_rate(q, v), a)

    def toe_state(self, q, v, legs):
        fn = self._cached(("toes", tuple(legs)), lambda: cd.toe_kinematics_function(self.pin_model, legs))
        return fn(q, v)

    def com(self, q):
        fn = self._cached("com", lambda: cd.center_of_mass_function(self.pin_model))
        return fn(q)

    def com_velocity(self, q, v):
        """Whole-robot CoM velocity, world frame: d com / dq . q'."""
        qs = ca.SX.sym("q", self.nq)
        com = self.com(qs)
        fn = self._cached("com_jac", lambda: ca.Function("com_jac", [qs], [ca.jacobian(com, qs)]))
        return fn(q) @ self.configuration_rate(q, v)

    # -- failure geometry -----------------------------------------------------------------------
    def trunk_lowest_corner(self, q):
        rot = sp.quaternion_to_rotation(q[3:7])
        half = 0.5 * np.asarray(self.params.trunk_box_size_m)
        return q[2] - sum(ca.fabs(rot[2, i]) * half[i] for i in range(3))

    def knee_heights(self, q):
        """World z of both 5-bar knees of every active leg (geometry.knee_positions_in_leg_plane)."""
        rot = sp.quaternion_to_rotation(q[3:7])
        l1 = self.params.upper_link_length_m
        out = []
        for leg in self.legs:
            idx = leg_indices(self.pin_model, leg)
            theta, r = q[idx.q_angle], q[idx.q_extension]
            m = opening_sx(r, self.params)
            sx, sy = (1.0 if leg[1] == "F" else -1.0), (1.0 if leg[0] == "L" else -1.0)
            hip = ca.DM([sx * self.params.hip_x_m, sy * self.params.hip_y_m, self.params.hip_z_m])
            for phi in (theta + m, theta - m):
                knee = hip + ca.vertcat(-l1 * ca.sin(phi), 0.0, l1 * ca.cos(phi))
                out.append(q[2] + ca.dot(rot[2, :].T, knee))
        return out

    # -- numeric helpers (diagnostics, tests) ---------------------------------------------------
    def mode_outputs(self, mode: str) -> FastFunction:
        """(x, p) -> [lambda (3k), tau (nv), leg forces, currents (2 per leg), elec. power, Joule, tau.v]."""
        def build():
            x, p = ca.SX.sym("x", self.nq + self.nv), ca.SX.sym("p", len(self.parameters))
            _, lam, ctrl = self.mode_dynamics(x, p, mode)
            lam = lam if lam is not None else ca.SX.zeros(0, 1)
            parts = [lam, ctrl.tau, *[ctrl.leg_force[l] for l in self.legs],
                     *[ctrl.motor_currents[l] for l in self.legs],
                     ctrl.electrical_power, ctrl.joule_heat, ctrl.mechanical_power]
            tag = mode.replace('+', '_').replace('/', '_c_')
            return ca.Function(_identifier(f"out_{tag}"), [x, p], [ca.cse(ca.densify(ca.vertcat(*parts)))])
        return self._cached(("outputs", mode), lambda: FastFunction(function_cache.cached_function(
            ("outputs", mode), build, fingerprint=self.fingerprint(), memo={})))

    def unpack_outputs(self, mode: str, values: np.ndarray) -> dict:
        contact = mode_sets(mode)[0]
        k, n, nl = 3 * len(contact), self.nv, len(self.legs)
        i = 0
        lam = values[i:i + k].reshape(-1, 3); i += k
        tau = values[i:i + n]; i += n
        forces = dict(zip(self.legs, values[i:i + nl])); i += nl
        currents = {leg: values[i + 2 * j:i + 2 * j + 2] for j, leg in enumerate(self.legs)}; i += 2 * nl
        return {"lambda": dict(zip(contact, lam)), "tau": tau, "leg_force": forces,
                "currents": currents, "electrical_power": values[i], "joule_heat": values[i + 1],
                "mechanical_power": values[i + 2]}


_SOURCES: list[str] = []


def _source_fingerprint() -> str:
    """The source fingerprint of the code that writes the robot's expressions (once per process)."""
    if not _SOURCES:
        _SOURCES.append(function_cache.source_fingerprint(Path(__file__).resolve().parents[1],
                                                          Path(stability.__file__).resolve().parent))
    return _SOURCES[0]


def build_robot(gait=DEFAULT_GAIT, calibration: str = "voltage", missing_leg=DEFAULT, *,
                params: MinitaurParameters | None = None, phase: str = "deflection",
                contact: str = DEFAULT_CONTACT) -> MinitaurRobot:
    """The :class:`MinitaurRobot` for one gait (a shipped gait name, a gait file or a :class:`Gait`)."""
    if calibration not in CALIBRATIONS:
        raise MinitaurHybridError(f"calibration = {calibration!r}; expected one of {CALIBRATIONS}")
    if contact not in CONTACT_MODELS:
        raise MinitaurHybridError(f"contact = {contact!r}; expected one of {CONTACT_MODELS}")
    g = _gait(gait, missing_leg)
    params = params if params is not None else load_parameters()
    pm = build_model(params, g.missing_leg)
    legs = active_legs(pm)
    if tuple(g.legs) != legs:
        raise MinitaurHybridError(f"gait {g.name!r} hops on {g.legs}, the model's active legs are {legs}")
    return MinitaurRobot(pm, params, g, calibration, phase, legs, parameter_table(g, legs, contact), contact)
