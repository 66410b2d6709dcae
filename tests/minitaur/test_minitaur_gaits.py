"""Gait data files: the paper's tables, validation, and the symmetry map to other missing legs."""
import math
import re
import shutil
import tomllib

import pytest

from robots.minitaur import gaits as gm
from robots.minitaur.gaits import GAIT_NAMES, GaitError, gait_path, load_gait


def test_tripedal_vertical_is_the_papers_table():
    g = load_gait("tripedal-vertical")
    assert g.name == "tripedal-vertical" and g.missing_leg == "RF" and g.legs == ("LF", "LB", "RB")
    assert (g.robot_mass_kg, g.software_damping, g.software_spring) == (6.173, 0.25, 1500.0)
    assert dict(g.rest_length_m) == {"LF": 0.17, "LB": 0.138, "RB": 0.18}
    assert dict(g.touchdown_angle_rad) == {"LF": 0.0, "LB": -0.15, "RB": 0.2}
    assert g.liftoff_angle_rad == g.touchdown_angle_rad  # one angle in the vertical table
    assert 5.5 <= g.kst <= 7.5
    assert g.omega_ss == pytest.approx(math.sqrt(1500.0 / 6.173))
    assert g.source.endswith("tripedal-vertical.toml")


def test_tripedal_fore_aft_is_the_papers_table():
    g = load_gait("tripedal-fore-aft")
    assert g.missing_leg == "RF" and g.software_spring == 1300.0 and g.software_damping == 0.25
    assert dict(g.rest_length_m) == {"LF": 0.18, "LB": 0.145, "RB": 0.18}
    assert dict(g.liftoff_angle_rad) == {"LF": -0.15, "LB": -0.1, "RB": 0.15}
    assert dict(g.touchdown_angle_rad) == {"LF": -0.1, "LB": -0.05, "RB": 0.1}
    assert 5.5 <= g.kst <= 7.5


def test_quadrupedal_fore_aft_is_the_papers_table():
    g = load_gait("quadrupedal-fore-aft")
    assert g.missing_leg is None and g.legs == ("LF", "LB", "RF", "RB")
    assert (g.robot_mass_kg, g.software_damping, g.software_spring) == (6.173, 0.25, 800.0)
    assert set(g.rest_length_m.values()) == {0.18}
    assert set(g.touchdown_angle_rad.values()) == {-0.05} and g.liftoff_angle_rad == g.touchdown_angle_rad


SETTINGS = ("angle_sign", "angle_frame")


def test_every_entry_has_unit_and_source():
    for name in GAIT_NAMES:
        with open(gm.gait_path(name), "rb") as stream:
            doc = tomllib.load(stream)
        numbers = [e for k, e in doc["control"].items() if k not in SETTINGS]
        entries = numbers + [e for leg in doc["legs"].values() for e in leg.values()]
        assert entries and all(e["unit"] and len(e["source"]) > 10 for e in entries), name
        assert "our default" in doc["control"]["kst"]["source"]
        # the two settings are words with a source (citing docs/sdk_conventions.md), no unit
        for key in SETTINGS:
            entry = doc["control"][key]
            assert "unit" not in entry and "docs/sdk_conventions.md" in entry["source"], (name, key)


def test_shipped_gaits_state_todays_angle_convention():
    """Every shipped file says it explicitly: + = toe forward, relative to the trunk."""
    for name in GAIT_NAMES:
        g = load_gait(name)
        assert (g.angle_sign, g.angle_frame) == ("toe-forward", "trunk"), name
        assert g.as_dict()["angle_sign"] == "toe-forward" and g.as_dict()["angle_frame"] == "trunk"
        for missing in ((None,) if g.missing_leg is None else ("LF", "LB", "RB")):
            h = load_gait(name, missing)  # the symmetry map keeps the settings
            assert (h.angle_sign, h.angle_frame) == ("toe-forward", "trunk")
    # the dataclass defaults are the same convention
    assert {f.name: f.default for f in gm.fields(gm.Gait) if f.name in SETTINGS} == {
        "angle_sign": "toe-forward", "angle_frame": "trunk"}


