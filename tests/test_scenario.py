"""Scenario files: defaults, SI conversion, and bad files that must name the key."""

import math
import re
import tomllib
from pathlib import Path

import pytest

from flight import constants
from ground.planning import config_from_scenario
from ground.scenario import (
    DEFAULT_SCENARIO,
    ScenarioError,
    load_scenario,
    scenario_from_dict,
)
from ground.schema import SCHEMA

DOCS = Path(__file__).resolve().parents[1] / "docs" / "scenario.md"


def default_doc():
    return tomllib.loads(DEFAULT_SCENARIO.read_text())


def test_default_scenario_is_the_papers_setting():
    s = load_scenario()
    assert s.initial.elements.a == pytest.approx(constants.R_EARTH + 747e3)
    assert s.target.elements.a == pytest.approx(constants.R_EARTH + 750e3)
    assert math.degrees(s.target.elements.raan - s.initial.elements.raan) == pytest.approx(0.5)
    assert math.degrees(s.target.elements.u - s.initial.elements.u) == pytest.approx(60.0)
    assert s.window_s == 30 * 86400.0
    assert s.thruster.thrust_n == pytest.approx(0.05)
    assert s.spacecraft.mass_kg == 12.0
    e = math.hypot(s.initial.elements.ex, s.initial.elements.ey)
    assert e == pytest.approx(0.001)
    assert s.epoch.isoformat() == "2027-03-01T00:00:00+00:00"


def test_a_km_is_accepted_instead_of_altitude():
    doc = default_doc()
    del doc["initial"]["altitude_km"]
    doc["initial"]["a_km"] = 7100.0
    assert scenario_from_dict(doc).initial.elements.a == 7.1e6


@pytest.mark.parametrize(
    ("section", "key", "value", "fragment"),
    [
        ("spacecraft", "mass_kg", -1.0, "spacecraft.mass_kg must be in (0, 1000] kg"),
        ("spacecraft", "mass_kg", "heavy", "spacecraft.mass_kg must be a number"),
        ("spacecraft", "speed", 1.0, "unknown key spacecraft.speed"),
        ("thruster", "mode", "warp", "thruster.mode must be one of"),
        ("initial", "e", 1.0, "initial.e must be in [0, 1)"),
        ("initial", "e", float("nan"), "initial.e must be in"),
        ("initial", "i_deg", 181.0, "initial.i_deg"),
        ("environment", "srp", "yes", "environment.srp must be true or false"),
        ("window", "days", 0.0, "window.days must be in (0, 365]"),
        ("run", "seed", 1.5, "run.seed must be an integer"),
    ],
)
def test_bad_values_name_the_key_and_range(section, key, value, fragment):
    doc = default_doc()
    doc[section][key] = value
    with pytest.raises(ScenarioError) as err:
        scenario_from_dict(doc)
    assert fragment in str(err.value)
    assert isinstance(err.value, ValueError)


def test_planner_arcs_choose_the_oblique_plan_and_need_finite_burns():
    doc = default_doc()
    assert scenario_from_dict(doc).arcs == "separate"
    assert not config_from_scenario(scenario_from_dict(doc)).oblique_arcs
    doc["planner"] = {"arcs": "oblique"}
    assert config_from_scenario(scenario_from_dict(doc)).oblique_arcs
    doc["planner"] = {"arcs": "diagonal"}
    with pytest.raises(ScenarioError, match=r"planner\.arcs must be one of 'separate', 'oblique'"):
        scenario_from_dict(doc)
    doc["planner"] = {"arcs": "oblique"}
    doc.setdefault("thruster", {})["mode"] = "impulsive"
    with pytest.raises(ScenarioError, match=r"planner\.arcs = 'oblique' needs thruster\.mode"):
        scenario_from_dict(doc)


def test_planner_arc_half_angle_reaches_the_planner_and_is_bounded():
    doc = default_doc()
    assert config_from_scenario(scenario_from_dict(doc)).arc_half_angle_rad == math.radians(7.5)
    doc["planner"] = {"arc_half_angle_deg": 15.0}
    assert config_from_scenario(scenario_from_dict(doc)).arc_half_angle_rad == math.radians(15.0)
    for bad in (0.0, 15.5, float("nan"), "7.5"):
        doc["planner"] = {"arc_half_angle_deg": bad}
        with pytest.raises(ScenarioError, match=r"planner\.arc_half_angle_deg"):
            scenario_from_dict(doc)


