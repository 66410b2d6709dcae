"""Floquet multipliers and the independent routes that check them.

* :func:`floquet_multipliers` - eigenvalues of the exact map Jacobian,
  sorted by descending modulus, near-zero ones (from impacts or plastic
  resets that collapse a direction) marked rather than dropped;
* :func:`finite_difference_jacobian` - central differences of the map;
* :func:`saltation_jacobian` - the classical product of flow Jacobians and
  saltation matrices S = DR + (f+ - DR f-) dg / (dg . f-), projected onto
  the section along the flow. The flow Jacobians come from CVODES' forward
  sensitivities for a CVODES map, and from SciPy's DOP853 on the variational
  equation dPhi/dt = (df/dx) Phi (error-controlled on Phi too) for a map of
  the ``variational`` route, so that neither check reuses the integration
  it checks;
* :func:`liouville_multiplier` - for a planar flow with a one-dimensional
  section: lambda = exp(sum of integral of div f dt) * prod det S
  (Liouville's formula), with the divergence integrated by quadrature
  along the simulated orbit.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from .poincare import PoincareMap
from .system import numeric, numeric_section

IMPACT_ZERO = 1e-8  #: |lambda| below this (relative to max(1, |J|)) is an impact zero


@dataclass(frozen=True)
class Multiplier:
    value: complex
    impact_zero: bool = False

    @property
    def modulus(self) -> float:
        return abs(self.value)

    def as_dict(self) -> dict:
        out = {"re": float(self.value.real), "im": float(self.value.imag), "abs": self.modulus}
        if self.impact_zero:
            out["impact_zero"] = True
        return out


def max_modulus(multipliers) -> float:
    """The spectral radius of a list of multipliers (0 for none); < 1 means stable."""
    return max((m.modulus for m in multipliers), default=0.0)


def is_stable(multipliers) -> bool:
    """Every multiplier strictly inside the unit circle."""
    return max_modulus(multipliers) < 1.0


def floquet_multipliers(jacobian: np.ndarray) -> list[Multiplier]:
    J = np.atleast_2d(np.asarray(jacobian, dtype=float))
    eig = np.linalg.eigvals(J)
    scale = max(1.0, float(np.abs(J).max()))
    order = np.argsort(-np.abs(eig), kind="stable")
    return [Multiplier(complex(eig[i]), bool(abs(eig[i]) < IMPACT_ZERO * scale)) for i in order]


def finite_difference_jacobian(pmap: PoincareMap, z, p, durations, step: float = 1e-5) -> np.ndarray:
    """Central differences of the map values, step ``step * max(1, |z_j|)`` per coordinate."""
    z = np.asarray(z, dtype=float)
    J = np.empty((pmap.section.nz, z.size))
    for j in range(z.size):
        h = step * max(1.0, abs(z[j]))
        zp, zm = z.copy(), z.copy()
        zp[j] += h
        zm[j] -= h
        J[:, j] = (pmap(zp, p, durations).z_next - pmap(zm, p, durations).z_next) / (2 * h)
    return J


def relative_error(J: np.ndarray, J_ref: np.ndarray) -> float:
    """max|J - J_ref| / max(1, max|J_ref|) - the measure the reports use."""
    return float(np.abs(J - J_ref).max() / max(1.0, np.abs(J_ref).max()))


def _state_transition(pmap: PoincareMap, mode: str):
    """dPhi/dx0 at a fixed duration, for one mode."""
    phi = pmap._flow(mode)
    x = ca.MX.sym("x", pmap.system.nx)
    p = ca.MX.sym("p", pmap.system.np)
    T = ca.MX.sym("T")
    return ca.Function("dPhi", [x, p, T], [ca.jacobian(phi(x, p, T), x)])


#: Tolerances of the SciPy integration of the variational equation (state and Phi together).
SALTATION_RTOL = 1e-12
SALTATION_ATOL = 1e-12


def _scipy_state_transition(pmap, mode: str, x, p, T: float) -> np.ndarray:
    """dPhi/dx0 over ``T`` s by SciPy's DOP853 on (x, Phi), Phi' = A(x) Phi, or from the mode's
    closed-form flow. The compiled f and df/dx are the variational route's (CasADi's AD of the
    vector field; the finite-difference check covers them)."""
    from .variational import _mode_functions
    mf = _mode_functions(pmap.system, mode, pmap.compile)
    nx = pmap.system.nx
    if mf.closed_form:
        return np.array(mf.derivatives(x, T, p)[1])

    def rhs(_t, y):
        f, fx, _ = mf.derivatives(y[:nx], p)
        return np.concatenate([f, (fx @ y[nx:].reshape(nx, nx)).reshape(-1)])

    y0 = np.concatenate([np.asarray(x, dtype=float), np.eye(nx).reshape(-1)])
    sol = solve_ivp(rhs, (0.0, float(T)), y0, method="DOP853", rtol=SALTATION_RTOL, atol=SALTATION_ATOL)
    if sol.status != 0:
        raise RuntimeError(f"variational equation in mode {mode!r}: {sol.message}")
    return sol.y[nx:, -1].reshape(nx, nx)


def saltation_jacobian(pmap: PoincareMap, z, p, durations) -> np.ndarray:
    """Map Jacobian from flow Jacobians and saltation matrices (fixed nominal durations)."""
    num = numeric(pmap.system)
    sec = numeric_section(pmap.system, pmap.section)
    value = pmap(z, p, durations)
    x_events = pmap.events(z, p, value.durations)
    x = sec.lift(z, p)
    M = sec.lift_jacobian(z, p)
    n = len(pmap.sequence)
    for i, tr in enumerate(pmap.sequence):
        if hasattr(pmap, "_flow"):      # a CVODES map: CVODES' sensitivities
            Phi = np.asarray(_state_transition(pmap, tr.mode)(x, p, value.durations[i]))
        else:                           # the variational route: SciPy on the variational equation
            Phi = _scipy_state_transition(pmap, tr.mode, x, p, value.durations[i])
        M = Phi @ M
        x_minus = x_events[:, i]
        key = (tr.mode, tr.guard)
        f_minus = num.vector_fields[tr.mode](x_minus, p)
        dg = np.asarray(num.guard_gradients[key](x_minus, p)).reshape(-1)
        rate = float(dg @ f_minus)
        if i == n - 1:   # the section: project along the flow
            S = np.eye(len(x)) - np.outer(f_minus, dg) / rate
            x_plus = x_minus
        else:
            DR = np.asarray(num.reset_jacobians[key](x_minus, p))
            x_plus = np.asarray(num.resets[key](x_minus, p)).reshape(-1)
            next_mode = pmap.system.modes[tr.mode].guard(tr.guard).next_mode
            f_plus = np.asarray(num.vector_fields[next_mode](x_plus, p)).reshape(-1)
            S = DR + np.outer(f_plus - DR @ f_minus, dg) / rate
        M = S @ M
        x = x_plus
    return sec.project_jacobian(np.asarray(x_events[:, -1]), p) @ M


def liouville_multiplier(pmap: PoincareMap, z, p, durations) -> float:
    """Multiplier of a planar hybrid orbit by Liouville's formula.

    For a flow in the plane with a one-dimensional section, the monodromy
    matrix has the eigenvalue 1 along the flow, so the multiplier is its
    determinant: exp(integral of div f) over each segment times det S at
    each reset.  The divergence is integrated by quadrature along a
    re-integration of each segment (SciPy, independent of CasADi's
    sensitivities); det S comes from the event states.
    """
    if pmap.system.nx != 2 or pmap.section.nz != 1:
        raise ValueError("Liouville's formula here needs a planar flow with a 1-D section")
    num = numeric(pmap.system)
    value = pmap(z, p, durations)
    x_events = pmap.events(z, p, value.durations)
    x = numeric_section(pmap.system, pmap.section).lift(z, p)
    log_det = 0.0
    for i, tr in enumerate(pmap.sequence):
        f, df = num.vector_fields[tr.mode], num.jacobians[tr.mode]

        def rhs(_t, y):
            return np.append(np.asarray(f(y[:2], p)).reshape(-1), np.trace(np.asarray(df(y[:2], p))))

        sol = solve_ivp(rhs, (0.0, value.durations[i]), np.append(x, 0.0), method="DOP853",
                        rtol=1e-12, atol=1e-13)
        log_det += sol.y[2, -1]
        if i < len(pmap.sequence) - 1:
            key = (tr.mode, tr.guard)
            x_minus = x_events[:, i]
            f_minus = np.asarray(f(x_minus, p)).reshape(-1)
            dg = np.asarray(num.guard_gradients[key](x_minus, p)).reshape(-1)
            DR = np.asarray(num.reset_jacobians[key](x_minus, p))
            x = np.asarray(num.resets[key](x_minus, p)).reshape(-1)
            next_mode = pmap.system.modes[tr.mode].guard(tr.guard).next_mode
            f_plus = np.asarray(num.vector_fields[next_mode](x, p)).reshape(-1)
            S = DR + np.outer(f_plus - DR @ f_minus, dg) / float(dg @ f_minus)
            log_det += np.log(abs(np.linalg.det(S)))
    return float(np.exp(log_det))
