"""A hybrid dynamical system as a value: modes, guards, resets, named states.

Every function a model supplies (vector field, guard, reset, section lift and
projection) is written once, symbolically, as ``fn(x, p)`` on CasADi SX
expressions.  The engine turns them into numeric functions for the
event-driven simulation and into differentiable building blocks for the
Poincaré map, so a model never writes the same physics twice.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

import casadi as ca
import numpy as np

from .compiled import compile_functions, resolve_policy
from .function_cache import system_function, system_identity

SymbolicFn = Callable[[ca.SX, ca.SX], ca.SX]

FALLING = -1  #: guard fires when its value crosses zero from + to -
RISING = +1   #: guard fires when its value crosses zero from - to +
EITHER = 0    #: guard fires on any crossing


@dataclass(frozen=True)
class Variable:
    """A named quantity (state, parameter, section coordinate) with its unit."""

    name: str
    unit: str = ""
    description: str = ""


@dataclass(frozen=True)
class Guard:
    """A zero-crossing event of a mode.

    ``function(x, p)`` is a scalar whose zero crossing in ``direction`` fires
    the event.  ``next_mode`` is the mode entered after ``reset`` (identity
    if None); ``next_mode=None`` with ``failure`` set stops a simulation
    with ``failure`` as the reason.  ``conditions`` are ``(name, fn)`` pairs
    evaluated at the event: a negative value stops the simulation with a
    failure naming the condition (e.g. SLIP liftoff with backward velocity).

    Outcomes chosen at the event (``choose`` and ``branch``). Where what
    happens after a crossing depends on the state there (which toes stick,
    slide or leave in an impact), the guard gives ``choose(x, p) -> name``, a
    *numeric* function of the state at the crossing (NumPy arrays), and
    ``branch(name) -> Guard``, which builds the outcome: a guard with the
    same function and direction and its own name (the guard's name, a space,
    then the outcome), next mode and reset. The simulation fires the guard,
    asks ``choose`` and records the branch (its name is what the event and
    the mode sequence hold), so the Poincaré map, held on that sequence,
    differentiates the branch's smooth reset; the choice itself is constant
    near an orbit whose outcomes are strict (a branch switch is a non-smooth
    point, like a grazing). ``choose`` raises :class:`OutcomeUndefined` where
    no outcome, or more than one, is consistent; the simulation stops there
    with a failure that names it. Such a guard needs no ``next_mode``.
    """

    name: str
    function: SymbolicFn
    direction: int
    next_mode: str | None = None
    reset: SymbolicFn | None = None
    failure: str | None = None
    conditions: tuple[tuple[str, SymbolicFn], ...] = ()
    choose: Callable[[np.ndarray, np.ndarray], str] | None = field(default=None, compare=False)
    branch: Callable[[str], "Guard"] | None = field(default=None, compare=False)

    def __post_init__(self):
        if self.direction not in (FALLING, RISING, EITHER):
            raise ValueError(f"guard {self.name!r}: direction must be -1, 0 or +1, got {self.direction!r}")
        if (self.choose is None) != (self.branch is None):
            raise ValueError(f"guard {self.name!r}: give both choose and branch, or neither")
        if self.next_mode is None and self.failure is None and self.choose is None:
            raise ValueError(f"guard {self.name!r}: give next_mode, a failure reason or choose/branch")

    @property
    def chosen(self) -> bool:
        """Whether the outcome of this guard is chosen at the event (see the class docstring)."""
        return self.choose is not None


class OutcomeUndefined(RuntimeError):
    """A guard's ``choose`` found no consistent outcome, or several (the message says which)."""


