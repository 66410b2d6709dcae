"""The differentiable Poincaré map along a fixed mode sequence, in CasADi.

Segment i flows in its mode for a free duration T_i, written on a fixed
interval as x' = T_i f(x) for s in [0, 1]; T_i is the root of the segment's
guard, g(Phi(x_i, T_i)) = 0, found by a CasADi rootfinder.  Resets join the
segments and the section's ``project`` ends the map.  CasADi differentiates
through the integrators (forward sensitivities) and the rootfinders
(implicit function theorem), so the Jacobian it returns is the exact
Jacobian of the hybrid map, saltation terms included.
"""
from __future__ import annotations

import ctypes
import os
import sys
from contextlib import contextmanager

import casadi as ca
import numpy as np

from .compiled import compile_functions, is_compiled, resolve_policy
from .map_value import EVENT_TIME_STEP, MapError, MapValue, check_sequence
from .variational import VariationalMap
from .system import (HybridSystem, ModeSequence, Section, _identifier, as_vector, identity_reset,
                     numeric_section)



#: CVODES settings: Adams (non-stiff) was ~4x faster than BDF on the templates at equal accuracy.
DEFAULT_INTEGRATOR = {"abstol": 1e-12, "reltol": 1e-12, "max_num_steps": 20000,
                      "linear_multistep_method": "adams"}


