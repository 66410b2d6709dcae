"""Dormand-Prince 8(5,3) steps, each one call of a CasADi function.

SciPy's ``DOP853`` takes a step in Python: twelve calls of the vector field, array arithmetic
between them, and three more calls for the dense output. On the robot that Python costs about
twice the vector field itself. Here the same method (SciPy's tableau, error norm, step-size
control and dense output, :mod:`scipy.integrate._ivp.dop853_coefficients`) is written once as a
CasADi MX graph around the mode's numeric vector field (compiled, where it is): one call takes a
trial step and returns the new state, its derivative and the error estimate; a second call, for
an accepted step, returns the interpolant's coefficients and every guard of the mode sampled on
the step, so the event search needs no further call unless a guard crossed zero.

:class:`DOP853Solver` steps like a SciPy ``OdeSolver`` (``step``, ``t``, ``t_old``, ``y``,
``status``, ``dense_output``), so the event-driven simulation uses either. Given the same
problem it takes the same steps as SciPy's DOP853 up to rounding (``tests/test_dop853.py``).

:class:`SensitivityStep` carries a matrix of state derivatives through an accepted step by
internal differentiation (the derivative of the discrete step, stage by stage):
dK_s = A(y_s) (Theta + h sum_j a_sj dK_j) + B(y_s), with A = df/dx and B = df/dp.
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np
from scipy.integrate._ivp import dop853_coefficients as _dop

from .compiled import compile_function
from .system import Buffered

N_STAGES = _dop.N_STAGES                 #: 12 stages; the 13th is f(y_new) (first same as last)
_A, _B = _dop.A, _dop.B
_E3, _E5, _D = _dop.E3, _dop.E5, _dop.D
ERROR_EXPONENT = -1.0 / 8.0              #: the error estimator is of order 7
SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 10.0   #: SciPy's step-size control


def _combination(coefficients, terms):
    """sum_j c_j terms_j over the nonzero c_j (an MX expression)."""
    out = None
    for c, term in zip(coefficients, terms):
        if c != 0.0:
            out = float(c) * term if out is None else out + float(c) * term
    return out


#: A step function around SX functions of at most this many instructions in all is expanded to
#: one SX function: CasADi's VM then runs it 2-2.5x faster than the MX graph calling them (measured
#: on the hopper's stance, 27 instructions: a trial step 6.3 -> 2.9 us, a sensitivity step 11.4 ->
#: 4.5 us). Larger ones (the robot's, 10^4+ instructions, 13 copies in a step) stay MX graphs, as
#: do compiled ones, which cannot be expanded.
EXPAND_MAX_INSTRUCTIONS = 2000


def small_sx(*functions: ca.Function) -> bool:
    """Every function an SX function, at most EXPAND_MAX_INSTRUCTIONS instructions in all."""
    return all(g.class_name() == "SXFunction" for g in functions) and \
        sum(g.n_instructions() for g in functions) <= EXPAND_MAX_INSTRUCTIONS


def _expanded(fn: ca.Function, *inner: ca.Function, compile: str | None = "never") -> ca.Function:
    """``fn`` as one SX function if every function it calls (``inner``) is a small SX function,
    then compiled under the policy ``compile`` (:mod:`stability.compiled`; "auto" compiles it
    from AUTO_MIN_INSTRUCTIONS on: the SLIP's fused step, 5659 instructions, 32 -> 1.8 us a call);
    else unchanged (an MX graph around its functions, compiled or not, as they are)."""
    if small_sx(*inner):
        return compile_function(fn.expand(), policy=compile)
    return fn


def error_norm(h: float, e5: float, e3: float, n: int) -> float:
    """SciPy's DOP853 error norm from the squared norms of the scaled 5th- and 3rd-order
    error estimates (``DOP853._estimate_error_norm``)."""
    if e5 == 0.0 and e3 == 0.0:
        return 0.0
    return abs(h) * e5 / math.sqrt((e5 + 0.01 * e3) * n)


class DOP853Functions:
    """The step and dense-output functions of one vector field ``f(x, p)`` (a CasADi Function,
    compiled or not), with the mode's guards ``guards(x, p)`` sampled on ``subsamples`` equal
    parts of each step."""

    def __init__(self, f: ca.Function, guards: ca.Function | None = None, subsamples: int = 1, *,
                 dense: bool = True, compile: str | None = "never"):
        nx, npar = f.size1_in(0), f.size1_in(1)
        self.nx, self.subsamples = nx, subsamples
        y, f0, h, p = ca.MX.sym("y", nx), ca.MX.sym("f0", nx), ca.MX.sym("h"), ca.MX.sym("p", npar)
        rtol, atol = ca.MX.sym("rtol"), ca.MX.sym("atol")
        K = [f0]
        for s in range(1, N_STAGES):
            K.append(f(y + h * _combination(_A[s, :s], K), p))
        y_new = y + h * _combination(_B, K)
        K.append(f(y_new, p))
        scale = atol + ca.fmax(ca.fabs(y), ca.fabs(y_new)) * rtol
        e5 = ca.sumsqr(_combination(_E5, K) / scale)
        e3 = ca.sumsqr(_combination(_E3, K) / scale)
        self.step = Buffered(_expanded(ca.Function("dop853_step", [y, f0, h, p, rtol, atol],
                                                   [y_new, ca.vertcat(e5, e3), ca.horzcat(*K)]), f, compile=compile),
                             vectors=(0, 1))
        self.has_guards = guards is not None
        if dense:
            self._build_dense(f, guards, nx, npar, subsamples, compile)

    def _build_dense(self, f, guards, nx, npar, subsamples, compile):
        h, p = ca.MX.sym("h"), ca.MX.sym("p", npar)

        # dense output (SciPy's Dop853DenseOutput): three more stages, then F (7 x nx)
        Km = ca.MX.sym("K", nx, N_STAGES + 1)
        y_old, y_end = ca.MX.sym("y_old", nx), ca.MX.sym("y_new", nx)
        Ks = [Km[:, j] for j in range(N_STAGES + 1)]
        for s in range(N_STAGES + 1, _dop.N_STAGES_EXTENDED):
            Ks.append(f(y_old + h * _combination(_A[s, :s], Ks), p))
        dy = y_end - y_old
        F = [dy, h * Ks[0] - dy, 2 * dy - h * (Ks[N_STAGES] + Ks[0])]
        F += [h * _combination(_D[i], Ks) for i in range(_D.shape[0])]
        states = [self._interpolate(F, y_old, k / subsamples) for k in range(1, subsamples)] + [y_end]
        outputs = [ca.horzcat(*F)]
        if guards is not None:
            outputs.append(ca.horzcat(*[guards(x, p) for x in states]))
        inner = [f] if guards is None else [f, guards]
        self.dense = Buffered(_expanded(ca.Function("dop853_dense", [y_old, y_end, Km, h, p], outputs), *inner,
                                        compile=compile), vectors=())
        if guards is not None:   # every guard at one fraction of the step, for the event search
            Fm, fraction = ca.MX.sym("F", nx, len(F)), ca.MX.sym("fraction")
            at = guards(self._interpolate([Fm[:, i] for i in range(len(F))], y_old, fraction), p)
            self.guard_at = Buffered(_expanded(ca.Function("dop853_guard_at", [y_old, Fm, fraction, p], [at]),
                                               guards, compile=compile))

    @staticmethod
    def _interpolate(F, y_old, x: float):
        """The dense output at the fraction x of the step (SciPy's Horner-like scheme)."""
        y = 0
        for i, term in enumerate(reversed(F)):
            y = (y + term) * (x if i % 2 == 0 else 1.0 - x)
        return y + y_old


class DenseOutput:
    """The interpolant of one step: ``sol(t)`` for a time or an array of times (SciPy's
    ``Dop853DenseOutput``)."""

    def __init__(self, t_old: float, t: float, y_old: np.ndarray, F: np.ndarray):
        self.t_old, self.t, self.h = t_old, t, t - t_old
        self.y_old, self.F = y_old, F      # F: (7, nx)

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        x = (t - self.t_old) / self.h
        if t.ndim == 0:
            y = np.zeros_like(self.y_old)
        else:
            x = x[:, None]
            y = np.zeros((len(x), len(self.y_old)))
        for i, f in enumerate(reversed(self.F)):
            y += f
            if i % 2 == 0:
                y *= x
            else:
                y *= 1 - x
        y += self.y_old
        return y.T


def initial_step(f, y0, p, f0, interval: float, max_step: float, rtol: float, atol: float) -> float:
    """SciPy's ``select_initial_step`` for an autonomous f(x, p) (Hairer, Norsett & Wanner, II.4)."""
    if interval == 0.0:
        return 0.0

    def rms(v):
        return math.sqrt(float(v @ v) / v.size)

    scale = atol + np.abs(y0) * rtol
    d0, d1 = rms(y0 / scale), rms(f0 / scale)
    h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
    h0 = min(h0, interval)
    f1 = f(y0 + h0 * f0, p)
    d2 = rms((f1 - f0) / scale) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / 8.0)
    return min(100 * h0, h1, interval, max_step)


class DOP853Solver:
    """Forward steps of ``fns`` from (t0, y0) towards ``t_bound``, like SciPy's
    ``DOP853(fun, t0, y0, t_bound, rtol=, atol=, max_step=)``: ``step()`` takes one accepted
    step (``status`` becomes "finished" at ``t_bound``, "failed" on a too small step),
    ``dense_output()`` interpolates the last one and ``guard_samples()`` gives the mode's guards
    at its ``subsamples`` points (the last at the step's end)."""

    def __init__(self, fns: DOP853Functions, f, p, t0: float, y0, t_bound: float, *,
                 rtol: float, atol: float, max_step: float):
        self.fns, self.p = fns, np.asarray(p, dtype=float)
        self.t, self.t_old, self.t_bound = float(t0), None, float(t_bound)
        self.y = np.array(y0, dtype=float)
        self.rtol, self.atol, self.max_step = float(rtol), float(atol), float(max_step)
        self.f = np.array(f(self.y, self.p))
        self.h_abs = initial_step(f, self.y, self.p, self.f, abs(self.t_bound - self.t), self.max_step,
                                  self.rtol, self.atol)
        self.status = "running" if self.t < self.t_bound else "finished"
        self._K = self._dense = self._y_old = None

    def step(self):
        """One accepted step; returns None or, on failure, a message (SciPy's convention)."""
        if self.status != "running":
            raise RuntimeError(f"step() of a solver whose status is {self.status!r}")
        t, y = self.t, self.y
        min_step = 10 * abs(np.nextafter(t, np.inf) - t)
        h_abs = min(max(self.h_abs, min_step), self.max_step)
        rejected = False
        while True:
            if h_abs < min_step:
                self.status = "failed"
                return "Required step size is less than spacing between numbers."
            t_new = min(t + h_abs, self.t_bound)
            h = t_new - t
            y_new, errs, K = self.fns.step(y, self.f, h, self.p, self.rtol, self.atol)
            err = error_norm(h, float(errs[0]), float(errs[1]), y.size)
            if err < 1:
                factor = MAX_FACTOR if err == 0 else min(MAX_FACTOR, SAFETY * err ** ERROR_EXPONENT)
                if rejected:
                    factor = min(1.0, factor)
                self.h_abs = abs(h) * factor
                break
            h_abs = abs(h) * max(MIN_FACTOR, SAFETY * err ** ERROR_EXPONENT)
            rejected = True
        self._y_old, self._K, self._h, self._dense = y, K.copy(), h, None
        self.t_old, self.t = t, t_new
        self.y = y_new.copy()
        self.f = self._K[:, N_STAGES].copy()
        if self.t >= self.t_bound:
            self.status = "finished"
        return None

    def _dense_call(self):
        if self._dense is None:
            outs = self.fns.dense(self._y_old, self.y, self._K, self._h, self.p)
            self._dense = [o.copy() for o in outs]
        return self._dense

    def dense_output(self) -> DenseOutput:
        return DenseOutput(self.t_old, self.t, self._y_old, self._dense_call()[0].T)

    def guard_samples(self) -> np.ndarray:
        """(subsamples, n_guards): every guard at t_old + k h / subsamples, k = 1..subsamples."""
        if not self.fns.has_guards:
            raise ValueError("these DOP853 functions were built without guards")
        return self._dense_call()[1].T

    def guards_at(self, t: float) -> np.ndarray:
        """Every guard at time t of the last step, on its dense output (a view: copy to keep)."""
        if not self.fns.has_guards:
            raise ValueError("these DOP853 functions were built without guards")
        return self.fns.guard_at(self._y_old, self._dense_call()[0], (t - self.t_old) / self._h, self.p)[0]


class SensitivityStep:
    """Theta(t + h) from Theta(t) through one step whose stages ``K`` are known, by internal
    differentiation, with the DOP853 error estimate of Theta itself (the squared norms of its
    scaled 5th- and 3rd-order estimates, as for the state: :func:`error_norm`). A step is only as
    good as the larger of the two errors: stiff modes that the state does not excite (it lies on
    their slow manifold) still amplify Theta when the step is outside the method's stability
    region, which the state's error alone does not see (CVODES' ``errconS``).
    ``derivatives(x, p) -> [f, df/dx, df/dp]``; the last ``n_par`` of Theta's ``columns`` are
    derivatives with respect to p."""

    def __init__(self, derivatives: ca.Function, columns: int, n_par: int, compile: str | None = "never"):
        nx, npar = derivatives.size1_in(0), derivatives.size1_in(1)
        y, h, p = ca.MX.sym("y", nx), ca.MX.sym("h"), ca.MX.sym("p", npar)
        rtol, atol = ca.MX.sym("rtol"), ca.MX.sym("atol")
        Km, theta = ca.MX.sym("K", nx, N_STAGES + 1), ca.MX.sym("theta", nx, columns)
        K = [Km[:, j] for j in range(N_STAGES + 1)]
        dK = []
        for s in range(N_STAGES):
            ys = y if s == 0 else y + h * _combination(_A[s, :s], K)
            thetas = theta if s == 0 else theta + h * _combination(_A[s, :s], dK)
            _, fx, fp = derivatives(ys, p)
            d = ca.mtimes(fx, thetas)
            if n_par:
                d = d + ca.horzcat(ca.MX.zeros(nx, columns - n_par), fp)
            dK.append(d)
        theta_new = theta + h * _combination(_B, dK)
        # E5 and E3 weigh only the first 12 stages (their 13th, f(y_new), coefficient is 0)
        assert _E5[N_STAGES] == 0.0 and _E3[N_STAGES] == 0.0
        scale = atol + ca.fmax(ca.fabs(theta), ca.fabs(theta_new)) * rtol
        e5 = ca.sumsqr(_combination(_E5[:N_STAGES], dK) / scale)
        e3 = ca.sumsqr(_combination(_E3[:N_STAGES], dK) / scale)
        self.fn = Buffered(_expanded(ca.Function(f"dop853_sensitivity_{columns}_{n_par}",
                                                 [y, Km, theta, h, p, rtol, atol], [theta_new, ca.vertcat(e5, e3)]),
                                     derivatives, compile=compile), vectors=(1,))
        self.size = nx * columns

    def __call__(self, y, K, theta, h, p, rtol: float, atol: float) -> tuple[np.ndarray, float]:
        """(Theta(t + h), the error norm of Theta's step)."""
        theta_new, errs = self.fn(y, K, theta, h, p, rtol, atol)
        return theta_new.copy(), error_norm(h, float(errs[0]), float(errs[1]), self.size)
