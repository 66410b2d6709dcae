"""Gait data files: the paper's tables, validation, and the symmetry map to other missing legs."""
import math
import shutil
import tomllib

import pytest

from robots.minitaur import gaits as gm
from robots.minitaur.gaits import GAIT_NAMES, GaitError, load_gait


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


def test_every_entry_has_unit_and_source():
    for name in GAIT_NAMES:
        with open(gm.gait_path(name), "rb") as stream:
            doc = tomllib.load(stream)
        entries = list(doc["control"].values()) + [e for leg in doc["legs"].values() for e in leg.values()]
        assert entries and all(e["unit"] and len(e["source"]) > 10 for e in entries), name
        assert "our default" in doc["control"]["kst"]["source"]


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
