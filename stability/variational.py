"""The Poincaré map and its exact Jacobians by the variational equations (``integrator="variational"``).

The same map as :class:`stability.poincare.PoincareMap` (same mode sequence, section, event
times found by Newton on each guard, resets, projection), integrated by a different route:

* each segment is integrated by an explicit Dormand-Prince 8(5,3) Runge-Kutta method (SciPy's
  DOP853 tableau and error norm, :mod:`stability.dop853`: a trial step is one CasADi call) with
  adaptive steps, error-controlled on the state and, where derivatives are carried, on them too
  (as CVODES' ``errconS``: explicit steps outside the stability region of a stiff mode amplify
  the derivatives long before the state, which lies on the mode's slow manifold, shows it);
* the Jacobian is the derivative of that discrete map (internal differentiation): every stage
  carries the matrix of state derivatives, dK_s = A(y_s) (Theta + h sum_j a_sj dK_j) + B(y_s),
  with A = df/dx and B = df/dp evaluated once per stage by one compiled function. One Jacobian
  of the vector field costs about 12 vector-field evaluations (robot, compiled), against one
  directional derivative per column in CVODES' forward sensitivities;
* an event time T solves g(Phi(x_g, T - T_g)) = 0 by Newton from the guessed duration T_g
  (integrating the short correction only), and its derivative is the implicit-function one,
  dT = -(g_x dx + g_p dp) / (g_x f); the state at the event then moves by f dT (the saltation
  terms), and the reset's Jacobian carries the derivatives into the next segment.

Nothing here is CasADi's integrator, so the default map (CVODES + CasADi's sensitivities, the
``cvodes`` route) stays an independent second route to the same Jacobian. Of the cross-checks
of every fixed point, the saltation product integrates the variational equation with SciPy, and
the event-driven simulation takes the same DOP853 steps (:mod:`stability.dop853`) but finds its
events its own way (guards sampled on each step's dense output, Brent's method). Closed-form flows (``Mode.flow``) are evaluated
with their symbolic derivatives.

Tolerances: ``rtol`` and ``atol`` of the step-size control (default 1e-12, the robot's CVODES
values); the error norm is Hairer's DOP853 one.
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from .compiled import compile_function, compile_functions
from .function_cache import system_function, system_identity
from .dop853 import (ERROR_EXPONENT as _ORDER_EXPONENT, MAX_FACTOR as _MAX_FACTOR, MIN_FACTOR as _MIN_FACTOR,
                     N_STAGES, SAFETY as _SAFETY, DOP853Functions, SensitivityStep, error_norm, small_sx)
from .map_value import EVENT_TIME_STEP, MapError, MapValue, check_sequence
from .system import Buffered, HybridSystem, ModeSequence, Section, _identifier, as_vector, identity_reset

#: steps one segment (or one event correction) may take before the map gives up
MAX_STEPS = 100_000
#: Newton iterations for one event time
MAX_EVENT_ITERATIONS = 30
#: |g| below this (in the guard's units) ends the event Newton iteration, like the CVODES route
EVENT_GUARD_TOL = 1e-13

DEFAULTS = {"rtol": 1e-12, "atol": 1e-12}


def _event_converged(g: float) -> bool:
    """Whether the event Newton iteration may stop after one more step: |g| <= EVENT_GUARD_TOL.

    The guard's own units decide how far from the event |g| <= 1e-13 leaves the time: for a guard
    in N^2 ~1e-17 s, but for one in m^2/s^2 of a toe's slip speed (values ~1e-6, rates ~1e-4 /s)
    up to 5e-10 s, and the state moves by f dT across the event's vector-field jump. Measured (Dec
    22 2026, the robot's rigid Coulomb ground): the map's value then flipped by up to 6e-10 between
    points 1e-11 apart, whichever iteration happened to stop first, independent of the integration
    tolerance; Newton on P^3 stalled at |P(z) - z| = 1.35e-9. One more Newton step past the
    tolerance makes the time error quadratic in that last step (noise 3e-11 there)."""
    return abs(g) <= EVENT_GUARD_TOL


def _dense(name, inputs, outputs):
    return ca.Function(_identifier(name), inputs, [ca.densify(o) for o in outputs])


class _ModeFunctions:
    """One mode's vector field f, and f with its Jacobians [f, df/dx, df/dp], compiled together
    (or its closed-form flow with [phi, dphi/dx, dphi/dt, dphi/dp])."""

    def __init__(self, system: HybridSystem, name: str, compile: str | None):
        mode = system.modes[name]
        self.closed_form = mode.flow is not None

        def build():
            x, p = system.symbols()
            if self.closed_form:
                t = ca.SX.sym("t")
                phi = mode.flow(x, t, p)
                return _dense(f"vdphi_{name}", [x, t, p], ca.cse([phi, ca.jacobian(phi, x), ca.jacobian(phi, t),
                                                                  ca.jacobian(phi, p)]))
            f = mode.vector_field(x, p)
            fx, fp = mode.jacobian(x, p) if mode.jacobian is not None else (ca.jacobian(f, x), ca.jacobian(f, p))
            return _dense(f"vdf_{name}", [x, p], ca.cse([f, fx, fp]))

        names = [_identifier(f"vphi_{name}" if self.closed_form else f"vf_{name}"),
                 _identifier(f"vdphi_{name}" if self.closed_form else f"vdf_{name}")]

        def functions():
            joint = system_function(system, ("variational", name), build)
            inputs = joint.sx_in()
            return [ca.Function(names[0], inputs, [joint.call(inputs)[0]]), joint]

        identity = system_identity(system, ("variational", name))
        fns = compile_functions(functions if identity else functions(), label=f"{system.name}-{name}-variational",
                                policy=compile, identity=identity, names=names)
        self.value, self.derivatives = Buffered(fns[0]), Buffered(fns[1])
        self.compile = compile
        self.steps = None if self.closed_form else DOP853Functions(fns[0], dense=False, compile=compile)
        self._sensitivities = {}

    def sensitivity(self, columns: int, n_par: int) -> SensitivityStep:
        """The step carrying a derivative matrix of ``columns`` columns (the last ``n_par`` by p)."""
        key = (columns, n_par)
        if key not in self._sensitivities:
            self._sensitivities[key] = SensitivityStep(self.derivatives.fn, columns, n_par, self.compile)
        return self._sensitivities[key]

    def fused(self, columns: int, n_par: int) -> Buffered | None:
        """The trial step and the derivative matrix's step in one call, (y, f0, theta, h, p, rtol,
        atol) -> [y_new, state errors, K, theta_new, theta errors], where the mode's functions are
        small SX functions (``dop853.EXPAND_MAX_INSTRUCTIONS``: the templates), as one SX function
        compiled under the mode's policy; None otherwise (the robot: a rejected trial step would
        waste the expensive derivative step)."""
        key = ("fused", columns, n_par)
        if key not in self._sensitivities:
            fn = None
            if self.closed_form is False and small_sx(self.value.fn, self.derivatives.fn):
                step = DOP853Functions(self.value.fn, dense=False).step.fn           # expanded, in the VM
                sens = SensitivityStep(self.derivatives.fn, columns, n_par).fn.fn
                nx, npar = step.size1_in(0), step.size1_in(3)
                y, f0, h, p = ca.MX.sym("y", nx), ca.MX.sym("f0", nx), ca.MX.sym("h"), ca.MX.sym("p", npar)
                theta, rtol, atol = ca.MX.sym("theta", nx, columns), ca.MX.sym("rtol"), ca.MX.sym("atol")
                y_new, errs, K = step(y, f0, h, p, rtol, atol)
                theta_new, errs_theta = sens(y, K, theta, h, p, rtol, atol)
                fn = Buffered(compile_function(ca.Function(
                    f"dop853_fused_{columns}_{n_par}", [y, f0, theta, h, p, rtol, atol],
                    [y_new, errs, K, theta_new, errs_theta]).expand(), policy=self.compile), vectors=(0, 1, 4))
            self._sensitivities[key] = fn
        return self._sensitivities[key]


def _unconverged(tr, history, what: str | None = None) -> str:
    """The message of an event Newton that failed (``what``; default: it did not converge), from
    its iterates [(t, g, rate)]: where the guard kept its sign while its rate changed sign, it has
    a local extremum on its near side of zero and no root there (a grazing: the event of this
    sequence may not exist at this point, e.g. past a continuation's grazing bifurcation), and the
    message says so."""
    if what is None:
        what = f"Newton did not converge in {MAX_EVENT_ITERATIONS} iterations (|g| = {abs(history[-1][1]):.3g})"
    text = f"event {tr.mode}[{tr.guard}]: {what}"
    last = [h for h in history[-6:] if math.isfinite(h[1]) and math.isfinite(h[2])]
    if len(last) >= 2 and len({math.copysign(1.0, h[1]) for h in last}) == 1 and \
            len({math.copysign(1.0, h[2]) for h in last}) == 2:
        t_best, g_best, _ = min(last, key=lambda h: abs(h[1]))
        text += (f"; the guard keeps its sign while its rate changes sign: it grazes zero without crossing near "
                 f"t = {t_best:.9g} s (closest |g| = {abs(g_best):.3g}), so this event may not exist here")
    return text


class _TransitionFunctions:
    """A guard's value and gradient, its reset and the reset's Jacobians (CasADi's VM: called
    once per event)."""

    def __init__(self, system: HybridSystem, mode: str, guard: str):
        g = system.modes[mode].guard(guard)
        tag = f"{mode}_{guard}"

        def guard_function():
            x, p = system.symbols()
            gx = g.function(x, p)
            return _dense(f"vg_{tag}", [x, p], ca.cse([gx, ca.jacobian(gx, x), ca.jacobian(gx, p)]))

        def reset_function():
            x, p = system.symbols()
            r = (g.reset or identity_reset)(x, p)
            return _dense(f"vr_{tag}", [x, p], ca.cse([r, ca.jacobian(r, x), ca.jacobian(r, p)]))

        self.guard = Buffered(system_function(system, ("variational-guard", mode, guard), guard_function))
        self.reset = Buffered(system_function(system, ("variational-reset", mode, guard), reset_function))


def _mode_functions(system: HybridSystem, name: str, compile: str | None) -> _ModeFunctions:
    key = ("variational-mode", name, compile)
    if key not in system.derived:
        system.derived[key] = _ModeFunctions(system, name, compile)
    return system.derived[key]


class VariationalMap:
    """P(z, p) for one system, section and mode sequence; the interface of
    :class:`stability.poincare.PoincareMap` (``durations`` are the guesses of the segment
    durations, in s)."""

    def __init__(self, system: HybridSystem, section: Section, sequence: ModeSequence,
                 integrator_options: dict | None = None, compile: str | None = None):
        check_sequence(sequence, section)
        opts = {**DEFAULTS, **{k: v for k, v in (integrator_options or {}).items() if k in ("rtol", "atol")}}
        if "reltol" in (integrator_options or {}):
            opts["rtol"] = float(integrator_options["reltol"])
        if "abstol" in (integrator_options or {}):
            opts["atol"] = float(integrator_options["abstol"])
        for name in ("rtol", "atol"):
            if not (opts[name] > 0 and math.isfinite(opts[name])):
                raise ValueError(f"integrator option {name} = {opts[name]!r}: expected a positive number")
        self.rtol, self.atol = float(opts["rtol"]), float(opts["atol"])
        self.system, self.section, self.sequence = system, section, sequence
        self.integrator = "variational"
        self.integrator_options = opts
        self.compile = compile
        self._modes = {tr.mode: _mode_functions(system, tr.mode, compile) for tr in sequence}
        self._transitions = [_TransitionFunctions(system, tr.mode, tr.guard) for tr in sequence]
        z, p = ca.SX.sym("z", section.nz), ca.SX.sym("p", system.np)
        x = ca.SX.sym("x", system.nx)
        lifted, projected = section.lift(z, p), section.project(x, p)
        self._lift = Buffered(_dense("vlift", [z, p], [lifted, ca.jacobian(lifted, z), ca.jacobian(lifted, p)]))
        self._project = Buffered(_dense("vproject", [x, p], [projected, ca.jacobian(projected, x),
                                                                ca.jacobian(projected, p)]))
        self.steps = 0            # integration steps of the last call (all segments)

    # -- one explicit Runge-Kutta integration --------------------------------------------------
    def _integrate(self, mf: _ModeFunctions, y, theta, p, duration: float, n_par: int):
        """y(duration) from y (and its derivative matrix from ``theta`` if given: nx x m, whose
        last ``n_par`` columns are derivatives with respect to p). Steps end exactly at
        ``duration`` (which may be negative). A trial step is one call (the state only); one whose
        state error passes carries ``theta`` by a second call (stage-wise df/dx, df/dp), and is
        accepted if theta's error passes too."""
        if duration == 0.0:
            return y.copy(), None if theta is None else theta.copy()
        nx = y.size
        direction = 1.0 if duration > 0 else -1.0
        t, t_end = 0.0, abs(duration)
        y = y.copy()
        f0 = np.array(mf.value(y, p)[0])
        fused = None if theta is None else mf.fused(theta.shape[1], n_par)
        sensitivity = None if theta is None or fused is not None else mf.sensitivity(theta.shape[1], n_par)
        h = self._initial_step(y, f0, t_end)
        steps = 0
        while t < t_end:
            if steps >= MAX_STEPS:
                raise MapError(f"integration stalled: {MAX_STEPS} steps without reaching t = {duration:.6g} s")
            last = t + h >= t_end * (1 - 1e-15)
            if last:
                h = t_end - t
            hs = direction * h
            if fused is not None:   # the same step, both parts in one call
                y_new, errs, K, theta_new, errs_theta = fused(y, f0, theta, hs, p, self.rtol, self.atol)
                err = error_norm(h, float(errs[0]), float(errs[1]), nx)
                if err <= 1.0:
                    err = max(err, error_norm(hs, float(errs_theta[0]), float(errs_theta[1]), theta.size))
                    theta_new = theta_new.copy()
                steps += 1
            else:
                y_new, errs, K = mf.steps.step(y, f0, hs, p, self.rtol, self.atol)
                err = error_norm(h, float(errs[0]), float(errs[1]), nx)
                steps += 1
                theta_new = None
                if err <= 1.0 and theta is not None:   # the derivatives' error counts too (errconS)
                    theta_new, err_theta = sensitivity(y, K, theta, hs, p, self.rtol, self.atol)
                    err = max(err, err_theta)
            if err <= 1.0:
                if theta is not None:
                    theta = theta_new
                t = t_end if last else t + h
                y = y_new.copy()
                f0 = K[:, N_STAGES].copy()
                factor = _MAX_FACTOR if err == 0.0 else min(_MAX_FACTOR, _SAFETY * err ** _ORDER_EXPONENT)
                h *= factor
            else:
                h *= max(_MIN_FACTOR, _SAFETY * err ** _ORDER_EXPONENT)
                if h < 1e-14 * max(1.0, t_end):
                    raise MapError(f"step size underflow at t = {t:.6g} s of {duration:.6g} s")
        self.steps += steps
        return y, theta

    def _initial_step(self, y, f0, t_end):
        scale = self.atol + np.abs(y) * self.rtol
        u, v = y / scale, f0 / scale
        d0, d1 = math.sqrt(float(u @ u) / u.size), math.sqrt(float(v @ v) / v.size)   # RMS norms
        h = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
        return min(h, t_end)

    # -- the map ---------------------------------------------------------------------------------
    def _run(self, z, p, durations, derivatives: str):
        """derivatives: "none", "state" (d/dz) or "all" (d/dz and d/dp)."""
        z = as_vector(z, self.section.nz, "section coordinates")
        p = as_vector(p, self.system.np, "parameters")
        Tg = as_vector(durations, len(self.sequence), "duration guesses")
        nz, npar = self.section.nz, self.system.np
        n_par = npar if derivatives == "all" else 0
        x, Lz, Lp = (np.array(a) for a in self._lift(z, p))
        theta = None
        if derivatives != "none":
            theta = np.hstack([Lz, Lp]) if n_par else Lz.copy()
        self.steps = 0
        times, pre_event = [], []
        for i, tr in enumerate(self.sequence):
            mf, tf = self._modes[tr.mode], self._transitions[i]
            if mf.closed_form:
                T, x_e, dx_e, f_e = self._closed_form_segment(mf, tf, x, theta, p, Tg[i], n_par, tr)
            else:
                T, x_e, dx_e, f_e = self._integrated_segment(mf, tf, x, theta, p, Tg[i], n_par, tr)
            times.append(T)
            pre_event.append(x_e)
            r, rx, rp = tf.reset(x_e, p)
            x = np.array(r)
            if theta is not None:
                theta = rx @ dx_e
                if n_par:
                    theta[:, -n_par:] += rp
        zn, px, pp = self._project(x, p)
        z_next = np.array(zn)
        J = Jp = None
        if theta is not None:
            D = px @ theta
            if n_par:
                D[:, -n_par:] += pp
            J = D[:, :nz].copy()
            Jp = D[:, nz:].copy() if n_par else None
        T = np.array(times)
        if not all(math.isfinite(t) and t >= -1e-12 for t in times):
            raise MapError(f"segment durations {T.tolist()} s along {self.sequence}: a negative or "
                           f"non-finite event time, so this sequence is not what the flow does here")
        return z_next, T, np.array(pre_event).T, J, Jp

    def _event_derivatives(self, tf, x_e, theta_e, f_e, p, n_par, guard=None):
        """(dT, dx_e): the event time's and the event state's derivatives (implicit function);
        ``guard``: the guard's gradients (g_x, g_p) at x_e where known."""
        _, gx, gp = tf.guard(x_e, p) if guard is None else (None,) + tuple(guard)
        gx = np.array(gx).reshape(-1)
        rate = float(gx @ f_e)
        dg = gx @ theta_e
        if n_par:
            dg[-n_par:] += np.array(gp).reshape(-1)
        dT = -dg / rate
        return dT, theta_e + np.outer(f_e, dT)

    def _integrated_segment(self, mf, tf, x, theta, p, Tg, n_par, tr):
        try:
            return self._event_of_segment(mf, tf, x, theta, p, Tg, n_par, tr)
        except MapError as exc:
            if str(exc).startswith("event "):
                raise
            raise MapError(f"event {tr.mode}[{tr.guard}]: {exc}") from None   # name the segment

    def _event_of_segment(self, mf, tf, x, theta, p, Tg, n_par, tr):
        x_g, theta_g = self._integrate(mf, x, theta, p, float(Tg), n_par)
        delta, x_e = 0.0, x_g
        history = []
        final = False
        for _ in range(MAX_EVENT_ITERATIONS + 2):
            g, gx, _ = tf.guard(x_e, p)
            g = float(g[0])
            f_e = np.array(mf.value(x_e, p)[0])
            rate = float(np.array(gx).reshape(-1) @ f_e)
            history.append((Tg + delta, g, rate))
            if not math.isfinite(g) or rate == 0.0 or not math.isfinite(rate):
                raise MapError(_unconverged(tr, history, f"guard {g!r} with rate {rate!r} along the flow at "
                                                         f"t = {Tg + delta:.6g} s"))
            step = -g / rate
            if final or abs(step) <= EVENT_TIME_STEP:
                break
            # |g| below the guard tolerance: take this last Newton step too (see _event_converged)
            final = _event_converged(g)
            delta += step
            if not math.isfinite(delta) or abs(delta) > 10.0 * max(1.0, Tg):
                raise MapError(_unconverged(tr, history, f"Newton left the segment (correction {delta:.3g} s to "
                                                         f"the guessed {Tg:.6g} s)"))
            x_e, _ = self._integrate(mf, x_g, None, p, delta, 0)
        else:
            raise MapError(_unconverged(tr, history))
        if theta is None:
            return Tg + delta, x_e, None, f_e
        x_e, theta_e = self._integrate(mf, x_g, theta_g, p, delta, n_par)
        f_e = np.array(mf.value(x_e, p)[0])
        _, dx_e = self._event_derivatives(tf, x_e, theta_e, f_e, p, n_par)
        return Tg + delta, x_e, dx_e, f_e

    def _closed_form_segment(self, mf, tf, x, theta, p, Tg, n_par, tr):
        T = float(Tg)
        history = []
        final = False
        for _ in range(MAX_EVENT_ITERATIONS + 2):
            phi, phix, phit, phip = mf.derivatives(x, T, p)
            g, gx, gp = tf.guard(phi, p)
            g = float(g[0])
            rate = float(gx.reshape(-1) @ phit.reshape(-1))
            history.append((T, g, rate))
            if not math.isfinite(g) or rate == 0.0 or not math.isfinite(rate):
                raise MapError(_unconverged(tr, history, f"guard {g!r} with rate {rate!r} at t = {T:.6g} s"))
            step = -g / rate
            if final or abs(step) <= EVENT_TIME_STEP:
                break
            final = _event_converged(g)
            T += step
        else:
            raise MapError(_unconverged(tr, history))
        # the last iteration's flow and guard are at the event time T (it stopped before moving T)
        x_e, f_e = phi.reshape(-1).copy(), phit.reshape(-1).copy()
        if theta is None:
            return T, x_e, None, f_e
        theta_e = phix @ theta
        if n_par:
            theta_e[:, -n_par:] += phip
        _, dx_e = self._event_derivatives(tf, x_e, theta_e, f_e, p, n_par, guard=(gx, gp))
        return T, x_e, dx_e, f_e

    # -- the interface of PoincareMap -----------------------------------------------------------
    def __call__(self, z, p, durations) -> MapValue:
        z_next, T, _, _, _ = self._run(z, p, durations, "none")
        return MapValue(z_next, T)

    def events(self, z, p, durations) -> np.ndarray:
        """States just before each event (nx, nseg)."""
        return self._run(z, p, durations, "none")[2]

    def with_jacobian(self, z, p, durations) -> MapValue:
        z_next, T, _, J, _ = self._run(z, p, durations, "state")
        return MapValue(z_next, T, J)

    def with_parameter_jacobian(self, z, p, durations) -> MapValue:
        z_next, T, _, J, Jp = self._run(z, p, durations, "all")
        return MapValue(z_next, T, J, Jp)

    def with_events(self, z, p, durations, derivatives: str = "state") -> tuple[MapValue, np.ndarray]:
        """One run's map value, the states just before each event (nx, nseg), and its Jacobians:
        ``derivatives`` "none", "state" (d/dz) or "all" (d/dz and d/dp)."""
        if derivatives not in ("none", "state", "all"):
            raise ValueError(f"derivatives = {derivatives!r}; expected 'none', 'state' or 'all'")
        z_next, T, X, J, Jp = self._run(z, p, durations, derivatives)
        return MapValue(z_next, T, J, Jp if derivatives == "all" else None), X
