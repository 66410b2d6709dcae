"""The Minitaur's trajectory table (``trajectory.csv``): one row per sample of a simulated trajectory.

Every quantity is in SI units, named by its column's suffix (``_m``, ``_m_s``, ``_rad``, ``_N``,
``_A``, ``_W``, ``_kg_m2_s``). "World" is the inertial frame: z up, the ground at z = 0, gravity
along -z. The trajectory's state is x = (q, v), Pinocchio's layout (nq then nv).

* ``time_s``, ``mode`` (the hybrid mode of the sample's segment; a time at an event appears twice,
  at the end of one segment and the start of the next).
* Trunk: ``x_m, y_m, z_m`` the trunk origin (world); ``roll_rad, pitch_rad, yaw_rad`` its ZYX
  angles; ``vx_m_s, vy_m_s, vz_m_s`` the trunk origin's velocity rotated to world axes;
  ``wx_rad_s, wy_rad_s, wz_rad_s`` the angular velocity in trunk (body) axes.
* Per leg ``{LEG}``: ``_angle_rad, _extension_m`` and their rates (the SDK's leg coordinates);
  ``_force_{x,y,z}_N`` the force the ground exerts on the toe, world axes (0 off the ground);
  ``_leg_force_N``; ``_current_{0,1}_A`` the motor currents;
  ``_contact`` one of ``flight`` / ``stick`` / ``slip``: ``flight`` when the mode does not put
  the toe on the ground; with ``pinned`` contact a ground toe is always ``stick`` (bilateral, no
  slip); with ``coulomb`` contact it is the mode's label of the toe (robots.minitaur.coulomb);
  with ``compliant`` contact it is ``slip`` when its tangential speed
  |u_t| = |(u_x, u_y)| > ground.SLIDING_RATIO * slip_speed (friction within 1 % of mu F_n,
  :mod:`robots.minitaur.ground`) and ``stick`` otherwise (creeping at |u_t| <= 7 v_s);
  ``_toe_{x,y,z}_m`` and ``_toe_v{x,y,z}_m_s`` the toe point's world position and velocity.
* Whole robot: ``com_{x,y,z}_m`` and ``com_v{x,y,z}_m_s`` the centre of mass and its velocity
  (world); ``L_{x,y,z}_kg_m2_s`` the centroidal angular momentum, about the CoM, world axes
  (``pin.computeCentroidalMomentum(...).angular``, q's quaternion normalised), so that between
  events m d(com_v)/dt = sum F + m g and dL/dt = sum (toe - com) x F
  (tests/minitaur/test_trajectory_csv.py checks both from the CSV alone).
* ``electrical_power_W``, ``joule_heat_W``.

The model declares it as ``Model.trajectory_columns`` (see :func:`trajectory_columns`).
"""
from __future__ import annotations

from typing import Mapping

import numpy as np
import pinocchio as pin

from robots.minitaur.diagnostics import rpy
from robots.minitaur.ground import SLIDING_RATIO
from robots.minitaur.modes import mode_sets


def column_names(legs) -> list[str]:
    """The table's header for the robot's legs (in the robot's order)."""
    cols = ["time_s", "mode", "x_m", "y_m", "z_m", "roll_rad", "pitch_rad", "yaw_rad",
            "vx_m_s", "vy_m_s", "vz_m_s", "wx_rad_s", "wy_rad_s", "wz_rad_s"]
    for leg in legs:
        cols += [f"{leg}_angle_rad", f"{leg}_extension_m", f"{leg}_angle_rate_rad_s", f"{leg}_extension_rate_m_s",
                 f"{leg}_force_x_N", f"{leg}_force_y_N", f"{leg}_force_z_N", f"{leg}_leg_force_N",
                 f"{leg}_current_0_A", f"{leg}_current_1_A", f"{leg}_contact",
                 f"{leg}_toe_x_m", f"{leg}_toe_y_m", f"{leg}_toe_z_m",
                 f"{leg}_toe_vx_m_s", f"{leg}_toe_vy_m_s", f"{leg}_toe_vz_m_s"]
    return cols + ["com_x_m", "com_y_m", "com_z_m", "com_vx_m_s", "com_vy_m_s", "com_vz_m_s",
                   "L_x_kg_m2_s", "L_y_kg_m2_s", "L_z_kg_m2_s", "electrical_power_W", "joule_heat_W"]


