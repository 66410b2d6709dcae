"""The Jacobians of the robot's vector field by implicit differentiation of its equations of motion.

The vector field is f(x, p) = (q'(q, v), a(q, v, p)), where a and the contact unknowns lambda solve

    r1 = M(q) a + b(q, v) - tau(q, v, p) - W(q, v, p)^T lambda = 0      (Newton-Euler, RNEA)
    r2 = A(q) a + d(q, v) = 0                                            (the contact rows)

(A: the constraint rows, 3 per sticking or pinned toe and the normal row of a slipping one; W:
the rows the forces enter by, W = A for sticking toes and e_z - mu s for a slipping toe whose
ground force is lambda_n (-mu s, 1); d = Jdot v. Without contacts, r1 alone with a = ABA.)
Differentiating both at the solution, with R1 = d r1 / d(x, p) and R2 = d r2 / d(x, p) taken at
FIXED a and lambda (so only the inverse-dynamics residual is differentiated, not the solve):

    M da - W^T dlambda = -R1,   A da = -R2
    => (A M^-1 W^T) dlambda = A M^-1 R1 - R2,   da = M^-1 (W^T dlambda - R1).

The factorisations of M and of the Delassus matrix A M^-1 W^T are those of the value, so once
common subexpressions are merged this costs the inverse-dynamics Jacobian and a few solves with
many right-hand sides. Measured (Dec 2026, triple stance on the pinned ground, after ``ca.cse``):
48,307 instructions for [f, df/dx, df/dp] against 105,722 for CasADi's Jacobian of the whole
vector field through its LDL solves, equal to it to round-off (median 5e-15, worst 1.1e-13
relative over ten random states). Redundant contact sets (the
proximal solve of :func:`robots.minitaur.casadi_dynamics.contact_dynamics_function`, whose
Delassus matrix is singular) are not covered: their modes keep CasADi's Jacobian.

Cross-checked against CasADi's SX Jacobian of the vector field (tests/minitaur/test_derivatives.py);
in every fixed-point report the exact map Jacobian this feeds is checked again by central
differences and by the saltation product, both of which use CasADi's Jacobian, not this one.
"""
from __future__ import annotations

from typing import Sequence

import casadi as ca

from robots.minitaur import casadi_dynamics as cd
from robots.minitaur import casadi_spatial as sp
from robots.minitaur.pinocchio_model import toe_frame_ids


def vector_field_jacobians(h, x, p, a, lam, tau, stick: Sequence[str] = (), slip: Sequence[str] = (),
                           eta: float | None = None):
    """(df/dx, df/dp) of the robot ``h``'s vector field at the symbols (x, p), given the mode's
    own expressions of the acceleration ``a``, the contact forces ``lam`` (3 per contact toe,
    contact toes in model leg order, world axes: the force of the ground on the toe) and the
    generalised torques ``tau``; ``stick``: toes held in all three directions (pinned or
    sticking), ``slip``: toes held on the ground that slide with the regularised direction of
    :func:`robots.minitaur.casadi_dynamics._slip_direction` (``eta`` [m/s]) and friction
    coefficient ``h.parameter(p, "friction")``."""
    q, v = h.split(x)
    nx, n_par = x.shape[0], p.shape[0]
    tree = cd.joint_tree(h.pin_model)
    legs = [leg for leg in h.legs if leg in stick or leg in slip]
    a_bar = ca.SX.sym("a_bar", h.nv)
    rows_c, rows_f, drift, reduced = [], [], [], []
    if legs:
        mu = h.parameter(p, "friction")
        kin = cd.point_kinematics_sx(tree, cd._point_frames(h.pin_model, toe_frame_ids(h.pin_model, legs)), q, v)
        for j, leg in enumerate(legs):
            _, vel, jac, dr = kin[j]
            if leg in stick:
                rows_c.append(jac); rows_f.append(jac); drift.append(dr)
                reduced.append(lam[3 * j:3 * j + 3])
            else:
                s = cd._slip_direction(vel[0:2], eta)
                rows_c.append(jac[2, :]); drift.append(dr[2])
                rows_f.append(jac[2, :] - mu * (s[0] * jac[0, :] + s[1] * jac[1, :]))
                reduced.append(lam[3 * j + 2])
        A, W, d = ca.vertcat(*rows_c), ca.vertcat(*rows_f), ca.vertcat(*drift)
        lam_bar = ca.SX.sym("lam_bar", A.shape[0])
        r1 = cd.rnea_sx(tree, q, v, a_bar) - tau - W.T @ lam_bar
        r2 = A @ a_bar + d
        xp = ca.vertcat(x, p)
        R1, R2 = ca.substitute([ca.jacobian(r1, xp), ca.jacobian(r2, xp)], [a_bar, lam_bar],
                               [a, ca.vertcat(*reduced)])
        solved = sp.ldl_solve(cd.crba_sx(tree, q), ca.horzcat(R1, W.T))
        minv_r1, minv_wt = solved[:, :nx + n_par], solved[:, nx + n_par:]
        delassus = A @ minv_wt
        rhs = A @ minv_r1 - R2
        d_lam = sp.ldl_solve(delassus, rhs) if not slip else ca.solve(delassus, rhs)
        da = minv_wt @ d_lam - minv_r1
    else:
        r1 = cd.rnea_sx(tree, q, v, a_bar) - tau
        R1 = ca.substitute(ca.jacobian(r1, ca.vertcat(x, p)), a_bar, a)
        da = -sp.ldl_solve(cd.crba_sx(tree, q), R1)
    qdot = h.configuration_rate(q, v)
    fx = ca.vertcat(ca.jacobian(qdot, x), da[:, :nx])
    fp = ca.vertcat(ca.jacobian(qdot, p), da[:, nx:])
    return fx, fp


def covered(h, stick: Sequence[str]) -> bool:
    """Whether the implicit route covers a mode whose toes ``stick`` are held in all three
    directions: not when their rows are redundant (the proximal contact solve)."""
    legs = tuple(leg for leg in h.legs if leg in stick)
    if not legs:
        return True
    return h._cached(("implicit-jacobian-covers", legs), lambda: not cd._use_proximal(
        h.pin_model, toe_frame_ids(h.pin_model, list(legs)), h.contact_solver(legs), 1e-10, 16))
