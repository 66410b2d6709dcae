"""Gaits of the Minitaur as editable data files (``robots/minitaur/gaits/*.toml``).

Each file holds one table of the paper (Stewart-Height & Koditschek, Tables "Control Parameters
for Tripedal Gaits" and "Control Parameters for Quadrupedal Gait"): the controller constants of
eq. (closed_loop_robot) and, per hopping leg, its rest length and its touchdown / liftoff leg
angles. Every number carries its unit and source; :func:`load_gait` validates the file (unknown
keys, missing values, wrong units, non-finite or negative numbers are a :class:`GaitError`
naming the entry and the file).

``k_st`` (the AD gain) appears in no table. The files carry a documented default of 6.5, the
middle of the range 5.5 to 7.5 that the paper's vertical limit cycles use; override it with
``gait.with_overrides(kst=...)``.

Angle convention: two explicit ``[control]`` settings of every file say how its angles are read
(docs/sdk_conventions.md, "Leg-angle settings", for the sources and the choice):

* ``angle_sign``: ``"toe-forward"`` (theta > 0 swings the toe forward, the model's joint sense)
  or ``"toe-aft"`` (alias ``"sdk"``, the sense of the SDK's ANGLE coordinate: the controller
  negates the numbers);
* ``angle_frame``: ``"trunk"`` (theta relative to the trunk) or ``"absolute"`` (relative to
  gravity's vertical: the controller adds the trunk pitch, as the SDK examples add
  ``-S->imu.euler.y`` to the commanded ANGLE).

The shipped files say ``toe-forward`` and ``trunk``, the convention the model has always used:
theta is the rotation of the hip-to-toe line about the body's **-y** axis, theta > 0 swings the
toe forward, one sign for all four legs (:mod:`robots.minitaur.pinocchio_model`). The rest of
this docstring is in that convention. Under this convention the tables'
three-legged poses are statically stable (:mod:`robots.minitaur.statics`, tested). Static
stability alone barely discriminates the sign, though: the shortened diagonal leg tilts the body
and provides most of the margin, so the vertical pose is stable under both signs (40.3 mm here,
32.4 mm with the angles negated). What the sign decides is the angles' own contribution: with
the rest lengths equalised the vertical table's angles give +7.2 mm under this convention and
-7.8 mm (tip-over toward the missing corner) under the opposite one. The fore-aft table's angles
are nearly neutral (the LF and RB toes move symmetrically about the hips): -0.6 to -1.2 mm
either way.

Another missing leg: the symmetry rule
---------------------------------------
The tripedal tables are for a missing front-right (RF) leg. For another missing leg ``M`` the
table is carried over by the symmetry ``S`` of the robot's footprint that sends RF to ``M``:

=============  ===========================  ==========================================
missing leg    symmetry S                   leg map (table leg -> robot leg)
=============  ===========================  ==========================================
RF             identity                     LF->LF, LB->LB, RB->RB
LF             left-right mirror (y -> -y)  LF->RF (contralateral), LB->RB (diagonal),
                                            RB->LB (ipsilateral)
RB             front-back mirror (x -> -x)  LF->LB (contralateral), LB->LF (diagonal),
                                            RB->RF (ipsilateral)
LB             both (rotation by pi about   LF->RB (contralateral), LB->RF (diagonal),
               the vertical)                RB->LF (ipsilateral)
=============  ===========================  ==========================================

So each leg keeps its *role* relative to the missing one: the diagonal leg gets the diagonal's
(reduced) rest length and angles, the ipsilateral (same side) and the contralateral (same end)
legs likewise. Rest lengths are unchanged. Angles:

* a left-right mirror keeps the sign of theta: theta is a rotation about the lateral axis, and
  mirroring y leaves the toe's fore-aft offset r sin(theta) unchanged;
* a front-back mirror flips it: the toe's fore-aft offset r sin(theta) changes sign with x.

Why that is the right rule (paper Sec. III): the pose is built to move the centre of mass into
the support triangle of the three remaining toes, i.e. away from the edge that faces the missing
corner, by shortening the diagonal leg (tilting the body toward it) and by placing the toes so
that the edge joining the ipsilateral and contralateral toes passes on the missing corner's side
of the centre of mass. Both are statements about positions relative to the missing corner, so
they are preserved exactly by a symmetry that moves the missing corner; keeping the angle signs
under a front-back mirror would instead move the ipsilateral toe *away* from the missing corner
and pull that edge across the centre of mass. In this model (mass distribution symmetric about
both mid-planes, retracted leg straight under its hip) the mapped pose is therefore statically
stable with the same margin for every missing leg (tested in tests/minitaur/test_minitaur_statics.py).
A consequence for the fore-aft gait: under a front-back mirror the direction of travel in the
body frame flips too (the robot keeps pronking toward its missing corner's end, as with RF).
The real robot is heavier at the rear (paper footnote); the mirrored tables are a starting point
there, not measured gains.

The quadrupedal gait has no missing leg; asking it for one (or a tripedal gait for none) is a
:class:`GaitError`.
"""
from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any, Iterator, Mapping

