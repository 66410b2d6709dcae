"""Minitaur 5-bar leg kinematics in the SDK's end-effector coordinates.

Conventions (one leg, in its sagittal plane; all angles in rad, lengths in m):

* Both hip motors are coaxial. Their angles ``phi0``, ``phi1`` are measured in the same sense
  as the leg angle: about the body's **negative y** axis, so a positive increment swings the
  toe forward (+x). This is the paper's footnote "distance from the negative y Euler angle".
* Upper link 0 sits at ``phi0 = theta + m``, link 1 at ``phi1 = theta - m``, both measured from
  the direction *opposite* the toe. Hence

      theta = (phi0 + phi1) / 2      leg angle (hip-to-toe direction from straight down)
      m     = (phi0 - phi1) / 2      opening (half-difference of the motor angles)

  m = 0 folds the leg (r = l2 - l1), m = pi stretches it (r = l2 + l1).
* Extension (hip-to-toe length, the paper's chi):  r = sqrt(l2^2 - (l1 sin m)^2) - l1 cos m.

Generalized forces (virtual work). Let ``tau_theta`` [N m] be the torque about -y on the leg and
``f_r`` [N] the force pushing the toe away from the hip along the leg. With
J = d(theta, r)/d(phi0, phi1) = [[1/2, 1/2], [r'/2, -r'/2]] (r' = dr/dm), virtual work
tau_theta dtheta + f_r dr = tau0 dphi0 + tau1 dphi1 gives (tau0, tau1) = J^T (tau_theta, f_r):

      tau0 = (tau_theta + r' f_r) / 2,   tau1 = (tau_theta - r' f_r) / 2.

So a per-motor command tau0 = r' u_ext + u_ang, tau1 = -r' u_ext + u_ang (the SDK/koduino
Jacobian-transpose mapping without its 1/2, written in our same-sense motor convention; koduino's
mirrored motors put the sign flip on the angle term instead) produces the *doubled* physical leg
forces f_r = 2 u_ext and tau_theta = 2 u_ang: the factor 2 is the two motors sharing each
end-effector coordinate. The functions below use the physical J^T (with the 1/2).
"""
from __future__ import annotations

import numpy as np

from robots.minitaur.parameters import MinitaurParameters


class LegGeometryError(ValueError):
    """An extension or opening outside the 5-bar's reach; the message names the value."""


def _links(params: MinitaurParameters) -> tuple[float, float]:
    return params.upper_link_length_m, params.lower_link_length_m


def extension_from_opening(m_rad, params: MinitaurParameters):
    """Hip-to-toe length r [m] from the opening m [rad]."""
    l1, l2 = _links(params)
    m = np.asarray(m_rad, dtype=float)
    return np.sqrt(l2**2 - (l1 * np.sin(m)) ** 2) - l1 * np.cos(m)


def extension_rate_per_opening(m_rad, params: MinitaurParameters):
    """dr/dm [m/rad] at the opening m [rad]."""
    l1, l2 = _links(params)
    m = np.asarray(m_rad, dtype=float)
    return l1 * np.sin(m) - l1**2 * np.cos(m) * np.sin(m) / np.sqrt(l2**2 - (l1 * np.sin(m)) ** 2)


def opening_from_extension(r_m, params: MinitaurParameters):
    """Opening m in [0, pi] [rad] from the extension r [m] (law of cosines on hip-knee-toe).

    The lower link closes the triangle hip-knee-toe: l2^2 = r^2 + l1^2 + 2 r l1 cos m.
    """
    l1, l2 = _links(params)
    r = np.asarray(r_m, dtype=float)
    if np.any(r < l2 - l1) or np.any(r > l2 + l1) or not np.all(np.isfinite(r)):
        raise LegGeometryError(f"extension r = {r_m!r} m is outside the 5-bar's reach [{l2 - l1}, {l2 + l1}] m")
    cos_m = (l2**2 - l1**2 - r**2) / (2.0 * l1 * r)
    return np.arccos(np.clip(cos_m, -1.0, 1.0))


