"""The Minitaur's Pinocchio model transcribed into CasADi SX functions.

The PyPI ``pin`` wheel has no ``pinocchio.casadi``, so the joint tree (``model.parents``,
``model.jointPlacements``, ``model.inertias``, joint types and axes) is read once and the
recursive algorithms are written out symbolically here. Everything is in Pinocchio's conventions
(q of size nq with the trunk quaternion (x, y, z, w); v, a, tau of size nv with the trunk
velocity in the trunk frame), so results match ``pin.aba`` / ``pin.constraintDynamics`` /
``pin.impulseDynamics`` to round-off (tests/minitaur/test_dynamics.py).

Functions built here (all return ``casadi.Function``):

* :func:`flight_dynamics_function`   a = ABA(q, v, tau)                     (flight)
* :func:`contact_dynamics_function`  (a, lambda) with  M a + b = tau + J^T lambda,
                                     J a + Jdot v = 0                        (stance)
* :func:`impulse_dynamics_function`  (v+, impulse) with M (v+ - v-) = J^T impulse, J v+ = 0
                                                                             (plastic touchdown)
* :func:`integrate_function`, :func:`in_tangent_coordinates` for derivatives in the tangent space.

Contacts are 3-D points at the toes; J is the toe point's linear Jacobian and lambda the force
on the robot, both in world-aligned axes (Pinocchio's LOCAL_WORLD_ALIGNED); per-contact blocks
are stacked in the order the legs are given.

Redundant contacts. With no ab/adduction a toe's lateral (trunk-y) velocity comes from the trunk
alone (v_y + w_z x_i - w_x z_i, toe i at (x_i, z_i) in the trunk's sagittal projection), so four
stance toes give four lateral constraints on three trunk freedoms: J loses one rank, and the
lateral "squeeze" force between the toes is undetermined by rigid-body mechanics. (It loses one
more rank when the toes are collinear in the sagittal projection, e.g. all at one height in the
trunk frame; three toes are then rank deficient too.)
``solver="auto"`` (default) checks the contact set's rank numerically when the function is built:
full rank -> direct LDL^T solve of the Delassus system G lambda = rhs, G = J M^-1 J^T (exact);
rank deficient -> ``solver="proximal"``: lambda = minimum-norm least-squares solution, computed by
nonstationary iterated Tikhonov regularisation of the normal equations,
    lambda_{k+1} = lambda_k + (G^2 + mu_k s I)^-1 G (rhs - G lambda_k),   s = tr(G^2)/n,
    mu_k = max(1e-2 * 10^-k, proximal_mu)   (k = 0 .. proximal_iterations - 1).
The iterates stay in range(G) = range(J), so no squeeze force is added (up to rounding: measured
<= 3e-8 relative); for consistent constraints (J v = 0 in stance) this is the limit of Pinocchio's
proximal solver. The acceleration a and J^T lambda are unique whenever the constraints are
consistent and are computed to round-off. Where G has a nonzero eigenvalue s_min with
s_min^2 < ~proximal_mu tr(G^2)/n (toes all but exactly collinear) the answer is regularised
(like a slightly compliant contact) rather than rigid.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import casadi as ca
import numpy as np
import pinocchio as pin

from robots.minitaur import casadi_spatial as sp
from robots.minitaur.pinocchio_model import leg_name, toe_frame_ids

_AXES = {"X": np.array([1.0, 0.0, 0.0]), "Y": np.array([0.0, 1.0, 0.0]), "Z": np.array([0.0, 0.0, 1.0])}


@dataclass(frozen=True)
class _Joint:
    kind: str  # "free_flyer", "revolute" or "prismatic"
    axis: np.ndarray | None  # unit axis in the joint frame (1-DoF joints)
    idx_q: int
    idx_v: int
    nq: int
    nv: int


@dataclass(frozen=True)
class JointTree:
    """The numbers of a ``pinocchio.Model`` the SX algorithms need (index 0 is the universe)."""

    parents: tuple[int, ...]
    placements: tuple[tuple[np.ndarray, np.ndarray], ...]  # (R, p) of joint i in its parent
    inertias: tuple[np.ndarray, ...]  # 6x6 spatial inertia of body i in joint frame i
    masses: tuple[float, ...]  # [kg] of body i
    levers: tuple[np.ndarray, ...]  # [m] centre of mass of body i in joint frame i
    joints: tuple[_Joint | None, ...]
    armature: np.ndarray  # [kg m^2 or kg] per velocity coordinate, added to the mass matrix
    gravity: np.ndarray  # spatial gravity acceleration [linear; angular] in the world frame
    nq: int
    nv: int

    @property
    def njoints(self) -> int:
        return len(self.parents)


def joint_tree(model: pin.Model) -> JointTree:
    """Read the joint tree of ``model``; refuses joint types this transcription does not know."""
    joints: list[_Joint | None] = [None]
    for i in range(1, model.njoints):
        jm = model.joints[i]
        name = jm.shortname()
        if name == "JointModelFreeFlyer":
            kind, axis = "free_flyer", None
        elif name in ("JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"):
            kind = "revolute" if "Revolute" in name else "prismatic"
            axis = np.asarray(jm.extract().axis, dtype=float)
            axis = axis / np.linalg.norm(axis)
        elif name[:-1] in ("JointModelR", "JointModelP") and name[-1] in _AXES:
            kind = "revolute" if name[-2] == "R" else "prismatic"
            axis = _AXES[name[-1]]
        else:
            raise NotImplementedError(f"joint '{model.names[i]}' of type {name} is not supported by the SX transcription")
        joints.append(_Joint(kind, axis, jm.idx_q, jm.idx_v, jm.nq, jm.nv))
    return JointTree(
        parents=tuple(int(p) for p in model.parents),
        placements=tuple((np.array(m.rotation), np.array(m.translation)) for m in model.jointPlacements),
        inertias=tuple(np.array(inertia.matrix()) for inertia in model.inertias),
        masses=tuple(float(inertia.mass) for inertia in model.inertias),
        levers=tuple(np.array(inertia.lever) for inertia in model.inertias),
        joints=tuple(joints),
        armature=np.array(model.armature, dtype=float),
        gravity=np.array(model.gravity.vector, dtype=float),
        nq=model.nq,
        nv=model.nv,
    )


# ----------------------------------------------------------------------------------------------
# Joint-level kinematics


def _motion_subspace(joint: _Joint):
    """S (6 x nv_j) in the joint's child frame."""
    if joint.kind == "free_flyer":
        return ca.DM.eye(6)  # v_trunk is the trunk's spatial velocity in its own frame
    column = np.zeros(6)
    if joint.kind == "revolute":
        column[3:6] = joint.axis
    else:
        column[0:3] = joint.axis
    return ca.DM(column)


