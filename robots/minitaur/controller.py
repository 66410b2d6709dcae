"""The paper's leg controller, eq. ``closed_loop_robot``, as CasADi SX expressions.

Per stance leg j (the paper's Sec. III-C):

    u_j = -2 beta_s omega_ss chi_j' - omega_ss^2 (chi_j - rho_j) + k_st cos(angle(x_bar)),
    omega_ss = sqrt(k_ss / mu_r).

Individual leg data (chi_j, chi_j', rho_j) in the spring and damper terms; *averaged* data in
the active-damping (AD) term, averaged over the legs currently in stance (the paper says "the
three remaining legs"; during a staggered touchdown or liftoff fewer are down, and a leg in
flight is not pushing, so it is left out of the average).

Phase angle of the AD term (default ``phase="deflection"``):

    x1 = chi_bar - rho_bar,   x2 = chi_bar' / omega_ss,   cos(angle x) = x2 / |x|.

Why: the template (robots/templates/hopper.py, eq. ``first_order_dyn``) measures x1 = chi as
the *deflection from rest length*, zero at touchdown and liftoff, and uses the four-quadrant
angle from the x2 axis, which makes the AD input inject energy over stance (tau chi' >= 0). The
robot's extension chi_j is a hip-to-toe length (about 0.17 m), not a deflection: read
literally, arctan(chi_bar / chi_bar') is near +-pi/2 over most of stance and the AD term
nearly vanishes. ``phase="extension"`` is that literal reading (x1 = chi_bar), kept for
comparison. |x| is regularised, |x| = sqrt(x1^2 + x2^2 + PHASE_EPS^2), so the law is defined
at rest (x = 0, where it gives 0).

How u_j becomes a leg force (the paper's footnote: the calibration is not settled) is an
explicit choice, ``calibration``:

* ``"template"``: F_j = mu_r u_j / n, n the number of legs in stance, so that with equal legs
  the virtual leg (sum of F_j) is exactly the template's force
  mu_r (-2 beta omega chi' - omega^2 (chi - rho) + k_t cos angle x). The motor currents are
  then *estimated* from the leg force by the 5-bar Jacobian transpose and the torque constant
  (static, no back-EMF: the current the force needs).
* ``"voltage"``: u_j is the SDK's open-loop extension command (Appendix A: "voltage control on
  the selected end-effector coordinate"): motor duties through the 5-bar Jacobian transpose,
  then the motor model with back-EMF, smoothed duty clipping and current saturation
  (:mod:`robots.minitaur.actuators`). It gives about 2 Kt V / R = 16.4 N per unit of u at
  stall (minus about 9 N s/m of back-EMF damping), about 8 times the template's
  mu_r / 3 = 2.06 N (MINITAUR_FACTS.md).

Flight: a leg's extension is held at its rest length by the spring-damper part of the same law
(u_j = -2 beta_s omega_ss chi_j' - omega_ss^2 (chi_j - rho_j), no AD term), passed through the
same calibration with n = the number of active legs; under "template" that is a PD of stiffness
k_ss / n [N/m] and damping 2 beta_s sqrt(k_ss mu_r) / n [N s/m] (500 N/m and 16 N s/m for the
vertical gait on three legs). This is our choice: the paper does not say what holds a leg in
flight.

Leg angles (fixed-angle stepping): every leg angle follows the SDK's PD, P = 2.0, D = 0.03
(Appendix A), to theta_td while the leg is in flight and theta_lo while it is in stance. Under
"voltage" the SDK angle command u_ang = P (theta_d - theta) - D theta' goes through the same
motor model as the extension (duty per rad). Under "template" the gains are converted once to
physical units by :func:`actuators.sdk_pd_to_physical` (at stall: 2 Kt V / R per unit duty, plus
the motors' back-EMF damping in D) and applied as a torque about the leg's -y axis.

Everything is a function of (q, v) and of gains that may be numbers or SX symbols, so the model
can expose them as parameters. :func:`leg_controller` returns the generalized force vector tau
(size nv, Pinocchio's ordering; zero on the free flyer) plus named by-products (leg forces,
motor currents, electrical and Joule power) as SX, so they can be tabulated and integrated.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence

import casadi as ca
import pinocchio as pin

from robots.minitaur.actuators import (Actuator, actuator_from_parameters, physical_leg_force_from_command,
                                       sdk_leg_command_sx, sdk_pd_to_physical, extension_rate_per_opening_sx)
from robots.minitaur.pinocchio_model import active_legs, leg_indices, leg_name
from robots.minitaur.parameters import MinitaurParameters, load_parameters

CALIBRATIONS = ("template", "voltage")
PHASES = ("deflection", "extension")
PHASE_EPS = 1e-9  #: m, regularisation of |x| in the AD term (only matters at x = 0)
SDK_ANGLE_P = 2.0   #: SDK units (duty per rad), paper Appendix A
SDK_ANGLE_D = 0.03  #: SDK units (duty s per rad), paper Appendix A
ANGLE_SIGNS = ("toe-forward", "toe-aft")  #: sense of a gait's leg angles (+ = toe forward / aft)
ANGLE_SIGN_ALIASES = {"sdk": "toe-aft"}  #: the SDK's ANGLE sense, docs/sdk_conventions.md section 1
ANGLE_FRAMES = ("trunk", "absolute")  #: trunk-relative or pitch-compensated (relative to gravity's vertical)

Number = float | ca.SX


class ControllerError(ValueError):
    """A bad controller option; the message names it and its value."""


@dataclass(frozen=True)
class Gains:
    """The gait's control parameters (numbers or SX scalars), in the paper's symbols.

    ``rest_length`` rho_j [m], ``touchdown_angle`` theta_td and ``liftoff_angle`` theta_lo
    [rad] per active leg; ``kst`` k_st (the AD gain, in the units of u: m/s^2 read as an
    acceleration, an SDK command per the voltage calibration); ``software_damping`` beta_s [1];
    ``software_spring`` k_ss [N/m]; ``robot_mass`` mu_r [kg]; SDK angle PD gains.
    """

    kst: Number
    software_damping: Number
    software_spring: Number
    robot_mass: Number
    rest_length: Mapping[str, Number]
    touchdown_angle: Mapping[str, Number]
    liftoff_angle: Mapping[str, Number]
    angle_p: Number = SDK_ANGLE_P
    angle_d: Number = SDK_ANGLE_D

    @property
    def omega(self):
        """omega_ss = sqrt(k_ss / mu_r) [rad/s]."""
        return ca.sqrt(self.software_spring / self.robot_mass)


@dataclass
class ControllerOutput:
    """tau (nv) and by-products of one evaluation, all SX (or DM)."""

    tau: ca.SX
    command: dict[str, ca.SX]          # u_j (extension command)
    leg_force: dict[str, ca.SX]        # f_r, N, along the leg (pushing the toe away from the hip)
    angle_torque: dict[str, ca.SX]     # tau_theta, N m, about the trunk's -y axis
    motor_currents: dict[str, ca.SX]   # (i0, i1), A
    motor_torques: dict[str, ca.SX]    # (tau0, tau1), N m
    duties: dict[str, ca.SX]           # (d0, d1), 1 (template: the duties the currents need)
    electrical_power: ca.SX            # W, all motors
    joule_heat: ca.SX                  # W, all motors, sum of R i^2
    mechanical_power: ca.SX            # W, tau . v
    phase: ca.SX                       # (x1, x2) of the AD term (zeros in flight)
    ad_term: ca.SX                     # k_st cos(angle x) (0 in flight)
    extras: dict[str, ca.SX] = field(default_factory=dict)

    def byproducts(self) -> dict[str, ca.SX]:
        """Flat name -> scalar SX, for tables (e.g. ``leg_force_LF``, ``current_LF_0``)."""
        out: dict[str, ca.SX] = {}
        for leg in self.leg_force:
            out[f"command_{leg}"] = self.command[leg]
            out[f"leg_force_{leg}"] = self.leg_force[leg]
            out[f"angle_torque_{leg}"] = self.angle_torque[leg]
            for k in range(2):
                out[f"current_{leg}_{k}"] = self.motor_currents[leg][k]
                out[f"motor_torque_{leg}_{k}"] = self.motor_torques[leg][k]
                out[f"duty_{leg}_{k}"] = self.duties[leg][k]
        out["electrical_power"] = self.electrical_power
        out["joule_heat"] = self.joule_heat
        out["mechanical_power"] = self.mechanical_power
        out["phase_x1"], out["phase_x2"] = self.phase[0], self.phase[1]
        out["ad_term"] = self.ad_term
        out.update(self.extras)
        return out


# ----------------------------------------------------------------------------------------------
# 5-bar in SX (geometry.py's law of cosines; dr/dm from actuators)


def opening_sx(r, params: MinitaurParameters):
    """Opening m [rad] in [0, pi] from the extension r [m] (law of cosines, geometry.py)."""
    l1, l2 = params.upper_link_length_m, params.lower_link_length_m
    return ca.acos((l2**2 - l1**2 - r**2) / (2.0 * l1 * r))


# ----------------------------------------------------------------------------------------------
# Actuators (robots.minitaur.actuators)


def default_actuator(params: MinitaurParameters) -> Actuator:
    """The parameter file's motor (table saturation, smoothed clip and corners)."""
    return actuator_from_parameters(params)


