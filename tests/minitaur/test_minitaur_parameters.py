"""The parameter file: complete, sourced, and consistent with the paper's mass."""
import copy
import tomllib

import pytest

from robots.minitaur.parameters import (
    DEFAULT_PARAMETER_FILE,
    MinitaurParameterError,
    load_parameters,
    parameters_from_mapping,
)


@pytest.fixture(scope="module")
def document():
    with open(DEFAULT_PARAMETER_FILE, "rb") as stream:
        return tomllib.load(stream)


def test_every_entry_has_value_unit_and_source(document):
    params = load_parameters()
    assert len(params.quantities) == sum(len(table) for table in document.values())
    for name, quantity in params.quantities.items():
        assert quantity.unit, name
        assert len(quantity.source) > 5, name


def test_total_mass_is_the_papers_and_components_add_up():
    params = load_parameters()
    assert params.total_mass_kg == 6.173
    assert params.component_mass_sum_kg() == pytest.approx(6.173, abs=1e-12)


def test_estimated_sizes_are_marked_as_estimates():
    quantities = load_parameters().quantities
    for name in ("trunk.box_mass", "trunk.side_plate_size", "motor.radius", "motor.length", "leg.link_width"):
        assert quantities[name].estimate, name
    assert not quantities["robot.total_mass"].estimate


def test_derived_geometry():
    params = load_parameters()
    assert params.min_extension_m == pytest.approx(0.1)
    assert params.max_extension_m == pytest.approx(0.3)
    assert params.height_marker_above_hip_m == pytest.approx(0.067)


def test_mass_mismatch_is_refused_with_the_numbers(document):
    bad = copy.deepcopy(document)
    bad["trunk"]["box_mass"]["value"] = 3.0
    with pytest.raises(MinitaurParameterError, match="robot.total_mass"):
        parameters_from_mapping(bad)


@pytest.mark.parametrize(
    "section, key, value, message",
    [
        ("leg", "upper_link_length", -0.1, "leg.upper_link_length"),
        ("motor", "mass", float("nan"), "motor.mass"),
        ("trunk", "box_size", [0.3, 0.1], "trunk.box_size"),
        ("leg", "retracted_extension", 0.05, "leg.retracted_extension"),
    ],
)
def test_bad_values_name_the_parameter(document, section, key, value, message):
    bad = copy.deepcopy(document)
    bad[section][key]["value"] = value
    with pytest.raises(MinitaurParameterError, match=message):
        parameters_from_mapping(bad)


def test_missing_source_is_refused(document):
    bad = copy.deepcopy(document)
    del bad["hip"]["x"]["source"]
    with pytest.raises(MinitaurParameterError, match="hip.x"):
        parameters_from_mapping(bad)