def _joint_transform(joint: _Joint, q):
    """Joint placement X_J(q) = (R, p) of the child frame in the joint's reference frame."""
    qj = q[joint.idx_q : joint.idx_q + joint.nq]
    if joint.kind == "free_flyer":
        return sp.quaternion_to_rotation(qj[3:7]), qj[0:3]
    if joint.kind == "revolute":
        return sp.axis_rotation(joint.axis, qj[0]), ca.SX.zeros(3, 1)
    return ca.SX.eye(3), ca.DM(joint.axis) * qj[0]


def _local_placements(tree: JointTree, q):
    """liMi: placement of each joint frame in its parent's frame, at configuration q."""
    out = [None]
    for i in range(1, tree.njoints):
        rot, pos = tree.placements[i]
        out.append(sp.compose((ca.DM(rot), ca.DM(pos)), _joint_transform(tree.joints[i], q)))
    return out


def _world_placements(tree: JointTree, local):
    """oMi: placement of each joint frame in the world."""
    out = [(ca.SX.eye(3), ca.SX.zeros(3, 1))]
    for i in range(1, tree.njoints):
        out.append(sp.compose(out[tree.parents[i]], local[i]))
    return out


def _velocities_and_bias(tree: JointTree, local, v):
    """Body spatial velocities v_i and velocity-product accelerations c_i = v_i x (S_i qdot_i)."""
    vel = [ca.SX.zeros(6, 1)]
    bias = [ca.SX.zeros(6, 1)]
    for i in range(1, tree.njoints):
        joint = tree.joints[i]
        v_joint = _motion_subspace(joint) @ v[joint.idx_v : joint.idx_v + joint.nv]
        vel.append(sp.motion_inverse_transform(local[i]) @ vel[tree.parents[i]] + v_joint)
        bias.append(sp.motion_cross(vel[i], v_joint))
    return vel, bias


def _v_slice(joint: _Joint) -> slice:
    return slice(joint.idx_v, joint.idx_v + joint.nv)


# ----------------------------------------------------------------------------------------------
# Dynamics algorithms (SX expressions)