def physical_angle_gains(params: MinitaurParameters, act: Actuator | None = None, p_sdk: float = SDK_ANGLE_P,
                         d_sdk: float = SDK_ANGLE_D) -> tuple[float, float]:
    """SDK angle gains (P, D) -> (N m/rad, N m s/rad) by :func:`actuators.sdk_pd_to_physical`.

    At stall both motors add n Kt V / R per unit duty, and their back-EMF n Kt^2 / R of damping:
    (32.8 N m/rad, 0.590 N m s/rad) for P = 2.0, D = 0.03.
    """
    act = act if act is not None else default_actuator(params)
    return sdk_pd_to_physical(p_sdk, d_sdk, act, params)


# ----------------------------------------------------------------------------------------------
# The law


def ad_phase(chi_bar, chi_bar_dot, rho_bar, omega, phase: str = "deflection"):
    """(x1, x2, cos angle x) of the AD term; see the module docstring for the convention."""
    if phase not in PHASES:
        raise ControllerError(f"phase = {phase!r}; expected one of {PHASES}")
    x1 = chi_bar - rho_bar if phase == "deflection" else chi_bar
    x2 = chi_bar_dot / omega
    return x1, x2, x2 / ca.sqrt(x1**2 + x2**2 + PHASE_EPS**2)