class PoincareMap:
    """P(z, p) for one system, section and mode sequence.

    The rootfinders need a guess of every segment duration: pass the
    durations of a simulation (or of the previous call) as ``durations``.
    ``compile`` ("never", "auto", "always"; None: ``$TRIPEDAL_COMPILE``, default
    "auto") says whether the integrated vector fields are compiled to C, with
    the derivatives CVODES' sensitivities need (``stability.compiled``).
    """

    def __init__(self, system: HybridSystem, section: Section, sequence: ModeSequence,
                 integrator: str = "cvodes", integrator_options: dict | None = None,
                 compile: str | None = None):
        check_sequence(sequence, section)
        self.system, self.section, self.sequence = system, section, sequence
        self.integrator = integrator
        self.compile = resolve_policy(compile)
        defaults = DEFAULT_INTEGRATOR if integrator == "cvodes" else {}
        self.integrator_options = {**defaults, **(integrator_options or {})}
        self._flows: dict[str, ca.Function] = {}
        self._rootfinders: dict[tuple[str, str], ca.Function] = {}
        self._build()

    # -- construction -------------------------------------------------------
    def _flow(self, mode_name: str) -> ca.Function:
        """Phi(x0, p, T) -> x(T) for one mode (closed form or integrator)."""
        if mode_name in self._flows:
            return self._flows[mode_name]
        mode = self.system.modes[mode_name]
        x, p = self.system.symbols()
        T = ca.SX.sym("T")
        if mode.flow is not None:
            fn = ca.Function(_identifier(f"Phi_{mode_name}"), [x, p, T], [mode.flow(x, T, p)])
        else:
            f = mode.vector_field(x, p)
            vf = compile_functions([ca.Function(_identifier(f"f_{mode_name}"), [x, p], [f])],
                                   label=f"{self.system.name}-{mode_name}", derivatives=True,
                                   policy=self.compile)[0]
            if is_compiled(vf):
                dae = _compiled_dae(vf, self.system.nx, self.system.np)
            else:
                dae = {"x": x, "p": ca.vertcat(p, T), "ode": T * f}
            opts = dict(self.integrator_options)
            integ = ca.integrator(_identifier(f"I_{mode_name}"), self.integrator, dae, 0.0, 1.0, opts)
            x0, pm, Tm = ca.MX.sym("x0", self.system.nx), ca.MX.sym("p", self.system.np), ca.MX.sym("T")
            xf = integ(x0=x0, p=ca.vertcat(pm, Tm))["xf"]
            fn = ca.Function(_identifier(f"Phi_{mode_name}"), [x0, pm, Tm], [xf])
        self._flows[mode_name] = fn
        return fn

    def _rootfinder(self, mode_name: str, guard_name: str) -> ca.Function:
        key = (mode_name, guard_name)
        if key in self._rootfinders:
            return self._rootfinders[key]
        guard = self.system.modes[mode_name].guard(guard_name)
        phi = self._flow(mode_name)
        nx, npar = self.system.nx, self.system.np
        T = ca.MX.sym("T")
        xp = ca.MX.sym("xp", nx + npar)
        x0, p = xp[:nx], xp[nx:]
        xs, ps = self.system.symbols()
        gfun = ca.Function("g", [xs, ps], [guard.function(xs, ps)])
        residual = gfun(phi(x0, p, T), p)
        G = ca.Function(_identifier(f"G_{mode_name}_{guard_name}"), [T, xp], [residual])
        # Stop when the guard is zero to 1e-13 in its own units, or when Newton's step in the event
        # time is below EVENT_TIME_STEP: a guard in newtons (a contact force) stalls at ~1e-12 N of
        # integration noise while its event time is already known to ~1e-15 s.
        rf = ca.rootfinder(_identifier(f"event_{mode_name}_{guard_name}"), "newton", G,
                           {"abstol": 1e-13, "abstolStep": EVENT_TIME_STEP, "max_iter": 20,
                            "error_on_fail": True})
        self._rootfinders[key] = rf
        return rf

    def _build(self):
        sys_, sec = self.system, self.section
        nz, npar, nseg = sec.nz, sys_.np, len(self.sequence)
        z, p, Tg = ca.MX.sym("z", nz), ca.MX.sym("p", npar), ca.MX.sym("T_guess", nseg)
        xs, ps = sys_.symbols()
        num_sec = numeric_section(sys_, sec)
        lift, project = num_sec.lift_function, num_sec.project_function
        x = lift(z, p)
        durations, pre_event = [], []
        for i, tr in enumerate(self.sequence):
            rf = self._rootfinder(tr.mode, tr.guard)
            phi = self._flow(tr.mode)
            if sys_.modes[tr.mode].flow is not None:
                Ti = rf(Tg[i], ca.vertcat(x, p))
                x = phi(x, p, Ti)
            else:
                # Integrate to the guessed event time once, then let the rootfinder
                # re-integrate only the short correction: Phi(x, T) = Phi(Phi(x, Tg), T - Tg)
                # holds for any Tg, so the value and its derivatives are exact, and a
                # Newton iteration costs a short integration instead of a whole segment.
                x_guess = phi(x, p, Tg[i])
                delta = rf(0.0, ca.vertcat(x_guess, p))
                Ti = Tg[i] + delta
                x = phi(x_guess, p, delta)
            durations.append(Ti)
            pre_event.append(x)
            guard = sys_.modes[tr.mode].guard(tr.guard)
            reset = ca.Function("reset", [xs, ps], [(guard.reset or identity_reset)(xs, ps)])
            x = reset(x, p)
        z_next = project(x, p)
        T = ca.vertcat(*durations)
        X = ca.horzcat(*pre_event)
        self._map = ca.Function("P", [z, p, Tg], [z_next, T, X], ["z", "p", "T_guess"], ["z_next", "T", "x_events"])
        self._jac = ca.Function("dP", [z, p, Tg], [z_next, T, ca.jacobian(z_next, z)])
        self._pjac = ca.Function("dPdp", [z, p, Tg], [z_next, T, ca.jacobian(z_next, z), ca.jacobian(z_next, p)])

    @property
    def symbolic(self) -> ca.Function:
        """The map as a CasADi Function (z, p, T_guess) -> (z_next, T, x_events), to compose into
        larger graphs (``stability.optimize``): CasADi differentiates it to any order, through
        CVODES' sensitivities and the rootfinders' implicit derivatives."""
        return self._map

    # -- evaluation ---------------------------------------------------------
    def _call(self, fn, z, p, durations):
        z = as_vector(z, self.section.nz, "section coordinates")
        p = as_vector(p, self.system.np, "parameters")
        Tg = as_vector(durations, len(self.sequence), "duration guesses")
        try:
            with quiet_casadi():
                out = fn(z, p, Tg)
        except RuntimeError as exc:
            raise MapError(f"event rootfinder failed along {self.sequence} at z = {z.tolist()}: "
                           f"{str(exc).splitlines()[-1] if str(exc) else exc}") from None
        out = [np.array(o) for o in out]
        T = out[1].reshape(-1)
        if np.any(~np.isfinite(T)) or np.any(T < -1e-12):
            raise MapError(f"segment durations {T.tolist()} s along {self.sequence}: a negative or "
                           f"non-finite event time, so this sequence is not what the flow does here")
        return out

    def __call__(self, z, p, durations) -> MapValue:
        z_next, T, _ = self._call(self._map, z, p, durations)
        return MapValue(z_next.reshape(-1), T.reshape(-1))

    def events(self, z, p, durations) -> np.ndarray:
        """States just before each event (nx, nseg)."""
        return self._call(self._map, z, p, durations)[2]

    def with_jacobian(self, z, p, durations) -> MapValue:
        z_next, T, J = self._call(self._jac, z, p, durations)
        return MapValue(z_next.reshape(-1), T.reshape(-1), J.reshape(self.section.nz, self.section.nz))

    def with_parameter_jacobian(self, z, p, durations) -> MapValue:
        z_next, T, J, Jp = self._call(self._pjac, z, p, durations)
        nz = self.section.nz
        return MapValue(z_next.reshape(-1), T.reshape(-1), J.reshape(nz, nz), Jp.reshape(nz, self.system.np))


