"""``cubecorr simulate``: the JSON contract of issue 6, the text view and bad input (exit 2)."""

from __future__ import annotations

import json

import pytest

import ground.cli as cli

from scenarios import SHORT_J2J6_MISSION

SHORT = SHORT_J2J6_MISSION


@pytest.fixture
def short_scenario(tmp_path):
    path = tmp_path / "short.toml"
    path.write_text(SHORT)
    return path


def run_cli(capsys, *argv):
    code = cli.main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_json_has_the_keys_of_issue_6(capsys, short_scenario):
    code, out, err = run_cli(capsys, "simulate", str(short_scenario), "--controller",
                             "feedback", "--seed", "7", "--alpha", "2", "--json")
    assert code == 0, err
    doc = json.loads(out)
    for key in ("miss_distance_m", "min_distance_to_orbit_m", "final_mean_element_errors",
                "dv_used_mps", "dv_planned_mps", "propellant_kg", "final_r_eci_m", "seed"):
        assert key in doc, key
    assert doc["seed"] == 7 and doc["controller"] == "feedback" and doc["alpha_deg"] == 2.0
    assert len(doc["final_r_eci_m"]) == 3
    assert set(doc["final_mean_element_errors"]) >= {"a_m", "ex", "ey", "i_rad", "raan_rad",
                                                     "u_rad"}
    assert doc["dv_used_mps"] > 0.0 and doc["propellant_kg"] > 0.0
    assert doc["min_distance_to_orbit_m"] <= doc["final_distance_to_orbit_m"]
    # The same seed gives the same result.
    code, out2, _ = run_cli(capsys, "simulate", str(short_scenario), "--controller",
                            "feedback", "--seed", "7", "--alpha", "2", "--json")
    doc2 = json.loads(out2)
    doc.pop("wall_s")
    doc2.pop("wall_s")
    assert doc == doc2


def test_text_output(capsys, short_scenario):
    code, out, _ = run_cli(capsys, "simulate", str(short_scenario), "--controller",
                           "open-loop")
    assert code == 0
    assert "miss distance to the slot" in out and "dv used / planned" in out


@pytest.mark.parametrize(
    ("args", "toml", "fragment"),
    [
        ((), "[initial]\nbogus = 1\n", "unknown key"),
        ((), "[window]\ndays = -3.0\n", "window.days"),
        (("--alpha", "-1"), SHORT, "--alpha"),
        (("--alpha", "nan"), SHORT, "--alpha"),
        (("--alpha", "inf"), SHORT, "--alpha"),
        (("--controller", "pid"), SHORT, "--controller"),
        (("--seed", "-4"), SHORT, "--seed"),
    ],
)
def test_bad_input_exits_2_with_one_line(capsys, tmp_path, args, toml, fragment):
    path = tmp_path / "s.toml"
    path.write_text(toml)
    code, out, err = run_cli(capsys, "simulate", str(path), *args, "--json")
    assert code == 2
    assert out == ""
    assert err.count("\n") == 1, err
    assert fragment in err


def test_missing_scenario_file_exits_2(capsys, tmp_path):
    code, out, err = run_cli(capsys, "simulate", str(tmp_path / "nope.toml"), "--json")
    assert code == 2 and out == "" and "cannot read scenario file" in err