def extension_commands(chi: Mapping[str, ca.SX], chi_dot: Mapping[str, ca.SX], stance_legs: Sequence[str],
                       gains: Gains, phase: str = "deflection"):
    """u_j for every leg (eq. closed_loop_robot in stance, its spring-damper part in flight).

    Returns (u: dict leg -> SX, x1, x2, ad_term).
    """
    omega = gains.omega
    beta = gains.software_damping
    stance = [leg_name(leg) for leg in stance_legs]
    if stance:
        n = float(len(stance))
        chi_bar = sum(chi[leg] for leg in stance) / n
        chi_bar_dot = sum(chi_dot[leg] for leg in stance) / n
        rho_bar = sum(gains.rest_length[leg] for leg in stance) / n
        x1, x2, cos_angle = ad_phase(chi_bar, chi_bar_dot, rho_bar, omega, phase)
        ad = gains.kst * cos_angle
    else:
        x1 = x2 = ad = ca.SX(0.0)
    u = {}
    for leg in chi:
        spring_damper = -2.0 * beta * omega * chi_dot[leg] - omega**2 * (chi[leg] - gains.rest_length[leg])
        u[leg] = spring_damper + ad if leg in stance else spring_damper
    return u, x1, x2, ad


def canonical_angle_sign(angle_sign: str) -> str:
    """'toe-forward' or 'toe-aft' ('sdk' is an alias of 'toe-aft'); a ControllerError otherwise."""
    value = ANGLE_SIGN_ALIASES.get(angle_sign, angle_sign) if isinstance(angle_sign, str) else angle_sign
    if value not in ANGLE_SIGNS:
        raise ControllerError(f"angle_sign = {angle_sign!r}; expected one of {ANGLE_SIGNS} "
                              f"or an alias {tuple(ANGLE_SIGN_ALIASES)}")
    return value