def _compiled_dae(vf: ca.Function, nx: int, npar: int) -> ca.Function:
    """The DAE x' = T vf(x, p) over parameters (p, T) as a Function calling a compiled ``vf``.

    CasADi differentiates the call through the derivative functions compiled with ``vf``.
    """
    x, pT = ca.MX.sym("x", nx), ca.MX.sym("p", npar + 1)
    given = {"t": ca.MX.sym("t"), "x": x, "p": pT}
    inputs = [given.get(name, ca.MX.sym(name, 0)) for name in ca.dyn_in()]
    outputs = [pT[npar] * vf(x, pT[:npar]) if name == "ode" else ca.MX(0, 1) for name in ca.dyn_out()]
    return ca.Function(f"dae_{vf.name()}", inputs, outputs, ca.dyn_in(), ca.dyn_out())


_LIBC = ctypes.CDLL(None)


@contextmanager
def quiet_casadi():
    """Silence CasADi's C++ prints during a call (a failed rootfinder dumps its inputs).

    stdout is the JSON channel of the CLI and stderr carries our own clear
    messages, so CasADi's dumps are sent to /dev/null; the failure itself
    still arrives as an exception.
    """
    fds = []
    for stream in (sys.stdout, sys.stderr):
        try:
            fds.append(stream.fileno())
            stream.flush()
        except (AttributeError, ValueError, OSError):
            pass
    _LIBC.fflush(None)
    devnull = os.open(os.devnull, os.O_WRONLY)
    saved = [(fd, os.dup(fd)) for fd in fds]
    for fd in fds:
        os.dup2(devnull, fd)
    try:
        yield
    finally:
        _LIBC.fflush(None)
        for fd, copy in saved:
            os.dup2(copy, fd)
            os.close(copy)
        os.close(devnull)


#: The map's integration routes: CasADi integrators with CasADi's sensitivities (the plugin name,
#: e.g. "cvodes"), or "variational" (stability.variational: an explicit Runge-Kutta method with
#: the variational equations and implicit event derivatives, integrated outside CasADi).
VARIATIONAL = "variational"


def poincare_map(system: HybridSystem, section: Section, sequence: ModeSequence,
                 integrator: str = "cvodes", integrator_options: dict | None = None,
                 compile: str | None = None) -> PoincareMap:
    """The map along ``sequence`` (a :class:`PoincareMap`, or for ``integrator="variational"`` a
    :class:`stability.variational.VariationalMap` with the same interface), built once per system,
    section, sequence and options (kept in ``system.derived``); building one costs more than
    evaluating it."""
    policy = resolve_policy(compile)
    key = ("map", section, sequence, integrator, repr(sorted((integrator_options or {}).items())), policy)
    if key not in system.derived:
        if integrator == VARIATIONAL:
            system.derived[key] = VariationalMap(system, section, sequence, integrator_options, policy)
        else:
            system.derived[key] = PoincareMap(system, section, sequence, integrator, integrator_options, policy)
    return system.derived[key]