@dataclass(frozen=True)
class Mode:
    """A continuous mode: ``vector_field(x, p)`` and the guards that end it.

    ``flow(x0, t, p)``, if given, is the closed-form solution of the vector
    field (e.g. ballistic flight); the Poincaré map then uses it instead of
    a numerical integrator.

    ``jacobian(x, p) -> (df/dx, df/dp)``, if given, is the vector field's Jacobians by a route
    the model chooses (e.g. implicit differentiation of its equations of motion, cheaper than
    differentiating through their solve); the variational route of the map uses it, while
    the saltation check and the CVODES route keep CasADi's own Jacobian of ``vector_field``,
    so they cross-check it. None: CasADi's Jacobian everywhere.
    """

    name: str
    vector_field: SymbolicFn
    guards: tuple[Guard, ...]
    flow: Callable[[ca.SX, ca.SX, ca.SX], ca.SX] | None = None
    jacobian: Callable[[ca.SX, ca.SX], tuple[ca.SX, ca.SX]] | None = None

    def guard(self, name: str) -> Guard:
        """The guard ``name`` of this mode, or the branch ``name`` of a chosen guard
        (branch names start with their guard's name and a space)."""
        for g in self.guards:
            if g.name == name:
                return g
        for g in self.guards:
            if g.chosen and name.startswith(g.name + " "):
                b = g.branch(name)
                if b.name != name or b.chosen:
                    raise ValueError(f"guard {self.name}.{g.name}: branch({name!r}) gave {b.name!r}")
                return b
        raise KeyError(f"mode {self.name!r} has no guard {name!r}; it has {[g.name for g in self.guards]}")


@dataclass(frozen=True)
class HybridSystem:
    """Named states and parameters, and the modes that act on them."""

    name: str
    states: tuple[Variable, ...]
    parameters: tuple[Variable, ...]
    modes: Mapping[str, Mode]
    #: Identifies everything the modes' expressions are built from (a model's construction values
    #: and the source of the code that writes them): with one, the functions built from them are
    #: kept on disk across processes (:mod:`stability.function_cache`); None builds them every time.
    fingerprint: str | None = field(default=None, compare=False, repr=False)
    #: Numeric functions derived from the symbolic ones (:func:`numeric`, :func:`numeric_section`,
    #: ``stability.poincare.poincare_map``): pure functions of this value, built on first use and
    #: kept with it (never pickled: a worker process builds its own).
    derived: dict = field(default_factory=dict, init=False, compare=False, repr=False)

    def __getstate__(self):
        state = dict(self.__dict__)
        state["derived"] = {}
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)

    def __post_init__(self):
        for mode in self.modes.values():
            for g in mode.guards:
                if g.next_mode is not None and g.next_mode not in self.modes:
                    raise ValueError(f"guard {mode.name}.{g.name} leads to unknown mode {g.next_mode!r}")

    @property
    def nx(self) -> int:
        return len(self.states)

    @property
    def np(self) -> int:
        return len(self.parameters)

    @property
    def state_names(self) -> list[str]:
        return [s.name for s in self.states]

    @property
    def parameter_names(self) -> list[str]:
        return [p.name for p in self.parameters]

    def parameter_vector(self, values: Mapping[str, float]) -> np.ndarray:
        """Parameter dict -> vector in the system's order; names every missing or unknown key."""
        unknown = sorted(set(values) - set(self.parameter_names))
        if unknown:
            raise KeyError(f"{self.name}: unknown parameter(s) {unknown}; known: {self.parameter_names}")
        missing = [n for n in self.parameter_names if n not in values]
        if missing:
            raise KeyError(f"{self.name}: missing parameter(s) {missing}")
        return np.array([float(values[n]) for n in self.parameter_names])

    def symbols(self) -> tuple[ca.SX, ca.SX]:
        return ca.SX.sym("x", self.nx), ca.SX.sym("p", self.np)


