"""The robot's optimisation objectives (``tripedal optimize minitaur --objective heat|power|cot|speed``):
numbers of one sampled period of the orbit (:func:`studies.analysis.robot_cycle.sample_orbit`,
:func:`studies.analysis.cost_of_transport.energetics`), as numeric objectives for the reduced NLP
(:class:`stability.optimize.Objective` with ``numeric``; :mod:`stability.reduced` differentiates
them by central differences of exact orbits, like its constraints).

* ``heat``: the Joule heat of every motor, mean(sum R I^2) over the period [W] (the paper's
  footnote: motors overheating).
* ``power``: the physical power, Joule heat + the mean positive mechanical power of the joints
  [W] (negative work lost, not regenerated).
* ``cot``: the physical specific resistance, power / (mu_r g |v|) (eq. ``specific``); needs a
  fore-aft speed of at least :data:`studies.analysis.cost_of_transport.MIN_SPEED` at the start.
* ``speed``: minus the fore-aft speed [m/s] (so minimising it is the fastest gait).

Each value costs one simulated period with dense output (200 samples per segment, SciPy-free:
the engine's own stepper) on top of the orbit's Newton solve.
"""
from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Callable, Mapping

import numpy as np

from robots.model import Model
from stability.optimize import Objective
from studies.analysis.cost_of_transport import MIN_SPEED, energetics
from studies.analysis.robot_cycle import orbit_period, sample_orbit

#: name -> (description, the number minimised from energetics' dict)
ROBOT_OBJECTIVES: dict[str, tuple[str, Callable[[dict], float]]] = {
    "heat": ("the motors' Joule heat, mean(sum R I^2) over the period (W)", lambda e: e["joule_power_W"]),
    "power": ("the physical power: Joule heat + the joints' mean positive mechanical power (W)",
              lambda e: e["physical_power_W"]),
    "cot": ("the physical specific resistance, power / (mu_r g |v|) (eq. specific)",
            lambda e: math.nan if e["sigma_physical"] is None else e["sigma_physical"]),
    "speed": ("minus the fore-aft speed (m/s): the fastest gait", lambda e: -abs(e["fore_aft_speed_m_s"])),
}


#: Sampled periods kept (the objective and every constraint of one trial point read the same one).
PERIOD_CACHE_SIZE = 64
_PERIODS: OrderedDict = OrderedDict()


def period_facts(model: Model, params: Mapping[str, float], z, p, returns: int = 1) -> dict:
    """One simulated period of the orbit through section point z at the parameter vector p (the
    other settings from ``params``; ``returns`` = k: a period-k orbit's k returns, every average
    and extreme over all of them), and what the objectives and constraints read from it:
    ``energetics`` (:func:`studies.analysis.cost_of_transport.energetics`), ``samples``
    (:class:`studies.analysis.robot_cycle.OrbitSamples`), ``trajectory`` (the simulated return)
    and ``parameters`` (the settings used); the contact block is :func:`period_contact`'s.
    Cached on (model, z, p), so an objective and its constraints simulate a trial point once."""
    from robots.minitaur.hybrid import hybrid_of

    z, p = np.asarray(z, float).reshape(-1), np.asarray(p, float).reshape(-1)
    key = (id(model), tuple(sorted((k, repr(v)) for k, v in params.items())), z.tobytes(), p.tobytes(), int(returns))
    if key in _PERIODS and _PERIODS[key]["model"] is model:     # the same model, not one at a reused id
        _PERIODS.move_to_end(key)
        return _PERIODS[key]
    at = {**dict(params), **dict(zip(model.system.parameter_names, p.tolist()))}
    robot = hybrid_of(model)
    trajectory = orbit_period(model, at, z, returns=returns)
    samples = sample_orbit(model, at, z, trajectory=trajectory)
    facts = {"model": model, "parameters": at, "trajectory": trajectory, "samples": samples,
             "energetics": energetics(samples, at, robot)}
    _PERIODS[key] = facts
    if len(_PERIODS) > PERIOD_CACHE_SIZE:
        _PERIODS.popitem(last=False)
    return facts


def period_contact(model: Model, params: Mapping[str, float], z, p, returns: int = 1) -> dict:
    """The contact block of :func:`robots.minitaur.diagnostics.diagnostics` on :func:`period_facts`'s
    period (forces and impulses at every sample: computed on first use only, so an objective
    without contact constraints does not pay for it)."""
    from robots.minitaur.diagnostics import diagnostics
    from robots.minitaur.hybrid import hybrid_of

    facts = period_facts(model, params, z, p, returns)
    if "contact" not in facts:
        facts["contact"] = diagnostics(hybrid_of(model), facts["trajectory"], facts["parameters"])["contact"]
    return facts["contact"]


def robot_energetics(model: Model, params: Mapping[str, float], z, p, returns: int = 1) -> dict:
    """``energetics`` of the orbit through section point z at the parameter vector p (the other
    settings from ``params``; ``returns``: a period-k orbit's k)."""
    return period_facts(model, params, z, p, returns)["energetics"]


def robot_objective(name: str) -> Callable[..., Objective]:
    """The builder ``(model, params, start orbit, free indices) -> Objective`` of ``name``."""
    description, pick = ROBOT_OBJECTIVES[name]

    def build(model: Model, params, fp, free) -> Objective:
        k = fp.returns     # a period-k start orbit: every trial point's period spans k returns
        if name == "cot":
            speed = robot_energetics(model, params, fp.z, model.vector(params), k)["fore_aft_speed_m_s"]
            if abs(speed) < MIN_SPEED:
                raise ValueError(f"--objective cot needs a fore-aft speed >= {MIN_SPEED} m/s; the start orbit "
                                 f"moves at {speed:.3g} m/s (a vertical pronk): use heat, power or speed")
        return Objective(name, description, numeric=lambda z, p: float(pick(robot_energetics(model, params, z, p, k))))

    return build


def robot_objectives() -> dict[str, Callable[..., Objective]]:
    return {name: robot_objective(name) for name in ROBOT_OBJECTIVES}