from robots.minitaur.controller import ANGLE_FRAMES, ANGLE_SIGN_ALIASES, ANGLE_SIGNS
from robots.minitaur.pinocchio_model import LEG_NAMES, MinitaurModelError, leg_name

GAIT_NAMES: tuple[str, ...] = ("tripedal-vertical", "tripedal-fore-aft", "quadrupedal-fore-aft")
GAIT_DIRECTORY = Path(__file__).with_name("gaits")


class GaitError(ValueError):
    """A bad gait file or override; the message names the entry, its value and the file."""


class _Default:
    def __repr__(self) -> str:
        return "DEFAULT"


DEFAULT: Any = _Default()  # sentinel of load_gait: "the missing leg the file was written for"


class FrozenMap(Mapping):
    """An immutable, hashable leg -> value mapping (keys in model order)."""

    __slots__ = ("_items",)

    def __init__(self, items: Mapping[str, float]):
        self._items = {k: items[k] for k in LEG_NAMES if k in items}

    def __getitem__(self, key: str) -> float:
        return self._items[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)

    def __hash__(self) -> int:
        return hash(tuple(self._items.items()))

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Mapping) and dict(self._items) == dict(other)

    def __repr__(self) -> str:
        return f"FrozenMap({self._items!r})"


@dataclass(frozen=True)
class Gait:
    """One gait: the controller constants of eq. (closed_loop_robot) and the per-leg pose."""

    name: str
    missing_leg: str | None  # canonical 'LF','LB','RF','RB' or None
    legs: tuple[str, ...]  # the legs that hop, in model order (model.active_legs order)
    robot_mass_kg: float  # mu_r
    software_damping: float  # beta_s (dimensionless)
    software_spring: float  # k_ss [N/m] as used in omega_ss = sqrt(k_ss / mu_r)
    rest_length_m: Mapping[str, float]  # rho_j
    touchdown_angle_rad: Mapping[str, float]  # theta_j,td (flight set point)
    liftoff_angle_rad: Mapping[str, float]  # theta_j,lo (stance set point)
    kst: float  # default AD gain k_st
    source: str  # the file it came from (plus the symmetry map / overrides applied)
    angle_sign: str = "toe-forward"  # 'toe-forward' (+ = toe forward) or 'toe-aft' (the SDK's sense)
    angle_frame: str = "trunk"  # 'trunk' (trunk-relative) or 'absolute' (pitch-compensated)
    #: the optional [model] table: the force calibration and the ground it was made for (None: the
    #: model's defaults), and the other model parameters' values as (name, value, unit), which
    #: become the model's defaults (robots.minitaur.robot.parameter_table checks names and units)
    calibration: str | None = None
    contact: str | None = None
    model_parameters: tuple[tuple[str, float, str], ...] = ()

    @property
    def omega_ss(self) -> float:
        """Software natural frequency omega_ss = sqrt(k_ss / mu_r) [rad/s]."""
        return math.sqrt(self.software_spring / self.robot_mass_kg)

    def with_overrides(self, **kw: Any) -> "Gait":
        """A copy with some fields replaced, validated like a file.

        Scalars: ``kst``, ``software_damping``, ``software_spring``, ``robot_mass_kg``; settings
        ``angle_sign``, ``angle_frame`` (validated like the file's). Per-leg
        mappings (``rest_length_m``, ``touchdown_angle_rad``, ``liftoff_angle_rad``) may be
        partial: the legs given are replaced, the others kept. ``name`` may be renamed.
        """
        allowed = {"name", "kst", "software_damping", "software_spring", "robot_mass_kg",
                   "rest_length_m", "touchdown_angle_rad", "liftoff_angle_rad", *_SETTINGS}
        unknown = sorted(set(kw) - allowed)
        if unknown:
            raise GaitError(f"gait {self.name!r}: unknown override(s) {unknown}; allowed: {sorted(allowed)}")
        changes: dict[str, Any] = {}
        for key, value in kw.items():
            if key in ("rest_length_m", "touchdown_angle_rad", "liftoff_angle_rad"):
                if not isinstance(value, Mapping):
                    raise GaitError(f"gait {self.name!r}: override {key} = {value!r} must be a mapping leg -> value")
                merged = dict(getattr(self, key))
                for leg, v in value.items():
                    try:
                        canonical = leg_name(leg)
                    except MinitaurModelError as exc:
                        raise GaitError(f"gait {self.name!r}: override {key}: {exc}") from None
                    if canonical not in self.legs:
                        raise GaitError(f"gait {self.name!r}: override {key} names leg {leg!r}, which does not hop (legs {self.legs})")
                    merged[canonical] = v
                changes[key] = merged
            else:
                changes[key] = value
        source = self.source + " + overrides(" + ", ".join(f"{k}={kw[k]!r}" for k in sorted(kw)) + ")"
        candidate = replace(self, source=source, **{k: v for k, v in changes.items()})
        return _validated(candidate, origin=f"gait {self.name!r} overrides")

    def as_dict(self) -> dict[str, Any]:
        """Plain-data view (for JSON / metadata sidecars)."""
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            out[f.name] = dict(value) if isinstance(value, Mapping) else (list(value) if isinstance(value, tuple) else value)
        return out