def contact_label(on_ground: bool, toe_velocity, slip_speed: float | None) -> str:
    """``flight`` / ``stick`` / ``slip`` of one toe (see the module docstring); ``slip_speed``
    None for the pinned model (a ground toe sticks)."""
    if not on_ground:
        return "flight"
    if slip_speed is None:
        return "stick"
    return "slip" if float(np.hypot(toe_velocity[0], toe_velocity[1])) > SLIDING_RATIO * slip_speed else "stick"


def _mode_labels(h, mode: str):
    """leg -> stick/slip of a rigid Coulomb mode (its labels are the mode's); None otherwise."""
    if h.contact != "coulomb":
        return None
    from robots.minitaur.coulomb import mode_labels
    return mode_labels(mode)[0]


def trajectory_rows(h, traj, p) -> tuple[list[str], list[list]]:
    """Header and rows of ``traj`` for the :class:`~robots.minitaur.hybrid.MinitaurHybrid` ``h``
    at the parameter vector ``p``."""
    slip_speed = float(h.parameter(p, "slip_speed")) if h.contact == "compliant" else None
    data = h.pin_model.createData()
    rows = []
    for seg in traj.segments:
        outputs = h.mode_outputs(seg.mode)
        on_ground = mode_sets(seg.mode)[0]
        for t, x in zip(seg.t, seg.x):
            q, v = np.asarray(x[: h.nq], dtype=float), np.asarray(x[h.nq:], dtype=float)
            out = h.unpack_outputs(seg.mode, outputs(x, p))
            roll, pitch, yaw = rpy(q[3:7])
            qn = q.copy()
            qn[3:7] /= np.linalg.norm(q[3:7])
            rot = pin.Quaternion(qn[3:7]).toRotationMatrix()
            vel = rot @ v[:3]
            toe_p, toe_v = (np.asarray(a, dtype=float) for a in h.toe_state(q, v, h.legs))
            momentum = pin.computeCentroidalMomentum(h.pin_model, data, qn, v)   # also sets com, vcom
            row = [float(t), seg.mode, q[0], q[1], q[2], roll, pitch, yaw, vel[0], vel[1], vel[2], v[3], v[4], v[5]]
            labels = _mode_labels(h, seg.mode)
            for j, leg in enumerate(h.legs):
                f = out["lambda"].get(leg, np.zeros(3))
                label = ({"slip0": "slip"}.get(labels.get(leg), labels.get(leg, "flight")) if labels is not None
                         else contact_label(leg in on_ground, toe_v[:, j], slip_speed))
                row += [q[7 + 2 * j], q[8 + 2 * j], v[6 + 2 * j], v[7 + 2 * j], f[0], f[1], f[2],
                        out["leg_force"][leg], *out["currents"][leg], label, *toe_p[:, j], *toe_v[:, j]]
            row += [*data.com[0], *data.vcom[0], *momentum.angular]
            row += [out["electrical_power"], out["joule_heat"]]
            rows.append(row)
    return column_names(h.legs), rows


def trajectory_columns(h):
    """``Model.trajectory_columns`` of the robot ``h``: (trajectory, params) -> (header, rows)."""

    def columns(traj, params: Mapping[str, float]):
        return trajectory_rows(h, traj, np.array([params[n] for n in h.parameter_names]))

    return columns


def plot_panels(legs) -> tuple[tuple[str, tuple[str, ...]], ...]:
    """``Model.plot_panels`` of the robot: panel titles and the table's columns they draw."""
    return (
        ("trunk origin height [m]", ("z_m",)),
        ("trunk attitude [rad]", ("roll_rad", "pitch_rad", "yaw_rad")),
        ("leg extensions [m]", tuple(f"{leg}_extension_m" for leg in legs)),
        ("normal contact forces [N] (nonzero: toe in stance)", tuple(f"{leg}_force_z_N" for leg in legs)),
        ("electrical power and Joule heat [W]", ("electrical_power_W", "joule_heat_W")),
    )