@dataclass(frozen=True)
class Section:
    """A Poincaré section: the zero set of guard ``guard`` of mode ``mode``.

    The section is parametrised by ``coordinates`` z (the reduced state: the
    flow direction, cyclic coordinates and parameter-fixed conserved
    quantities are not in it).  ``lift(z, p)`` gives the full state on the
    section *just after* the section guard's reset (the state the next
    period starts from), and ``project(x, p)`` the coordinates of a full
    state there: the map applies the section guard's reset before
    projecting.  ``project(lift(z)) == z`` must hold.  ``removed`` says, for the report,
    which trivial multipliers the construction removed and why.
    """

    mode: str
    guard: str
    coordinates: tuple[Variable, ...]
    lift: SymbolicFn
    project: SymbolicFn
    removed: tuple[str, ...] = ()

    @property
    def nz(self) -> int:
        return len(self.coordinates)

    @property
    def coordinate_names(self) -> list[str]:
        return [c.name for c in self.coordinates]


@dataclass(frozen=True)
class Transition:
    """One segment of a mode sequence: flow in ``mode`` until ``guard`` fires."""

    mode: str
    guard: str


@dataclass(frozen=True)
class ModeSequence:
    """The signature of a hybrid orbit: the segments it visits, in order.

    Discovered by the event-driven simulation, then held fixed for Newton and
    differentiation (the last segment ends on the section's guard).
    """

    transitions: tuple[Transition, ...]

    def __iter__(self):
        return iter(self.transitions)

    def __len__(self):
        return len(self.transitions)

    def __str__(self):
        return " -> ".join(f"{t.mode}[{t.guard}]" for t in self.transitions)

    def as_list(self) -> list[dict]:
        return [{"mode": t.mode, "guard": t.guard} for t in self.transitions]


def identity_reset(x: ca.SX, p: ca.SX) -> ca.SX:
    return x


class Buffered:
    """A numeric CasADi Function evaluated through preallocated buffers, its outputs as arrays
    that are *views* into the buffers (copy what must survive the next call). The outputs whose
    indices are in ``vectors`` come back 1-D, the others 2-D (even with one column). Not
    re-entrant: one buffer per function and process."""

    def __init__(self, fn: ca.Function, vectors: Sequence[int] = (0,)):
        self.fn = fn
        self._buffer, self._eval = fn.buffer()
        self.args = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        flat = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        for i, a in enumerate(self.args):
            self._buffer.set_arg(i, memoryview(a))
        for i, r in enumerate(flat):
            self._buffer.set_res(i, memoryview(r))
        self.out = []
        for i, r in enumerate(flat):
            rows, cols = fn.size_out(i)
            self.out.append(r if i in vectors else r.reshape((cols, rows)).T)   # CasADi is column-major

    def __call__(self, *inputs):
        for buf, value in zip(self.args, inputs):
            if type(value) is np.ndarray and value.ndim == 2:
                buf[:] = value.ravel(order="F")
            else:
                buf[:] = value
        self._eval()
        return self.out


class FastFunction:
    """A numeric CasADi Function evaluated through a preallocated buffer.

    A plain ``Function.__call__`` from Python costs ~30 us in argument
    conversion; the buffer interface costs < 1 us, which is what makes the
    event-driven simulation (thousands of vector-field calls) cheap.
    Scalar outputs come back as ``float``, vectors as 1-D arrays, matrices
    as 2-D arrays.  Not re-entrant: one buffer per function and process.
    """

    def __init__(self, fn: ca.Function, kind: str = "vector"):
        if kind not in ("scalar", "vector", "matrix"):
            raise ValueError(f"kind must be scalar, vector or matrix, got {kind!r}")
        self.fn, self.kind = fn, kind
        self._buffer, self._handle = fn.buffer()
        self._args = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self._res = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        self._shapes = [fn.size_out(i) for i in range(fn.n_out())]
        for i, a in enumerate(self._args):
            self._buffer.set_arg(i, memoryview(a))
        for i, r in enumerate(self._res):
            self._buffer.set_res(i, memoryview(r))

    def __call__(self, *inputs):
        for buf, value in zip(self._args, inputs):
            buf[:] = value
        self._buffer._eval()
        rows, cols = self._shapes[0]
        res = self._res[0]
        if self.kind == "scalar":
            return float(res[0])
        if self.kind == "vector":
            return res.copy()
        return res.reshape((rows, cols), order="F").copy()