def aba_sx(tree: JointTree, q, v, tau):
    """Articulated-body algorithm (Featherstone), local frames, gravity from the tree."""
    local = _local_placements(tree, q)
    vel, bias = _velocities_and_bias(tree, local, v)
    n = tree.njoints
    art_inertia = [None] + [ca.SX(tree.inertias[i]) for i in range(1, n)]
    art_bias = [None] + [sp.force_cross(vel[i], ca.DM(tree.inertias[i]) @ vel[i]) for i in range(1, n)]
    u_cols, d_inv, u_vec = [None] * n, [None] * n, [None] * n
    for i in reversed(range(1, n)):
        joint = tree.joints[i]
        s = _motion_subspace(joint)
        u_cols[i] = art_inertia[i] @ s
        d = s.T @ u_cols[i] + ca.diag(ca.DM(tree.armature[_v_slice(joint)]))
        d_inv[i] = sp.ldl_solve(d, ca.SX.eye(joint.nv))
        u_vec[i] = tau[_v_slice(joint)] - s.T @ art_bias[i]
        parent = tree.parents[i]
        if parent > 0:
            inertia_a = art_inertia[i] - u_cols[i] @ d_inv[i] @ u_cols[i].T
            bias_a = art_bias[i] + inertia_a @ bias[i] + u_cols[i] @ (d_inv[i] @ u_vec[i])
            xf = sp.force_transform(local[i])
            art_inertia[parent] = art_inertia[parent] + xf @ inertia_a @ xf.T
            art_bias[parent] = art_bias[parent] + xf @ bias_a
    acc = [ca.SX(-tree.gravity)]  # the universe accelerates upward: gravity as a fictitious force
    qdd = [None] * tree.nv
    for i in range(1, n):
        joint = tree.joints[i]
        a_prime = sp.motion_inverse_transform(local[i]) @ acc[tree.parents[i]] + bias[i]
        qdd_i = d_inv[i] @ (u_vec[i] - u_cols[i].T @ a_prime)
        acc.append(a_prime + _motion_subspace(joint) @ qdd_i)
        for k in range(joint.nv):
            qdd[joint.idx_v + k] = qdd_i[k]
    return ca.vertcat(*qdd)


def rnea_sx(tree: JointTree, q, v, a, with_gravity: bool = True):
    """Recursive Newton-Euler inverse dynamics tau = M a + b (b with or without gravity)."""
    local = _local_placements(tree, q)
    vel, bias = _velocities_and_bias(tree, local, v)
    n = tree.njoints
    acc = [ca.SX(-tree.gravity) if with_gravity else ca.SX.zeros(6, 1)]
    force = [None]
    for i in range(1, n):
        joint = tree.joints[i]
        acc_i = sp.motion_inverse_transform(local[i]) @ acc[tree.parents[i]] + _motion_subspace(joint) @ a[_v_slice(joint)] + bias[i]
        acc.append(acc_i)
        inertia = ca.DM(tree.inertias[i])
        force.append(inertia @ acc_i + sp.force_cross(vel[i], inertia @ vel[i]))
    tau = [None] * tree.nv
    for i in reversed(range(1, n)):
        joint = tree.joints[i]
        tau_i = _motion_subspace(joint).T @ force[i] + ca.DM(tree.armature[_v_slice(joint)]) * a[_v_slice(joint)]
        for k in range(joint.nv):
            tau[joint.idx_v + k] = tau_i[k]
        if tree.parents[i] > 0:
            force[tree.parents[i]] = force[tree.parents[i]] + sp.force_transform(local[i]) @ force[i]
    return ca.vertcat(*tau)


def crba_sx(tree: JointTree, q):
    """Joint-space mass matrix M(q) by the composite-rigid-body algorithm (armature included)."""
    local = _local_placements(tree, q)
    n = tree.njoints
    composite = [None] + [ca.SX(tree.inertias[i]) for i in range(1, n)]
    mass = ca.SX.zeros(tree.nv, tree.nv)
    for i in reversed(range(1, n)):
        joint = tree.joints[i]
        block = composite[i] @ _motion_subspace(joint)  # force per unit joint-i velocity, frame i
        mass[_v_slice(joint), _v_slice(joint)] = _motion_subspace(joint).T @ block + ca.diag(ca.DM(tree.armature[_v_slice(joint)]))
        j = i
        while tree.parents[j] > 0:
            block = sp.force_transform(local[j]) @ block
            j = tree.parents[j]
            coupling = _motion_subspace(tree.joints[j]).T @ block
            mass[_v_slice(tree.joints[j]), _v_slice(joint)] = coupling
            mass[_v_slice(joint), _v_slice(tree.joints[j])] = coupling.T
        parent = tree.parents[i]
        if parent > 0:
            xf = sp.force_transform(local[i])
            composite[parent] = composite[parent] + xf @ composite[i] @ xf.T
    return mass


@dataclass(frozen=True)
class _PointFrame:
    joint: int
    translation: np.ndarray  # [m] frame origin in its joint's frame (a point: no orientation)


def _point_frames(model: pin.Model, frame_ids: Sequence[int]) -> list[_PointFrame]:
    return [
        _PointFrame(int(model.frames[f].parentJoint), np.array(model.frames[f].placement.translation))
        for f in frame_ids
    ]