# --- file format --------------------------------------------------------------------------------

_GAIT_KEYS = {"name", "description", "missing_leg"}
_CONTROL = {  # key -> (Gait field, unit, kind)
    "robot_mass": ("robot_mass_kg", "kg", "pos"),
    "software_damping": ("software_damping", "1", "nonneg"),
    "software_spring": ("software_spring", "N/m", "pos"),
    "kst": ("kst", "m/s^2", "nonneg"),
}
_SETTINGS = {  # [control] key (= Gait field) -> (allowed values, aliases); entries {value, source[, note]}
    "angle_sign": (ANGLE_SIGNS, ANGLE_SIGN_ALIASES),
    "angle_frame": (ANGLE_FRAMES, {}),
}
_LEG = {  # key -> (Gait field, unit, kind)
    "rest_length": ("rest_length_m", "m", "pos"),
    "touchdown_angle": ("touchdown_angle_rad", "rad", "angle"),
    "liftoff_angle": ("liftoff_angle_rad", "rad", "angle"),
}
_ENTRY_KEYS = {"value", "unit", "source", "note"}
#: the optional [model] table's settings: key -> allowed values (robots.minitaur.controller.CALIBRATIONS,
#: robots.minitaur.robot.CONTACT_MODELS; repeated here, and checked equal by the tests, to keep
#: this module free of the robot builder)
_MODEL_SETTINGS = {"calibration": ("template", "voltage"), "contact": ("pinned", "compliant", "coulomb")}


def gait_path(name: str) -> Path:
    """Path of a shipped gait file by name."""
    if name not in GAIT_NAMES:
        raise GaitError(f"unknown gait {name!r}; shipped gaits: {GAIT_NAMES} (or give a path to a .toml file)")
    return GAIT_DIRECTORY / f"{name}.toml"