def _identifier(text: str) -> str:
    """A CasADi Function name from free text (condition names may be sentences)."""
    out = re.sub(r"_+", "_", "".join(ch if ch.isalnum() else "_" for ch in text)).rstrip("_")
    return out if out[:1].isalpha() else f"f_{out}"


def _dense(name, inputs, output) -> ca.Function:
    return ca.Function(_identifier(name), inputs, [ca.densify(output)])


class _OnDemand(dict):
    """A dict whose missing entries are built by ``load(key)`` (which must store them)."""

    def __init__(self, load):
        super().__init__()
        self._load = load

    def __missing__(self, key):
        self._load(key)
        return dict.__getitem__(self, key)

    def get(self, key, default=None):
        try:
            return self[key]
        except KeyError:
            return default


class NumericSystem:
    """Numeric functions of a system, built on first use and shared.

    Kept separate from :class:`HybridSystem` so that the system stays a
    plain, picklable value; this cache is rebuilt per process.  A mode's
    functions are built the first time the mode is used (a robot with
    hundreds of contact modes visits a few), a guard's reset and conditions
    the first time the guard fires (a chosen guard's branches, see
    :class:`Guard`, only when chosen).  The functions the simulation calls
    at every step (each mode's vector field and guards) are compiled per
    mode under ``compile`` ("never", "auto", "always"; None:
    ``$TRIPEDAL_COMPILE``, see ``stability.compiled``); the ones called once
    per event (Jacobians, resets, conditions) stay in CasADi's VM.

    Entries: ``vector_fields``, ``jacobians``, ``mode_guards`` (every guard
    of a mode as one vector function) and ``flows`` (closed-form flows
    (x0, t, p) -> x(t), None where the mode has none) by mode name;
    ``guards``, ``guard_gradients``, ``resets``, ``reset_jacobians`` and
    ``conditions`` by (mode, guard or branch name); ``flow_samples`` by (mode, number of
    samples).
    """

    def __init__(self, system: HybridSystem, compile: str | None = None):
        self.system, self.compile = system, compile
        self._x, self._p = system.symbols()
        hot = self._build_mode
        self.vector_fields, self.mode_guards = _OnDemand(hot), _OnDemand(hot)
        self.jacobians = _OnDemand(self._build_jacobian)
        self.flows = _OnDemand(self._build_flow)
        self.flow_samples = _OnDemand(self._build_flow_samples)
        self.guards = _OnDemand(self._build_guard)
        self.guard_gradients = _OnDemand(self._build_guard_gradient)
        self.resets = _OnDemand(self._build_reset)
        self.reset_jacobians = _OnDemand(self._build_reset_jacobian)
        self.conditions = _OnDemand(self._build_conditions)

    @classmethod
    def build(cls, system: HybridSystem, compile: str | None = None) -> "NumericSystem":
        return cls(system, compile)

    def _mode(self, name: str) -> Mode:
        if name not in self.system.modes:
            raise KeyError(f"unknown mode {name!r}")
        return self.system.modes[name]

    def _cached(self, key: tuple, build: Callable[[], ca.Function]) -> ca.Function:
        return system_function(self.system, key, build)

    def _function(self, key: tuple, name: str, expression: Callable[[], ca.SX], kind: str = "vector") -> FastFunction:
        """A numeric function of (x, p), built (common subexpressions merged) or loaded by ``key``."""
        return FastFunction(self._cached(key, lambda: _dense(name, [self._x, self._p], ca.cse(expression()))), kind)

    def _joint(self, name: str) -> ca.Function:
        """(x, p) -> [f, every guard, guard 1, ..., guard n] of mode ``name``, common terms merged."""
        mode = self._mode(name)

        def build():
            x, p = self._x, self._p
            guard_values = [g.function(x, p) for g in mode.guards]
            outs = [mode.vector_field(x, p), ca.vertcat(*guard_values) if mode.guards else ca.SX.zeros(0, 1)]
            return ca.Function(_identifier(f"sim_{mode.name}"), [x, p],
                               ca.cse([ca.densify(o) for o in outs + guard_values]))

        return self._cached(("simulation", name), build)

    def _build_mode(self, name: str) -> None:
        """The functions the simulation calls at every step, f and all guards in one, compiled
        together per mode. (Each guard alone, for a root search, is ``guards[(mode, guard)]``:
        built on demand, in the VM.)"""
        mode = self._mode(name)
        names = [_identifier(f"f_{mode.name}"), _identifier(f"guards_{mode.name}")]

        def functions():
            joint = self._joint(name)
            x, p = joint.sx_in()
            return [ca.Function(n, [x, p], [o]) for n, o in zip(names, joint.call([x, p])[:2])]

        identity = system_identity(self.system, ("simulation", name))
        hot = compile_functions(functions if identity else functions(), label=f"{self.system.name}-{mode.name}-simulation",
                                policy=self.compile, identity=identity, names=names)
        self.vector_fields[name] = FastFunction(hot[0])
        self.mode_guards[name] = FastFunction(hot[1])

    def _build_jacobian(self, name: str) -> None:
        self.jacobians[name] = self._function(("df", name), f"df_{name}", lambda: ca.jacobian(
            self._mode(name).vector_field(self._x, self._p), self._x), "matrix")

    def _build_flow(self, name: str) -> None:
        mode = self._mode(name)
        flow = None
        if mode.flow is not None:
            def build():
                t = ca.SX.sym("t")
                return _dense(f"phi_{name}", [self._x, t, self._p], mode.flow(self._x, t, self._p))
            flow = FastFunction(self._cached(("phi", name), build))
        self.flows[name] = flow

    def _build_flow_samples(self, key) -> None:
        """``(mode name, k)``: a closed-form mode's flow and all its guards at k times in one call,
        (x0, tau (k,), p) -> [x(tau_1..k) (nx, k), guards (n_guards, k)], tau measured from x0's
        time (None where the mode has no closed-form flow). One call per simulation step instead
        of 2 k + 1 (the flow and the guards at each sample, and the step's end)."""
        name, k = key
        mode = self._mode(name)
        fn = None
        if mode.flow is not None:
            def build():
                tau = ca.SX.sym("tau", k)
                states = [mode.flow(self._x, tau[i], self._p) for i in range(k)]
                guards = [ca.vertcat(*[g.function(xi, self._p) for g in mode.guards]) if mode.guards
                          else ca.SX.zeros(0, 1) for xi in states]
                return ca.Function(_identifier(f"phi_samples_{name}_{k}"), [self._x, tau, self._p],
                                   ca.cse([ca.densify(ca.horzcat(*states)), ca.densify(ca.horzcat(*guards))]))
            fn = Buffered(self._cached(("phi_samples", name, k), build), vectors=())
        dict.__setitem__(self.flow_samples, key, fn)

    def _build_guard(self, key) -> None:
        mode_name, guard_name = key
        mode = self._mode(mode_name)
        g = mode.guard(guard_name)
        index = next((i for i, h in enumerate(mode.guards) if h.name == guard_name), None)
        if index is not None:                                 # a guard of the mode: from its joint function
            joint = self._joint(mode_name)
            x, p = joint.sx_in()
            self.guards[key] = FastFunction(ca.Function(_identifier(f"g_{mode_name}_{guard_name}"), [x, p],
                                                        [joint.call([x, p])[2 + index]]), "scalar")
        else:                                                 # a branch: its parent's zero function
            self.guards[key] = self._function(("g",) + key, f"g_{mode_name}_{guard_name}",
                                              lambda: g.function(self._x, self._p), "scalar")

    def _build_guard_gradient(self, key) -> None:
        mode_name, guard_name = key
        g = self._mode(mode_name).guard(guard_name)
        self.guard_gradients[key] = self._function(("dg",) + key, f"dg_{mode_name}_{guard_name}",
                                                   lambda: ca.jacobian(g.function(self._x, self._p), self._x).T)

    def _reset_expression(self, key):
        g = self._mode(key[0]).guard(key[1])
        return (g.reset or identity_reset)(self._x, self._p)

    def _chosen(self, key) -> bool:
        """A chosen guard has no reset of its own (its branches reset)."""
        return self._mode(key[0]).guard(key[1]).chosen

    def _build_reset(self, key) -> None:
        dict.__setitem__(self.resets, key, None if self._chosen(key) else self._function(
            ("r",) + key, f"r_{key[0]}_{key[1]}", lambda: self._reset_expression(key)))

    def _build_reset_jacobian(self, key) -> None:
        dict.__setitem__(self.reset_jacobians, key, None if self._chosen(key) else self._function(
            ("dr",) + key, f"dr_{key[0]}_{key[1]}", lambda: ca.jacobian(self._reset_expression(key), self._x),
            "matrix"))

    def _build_conditions(self, key) -> None:
        g = self._mode(key[0]).guard(key[1])
        self.conditions[key] = [
            (name, self._function(("c",) + key + (name,), f"c_{key[0]}_{key[1]}_{name}",
                                  (lambda fn: lambda: fn(self._x, self._p))(fn), "scalar"))
            for name, fn in g.conditions
        ]