def test_unknown_section_is_rejected():
    doc = default_doc()
    doc["propulsion"] = {"thrust_mN": 1.0}
    with pytest.raises(ScenarioError, match=r"unknown section \[propulsion\]"):
        scenario_from_dict(doc)


def test_perigee_inside_the_earth_is_rejected():
    doc = default_doc()
    doc["initial"]["e"] = 0.3
    with pytest.raises(ScenarioError, match="initial: perigee"):
        scenario_from_dict(doc)


def test_both_altitude_and_a_km_is_rejected():
    doc = default_doc()
    doc["target"]["a_km"] = 7100.0
    with pytest.raises(ScenarioError, match="altitude_km or a_km, not both"):
        scenario_from_dict(doc)


def test_zero_thrust_is_valid_until_burns_are_planned():
    doc = default_doc()
    doc["thruster"]["thrust_mN"] = 0.0
    s = scenario_from_dict(doc)
    with pytest.raises(ScenarioError, match=r"thruster.thrust_mN must be > 0 when burns"):
        s.require_thrust()


def test_malformed_files(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[initial\naltitude_km = 1")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(bad)
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(tmp_path / "missing.toml")
    epoch = tmp_path / "epoch.toml"
    epoch.write_text('[initial]\nepoch = "yesterday"\n')
    with pytest.raises(ScenarioError, match=r"initial\.epoch must be ISO 8601"):
        load_scenario(epoch)


def test_docs_list_every_key():
    text = DOCS.read_text()
    for section, keys in SCHEMA.items():
        assert f"[{section}]" in text, section
        for name in keys:
            assert f"`{name}`" in text, f"{section}.{name} undocumented"


def test_hostile_files_are_clear_errors(tmp_path):
    huge = tmp_path / "huge.toml"
    huge.write_text("[spacecraft]\nmass_kg = 1" + "0" * 400 + "\n")
    with pytest.raises(ScenarioError, match=r"spacecraft\.mass_kg must be in"):
        load_scenario(huge)
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\xff\xfe[initial]\x00\x81")
    with pytest.raises(ScenarioError, match="not a UTF-8 text file"):
        load_scenario(binary)
    for text in ("9999-12-31T23:00:00-05:00", "0001-01-01T00:00:00+05:00",
                 "2200-01-01T00:00:00Z"):
        far = tmp_path / "far.toml"
        far.write_text(f'[initial]\nepoch = "{text}"\n')
        with pytest.raises(ScenarioError, match=r"initial\.epoch"):
            load_scenario(far)


def _doc_default(key) -> str:
    d = key.default
    if d is None:
        return "—"
    if isinstance(d, bool):
        return "true" if d else "false"
    return repr(d) if isinstance(d, str) else f"{d:g}"


def test_docs_give_every_key_its_unit_default_and_range():
    """Each key's row in its own section of docs/scenario.md has the schema's unit, default and
    allowed range (the range may be followed by a cross-key condition) and a meaning, so the page
    cannot drift from the validation."""
    text = DOCS.read_text()
    sections = dict(zip(re.findall(r"^## \[(\w+)\]$", text, re.MULTILINE),
                        re.split(r"^## \[\w+\]$", text, flags=re.MULTILINE)[1:], strict=True))
    assert set(sections) == set(SCHEMA)
    for section, keys in SCHEMA.items():
        for name, key in keys.items():
            row = re.compile(rf"^\| `{name}` \| {re.escape(key.unit or '–')} \| "
                             rf"{re.escape(_doc_default(key))} \| {re.escape(key.range_text())}"
                             r"[^|]* \| [^|]+ \|$", re.MULTILINE)
            assert row.search(sections[section]), (
                f"{section}.{name}: expected | `{name}` | {key.unit or '–'} | "
                f"{_doc_default(key)} | {key.range_text()} | meaning |")
