"""The models the CLI knows by name."""
from __future__ import annotations

from importlib import import_module

from .model import Model, ParameterError

#: name -> module whose ``model(**options)`` builds it (imported on demand: the Minitaur needs pinocchio).
MODELS = {
    "hopper": "robots.templates.hopper",
    "slip": "robots.templates.slip",
    "monopod": "robots.templates.monopod",
    "minitaur": "robots.minitaur.hybrid",
}
#: Build options a model takes (the others take none).
OPTIONS = {"minitaur": ("gait", "calibration", "missing_leg")}

_BUILT: dict[tuple, Model] = {}


def get_model(name: str, **options) -> Model:
    """The model ``name`` (built once per process and options).

    The Minitaur takes ``gait`` (a shipped gait name or a gait file), ``calibration``
    ("template" or "voltage") and ``missing_leg`` (None: the intact robot); options not given take
    the model's defaults.
    """
    if name not in MODELS:
        raise ParameterError(f"unknown model {name!r}; known models: {', '.join(MODELS)}")
    unknown = sorted(set(options) - set(OPTIONS.get(name, ())))
    if unknown:
        raise ParameterError(f"model {name} takes no option(s) {unknown}"
                             + (f"; it takes {list(OPTIONS[name])}" if name in OPTIONS else ""))
    key = (name, tuple(sorted(options.items())))
    if key not in _BUILT:
        _BUILT[key] = import_module(MODELS[name]).model(**options)
    return _BUILT[key]
