"""Load and validate the Minitaur parameter file (``parameters.toml``).

The file is the single source of every physical number of the robot; this module only reads it,
checks it, and hands the numbers out under names that carry their units.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

DEFAULT_PARAMETER_FILE = Path(__file__).with_name("parameters.toml")


class MinitaurParameterError(ValueError):
    """A missing, malformed or unphysical entry; the message names the entry and its value."""


@dataclass(frozen=True)
class Quantity:
    """One entry of the parameter file: a value with its unit and provenance."""

    value: float | tuple[float, ...]
    unit: str
    source: str
    estimate: bool = False


@dataclass(frozen=True)
class MinitaurParameters:
    """The numbers the model builder needs, named with their units (SI)."""

    total_mass_kg: float
    gravity_m_s2: float
    resting_limb_length_m: float
    resting_height_m: float
    trunk_box_mass_kg: float
    trunk_box_size_m: tuple[float, float, float]
    side_plate_mass_kg: float
    side_plate_size_m: tuple[float, float, float]
    side_plate_y_m: float
    hip_x_m: float
    hip_y_m: float
    hip_z_m: float
    motors_per_leg: int
    motor_mass_kg: float
    motor_lateral_offset_m: float
    motor_radius_m: float
    motor_length_m: float
    upper_link_length_m: float
    lower_link_length_m: float
    upper_link_mass_kg: float
    lower_link_mass_kg: float
    link_width_m: float
    retracted_angle_rad: float
    retracted_extension_m: float
    quantities: Mapping[str, Quantity]  # every entry of the file, keyed "section.name"
    #: m, fore-aft position of the trunk box's mass centre in the trunk frame (a shifted payload:
    #: the box's geometry, and so the trunk's ground contact, stays centred). Not in the file: 0
    #: there; the model option ``com_offset`` sets it (robots.minitaur.hybrid.with_com_offset).
    trunk_mass_offset_x_m: float = 0.0

    @property
    def min_extension_m(self) -> float:
        """Shortest hip-to-toe length of the 5-bar, l2 - l1."""
        return self.lower_link_length_m - self.upper_link_length_m

    @property
    def max_extension_m(self) -> float:
        """Longest hip-to-toe length of the 5-bar, l2 + l1."""
        return self.lower_link_length_m + self.upper_link_length_m

    @property
    def height_marker_above_hip_m(self) -> float:
        """Height of the paper's measured 'height' point above the hip line.

        Paper footnote: at rest with limb length 0.18 m the height is 0.247 m, so the point sits
        0.247 - 0.18 = 0.067 m above the hips (legs vertical, trunk level).
        """
        return self.resting_height_m - self.resting_limb_length_m

    def component_mass_sum_kg(self) -> float:
        """Sum of all modelled component masses, four legs included."""
        n_legs = 4
        return (
            self.trunk_box_mass_kg
            + 2 * self.side_plate_mass_kg
            + n_legs * self.motors_per_leg * self.motor_mass_kg
            + n_legs * 2 * (self.upper_link_mass_kg + self.lower_link_mass_kg)
        )


# (section, key in file) -> (field name, kind); kind: "pos" > 0, "nonneg" >= 0, "any", "int",
# "vec3pos" three positive numbers, "table" a list kept only in `quantities`.
_FIELDS: dict[tuple[str, str], tuple[str, str]] = {
    ("robot", "total_mass"): ("total_mass_kg", "pos"),
    ("robot", "gravity"): ("gravity_m_s2", "pos"),
    ("robot", "resting_limb_length"): ("resting_limb_length_m", "pos"),
    ("robot", "resting_height"): ("resting_height_m", "pos"),
    ("trunk", "box_mass"): ("trunk_box_mass_kg", "pos"),
    ("trunk", "box_size"): ("trunk_box_size_m", "vec3pos"),
    ("trunk", "side_plate_mass"): ("side_plate_mass_kg", "nonneg"),
    ("trunk", "side_plate_size"): ("side_plate_size_m", "vec3pos"),
    ("trunk", "side_plate_y"): ("side_plate_y_m", "nonneg"),
    ("hip", "x"): ("hip_x_m", "pos"),
    ("hip", "y"): ("hip_y_m", "pos"),
    ("hip", "z"): ("hip_z_m", "any"),
    ("motor", "count_per_leg"): ("motors_per_leg", "int"),
    ("motor", "mass"): ("motor_mass_kg", "nonneg"),
    ("motor", "lateral_offset"): ("motor_lateral_offset_m", "nonneg"),
    ("motor", "radius"): ("motor_radius_m", "pos"),
    ("motor", "length"): ("motor_length_m", "pos"),
    ("leg", "upper_link_length"): ("upper_link_length_m", "pos"),
    ("leg", "lower_link_length"): ("lower_link_length_m", "pos"),
    ("leg", "upper_link_mass"): ("upper_link_mass_kg", "nonneg"),
    ("leg", "lower_link_mass"): ("lower_link_mass_kg", "nonneg"),
    ("leg", "link_width"): ("link_width_m", "pos"),
    ("leg", "retracted_angle"): ("retracted_angle_rad", "any"),
    ("leg", "retracted_extension"): ("retracted_extension_m", "pos"),
}


def load_parameters(path: str | Path | None = None) -> MinitaurParameters:
    """Read, validate and return the Minitaur parameters (default: the shipped file)."""
    path = Path(path) if path is not None else DEFAULT_PARAMETER_FILE
    with open(path, "rb") as stream:
        document = tomllib.load(stream)
    return parameters_from_mapping(document, origin=str(path))


def parameters_from_mapping(document: Mapping[str, Any], origin: str = "<mapping>") -> MinitaurParameters:
    """Validate a parsed parameter document (same layout as ``parameters.toml``)."""
    quantities = _read_quantities(document, origin)
    values: dict[str, Any] = {}
    for (section, key), (field_name, kind) in _FIELDS.items():
        name = f"{section}.{key}"
        if name not in quantities:
            raise MinitaurParameterError(f"{origin}: missing parameter '{name}'")
        values[field_name] = _checked_value(name, quantities[name].value, kind)
    params = MinitaurParameters(quantities=quantities, **values)
    _check_consistency(params)
    return params


def _read_quantities(document: Mapping[str, Any], origin: str) -> dict[str, Quantity]:
    quantities: dict[str, Quantity] = {}
    for section, table in document.items():
        if not isinstance(table, Mapping):
            raise MinitaurParameterError(f"{origin}: top-level entry '{section}' = {table!r} is not a table")
        for key, entry in table.items():
            name = f"{section}.{key}"
            if not isinstance(entry, Mapping) or not {"value", "unit", "source"} <= set(entry):
                raise MinitaurParameterError(
                    f"{origin}: parameter '{name}' = {entry!r} must be a table with value, unit and source"
                )
            unknown = set(entry) - {"value", "unit", "source", "estimate"}
            if unknown:
                raise MinitaurParameterError(f"{origin}: parameter '{name}' has unknown keys {sorted(unknown)}")
            value = entry["value"]
            value = tuple(float(x) for x in value) if isinstance(value, list) else value
            quantities[name] = Quantity(value, str(entry["unit"]), str(entry["source"]), bool(entry.get("estimate", False)))
    return quantities


def _checked_value(name: str, value: Any, kind: str) -> Any:
    if kind == "vec3pos":
        if not (isinstance(value, tuple) and len(value) == 3 and all(math.isfinite(x) and x > 0 for x in value)):
            raise MinitaurParameterError(f"parameter '{name}' = {value!r} must be three positive numbers")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise MinitaurParameterError(f"parameter '{name}' = {value!r} must be a finite number")
    if kind == "int":
        if int(value) != value or value < 1:
            raise MinitaurParameterError(f"parameter '{name}' = {value!r} must be a positive integer")
        return int(value)
    if kind == "pos" and not value > 0:
        raise MinitaurParameterError(f"parameter '{name}' = {value!r} must be > 0")
    if kind == "nonneg" and not value >= 0:
        raise MinitaurParameterError(f"parameter '{name}' = {value!r} must be >= 0")
    return float(value)


def _check_consistency(p: MinitaurParameters) -> None:
    # The model must weigh what the paper measured; a silent mismatch would shift every force.
    mass_sum = p.component_mass_sum_kg()
    if abs(mass_sum - p.total_mass_kg) > 1e-9 * p.total_mass_kg:
        raise MinitaurParameterError(
            f"component masses sum to {mass_sum!r} kg but 'robot.total_mass' = {p.total_mass_kg!r} kg"
        )
    if p.lower_link_length_m <= p.upper_link_length_m:
        raise MinitaurParameterError(
            f"'leg.lower_link_length' = {p.lower_link_length_m!r} m must exceed "
            f"'leg.upper_link_length' = {p.upper_link_length_m!r} m for the 5-bar to close"
        )
    for name, r in (("leg.retracted_extension", p.retracted_extension_m), ("robot.resting_limb_length", p.resting_limb_length_m)):
        if not p.min_extension_m < r < p.max_extension_m:
            raise MinitaurParameterError(
                f"'{name}' = {r!r} m is outside the 5-bar's reach ({p.min_extension_m}, {p.max_extension_m}) m"
            )