@pytest.mark.parametrize("key, value, expected", [
    ("angle_sign", "toe-forward", "toe-forward"),
    ("angle_sign", "toe-aft", "toe-aft"),
    ("angle_sign", "sdk", "toe-aft"),   # alias: the sense of the SDK's ANGLE coordinate
    ("angle_frame", "trunk", "trunk"),
    ("angle_frame", "absolute", "absolute"),
])
def test_angle_settings_parse(tmp_path, key, value, expected):
    path = _copy(tmp_path)
    text = path.read_text()
    old = f'{key} = {{ value = "{"toe-forward" if key == "angle_sign" else "trunk"}"'
    assert old in text
    path.write_text(text.replace(old, f'{key} = {{ value = "{value}"', 1))
    g = load_gait(path)
    assert getattr(g, key) == expected
    other = "angle_frame" if key == "angle_sign" else "angle_sign"
    assert getattr(g, other) == getattr(load_gait("tripedal-vertical"), other)
    # numbers are untouched: the settings are read by the controller, not applied to the table
    assert g.touchdown_angle_rad == load_gait("tripedal-vertical").touchdown_angle_rad
    # and kept by the symmetry map (which negates the numbers under a front-back mirror, in any sense)
    assert getattr(load_gait(path, "RB"), key) == expected


@pytest.mark.parametrize("key, old, new, message", [
    ("angle_sign", '"toe-forward"', '"forward"', r"control\.angle_sign' = 'forward' must be one of \('toe-forward', 'toe-aft', 'sdk'\)"),
    ("angle_sign", '"toe-forward"', '"Toe-Forward"', r"control\.angle_sign' = 'Toe-Forward'"),
    ("angle_sign", '"toe-forward"', "1.0", r"control\.angle_sign' = 1\.0 must be one of"),
    ("angle_frame", '"trunk"', '"world"', r"control\.angle_frame' = 'world' must be one of \('trunk', 'absolute'\)"),
    ("angle_frame", '"trunk"', '"sdk"', r"control\.angle_frame' = 'sdk'"),
])
def test_bad_angle_settings_name_key_value_and_file(tmp_path, key, old, new, message):
    path = _copy(tmp_path)
    text = path.read_text()
    old_entry = f"{key} = {{ value = {old}"
    assert old_entry in text
    path.write_text(text.replace(old_entry, f"{key} = {{ value = {new}", 1))
    with pytest.raises(GaitError, match=message) as info:
        load_gait(path)
    assert str(path) in str(info.value)


def test_angle_setting_entries_are_checked_like_the_others(tmp_path):
    def edited(edit):
        path = _copy(tmp_path)
        lines = path.read_text().splitlines()
        path.write_text("\n".join(edit(lines)))
        return path
    # missing: named, with the choices
    path = edited(lambda lines: [ln for ln in lines if not ln.startswith("angle_frame =")])
    with pytest.raises(GaitError, match=r"missing value.*angle_frame.*one of \('trunk', 'absolute'\)"):
        load_gait(path)
    path = edited(lambda lines: [ln for ln in lines if not ln.startswith("angle_sign =")])
    with pytest.raises(GaitError, match=r"missing value.*angle_sign"):
        load_gait(path)
    # a misspelt key is unknown
    path = edited(lambda lines: [ln.replace("angle_sign =", "angle_sing =") for ln in lines])
    with pytest.raises(GaitError, match=r"unknown key.*angle_sing"):
        load_gait(path)
    # a bare word instead of an entry, a unit on a word, no source, an unknown entry key
    for old, new, message in [
        ('angle_frame = { value = "trunk",', 'angle_frame = { value = "trunk", unit = "rad",', "takes no unit"),
        ('angle_frame = { value = "trunk", source =', 'angle_frame = { value = "trunk", origin =', r"unknown key.*origin"),
    ]:
        path = _copy(tmp_path)
        text = path.read_text()
        assert old in text, old
        path.write_text(text.replace(old, new, 1))
        with pytest.raises(GaitError, match=message) as info:
            load_gait(path)
        assert "control.angle_" in str(info.value)
    # a bare word instead of an entry
    path = edited(lambda lines: ['angle_sign = "toe-forward"' if ln.startswith("angle_sign =") else ln for ln in lines])
    with pytest.raises(GaitError, match=r"control\.angle_sign' = 'toe-forward' must be an inline table \{value, source\}"):
        load_gait(path)
    path = _copy(tmp_path)
    text = path.read_text()
    start = text.index('angle_frame = { value = "trunk", source = ')
    end = text.index("\n", start)
    path.write_text(text[:start] + 'angle_frame = { value = "trunk" }' + text[end:])
    with pytest.raises(GaitError, match=r"control\.angle_frame' is missing \['source'\]"):
        load_gait(path)