def point_kinematics_sx(tree: JointTree, frames: Sequence[_PointFrame], q, v):
    """World position, world-aligned velocity, linear Jacobian and drift of each frame's origin.

    Returns lists (position 3x1, velocity 3x1, J 3 x nv, drift 3x1) where drift = Jdot v is the
    point's classical acceleration when a = 0 (gravity excluded), in world-aligned axes.
    """
    local = _local_placements(tree, q)
    world = _world_placements(tree, local)
    vel, bias = _velocities_and_bias(tree, local, v)
    drift_acc = [ca.SX.zeros(6, 1)]
    for i in range(1, tree.njoints):
        drift_acc.append(sp.motion_inverse_transform(local[i]) @ drift_acc[tree.parents[i]] + bias[i])
    results = []
    for frame in frames:
        rot_j, pos_j = world[frame.joint]
        offset_local = ca.DM(frame.translation)
        position = rot_j @ offset_local + pos_j
        v_body = vel[frame.joint]
        v_point_local = v_body[0:3] + ca.cross(v_body[3:6], offset_local)
        a_body = drift_acc[frame.joint]
        # Classical acceleration of a point fixed in the body: a_lin + w x (v_lin at the point).
        a_point_local = a_body[0:3] + ca.cross(a_body[3:6], offset_local) + ca.cross(v_body[3:6], v_point_local)
        jacobian = ca.SX.zeros(3, tree.nv)
        k = frame.joint
        while k > 0:
            joint = tree.joints[k]
            rot_k, pos_k = world[k]
            s = _motion_subspace(joint)
            # Velocity of the point from a unit rate of joint k, in world axes.
            jacobian[:, _v_slice(joint)] = _point_columns(rot_k, pos_k, s, position)
            k = tree.parents[k]
        results.append((position, rot_j @ v_point_local, jacobian, rot_j @ a_point_local))
    return results


def _point_columns(rot_k, pos_k, s, point):
    """Columns of d(point velocity)/d(v_k): R sv + (R sw) x (point - p_k), per column of S."""
    cols = []
    for c in range(s.shape[1]):
        lin, ang = rot_k @ s[0:3, c], rot_k @ s[3:6, c]
        cols.append(lin + ca.cross(ang, point - pos_k))
    return ca.horzcat(*cols)


def integrate_sx(tree: JointTree, q, dq):
    """q (+) dq: exp map on the free flyer (as pin.integrate), plain sum on 1-DoF joints."""
    parts = []
    for i in range(1, tree.njoints):
        joint = tree.joints[i]
        qj = q[joint.idx_q : joint.idx_q + joint.nq]
        dj = dq[_v_slice(joint)]
        if joint.kind == "free_flyer":
            # M1 = M0 exp6(dq): translation p0 + R0 V(w) v, rotation quat0 * exp(w).
            rot0 = sp.quaternion_to_rotation(qj[3:7])
            parts.append(qj[0:3] + rot0 @ sp.se3_exp_translation(dj[3:6], dj[0:3]))
            quat = sp.quaternion_product(qj[3:7], sp.quaternion_exp(dj[3:6]))
            # Same rotation either sign; pick the one nearer q0, as pin.integrate does.
            parts.append(ca.if_else(ca.dot(quat, qj[3:7]) < 0, -quat, quat))
        else:
            parts.append(qj + dj)
    return ca.vertcat(*parts)


# ----------------------------------------------------------------------------------------------
# Contact solves


_FIRST_RELATIVE_MU = 1e-2  # start of the regularisation schedule (relative to tr(G^2)/n)


def _delassus_solve(delassus, rhs, proximal: bool, proximal_mu: float, iterations: int):
    """lambda with G lambda = rhs: direct (G regular) or min-norm least squares (proximal)."""
    if not proximal:
        return sp.ldl_solve(delassus, rhs)
    n = delassus.shape[0]
    # normal equations G^T G (G itself is symmetric for pinned toes; with slipping toes the
    # reduced Delassus matrix A M^-1 W^T is not, and G G would be wrong)
    g_sq = delassus.T @ delassus
    scale = ca.trace(g_sq) / n  # makes mu unit-free
    # Nonstationary iterated Tikhonov: mu_k = max(1e-2 * 10^-k, proximal_mu). A large mu first
    # converges the well-determined directions while the error is large; a small mu last
    # converges directions with small eigenvalues s (s^2 > ~mu). Rounding leaks about
    # eps |G|^2 / mu of each step into the null space (the undetermined squeeze forces), which
    # is why mu is not small from the start.
    lam = ca.SX.zeros(n, rhs.shape[1])
    factors: dict[float, object] = {}
    for k in range(iterations):
        mu = max(_FIRST_RELATIVE_MU * 10.0**-k, proximal_mu)
        if mu not in factors:
            factors[mu] = sp.ldl_factor(g_sq + mu * scale * ca.SX.eye(n))
        lam = lam + sp.ldl_substitute(factors[mu], delassus.T @ (rhs - delassus @ lam))
    return lam