def load_gait(name_or_path: str | Path, missing_leg: str | None | object = DEFAULT) -> Gait:
    """Load and validate a gait by shipped name or file path.

    ``missing_leg``: DEFAULT keeps the file's; another leg (any naming) maps a tripedal table by
    the symmetry rule of the module docstring; None asks for the intact robot (quadrupedal files
    only).
    """
    if isinstance(name_or_path, Path) or str(name_or_path).endswith(".toml") or "/" in str(name_or_path):
        path = Path(name_or_path)
    else:
        path = gait_path(str(name_or_path))
    try:
        with open(path, "rb") as stream:
            document = tomllib.load(stream)
    except FileNotFoundError:
        raise GaitError(f"gait file {str(path)!r} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise GaitError(f"{path}: not valid TOML ({exc})") from None
    gait = gait_from_mapping(document, origin=str(path))
    if missing_leg is DEFAULT:
        return gait
    return map_to_missing_leg(gait, missing_leg)


def gait_from_mapping(document: Mapping[str, Any], origin: str = "<mapping>") -> Gait:
    """Validate a parsed gait document (the layout of the shipped files)."""
    top_unknown = sorted(set(document) - {"gait", "control", "legs", "model"})
    if top_unknown:
        raise GaitError(f"{origin}: unknown top-level key(s) {top_unknown}; expected [gait], [control], [legs.<LEG>] "
                        f"and optionally [model]")
    for section in ("gait", "control", "legs"):
        if section not in document or not isinstance(document[section], Mapping):
            raise GaitError(f"{origin}: missing table [{section}]")
    head = document["gait"]
    unknown = sorted(set(head) - _GAIT_KEYS)
    if unknown:
        raise GaitError(f"{origin}: unknown key(s) {unknown} in [gait]; expected {sorted(_GAIT_KEYS)}")
    missing = sorted({"name", "missing_leg"} - set(head))
    if missing:
        raise GaitError(f"{origin}: missing key(s) {missing} in [gait]")
    name = head["name"]
    if not isinstance(name, str) or not name:
        raise GaitError(f"{origin}: [gait] name = {name!r} must be a non-empty string")
    missing_leg = _parse_missing_leg(head["missing_leg"], origin)

    control = document["control"]
    expected = sorted({*_CONTROL, *_SETTINGS})
    unknown = sorted(set(control) - set(expected))
    if unknown:
        raise GaitError(f"{origin}: unknown key(s) {unknown} in [control]; expected {expected}")
    absent = sorted(set(expected) - set(control))
    if absent:
        hint = "".join(f"; {key} is one of {_setting_choices(key)}" for key in absent if key in _SETTINGS)
        raise GaitError(f"{origin}: missing value(s) {absent} in [control]{hint}")
    values: dict[str, Any] = {}
    for key, (field_name, unit, _kind) in _CONTROL.items():
        values[field_name] = _entry_value(control[key], f"control.{key}", unit, origin)
    for key in _SETTINGS:
        values[key] = _setting_value(control[key], f"control.{key}", origin)

    legs_table = document["legs"]
    expected_legs = tuple(leg for leg in LEG_NAMES if leg != missing_leg)
    per_leg: dict[str, dict[str, float]] = {f: {} for f, _, _ in _LEG.values()}
    seen = []
    for raw_leg, table in legs_table.items():
        try:
            leg = leg_name(raw_leg)
        except MinitaurModelError:
            raise GaitError(f"{origin}: unknown leg [legs.{raw_leg}]; expected {expected_legs}") from None
        if leg == missing_leg:
            raise GaitError(f"{origin}: [legs.{raw_leg}] is the missing leg {missing_leg}; it does not hop")
        if leg in seen:
            raise GaitError(f"{origin}: leg {leg} is given twice in [legs]")
        seen.append(leg)
        if not isinstance(table, Mapping):
            raise GaitError(f"{origin}: [legs.{raw_leg}] = {table!r} must be a table")
        unknown = sorted(set(table) - set(_LEG))
        if unknown:
            raise GaitError(f"{origin}: unknown key(s) {unknown} in [legs.{raw_leg}]; expected {sorted(_LEG)}")
        absent = sorted(set(_LEG) - set(table))
        if absent:
            raise GaitError(f"{origin}: missing value(s) {absent} in [legs.{raw_leg}]")
        for key, (field_name, unit, _kind) in _LEG.items():
            per_leg[field_name][leg] = _entry_value(table[key], f"legs.{raw_leg}.{key}", unit, origin)
    absent_legs = [leg for leg in expected_legs if leg not in seen]
    if absent_legs:
        raise GaitError(f"{origin}: missing [legs.<LEG>] table(s) for {absent_legs} (missing_leg = {missing_leg})")

    gait = Gait(
        name=name,
        missing_leg=missing_leg,
        legs=expected_legs,
        source=origin,
        **values,
        **per_leg,
        **_model_table(document.get("model", {}), origin),
    )
    return _validated(gait, origin)


def _model_table(table: Any, origin: str) -> dict[str, Any]:
    """The optional [model] table: ``calibration`` and ``contact`` (settings {value, source[, note]})
    and ``parameters``, a table of entries {value, unit, source[, note]} by model parameter name."""
    if not isinstance(table, Mapping):
        raise GaitError(f"{origin}: [model] = {table!r} must be a table")
    unknown = sorted(set(table) - {*_MODEL_SETTINGS, "parameters"})
    if unknown:
        raise GaitError(f"{origin}: unknown key(s) {unknown} in [model]; expected {sorted({*_MODEL_SETTINGS, 'parameters'})}")
    out: dict[str, Any] = {}
    for key, choices in _MODEL_SETTINGS.items():
        if key in table:
            value = _setting_value(table[key], f"model.{key}", origin)
            if value not in choices:
                raise GaitError(f"{origin}: 'model.{key}' = {value!r} must be one of {choices}")
            out[key] = value
    params = table.get("parameters", {})
    if not isinstance(params, Mapping):
        raise GaitError(f"{origin}: [model.parameters] = {params!r} must be a table")
    entries = []
    gait_fields = {*_CONTROL, *_LEG} | {f"{k}_{leg}" for k in _LEG for leg in LEG_NAMES}
    for name, entry in params.items():
        if name in gait_fields:
            raise GaitError(f"{origin}: 'model.parameters.{name}' belongs in [control] or [legs.<LEG>], not [model]")
        if not isinstance(entry, Mapping) or "unit" not in entry:
            raise GaitError(f"{origin}: 'model.parameters.{name}' = {entry!r} must be an inline table {{value, unit, source}}")
        unit = entry["unit"]
        value = _check_number(_entry_value(entry, f"model.parameters.{name}", unit, origin),
                              f"model.parameters.{name}", "any", origin)
        entries.append((str(name), value, str(unit)))
    out["model_parameters"] = tuple(entries)
    return out


def gait_document(gait: Gait, values: Mapping[str, float], units: Mapping[str, str], *, source: str,
                  calibration: str, contact: str, description: str) -> str:
    """A gait file (TOML text, the shipped files' layout plus [model]) for ``gait``'s legs and
    missing leg with every model parameter at ``values`` (name -> value; ``units`` their units):
    the controller constants and legs in [control] / [legs.<LEG>], the calibration, the ground and
    every other parameter in [model]. Each entry's source is ``source``. Loading it
    (:func:`load_gait`) gives back these values as the model's defaults."""
    def text(v) -> str:   # a TOML basic string (JSON's escapes are TOML's)
        return json.dumps(str(v), ensure_ascii=True)

    def entry(v, unit):
        return f"{{ value = {float(v)!r}, unit = {text(unit)}, source = {text(source)} }}"

    def setting(v):
        return f"{{ value = {text(v)}, source = {text(source)} }}"

    lines = ["# Written by tripedal (robots.minitaur.gaits.gait_document); load it with --gait PATH.",
             "# Format: the shipped gait files' ([gait], [control], [legs.<LEG>]) plus [model]: the force",
             "# calibration, the ground and every other model parameter, the model's defaults when loaded.",
             "", "[gait]", f"name = {text(gait.name)}", f"description = {text(description)}",
             f"missing_leg = {text(gait.missing_leg or 'none')}", "", "[control]"]
    for key, (field_name, unit, _kind) in _CONTROL.items():
        lines.append(f"{key} = {entry(values[key], unit)}")
    for key in _SETTINGS:
        lines.append(f"{key} = {setting(getattr(gait, key))}")
    for leg in gait.legs:
        lines += ["", f"[legs.{leg}]"]
        for key, (_f, unit, _kind) in _LEG.items():
            lines.append(f"{key} = {entry(values[f'{key}_{leg}'], unit)}")
    lines += ["", "[model]", f"calibration = {setting(calibration)}", f"contact = {setting(contact)}", "",
              "[model.parameters]"]
    own = set(_CONTROL) | {f"{k}_{leg}" for k in _LEG for leg in gait.legs}
    for name, v in values.items():
        if name not in own:
            lines.append(f"{name} = {entry(v, units[name])}")
    return "\n".join(lines) + "\n"


def _parse_missing_leg(value: Any, origin: str) -> str | None:
    if isinstance(value, str) and value.strip().lower() == "none":
        return None
    try:
        return leg_name(value)
    except MinitaurModelError:
        raise GaitError(f"{origin}: [gait] missing_leg = {value!r} must be one of {LEG_NAMES} or \"none\"") from None


def _entry_value(entry: Any, name: str, unit: str, origin: str) -> Any:
    if not isinstance(entry, Mapping):
        raise GaitError(f"{origin}: '{name}' = {entry!r} must be an inline table {{value, unit, source}}")
    unknown = sorted(set(entry) - _ENTRY_KEYS)
    if unknown:
        raise GaitError(f"{origin}: '{name}' has unknown key(s) {unknown}; expected {sorted(_ENTRY_KEYS)}")
    absent = sorted({"value", "unit", "source"} - set(entry))
    if absent:
        raise GaitError(f"{origin}: '{name}' is missing {absent}")
    if entry["unit"] != unit:
        raise GaitError(f"{origin}: '{name}' has unit {entry['unit']!r}; this field is in {unit!r}")
    return entry["value"]  # checked in _validated


def _setting_choices(key: str) -> tuple[str, ...]:
    choices, aliases = _SETTINGS[key]
    return (*choices, *aliases)


def _setting_value(entry: Any, name: str, origin: str) -> Any:
    """The value of a setting entry {value, source[, note]} (a word, so no unit)."""
    if not isinstance(entry, Mapping):
        raise GaitError(f"{origin}: '{name}' = {entry!r} must be an inline table {{value, source}}")
    if "unit" in entry:
        raise GaitError(f"{origin}: '{name}' is a setting, not a number: it takes no unit (got {entry['unit']!r})")
    unknown = sorted(set(entry) - (_ENTRY_KEYS - {"unit"}))
    if unknown:
        raise GaitError(f"{origin}: '{name}' has unknown key(s) {unknown}; expected {sorted(_ENTRY_KEYS - {'unit'})}")
    absent = sorted({"value", "source"} - set(entry))
    if absent:
        raise GaitError(f"{origin}: '{name}' is missing {absent}")
    return entry["value"]  # checked in _validated


def _check_setting(value: Any, key: str, origin: str) -> str:
    choices, aliases = _SETTINGS[key]
    canonical = aliases.get(value, value) if isinstance(value, str) else value
    if canonical not in choices:
        raise GaitError(f"{origin}: 'control.{key}' = {value!r} must be one of {_setting_choices(key)}")
    return canonical


def _check_number(value: Any, name: str, kind: str, origin: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise GaitError(f"{origin}: '{name}' = {value!r} must be a number")
    value = float(value)
    if not math.isfinite(value):
        raise GaitError(f"{origin}: '{name}' = {value!r} must be finite")
    if kind == "pos" and not value > 0:
        raise GaitError(f"{origin}: '{name}' = {value!r} must be > 0")
    if kind == "nonneg" and value < 0:
        raise GaitError(f"{origin}: '{name}' = {value!r} must be >= 0 (negative values are unphysical here)")
    if kind == "angle" and abs(value) >= math.pi / 2:
        raise GaitError(f"{origin}: '{name}' = {value!r} rad must lie in (-pi/2, pi/2) (toe below the hip line)")
    return value


def _validated(gait: Gait, origin: str) -> Gait:
    """Type- and range-check every field; returns the gait with floats and frozen mappings."""
    if not isinstance(gait.name, str) or not gait.name:
        raise GaitError(f"{origin}: name = {gait.name!r} must be a non-empty string")
    scalars = {}
    for key, (field_name, _unit, kind) in _CONTROL.items():
        scalars[field_name] = _check_number(getattr(gait, field_name), f"control.{key}", kind, origin)
    for key in _SETTINGS:
        scalars[key] = _check_setting(getattr(gait, key), key, origin)
    mappings = {}
    for key, (field_name, _unit, kind) in _LEG.items():
        values = getattr(gait, field_name)
        if set(values) != set(gait.legs):
            raise GaitError(f"{origin}: '{key}' is given for legs {sorted(values)}; the hopping legs are {gait.legs}")
        mappings[field_name] = FrozenMap({leg: _check_number(values[leg], f"legs.{leg}.{key}", kind, origin) for leg in gait.legs})
    return replace(gait, **scalars, **mappings)


# --- symmetry map to another missing leg -------------------------------------------------------

_FRONT = {"LF": True, "RF": True, "LB": False, "RB": False}
_LEFT = {"LF": True, "LB": True, "RF": False, "RB": False}


def _reflect(leg: str, flip_x: bool, flip_y: bool) -> str:
    front = _FRONT[leg] != flip_x
    left = _LEFT[leg] != flip_y
    return {(True, True): "LF", (False, True): "LB", (True, False): "RF", (False, False): "RB"}[(front, left)]


def symmetry_between(from_missing: str, to_missing: str) -> tuple[bool, bool]:
    """(flip_x, flip_y): the footprint symmetry that sends leg ``from_missing`` to ``to_missing``."""
    a, b = leg_name(from_missing), leg_name(to_missing)
    return _FRONT[a] != _FRONT[b], _LEFT[a] != _LEFT[b]


def leg_roles(missing_leg: str) -> dict[str, str]:
    """The role of each remaining leg relative to the missing one: diagonal, ipsilateral, contralateral."""
    m = leg_name(missing_leg)
    return {
        _reflect(m, True, True): "diagonal",
        _reflect(m, True, False): "ipsilateral",  # same side, other end
        _reflect(m, False, True): "contralateral",  # same end, other side
    }


def map_to_missing_leg(gait: Gait, missing_leg: str | None) -> Gait:
    """The gait carried over to another missing leg by the robot's symmetry (module docstring)."""
    if missing_leg is None:
        if gait.missing_leg is None:
            return gait
        raise GaitError(
            f"gait {gait.name!r} ({gait.source}) is a tripedal gait for a missing {gait.missing_leg}; "
            "it has no table for the intact robot (use 'quadrupedal-fore-aft')"
        )
    try:
        target = leg_name(missing_leg)
    except MinitaurModelError as exc:
        raise GaitError(f"load_gait: missing_leg: {exc}") from None
    if gait.missing_leg is None:
        raise GaitError(
            f"gait {gait.name!r} ({gait.source}) is for the intact quadruped; it has no table for a "
            f"missing {target} (use a tripedal gait)"
        )
    if target == gait.missing_leg:
        return gait
    flip_x, flip_y = symmetry_between(gait.missing_leg, target)
    sign = -1.0 if flip_x else 1.0
    leg_map = {leg: _reflect(leg, flip_x, flip_y) for leg in gait.legs}
    symmetry = {(True, False): "front-back mirror", (False, True): "left-right mirror",
                (True, True): "rotation by pi about the vertical"}[(flip_x, flip_y)]
    new_legs = tuple(leg for leg in LEG_NAMES if leg != target)
    mapped = replace(
        gait,
        missing_leg=target,
        legs=new_legs,
        rest_length_m=FrozenMap({leg_map[k]: v for k, v in gait.rest_length_m.items()}),
        touchdown_angle_rad=FrozenMap({leg_map[k]: sign * v + 0.0 for k, v in gait.touchdown_angle_rad.items()}),
        liftoff_angle_rad=FrozenMap({leg_map[k]: sign * v + 0.0 for k, v in gait.liftoff_angle_rad.items()}),
        source=(
            f"{gait.source} mapped from missing {gait.missing_leg} to missing {target} "
            f"({symmetry}; "
            f"{', '.join(f'{k}->{v}' for k, v in leg_map.items())}; angles {'negated' if flip_x else 'kept'})"
        ),
    )
    return _validated(mapped, origin=mapped.source)