def leg_from_motor_angles(phi0_rad, phi1_rad, params: MinitaurParameters):
    """End-effector coordinates (theta [rad], r [m]) from the two motor angles [rad]."""
    theta = 0.5 * (np.asarray(phi0_rad, dtype=float) + np.asarray(phi1_rad, dtype=float))
    m = 0.5 * (np.asarray(phi0_rad, dtype=float) - np.asarray(phi1_rad, dtype=float))
    if np.any(m < 0.0) or np.any(m > np.pi):
        raise LegGeometryError(
            f"opening (phi0 - phi1)/2 = {m!r} rad must lie in [0, pi] (phi0={phi0_rad!r}, phi1={phi1_rad!r})"
        )
    return theta, extension_from_opening(m, params)


def motor_angles_from_leg(theta_rad, r_m, params: MinitaurParameters):
    """Motor angles (phi0, phi1) [rad] from the leg angle theta [rad] and extension r [m]."""
    m = opening_from_extension(r_m, params)
    theta = np.asarray(theta_rad, dtype=float)
    return theta + m, theta - m


def leg_jacobian(phi0_rad, phi1_rad, params: MinitaurParameters) -> np.ndarray:
    """J = d(theta, r)/d(phi0, phi1), a 2x2 array (rows theta [rad], r [m]; columns per rad)."""
    m = 0.5 * (float(phi0_rad) - float(phi1_rad))
    dr_dm = float(extension_rate_per_opening(m, params))
    return np.array([[0.5, 0.5], [0.5 * dr_dm, -0.5 * dr_dm]])


def motor_torques_from_leg_force(phi0_rad, phi1_rad, tau_theta_Nm, f_r_N, params: MinitaurParameters) -> np.ndarray:
    """Physical motor torques (tau0, tau1) [N m] that produce a leg torque and extension force.

    Jacobian transpose (virtual work, see module docstring): (tau0, tau1) = J^T (tau_theta, f_r).
    """
    return leg_jacobian(phi0_rad, phi1_rad, params).T @ np.array([tau_theta_Nm, f_r_N], dtype=float)


def leg_force_from_motor_torques(phi0_rad, phi1_rad, tau0_Nm, tau1_Nm, params: MinitaurParameters) -> np.ndarray:
    """Leg generalized forces (tau_theta [N m], f_r [N]) produced by the motor torques [N m].

    Inverse of :func:`motor_torques_from_leg_force`: tau_theta = tau0 + tau1,
    f_r = (tau0 - tau1) / r'; singular where r' = 0 (leg fully folded or stretched).
    """
    jac_t = leg_jacobian(phi0_rad, phi1_rad, params).T
    if abs(jac_t[0, 1]) < 1e-12:
        m = 0.5 * (float(phi0_rad) - float(phi1_rad))
        raise LegGeometryError(f"extension force undefined at opening m = {m!r} rad where dr/dm = 0")
    return np.linalg.solve(jac_t, np.array([tau0_Nm, tau1_Nm], dtype=float))


def toe_position_in_leg_plane(theta_rad, r_m) -> np.ndarray:
    """Toe (x forward, z up) [m] relative to the hip for leg angle theta and extension r.

    theta > 0 swings the toe forward: toe = r (sin theta, -cos theta).
    """
    return np.array([r_m * np.sin(theta_rad), -r_m * np.cos(theta_rad)])


def knee_positions_in_leg_plane(phi0_rad, phi1_rad, params: MinitaurParameters) -> np.ndarray:
    """The two knees (rows; x forward, z up) [m] relative to the hip.

    Upper link i points along the hip-to-toe direction rotated by pi, then by phi_i - theta,
    i.e. along (-sin phi_i, cos phi_i) in the leg plane.
    """
    l1 = params.upper_link_length_m
    phis = np.array([phi0_rad, phi1_rad], dtype=float)
    return l1 * np.stack([-np.sin(phis), np.cos(phis)], axis=1)