def _is_rank_deficient(model: pin.Model, frame_ids: Sequence[int]) -> bool:
    """Whether the stacked toe Jacobian loses rank, judged at a fixed generic configuration."""
    rng = np.random.default_rng(12345)
    q = pin.integrate(model, pin.neutral(model), 0.3 * rng.standard_normal(model.nv))
    for joint in joint_tree(model).joints[1:]:
        if joint.kind == "prismatic":  # a leg extension: keep it inside the 5-bar's reach
            lo, hi = model.lowerPositionLimit[joint.idx_q], model.upperPositionLimit[joint.idx_q]
            q[joint.idx_q] = lo + (hi - lo) * rng.uniform(0.3, 0.7) if np.isfinite(hi - lo) else 0.2
    data = model.createData()
    pin.computeJointJacobians(model, data, q)
    pin.framesForwardKinematics(model, data, q)
    jac = np.vstack([pin.getFrameJacobian(model, data, f, pin.LOCAL_WORLD_ALIGNED)[:3] for f in frame_ids])
    singular_values = np.linalg.svd(jac, compute_uv=False)
    return int(np.sum(singular_values > 1e-9 * singular_values[0])) < jac.shape[0]


# ----------------------------------------------------------------------------------------------
# Public builders


def _symbols(tree: JointTree, *names: str):
    sizes = {"q": tree.nq, "v": tree.nv, "tau": tree.nv, "v_minus": tree.nv, "dq": tree.nv}
    return [ca.SX.sym(name, sizes[name]) for name in names]


def flight_dynamics_function(model: pin.Model) -> ca.Function:
    """``aba(q, v, tau) -> a``: unconstrained forward dynamics (gravity included)."""
    tree = joint_tree(model)
    q, v, tau = _symbols(tree, "q", "v", "tau")
    return ca.Function("aba", [q, v, tau], [aba_sx(tree, q, v, tau)], ["q", "v", "tau"], ["a"])


def mass_matrix_function(model: pin.Model) -> ca.Function:
    """``mass_matrix(q) -> M`` (nv x nv)."""
    tree = joint_tree(model)
    (q,) = _symbols(tree, "q")
    return ca.Function("mass_matrix", [q], [crba_sx(tree, q)], ["q"], ["M"])


def bias_force_function(model: pin.Model) -> ca.Function:
    """``bias_force(q, v) -> b``: Coriolis, centrifugal and gravity terms, M a + b = tau."""
    tree = joint_tree(model)
    q, v = _symbols(tree, "q", "v")
    return ca.Function("bias_force", [q, v], [rnea_sx(tree, q, v, ca.SX.zeros(tree.nv, 1))], ["q", "v"], ["b"])


def toe_kinematics_function(model: pin.Model, legs: Sequence[str]) -> ca.Function:
    """``toe_kinematics(q, v) -> (position, velocity)``: 3 x k world toe positions [m] and velocities [m/s]."""
    tree = joint_tree(model)
    frames = _point_frames(model, [model.getFrameId(f"{leg_name(leg)}_toe") for leg in legs])
    q, v = _symbols(tree, "q", "v")
    kin = point_kinematics_sx(tree, frames, q, v)
    return ca.Function(
        "toe_kinematics", [q, v], [ca.horzcat(*[k[0] for k in kin]), ca.horzcat(*[k[1] for k in kin])], ["q", "v"], ["position", "velocity"]
    )


def center_of_mass_function(model: pin.Model) -> ca.Function:
    """``center_of_mass(q) -> com``: whole-robot centre of mass [m] in the world frame."""
    tree = joint_tree(model)
    (q,) = _symbols(tree, "q")
    world = _world_placements(tree, _local_placements(tree, q))
    total, moment = 0.0, ca.SX.zeros(3, 1)
    for i in range(1, tree.njoints):
        rot, pos = world[i]
        moment += tree.masses[i] * (rot @ ca.DM(tree.levers[i]) + pos)
        total += tree.masses[i]
    return ca.Function("center_of_mass", [q], [moment / total], ["q"], ["com"])


def contact_dynamics_function(
    model: pin.Model, stance_legs: Sequence[str], *, solver: str = "auto", proximal_mu: float = 1e-10, proximal_iterations: int = 16
) -> ca.Function:
    """``contact_dynamics(q, v, tau) -> (a, lambda)`` with the toes of ``stance_legs`` pinned.

    lambda (3k) is the force of the ground on each toe, world axes, stacked in leg order; see the
    module docstring for redundant contact sets (``proximal_mu`` relative, ``proximal_iterations``).
    Three toes collinear in the trunk's sagittal projection (e.g. equal vertical legs) make G
    singular; pass ``solver="proximal"`` if a trajectory can come near such a pose.
    """
    tree = joint_tree(model)
    frame_ids = _checked_contact_frames(model, stance_legs)
    proximal = _use_proximal(model, frame_ids, solver, proximal_mu, proximal_iterations)
    q, v, tau = _symbols(tree, "q", "v", "tau")
    jac, drift = _stacked_contacts(tree, _point_frames(model, frame_ids), q, v)
    mass = crba_sx(tree, q)
    bias = rnea_sx(tree, q, v, ca.SX.zeros(tree.nv, 1))
    # Schur complement of the KKT system: a = a_free + M^-1 J^T lambda.
    solved = sp.ldl_solve(mass, ca.horzcat(tau - bias, jac.T))
    a_free, minv_jt = solved[:, 0], solved[:, 1:]
    lam = _delassus_solve(jac @ minv_jt, -(jac @ a_free + drift), proximal, proximal_mu, proximal_iterations)
    acc = a_free + minv_jt @ lam
    return ca.Function("contact_dynamics", [q, v, tau], [acc, lam], ["q", "v", "tau"], ["a", "lambda"])


