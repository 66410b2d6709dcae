"""The models the CLI knows by name."""
from __future__ import annotations

from importlib import import_module

from .model import Model, ParameterError

#: name -> module whose ``model()`` builds it (imported on demand: the Minitaur needs pinocchio).
MODELS = {
    "hopper": "robots.templates.hopper",
    "slip": "robots.templates.slip",
    "monopod": "robots.templates.monopod",
}

_BUILT: dict[str, Model] = {}


def get_model(name: str) -> Model:
    if name not in MODELS:
        raise ParameterError(f"unknown model {name!r}; known models: {', '.join(MODELS)}")
    if name not in _BUILT:
        _BUILT[name] = import_module(MODELS[name]).model()
    return _BUILT[name]