def numeric(system: HybridSystem, compile: str | None = None) -> NumericSystem:
    """The numeric functions of ``system`` (``compile``: see NumericSystem), built once per system."""
    key = ("numeric", resolve_policy(compile))
    if key not in system.derived:
        system.derived[key] = NumericSystem.build(system, key[1])
    return system.derived[key]


@dataclass(frozen=True)
class NumericSection:
    """A section's lift and projection as numeric functions (built once per system and section)."""

    section: Section
    lift_function: ca.Function              # (z, p) -> x
    project_function: ca.Function           # (x, p) -> z
    lift_jacobian_function: ca.Function     # (z, p) -> dx/dz
    project_jacobian_function: ca.Function  # (x, p) -> dz/dx

    def lift(self, z, p) -> np.ndarray:
        return np.asarray(self.lift_function(z, p)).reshape(-1)

    def project(self, x, p) -> np.ndarray:
        return np.asarray(self.project_function(x, p)).reshape(-1)

    def lift_jacobian(self, z, p) -> np.ndarray:
        return np.asarray(self.lift_jacobian_function(z, p))

    def project_jacobian(self, x, p) -> np.ndarray:
        return np.asarray(self.project_jacobian_function(x, p))


def numeric_section(system: HybridSystem, section: Section) -> NumericSection:
    """The :class:`NumericSection` of ``section`` on ``system``."""
    key = ("section", section)
    if key not in system.derived:
        x, p = system.symbols()
        z = ca.SX.sym("z", section.nz)
        lifted, projected = section.lift(z, p), section.project(x, p)
        system.derived[key] = NumericSection(
            section, ca.Function("lift", [z, p], [lifted]), ca.Function("project", [x, p], [projected]),
            ca.Function("dlift", [z, p], [ca.jacobian(lifted, z)]),
            ca.Function("dproject", [x, p], [ca.jacobian(projected, x)]))
    return system.derived[key]


def as_vector(values: Sequence[float] | np.ndarray, n: int, what: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float).reshape(-1)
    if arr.size != n:
        raise ValueError(f"{what}: expected {n} values, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what}: non-finite value(s) {arr.tolist()}")
    return arr