def impulse_dynamics_function(
    model: pin.Model, contact_legs: Sequence[str], *, solver: str = "auto", proximal_mu: float = 1e-10, proximal_iterations: int = 16
) -> ca.Function:
    """``impulse_dynamics(q, v_minus) -> (v_plus, impulse)``: plastic impact of ``contact_legs``' toes.

    M (v+ - v-) = J^T impulse and J v+ = 0 for every listed toe (list the toes touching down
    *and* those already in stance). impulse [N s] in world axes, stacked in leg order.
    """
    tree = joint_tree(model)
    frame_ids = _checked_contact_frames(model, contact_legs)
    proximal = _use_proximal(model, frame_ids, solver, proximal_mu, proximal_iterations)
    q, v_minus = _symbols(tree, "q", "v_minus")
    jac, _ = _stacked_contacts(tree, _point_frames(model, frame_ids), q, v_minus)
    minv_jt = sp.ldl_solve(crba_sx(tree, q), jac.T)
    impulse = _delassus_solve(jac @ minv_jt, -(jac @ v_minus), proximal, proximal_mu, proximal_iterations)
    v_plus = v_minus + minv_jt @ impulse
    return ca.Function("impulse_dynamics", [q, v_minus], [v_plus, impulse], ["q", "v_minus"], ["v_plus", "impulse"])


def integrate_function(model: pin.Model) -> ca.Function:
    """``integrate(q, dq) -> q_plus``: q (+) dq on the configuration manifold (as pin.integrate)."""
    tree = joint_tree(model)
    q, dq = _symbols(tree, "q", "dq")
    return ca.Function("integrate", [q, dq], [integrate_sx(tree, q, dq)], ["q", "dq"], ["q_plus"])


def in_tangent_coordinates(function: ca.Function, model: pin.Model, q_input: str = "q") -> ca.Function:
    """``function`` (an SX function of this module) with its configuration input replaced by
    (q0, dq), evaluated at q0 (+) dq.

    Differentiate with respect to dq at dq = 0 for Jacobians in the tangent space (size nv), the
    space Pinocchio's derivatives and Floquet analysis of the floating base live in.
    """
    tree = joint_tree(model)
    names = function.name_in()
    if q_input not in names:
        raise ValueError(f"q_input = {q_input!r} is not an input of {function.name()} (inputs: {names})")
    q0, dq = ca.SX.sym("q0", tree.nq), ca.SX.sym("dq", tree.nv)
    rest = [n for n in names if n != q_input]
    args = {n: ca.SX.sym(n, function.sparsity_in(n)) for n in rest}
    outputs = function.call({**args, q_input: integrate_sx(tree, q0, dq)})
    return ca.Function(
        f"{function.name()}_tangent",
        [q0, dq, *args.values()],
        [outputs[n] for n in function.name_out()],
        ["q0", "dq", *rest],
        function.name_out(),
    )


def _use_proximal(model: pin.Model, frame_ids: Sequence[int], solver: str, mu: float, iterations: int) -> bool:
    if solver not in ("auto", "direct", "proximal"):
        raise ValueError(f"solver = {solver!r}; expected 'auto', 'direct' or 'proximal'")
    if not (np.isfinite(mu) and mu > 0):
        raise ValueError(f"proximal_mu = {mu!r} must be a positive number")
    if not (isinstance(iterations, int) and iterations >= 1):
        raise ValueError(f"proximal_iterations = {iterations!r} must be a positive integer")
    return solver == "proximal" or (solver == "auto" and _is_rank_deficient(model, frame_ids))


def _checked_contact_frames(model: pin.Model, legs: Sequence[str]) -> list[int]:
    legs = [leg_name(leg) for leg in legs]
    if not legs:
        raise ValueError("stance/contact legs = [] : give at least one leg (use flight_dynamics_function for none)")
    if len(set(legs)) != len(legs):
        raise ValueError(f"contact legs = {legs!r} list a leg twice")
    return toe_frame_ids(model, legs)


def _stacked_contacts(tree: JointTree, frames, q, v):
    kin = point_kinematics_sx(tree, frames, q, v)
    return ca.vertcat(*[k[2] for k in kin]), ca.vertcat(*[k[3] for k in kin])


# ----------------------------------------------------------------------------------------------
# Rigid one-sided Coulomb contact (contact model "coulomb", robots.minitaur.coulomb)


