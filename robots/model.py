"""What a model offers the studies: its hybrid system, section and parameters.

A :class:`Model` is plain data plus a few functions of the section
coordinates; it knows nothing of the studies that use it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Mapping

import numpy as np

from stability.poincare import DEFAULT_INTEGRATOR
from stability.system import HybridSystem, Section


@dataclass(frozen=True)
class Parameter:
    """A model parameter: unit, default, meaning, and the values it may take."""

    name: str
    unit: str
    default: float | None
    description: str
    positive: bool = False          # strictly > 0
    nonnegative: bool = False       # >= 0
    boolean: bool = False           # stored as 0.0 / 1.0
    minimum: float | None = None
    maximum: float | None = None


class ParameterError(ValueError):
    """A bad parameter value; the message names the parameter and the value."""


@dataclass(frozen=True)
class ModelOption:
    """A build option of a model: chosen when the model is built, not a parameter of its equations
    (the robot's gait file, force calibration, missing leg). The command line offers each as
    ``--name`` (underscores as dashes) on every command that builds the model."""

    name: str
    description: str
    default: object = None
    choices: tuple[str, ...] | None = None
    #: maps the command-line text to the value the model's builder takes (e.g. "none" -> None)
    parse: Callable[[str], object] | None = None

    @property
    def flag(self) -> str:
        return "--" + self.name.replace("_", "-")

    def value(self, raw: object) -> object:
        """The builder's value of ``raw``; ParameterError naming the option and the value."""
        if isinstance(raw, str):
            if self.choices is not None and raw not in self.choices:
                raise ParameterError(f"{self.flag} {raw!r}: expected one of {', '.join(self.choices)}")
            if self.parse is None:
                return raw
            try:
                return self.parse(raw)
            except ParameterError:
                raise
            except ValueError as exc:
                raise ParameterError(f"{self.flag} {raw!r}: {exc}") from None
        return raw


@dataclass(frozen=True)
class SolvePolicy:
    """How a model's orbits are found and checked: the jobs read it and never ask which model
    they hold.

    ``settle_returns`` > 0: Newton starts from the last of that many returns to the section,
    simulated from the model's start (the way a robot is started), and a simulation that
    fails on the way is the answer (no orbit from the start); 0: Newton starts from the model's
    initial guess and, if that fails and ``scan_fallback`` holds, the model's search range is
    scanned. ``integrator`` is the map's route (``stability.poincare.poincare_map``: "cvodes",
    CasADi's CVODES with its sensitivities, or "variational", the engine's own Runge-Kutta
    integration of the variational equations); ``integrator_options`` are its options (CVODES
    options; "variational" reads their ``reltol`` / ``abstol``; None: the engine's);
    ``decay_hops`` > 0 adds the decay check of the slowest multiplier. Continuation defaults:
    ``continuation_method``, ``continuation_step`` (None: a tenth of the range).
    """

    settle_returns: int = 0
    scan_fallback: bool = True
    integrator: str = "cvodes"
    integrator_options: Mapping[str, object] | None = None
    newton_tol: float = 1e-11
    fd_step: float = 1e-5
    decay_hops: int = 0
    decay_perturbation: float = 1e-3
    #: more events than this per return to the section is a failure (TooManyEvents, Zeno named)
    max_events_per_return: int = 20
    diagnostic_points: int = 2000
    continuation_method: str = "arclength"
    continuation_step: float | None = None
    #: what a fixed-point search will do, for the progress line (e.g. "settling 20 hops, then ...")
    description: str = "Newton from the model's initial guess"


#: The templates' policy (hopper, SLIP): the map by the variational equations at CVODES' default
#: tolerances (1e-12), Newton from the model's guess. Measured (Dec 2026, studies.benchmarks.templates):
#: the same fixed points and multipliers as the CVODES route to ~1e-11, and a faster Newton.
TEMPLATE_SOLVE_POLICY = SolvePolicy(integrator="variational", integrator_options={   # CVODES' tolerances
    k: DEFAULT_INTEGRATOR[k] for k in ("reltol", "abstol")})


@dataclass(frozen=True)
class Perturbation:
    """A named perturbation of an orbit's section point, for the robustness study: a size of 1
    (in ``unit``) moves the section coordinates by ``direction`` (a vector, section units per
    ``unit``). ``max_size``: the largest size the study tries by default."""

    name: str
    unit: str
    description: str
    direction: tuple[float, ...]
    max_size: float


@dataclass(frozen=True)
class Model:
    name: str
    system: HybridSystem
    section: Section
    parameters: tuple[Parameter, ...]
    initial_guess: Callable[[Mapping[str, float]], np.ndarray]
    apex_height: Callable[[np.ndarray, Mapping[str, float]], float]
    diagnostics: Callable[..., dict] | None = None       # (trajectory, params) -> dict of flags
    search_range: Callable[[Mapping[str, float]], list] | None = None  # [(lo, hi)] per coordinate
    max_period: float = 10.0                             # s, a simulation limit for one return
    start: Callable[[Mapping[str, float]], np.ndarray] | None = None  # simulations start here (else initial_guess)
    notes: tuple[str, ...] = field(default_factory=tuple)
    #: the build options the model was built with (name -> value), for reports and provenance
    options: Mapping[str, object] = field(default_factory=dict)
    solve: SolvePolicy = field(default_factory=SolvePolicy)
    #: (fixed point, its simulated orbit, params) -> facts of the orbit beyond the generic report
    #: (the robot: per-hop displacement, heading change, speeds)
    orbit_summary: Callable[..., dict] | None = None
    #: (stance states X (samples x nx), params) -> (leg deflection x1 = chi - rho [m], its rate [m/s]):
    #: the AD law's plane, for comparing a template's stance with the robot's (the anchoring test)
    leg_deflection: Callable[..., tuple] | None = None
    #: (trajectory, params) -> (header, rows) of the simulate job's ``trajectory.csv``, one row per
    #: sample (numbers or strings); None: time, mode and the states
    trajectory_columns: Callable[..., tuple[list[str], list[list]]] | None = None
    #: the simulate job's ``trajectory.png``: (panel title, the CSV columns it draws against the
    #: first column, time) per panel; None: one panel per state and the phase portrait of the
    #: first two states
    plot_panels: tuple[tuple[str, tuple[str, ...]], ...] | None = None
    #: state x -> {name: (n, 3) world points (x, y, z up) of one polyline of the robot's drawing},
    #: for the simulate job's ``animation.gif`` (None: no animation). A NaN row breaks a line, a
    #: single point is drawn as a marker, a name starting with "~" is an inactive part (grey)
    skeleton: Callable[[np.ndarray], dict[str, np.ndarray]] | None = None
    #: the robustness study's named perturbations (an apex height, a pitch, an impulse); empty:
    #: one per section coordinate (:meth:`perturbations_or_coordinates`)
    perturbations: tuple[Perturbation, ...] = ()
    #: whether the model's orbits can be sampled for motor currents and joint power (the robot's
    #: actuators, ``studies.analysis.robot_cycle``): ``tripedal optimize`` then offers the
    #: sampled-period objectives heat, power, cot and speed (``studies.analysis.orbit_objectives``)
    motor_power: bool = False
    #: (params, source, description) -> the text of a gait file that rebuilds this model with
    #: ``params`` as its defaults (the robot: ``--gait PATH``); None where the model has none
    gait_file: Callable[..., str] | None = None
    #: ``tripedal optimize``'s objectives beyond the generic ones (``distance``): name ->
    #: (model, params, start FixedPoint, free parameter indices) -> :class:`stability.optimize.Objective`,
    #: a CasADi expression of (z, p)
    objectives: Mapping[str, Callable[..., object]] = field(default_factory=dict)

    def perturbations_or_coordinates(self) -> tuple[Perturbation, ...]:
        """The model's perturbations, or one per section coordinate (size in its unit, tried up to
        0.1 of its unit by default) where it declares none."""
        if self.perturbations:
            return self.perturbations
        n = self.section.nz
        return tuple(Perturbation(v.name, v.unit, f"the section coordinate {v.name}",
                                  tuple(1.0 if j == i else 0.0 for j in range(n)), 0.1)
                     for i, v in enumerate(self.section.coordinates))

    @property
    def parameter_names(self) -> list[str]:
        return [p.name for p in self.parameters]

    def parameter(self, name: str) -> Parameter:
        for p in self.parameters:
            if p.name == name:
                return p
        raise ParameterError(f"{self.name}: unknown parameter {name!r}; known: {', '.join(self.parameter_names)}")

    def resolve(self, overrides: Mapping[str, object] | None = None) -> dict[str, float]:
        """Defaults updated by ``overrides``, every value checked; raises ParameterError."""
        values: dict[str, float] = {}
        given = dict(overrides or {})
        for name in given:
            self.parameter(name)
        for p in self.parameters:
            raw = given.get(p.name, p.default)
            if raw is None:
                raise ParameterError(f"{self.name}: parameter {p.name} ({p.unit}) is required: {p.description}")
            values[p.name] = coerce(p, raw)
        return values

    def start_point(self, params: Mapping[str, float]) -> np.ndarray:
        """Section coordinates a simulation starts from (the paper's start where it gives one)."""
        return np.asarray((self.start or self.initial_guess)(params), dtype=float)

    def vector(self, values: Mapping[str, float]) -> np.ndarray:
        return self.system.parameter_vector({k: values[k] for k in self.system.parameter_names})


def coerce(p: Parameter, raw: object) -> float:
    """One parameter value to float, with checks whose message names it."""
    if p.boolean:
        if isinstance(raw, str):
            low = raw.strip().lower()
            if low in ("true", "1", "yes", "on"):
                return 1.0
            if low in ("false", "0", "no", "off"):
                return 0.0
            raise ParameterError(f"parameter {p.name} must be true or false, got {raw!r}")
        if raw in (0, 1, True, False):
            return float(bool(raw))
        raise ParameterError(f"parameter {p.name} must be true or false, got {raw!r}")
    try:
        value = float(raw)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ParameterError(f"parameter {p.name} must be a number ({p.unit}), got {raw!r}") from None
    if not math.isfinite(value):
        raise ParameterError(f"parameter {p.name} must be finite, got {raw!r}")
    if p.positive and value <= 0:
        raise ParameterError(f"parameter {p.name} must be > 0 ({p.unit}), got {value:g}")
    if p.nonnegative and value < 0:
        raise ParameterError(f"parameter {p.name} must be >= 0 ({p.unit}), got {value:g}")
    if p.minimum is not None and value < p.minimum:
        raise ParameterError(f"parameter {p.name} must be >= {p.minimum:g} ({p.unit}), got {value:g}")
    if p.maximum is not None and value > p.maximum:
        raise ParameterError(f"parameter {p.name} must be <= {p.maximum:g} ({p.unit}), got {value:g}")
    return value