def trunk_pitch_sx(q):
    """The trunk's pitch [rad] from the quaternion q[3:7] (x, y, z, w), as a CasADi expression of q.

    The ZYX (yaw-pitch-roll) Euler pitch of the trunk's rotation R = Rz(yaw) Ry(pitch) Rx(roll),
    i.e. ``pin.rpy.matrixToRpy(R)[1]`` = atan2(-R20, sqrt(R00^2 + R10^2)); positive = nose down
    (a right-hand rotation about the left +y axis, the SDK's and koduino's sense of euler.y).
    Written with the homogeneous quadratic forms of the quaternion, so it does not depend on its
    norm, and smooth except at pitch = +-pi/2 (gimbal lock).
    """
    x, y, z, w = q[3], q[4], q[5], q[6]
    minus_r20 = 2.0 * (w * y - x * z)
    r00 = w * w + x * x - y * y - z * z
    r10 = 2.0 * (x * y + w * z)
    return ca.atan2(minus_r20, ca.sqrt(r00 * r00 + r10 * r10))


def leg_controller(model: pin.Model, q, v, stance_legs: Sequence[str], gains: Gains, *,
                   calibration: str = "template", phase: str = "deflection",
                   params: MinitaurParameters | None = None, actuator=None,
                   angle_sign: str = "toe-forward", angle_frame: str = "trunk") -> ControllerOutput:
    """tau (nv) and by-products of the controller with ``stance_legs`` down, at (q, v) SX/DM.

    Leg-angle set points (theta_lo in stance, theta_td in flight) are read in the gait's
    convention and mapped to the model's joint angle (revolute about the trunk's -y axis,
    + = toe forward relative to the trunk):

    * ``angle_sign``: "toe-forward" (default) takes them as they are; "toe-aft" (alias "sdk")
      negates them.
    * ``angle_frame``: "trunk" (default) takes them relative to the trunk; "absolute" takes them
      relative to gravity's vertical (the SDK examples' pitch compensation) and adds the trunk
      pitch: in the model's convention the toe direction in the world is
      Ry(pitch) Ry(-theta) (0, 0, -1), so a leg at absolute angle theta_abs needs the joint angle
      theta = theta_abs + pitch (:func:`trunk_pitch_sx`, a CasADi expression of q). Exact for
      zero roll; with roll the leg leaves the vertical plane and the error is second order in roll.

    The defaults add no operation: the tau is the same expression as without these keywords.
    """
    if calibration not in CALIBRATIONS:
        raise ControllerError(f"calibration = {calibration!r}; expected one of {CALIBRATIONS}")
    angle_sign = canonical_angle_sign(angle_sign)
    if angle_frame not in ANGLE_FRAMES:
        raise ControllerError(f"angle_frame = {angle_frame!r}; expected one of {ANGLE_FRAMES}")
    pitch = trunk_pitch_sx(q) if angle_frame == "absolute" else None
    params = params if params is not None else load_parameters()
    legs = active_legs(model)
    stance = [leg_name(leg) for leg in stance_legs]
    for leg in stance:
        if leg not in legs:
            raise ControllerError(f"stance leg {leg!r} is not an active leg of {model.name!r} (active: {legs})")
    act = actuator if actuator is not None else default_actuator(params)
    idx = {leg: leg_indices(model, leg) for leg in legs}
    chi = {leg: q[idx[leg].q_extension] for leg in legs}
    chi_dot = {leg: v[idx[leg].v_extension] for leg in legs}
    theta = {leg: q[idx[leg].q_angle] for leg in legs}
    theta_dot = {leg: v[idx[leg].v_angle] for leg in legs}
    u, x1, x2, ad = extension_commands(chi, chi_dot, stance, gains, phase)
    n_share = float(len(stance) if stance else len(legs))
    if calibration == "template":
        # The SDK gains may be SX parameters: use that the conversion is affine in (P, D),
        # gain_P = P * per_p, gain_D = D * per_d + back-EMF damping.
        _, kd_bemf = physical_angle_gains(params, act, 0.0, 0.0)
        per_p = physical_angle_gains(params, act, 1.0, 0.0)[0]
        per_d = physical_angle_gains(params, act, 0.0, 1.0)[1] - kd_bemf
    tau = ca.SX.zeros(model.nv, 1)
    out = ControllerOutput(tau, {}, {}, {}, {}, {}, {}, ca.SX(0.0), ca.SX(0.0), ca.SX(0.0),
                           ca.vertcat(x1, x2), ad)
    for leg in legs:
        target = gains.liftoff_angle[leg] if leg in stance else gains.touchdown_angle[leg]
        if angle_sign == "toe-aft":
            target = -target
        if pitch is not None:
            target = target + pitch
        m = opening_sx(chi[leg], params)
        m_dot = chi_dot[leg] / extension_rate_per_opening_sx(m, params)
        if calibration == "template":
            f_r = gains.robot_mass * u[leg] / n_share
            tau_theta = (gains.angle_p * per_p * (target - theta[leg])
                         - (gains.angle_d * per_d + kd_bemf) * theta_dot[leg])
            motor = physical_leg_force_from_command(tau_theta, f_r, m, params, act, theta_dot[leg], m_dot)
        else:
            u_ang = gains.angle_p * (target - theta[leg]) - gains.angle_d * theta_dot[leg]
            motor = sdk_leg_command_sx(u[leg], u_ang, m, theta_dot[leg], m_dot, params, act)
            f_r, tau_theta = motor["f_r"], motor["tau_theta"]
        tau[idx[leg].v_angle] = tau_theta
        tau[idx[leg].v_extension] = f_r
        out.command[leg], out.leg_force[leg], out.angle_torque[leg] = u[leg], f_r, tau_theta
        out.motor_currents[leg], out.motor_torques[leg] = motor["currents"], motor["torques"]
        out.duties[leg] = motor["duties"]
        out.electrical_power = out.electrical_power + motor["electrical_power"]
        out.joule_heat = out.joule_heat + motor["joule_heat"]
    out.tau = tau
    out.mechanical_power = ca.dot(tau, v)
    return out


def controller_function(model: pin.Model, stance_legs: Sequence[str], gains_fn, n_parameters: int, *,
                        calibration: str = "template", phase: str = "deflection",
                        params: MinitaurParameters | None = None) -> ca.Function:
    """A ``casadi.Function`` (q, v, p) -> (tau, by-products...) for one contact set.

    ``gains_fn(p)`` builds the :class:`Gains` from the parameter vector p (size n_parameters).
    Output names: ``tau`` then the keys of :meth:`ControllerOutput.byproducts`.
    """
    q, v, p = ca.SX.sym("q", model.nq), ca.SX.sym("v", model.nv), ca.SX.sym("p", n_parameters)
    out = leg_controller(model, q, v, stance_legs, gains_fn(p), calibration=calibration, phase=phase, params=params)
    named = out.byproducts()
    return ca.Function("leg_controller", [q, v, p], [out.tau, *named.values()], ["q", "v", "p"], ["tau", *named])