def test_angle_setting_overrides_are_validated():
    g = load_gait("tripedal-vertical")
    h = g.with_overrides(angle_sign="sdk", angle_frame="absolute")
    assert (h.angle_sign, h.angle_frame) == ("toe-aft", "absolute") and h != g
    assert (g.angle_sign, g.angle_frame) == ("toe-forward", "trunk")
    with pytest.raises(GaitError, match=r"angle_frame' = 'vertical'"):
        g.with_overrides(angle_frame="vertical")
    with pytest.raises(GaitError, match=r"angle_sign' = None"):
        g.with_overrides(angle_sign=None)


def _copy(tmp_path, name="tripedal-vertical"):
    dst = tmp_path / f"{name}.toml"
    shutil.copy(gm.gait_path(name), dst)
    return dst


@pytest.mark.parametrize(
    "old, new, message",
    [
        ("software_spring = {", "sofware_spring = {", "unknown key.*sofware_spring"),
        ("[legs.LB]\nrest_length", "[legs.LB]\nrest_lenght", "rest_lenght"),
        ('unit = "N/m"', 'unit = "N/mm"', "N/mm"),
        ("value = 1500.0", 'value = "nan"', "must be a number"),
        ("value = 1500.0", "value = nan", "software_spring.*finite"),
        ("value = 0.25", "value = -0.25", "software_damping.*>= 0"),
        ("value = 0.138", "value = -0.138", "legs.LB.rest_length.*> 0"),
        ('missing_leg = "RF"', 'missing_leg = "XX"', "missing_leg"),
        ("[legs.RB]", "[legs.RF]", "RF.*missing leg"),
        ("\n[gait]\n", "\n[gaits]\n", "unknown top-level"),
    ],
)
def test_bad_files_name_the_entry_and_the_file(tmp_path, old, new, message):
    path = _copy(tmp_path)
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(GaitError, match=message) as info:
        load_gait(str(path))
    assert str(path) in str(info.value)


def test_missing_values_are_named(tmp_path):
    path = _copy(tmp_path)
    lines = [ln for ln in path.read_text().splitlines() if not ln.startswith("kst =")]
    path.write_text("\n".join(lines))
    with pytest.raises(GaitError, match=r"missing value.*kst"):
        load_gait(path)
    path = _copy(tmp_path)
    text = path.read_text()
    path.write_text(text[: text.index("[legs.RB]")])
    with pytest.raises(GaitError, match=r"missing \[legs.<LEG>\].*RB"):
        load_gait(path)


def test_unknown_gait_name():
    with pytest.raises(GaitError, match="unknown gait"):
        load_gait("tripedal-sideways")
    with pytest.raises(GaitError, match="does not exist"):
        load_gait("/nonexistent/gait.toml")


def test_overrides_are_validated_and_partial():
    g = load_gait("tripedal-vertical")
    h = g.with_overrides(kst=7.5, rest_length_m={"LB": 0.14})
    assert h.kst == 7.5 and dict(h.rest_length_m) == {"LF": 0.17, "LB": 0.14, "RB": 0.18}
    assert g.kst == 6.5 and g.rest_length_m["LB"] == 0.138  # frozen original
    assert "overrides" in h.source and hash(h) != hash(g)
    with pytest.raises(GaitError, match="kst.*finite"):
        g.with_overrides(kst=float("nan"))
    with pytest.raises(GaitError, match="kst.*>= 0"):
        g.with_overrides(kst=-1.0)
    with pytest.raises(GaitError, match="unknown override.*kts"):
        g.with_overrides(kts=6.0)
    with pytest.raises(GaitError, match="RF.*does not hop"):
        g.with_overrides(rest_length_m={"RF": 0.18})


def test_symmetry_map_keeps_roles_and_flips_angles_front_back():
    g = load_gait("tripedal-fore-aft")
    roles_rf = gm.leg_roles("RF")
    assert roles_rf == {"LB": "diagonal", "RB": "ipsilateral", "LF": "contralateral"}
    for missing in ("LF", "LB", "RB", "FR"):
        h = load_gait("tripedal-fore-aft", missing)
        target = gm.leg_name(missing)
        assert h.missing_leg == target and target not in h.legs and len(h.legs) == 3
        flip_x, _ = gm.symmetry_between("RF", target)
        sign = -1.0 if flip_x else 1.0
        by_role = {role: leg for leg, role in gm.leg_roles(target).items()}
        for leg, role in roles_rf.items():
            assert h.rest_length_m[by_role[role]] == g.rest_length_m[leg]
            assert h.touchdown_angle_rad[by_role[role]] == sign * g.touchdown_angle_rad[leg]
            assert h.liftoff_angle_rad[by_role[role]] == sign * g.liftoff_angle_rad[leg]
    # the diagonal leg always gets the reduced rest length
    for missing in ("LF", "LB", "RF", "RB"):
        h = load_gait("tripedal-vertical", missing)
        diagonal = next(leg for leg, role in gm.leg_roles(missing).items() if role == "diagonal")
        assert h.rest_length_m[diagonal] == 0.138


