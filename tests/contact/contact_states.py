"""Random states of the three-legged Minitaur with its toes on the ground, for the contact tests.

The robot: ``build_model(missing_leg="RF")`` (legs LF, LB, RB). A state has the trunk near level
(roll, pitch, yaw within +-0.1 rad), leg angles theta within +-0.3 rad, and every toe at z = 0:
the trunk height is set so that the legs' extensions r come out in 0.14 .. 0.2 m (r of each leg
solved from its toe height, which is affine in r). Velocities are random with chosen toe
velocity components imposed (least-norm correction of a random v).
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from robots.minitaur import pinocchio_model as mm

from robots.contact.pinocchio_terms import contact_terms

LEGS = ("LF", "LB", "RB")


def robot():
    model = mm.build_model(missing_leg="RF")
    return model, mm.toe_frame_ids(model, LEGS)


def _rpy_quaternion(rpy):
    quat = pin.Quaternion(pin.rpy.rpyToMatrix(*rpy))
    return np.array([quat.x, quat.y, quat.z, quat.w])


def standing_configuration(model, frame_ids, rng, tilt=0.1):
    """q with the trunk near level and every toe at z = 0 (r in 0.14 .. 0.2 m)."""
    data = model.createData()
    for _ in range(200):
        q = pin.neutral(model)
        q[3:7] = _rpy_quaternion(rng.uniform(-tilt, tilt, 3))
        idx = {leg: mm.leg_indices(model, leg) for leg in LEGS}
        for leg in LEGS:
            q[idx[leg].q_angle] = rng.uniform(-0.3, 0.3)
        # Toe heights at r = 0 and r = 1 (trunk at z = 0): z_toe(r) = z0 + r (z1 - z0).
        z = {}
        for r in (0.0, 1.0):
            for leg in LEGS:
                q[idx[leg].q_extension] = r
            pin.framesForwardKinematics(model, data, q)
            z[r] = np.array([data.oMf[f].translation[2] for f in frame_ids])
        slope = z[1.0] - z[0.0]
        target = rng.uniform(0.15, 0.19)
        height = -np.mean(z[0.0] + target * slope)
        r = -(z[0.0] + height) / slope
        if np.all((r > 0.14) & (r < 0.2)):
            q[2] = height
            for leg, ri in zip(LEGS, r):
                q[idx[leg].q_extension] = ri
            pin.framesForwardKinematics(model, data, q)
            assert max(abs(data.oMf[f].translation[2]) for f in frame_ids) < 1e-12
            return q
    raise RuntimeError("no standing configuration found")


def impose_toe_velocities(model, frame_ids, q, v0, targets):
    """v0 corrected (least norm) so that the listed toe velocity components take given values.

    ``targets``: dict (toe index, axis 0=x 1=y 2=z) -> value [m/s].
    """
    data = model.createData()
    terms = contact_terms(model, data, q, v0, frame_ids)
    rows, values = [], []
    for (i, axis), value in targets.items():
        rows.append(terms.J_n[i] if axis == 2 else terms.J_t[2 * i + axis])
        values.append(value)
    A = np.array(rows)
    return v0 + np.linalg.lstsq(A, np.array(values) - A @ v0, rcond=None)[0]


def random_torques(model, rng, push=30.0):
    """Leg torques: hip angle N(0, 1) N m, extension N(push, 15) N (positive pushes the toe down)."""
    tau = np.zeros(model.nv)
    for leg in LEGS:
        idx = mm.leg_indices(model, leg)
        tau[idx.v_angle] = rng.normal(0.0, 1.0)
        tau[idx.v_extension] = rng.normal(push, 15.0)
    return tau
