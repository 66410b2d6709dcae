"""The models the command line knows by name, and the build options each takes."""
from __future__ import annotations

from importlib import import_module

from .model import Model, ModelOption, ParameterError

#: name -> module whose ``model(**options)`` builds it and whose ``OPTIONS`` (if any) lists its
#: build options (imported on demand: the Minitaur needs pinocchio).
MODELS = {
    "hopper": "robots.templates.hopper",
    "slip": "robots.templates.slip",
    "monopod": "robots.templates.monopod",
    "minitaur": "robots.minitaur.hybrid",
}

_BUILT: dict[tuple, Model] = {}


def _module(name: str):
    if name not in MODELS:
        raise ParameterError(f"unknown model {name!r}; known models: {', '.join(MODELS)}")
    return import_module(MODELS[name])


def model_options(name: str) -> tuple[ModelOption, ...]:
    """The build options of model ``name`` (none for the templates)."""
    return tuple(getattr(_module(name), "OPTIONS", ()))


def all_options() -> dict[str, tuple[ModelOption, list[str]]]:
    """Every build option of any model: name -> (the option, the models that take it)."""
    out: dict[str, tuple[ModelOption, list[str]]] = {}
    for model in MODELS:
        for opt in model_options(model):
            out.setdefault(opt.name, (opt, []))[1].append(model)
    return out


def get_model(name: str, **options) -> Model:
    """The model ``name`` (built once per process and options).

    ``options`` are the model's build options (see :func:`model_options`; the Minitaur takes
    ``gait``, ``calibration``, ``missing_leg``); text values are parsed and checked by the
    option, and options not given take their defaults. ParameterError names a bad one.
    """
    declared = {o.name: o for o in model_options(name)}
    unknown = sorted(set(options) - set(declared))
    if unknown:
        raise ParameterError(f"model {name} takes no option(s) {unknown}"
                             + (f"; it takes {list(declared)}" if declared else ""))
    values = {n: (o.value(options[n]) if n in options else o.default) for n, o in declared.items()}
    key = _key(name, values)
    if key not in _BUILT:
        try:
            built = _module(name).model(**values)
        except ValueError as exc:   # a bad gait file, leg or calibration: the builder names it
            if isinstance(exc, ParameterError):
                raise
            raise ParameterError(str(exc)) from None
        # Two spellings of one model (a default the builder resolves, e.g. "the gait's missing
        # leg" and that leg by name) give one object: it is filed under the options it records.
        canonical = _key(name, {n: built.options.get(n, v) for n, v in values.items()})
        _BUILT[key] = _BUILT.setdefault(canonical, built)
    return _BUILT[key]


def _key(name: str, values: dict) -> tuple:
    return (name, tuple(sorted(((n, repr(v)) for n, v in values.items()), key=lambda kv: kv[0])))