def test_missing_leg_requests_that_make_no_sense():
    with pytest.raises(GaitError, match="intact quadruped"):
        load_gait("quadrupedal-fore-aft", "RF")
    with pytest.raises(GaitError, match="tripedal gait"):
        load_gait("tripedal-vertical", None)
    with pytest.raises(GaitError, match="unknown leg"):
        load_gait("tripedal-vertical", "middle")
    assert load_gait("quadrupedal-fore-aft", None).missing_leg is None


# -- the [model] table: a gait file that rebuilds a model (tripedal optimize's DIR/gait.toml) -----

def test_a_written_gait_file_rebuilds_the_model_with_every_parameter_and_the_ground(tmp_path):
    """``Model.gait_file`` at changed values (a gain, a rest length, an angle, the friction and an
    SDK gain): loading the file with no other option gives back the calibration, the ground and
    every parameter exactly, as the model's defaults."""
    from robots.registry import get_model

    model = get_model("minitaur", gait="tripedal-vertical", calibration="template", contact="pinned")
    values = {**model.resolve({}), "kst": 5.613019114, "rest_length_LB": 0.1425, "touchdown_angle_RB": 0.21,
              "friction": 0.7, "angle_p_gain": 2.5}
    path = tmp_path / "gait.toml"
    path.write_text(model.gait_file(values, 'tripedal optimize "test"', "an optimum \\ with quotes \""))
    rebuilt = get_model("minitaur", gait=str(path))
    assert rebuilt.options["calibration"] == "template" and rebuilt.options["contact"] == "pinned"
    assert rebuilt.resolve({}) == values
    # an option given still wins over the file's
    assert get_model("minitaur", gait=str(path), contact="coulomb").options["contact"] == "coulomb"


def test_model_settings_name_the_builders_choices():
    from robots.minitaur.controller import CALIBRATIONS
    from robots.minitaur.gaits import _MODEL_SETTINGS
    from robots.minitaur.robot import CONTACT_MODELS

    assert set(_MODEL_SETTINGS["calibration"]) == set(CALIBRATIONS)
    assert set(_MODEL_SETTINGS["contact"]) == set(CONTACT_MODELS)


@pytest.mark.parametrize("model_table, needle", [
    ('contact = { value = "sand", source = "x" }', "'model.contact' = 'sand' must be one of"),
    ('calibration = { value = "volts", source = "x" }', "'model.calibration' = 'volts'"),
    ('ground = { value = "pinned", source = "x" }', "unknown key(s) ['ground'] in [model]"),
    ('[model.parameters]\nkst = { value = 5.0, unit = "m/s^2", source = "x" }', "belongs in [control]"),
    ('[model.parameters]\nfriction = { value = "high", unit = "1", source = "x" }', "must be a number"),
    ('[model.parameters]\nfriction = { value = 0.7, source = "x" }', "must be an inline table {value, unit, source}"),
])
def test_a_bad_model_table_is_a_gait_error_naming_the_entry(tmp_path, model_table, needle):
    text = gait_path("tripedal-vertical").read_text() + "\n[model]\n" + model_table + "\n"
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(GaitError, match=re.escape(needle)):
        load_gait(path)


@pytest.mark.parametrize("entry, needle", [
    ('stiffness = { value = 1.0, unit = "1", source = "x" }', "'model.parameters.stiffness' is not a parameter"),
    ('friction = { value = 0.7, unit = "N", source = "x" }', "'model.parameters.friction' has unit 'N'"),
])
def test_a_model_parameter_the_model_lacks_or_in_another_unit_is_refused_when_built(tmp_path, entry, needle):
    from robots.minitaur.robot import parameter_table

    text = gait_path("tripedal-vertical").read_text() + "\n[model.parameters]\n" + entry + "\n"
    path = tmp_path / "bad.toml"
    path.write_text(text)
    gait = load_gait(path)
    with pytest.raises(GaitError, match=re.escape(needle)):
        parameter_table(gait, gait.legs, "pinned")