def _ordered_legs(model: pin.Model, stick: Sequence[str], slip: Sequence[str]):
    """(contact legs in model order, sticking legs), names normalised; a leg the model lacks
    raises (as for the pinned contact functions)."""
    stick, slip = [leg_name(l) for l in stick], [leg_name(l) for l in slip]
    overlap = sorted(set(stick) & set(slip))
    if overlap:
        raise ValueError(f"legs {overlap} are listed as both sticking and slipping")
    if stick or slip:
        _checked_contact_frames(model, stick + slip)
    from robots.minitaur.pinocchio_model import active_legs
    legs = [leg for leg in active_legs(model) if leg in stick or leg in slip]
    return legs, [leg for leg in legs if leg in stick]


def _slip_direction(velocity_t, eta):
    """Unit slip direction of a toe's tangential velocity (2-vector), regularised:
    s = v_t / sqrt(|v_t|^2 + eta^2). |s| = 1 - O(eta^2 / |v_t|^2) once the toe slides faster than
    eta; s -> 0 at v_t = 0, so a toe that starts to slide from rest starts with zero friction and
    its friction builds up within ~eta / |a_t| seconds (see robots.minitaur.coulomb)."""
    return velocity_t / ca.sqrt(ca.sumsqr(velocity_t) + eta**2)


def coulomb_dynamics_function(model: pin.Model, stick_legs: Sequence[str], slip_legs: Sequence[str], *,
                              solver: str = "auto", proximal_mu: float = 1e-10,
                              proximal_iterations: int = 16, biased_legs: Sequence[str] = ()) -> ca.Function:
    """``coulomb_dynamics(q, v, tau, mu, eta[, bias]) -> (a, lambda, toe_acc)``: toes of ``stick_legs``
    pinned (3 rows), toes of ``slip_legs`` held on the ground (normal row) while the ground pushes
    them with lambda_n (e_z - mu s), s = the regularised slip direction of their tangential
    velocity (:func:`_slip_direction`, ``eta`` [m/s]); the other toes fly.

    ``biased_legs`` (a subset of ``slip_legs``) adds the input ``bias`` [m/s], 2 per biased toe in
    model leg order: their s is the direction of (tangential velocity + bias), the slip-from-rest
    law of robots.minitaur.coulomb (the bias there is ONSET_BLEND times the sticking-force
    direction, so a toe at rest slides along it and, once faster than the bias, along its velocity).

        M a + b = tau + J_c^T lambda,  lambda_slip = lambda_n (-mu s_x, -mu s_y, 1),
        J_stick a + Jdot_stick v = 0,  J_n,slip a + Jdot_n,slip v = 0.

    lambda (3 per contact toe, contact toes in model leg order, world axes) is the force of the
    ground on the toe; toe_acc (3 per active leg, model order, world) is every toe's classical
    acceleration (the leave test of a flying toe at zero gap). ``solver`` as for
    :func:`contact_dynamics_function`, judged on the sticking toes (slipping toes add normal rows
    only, never the redundant lateral ones).
    """
    from robots.minitaur.pinocchio_model import active_legs
    tree = joint_tree(model)
    legs, stick = _ordered_legs(model, stick_legs, slip_legs)
    all_legs = list(active_legs(model))
    q, v, tau = _symbols(tree, "q", "v", "tau")
    mu, eta = ca.SX.sym("mu"), ca.SX.sym("eta")
    biased = [leg for leg in legs if leg in {leg_name(l) for l in biased_legs}]
    if len(biased) != len(set(biased_legs)) or set(biased) & set(stick):
        raise ValueError(f"biased_legs {list(biased_legs)} must be slipping toes of {list(slip_legs)}")
    slip_bias = ca.SX.sym("bias", 2 * len(biased))
    kin = point_kinematics_sx(tree, _point_frames(model, toe_frame_ids(model, all_legs)), q, v)
    slip_dirs = {}
    for leg in legs:
        if leg not in stick:
            vt = kin[all_legs.index(leg)][1][0:2]
            if leg in biased:
                k = biased.index(leg)
                vt = vt + slip_bias[2 * k:2 * k + 2]
            slip_dirs[leg] = _slip_direction(vt, eta)
    mass = crba_sx(tree, q)
    bias = rnea_sx(tree, q, v, ca.SX.zeros(tree.nv, 1))
    rows_c, rows_f, drift = [], [], []   # constraint rows A, force rows W (lambda enters as W^T lam)
    for leg in legs:
        _, vel, jac, dr = kin[all_legs.index(leg)]
        if leg in stick:
            rows_c.append(jac); rows_f.append(jac); drift.append(dr)
        else:
            s = slip_dirs[leg]
            rows_c.append(jac[2, :]); drift.append(dr[2])
            rows_f.append(jac[2, :] - mu * (s[0] * jac[0, :] + s[1] * jac[1, :]))
    if legs:
        A, W, d = ca.vertcat(*rows_c), ca.vertcat(*rows_f), ca.vertcat(*drift)
        solved = sp.ldl_solve(mass, ca.horzcat(tau - bias, W.T))
        a_free, minv_wt = solved[:, 0], solved[:, 1:]
        proximal = bool(stick) and _use_proximal(model, toe_frame_ids(model, stick), solver, proximal_mu,
                                                 proximal_iterations)
        delassus = A @ minv_wt
        rhs = -(A @ a_free + d)
        if proximal:
            reduced = _delassus_solve(delassus, rhs, True, proximal_mu, proximal_iterations)
        else:
            reduced = ca.solve(delassus, rhs) if not stick or len(legs) > len(stick) else sp.ldl_solve(delassus, rhs)
        acc = a_free + minv_wt @ reduced
        lam, i = [], 0
        for leg in legs:
            if leg in stick:
                lam.append(reduced[i:i + 3]); i += 3
            else:
                s = slip_dirs[leg]
                lam.append(ca.vertcat(-mu * s[0] * reduced[i], -mu * s[1] * reduced[i], reduced[i])); i += 1
        lam = ca.vertcat(*lam)
    else:
        acc = aba_sx(tree, q, v, tau)
        lam = ca.SX.zeros(0, 1)
    toe_acc = ca.vertcat(*[k[2] @ acc + k[3] for k in kin])
    inputs, names = [q, v, tau, mu, eta], ["q", "v", "tau", "mu", "eta"]
    if biased:
        inputs, names = inputs + [slip_bias], names + ["bias"]
    return ca.Function("coulomb_dynamics", inputs, [acc, lam, toe_acc], names, ["a", "lambda", "toe_acc"])


def coulomb_impulse_function(model: pin.Model, stick_legs: Sequence[str], slide_legs: Sequence[str], *,
                             solver: str = "auto", proximal_mu: float = 1e-10,
                             proximal_iterations: int = 16) -> ca.Function:
    """``coulomb_impulse(q, v_minus, mu, eta) -> (v_plus, impulse, toe_v)``: a plastic impact in
    which the toes of ``stick_legs`` end at rest and the toes of ``slide_legs`` end with zero
    normal speed while taking the tangential impulse -mu P_n s, s = the regularised unit
    PRE-impact tangential velocity of the toe (:func:`_slip_direction`; the slip-direction rule of
    robots.contact.impact, ``slip_rule="pre"``); every other toe takes no impulse.

    impulse: 3 per impacting toe (model leg order, world axes, the ground on the robot);
    toe_v: 3 per active leg (model order, world), after the impact.
    """
    from robots.minitaur.pinocchio_model import active_legs
    tree = joint_tree(model)
    legs, stick = _ordered_legs(model, stick_legs, slide_legs)
    if not legs:
        raise ValueError("coulomb_impulse_function: give at least one sticking or sliding toe")
    all_legs = list(active_legs(model))
    q, v_minus = _symbols(tree, "q", "v_minus")
    mu, eta = ca.SX.sym("mu"), ca.SX.sym("eta")
    kin = point_kinematics_sx(tree, _point_frames(model, toe_frame_ids(model, all_legs)), q, v_minus)
    rows_c, rows_f, dirs = [], [], {}
    for leg in legs:
        _, vel, jac, _ = kin[all_legs.index(leg)]
        if leg in stick:
            rows_c.append(jac); rows_f.append(jac)
        else:
            s = dirs[leg] = _slip_direction(vel[0:2], eta)
            rows_c.append(jac[2, :])
            rows_f.append(jac[2, :] - mu * (s[0] * jac[0, :] + s[1] * jac[1, :]))
    A, W = ca.vertcat(*rows_c), ca.vertcat(*rows_f)
    minv_wt = sp.ldl_solve(crba_sx(tree, q), W.T)
    delassus, rhs = A @ minv_wt, -(A @ v_minus)
    proximal = bool(stick) and _use_proximal(model, toe_frame_ids(model, stick), solver, proximal_mu,
                                             proximal_iterations)
    if proximal:
        reduced = _delassus_solve(delassus, rhs, True, proximal_mu, proximal_iterations)
    else:
        reduced = ca.solve(delassus, rhs) if len(legs) > len(stick) else sp.ldl_solve(delassus, rhs)
    v_plus = v_minus + minv_wt @ reduced
    impulse, i = [], 0
    for leg in legs:
        if leg in stick:
            impulse.append(reduced[i:i + 3]); i += 3
        else:
            s = dirs[leg]
            impulse.append(ca.vertcat(-mu * s[0] * reduced[i], -mu * s[1] * reduced[i], reduced[i])); i += 1
    toe_v = ca.vertcat(*[k[2] @ v_plus for k in kin])
    return ca.Function("coulomb_impulse", [q, v_minus, mu, eta], [v_plus, ca.vertcat(*impulse), toe_v],
                       ["q", "v_minus", "mu", "eta"], ["v_plus", "impulse", "toe_v"])
