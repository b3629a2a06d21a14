"""``cubecorr plan``: the JSON contract, the text view and bad input (exit 2, one line)."""

import json

import pytest

import ground.cli as cli
from ground.scenario import DEFAULT_SCENARIO


def run_cli(capsys, *argv):
    code = cli.main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_json_has_the_keys_of_issue_4(capsys):
    code, out, err = run_cli(capsys, "plan", str(DEFAULT_SCENARIO), "--json")
    assert code == 0 and err == ""
    doc = json.loads(out)
    for key in ("burns", "total_dv_mps", "baseline_dv_mps", "transfer", "residuals"):
        assert key in doc
    assert set(doc["transfer"]) >= {"a_m", "i_rad", "k"}
    assert len(doc["burns"]) > 4
    for burn in doc["burns"]:
        assert {"t_start_s", "duration_s", "dv_rtn_mps", "waypoint"} <= set(burn)
        assert set(burn["waypoint"]) == {"a_m", "ex", "ey", "i_rad", "raan_rad", "u_rad"}
        assert len(burn["dv_rtn_mps"]) == 3
    assert doc["total_dv_mps"] == pytest.approx(
        sum(sum(c * c for c in b["dv_rtn_mps"]) ** 0.5 for b in doc["burns"]))
    assert doc["total_dv_mps"] < doc["baseline_dv_mps"]
    assert abs(doc["residuals"]["u_rad"]) < 1e-6
    assert abs(doc["residuals"]["raan_rad"]) < 1e-6


def test_text_output(capsys):
    code, out, _ = run_cli(capsys, "plan", str(DEFAULT_SCENARIO))
    assert code == 0
    assert "direct baseline" in out and "a_t->a_f" in out
    assert "sequence hybrid" in out


def test_plane_change_choice_shows_both_sequences(capsys):
    """Default: the cheaper sequence (the hybrid for the default scenario), with both
    closed-form estimates; --plane-change nodes flies the paper's node sequence."""
    _, out, _ = run_cli(capsys, "plan", str(DEFAULT_SCENARIO), "--json")
    hybrid = json.loads(out)
    _, out, _ = run_cli(capsys, "plan", str(DEFAULT_SCENARIO), "--json", "--plane-change",
                        "nodes")
    nodes = json.loads(out)
    assert hybrid["sequence"] == "hybrid" and hybrid["transfer"]["hybrid"]
    assert nodes["sequence"] == "nodes" and not nodes["transfer"]["hybrid"]
    est = hybrid["estimates"]
    assert est["hybrid_dv_mps"] < est["nodes_dv_mps"]
    assert nodes["estimates"]["hybrid_dv_mps"] is None
    assert hybrid["total_dv_mps"] < nodes["total_dv_mps"] < nodes["baseline_dv_mps"]
    assert hybrid["baseline_dv_mps"] == nodes["baseline_dv_mps"]
    m2, m4 = hybrid["maneuvers"][1], hybrid["maneuvers"][3]
    assert m2["phase_rad"] == pytest.approx(-m4["phase_rad"]) and m2["phase_rad"] > 0.0
    assert m2["raan_jump_rad"] + m4["raan_jump_rad"] == pytest.approx(
        hybrid["transfer"]["split_raan_rad"], rel=0.05)
    assert nodes["maneuvers"][1]["phase_rad"] == 0.0


@pytest.mark.parametrize(
    ("toml", "fragment"),
    [
        ("[window]\ndays = 1.0\n[target]\nraan_deg = 50.0\n", "cos i_t"),
        ("[window]\ndays = 5.0\n[target]\nraan_deg = 32.0\n", "shortest feasible window"),
        ("[thruster]\nthrust_mN = 0.0\n", "thrust_mN"),
        ("[window]\ndays = -3.0\n", "window.days"),
        ("[initial]\nbogus = 1\n", "unknown key"),
    ],
)
def test_bad_input_exits_2_with_one_line(capsys, tmp_path, toml, fragment):
    path = tmp_path / "s.toml"
    path.write_text(toml)
    code, out, err = run_cli(capsys, "plan", str(path), "--json")
    assert code == 2
    assert out == ""
    assert err.count("\n") == 1, err
    assert fragment in err


def test_missing_file_exits_2(capsys, tmp_path):
    code, _, err = run_cli(capsys, "plan", str(tmp_path / "nope.toml"))
    assert code == 2 and "cannot read" in err


def test_oblique_arcs_fly_m1_inside_m2(capsys, tmp_path):
    """--arcs oblique (or the scenario's planner.arcs): M1 and M3 have no arcs of their own and
    every arc carries T and N; a quarter cheaper on the default scenario (docs/planner.md)."""
    _, out, _ = run_cli(capsys, "plan", str(DEFAULT_SCENARIO), "--json")
    separate = json.loads(out)
    code, out, _ = run_cli(capsys, "plan", str(DEFAULT_SCENARIO), "--json", "--arcs", "oblique")
    oblique = json.loads(out)
    assert code == 0 and separate["arcs"] == "separate" and oblique["arcs"] == "oblique"
    assert {b["axis"] for b in oblique["burns"]} == {"oblique"}
    assert [m["n_arcs"] for m in oblique["maneuvers"]][0::2] == [0, 0]
    assert all(b["dv_rtn_mps"][1] != 0.0 and b["dv_rtn_mps"][2] != 0.0 for b in oblique["burns"])
    assert oblique["total_dv_mps"] < 0.75 * separate["total_dv_mps"]
    path = tmp_path / "oblique.toml"
    path.write_text(DEFAULT_SCENARIO.read_text() + '\n[planner]\narcs = "oblique"\n')
    _, out, _ = run_cli(capsys, "plan", str(path), "--json")
    assert json.loads(out)["total_dv_mps"] == oblique["total_dv_mps"]
    _, out, _ = run_cli(capsys, "plan", str(path))
    assert "arcs oblique" in out


def test_oblique_arcs_with_impulsive_burns_exit_2(capsys, tmp_path):
    path = tmp_path / "impulsive.toml"
    path.write_text(DEFAULT_SCENARIO.read_text().replace('mode = "finite"', 'mode = "impulsive"'))
    code, out, err = run_cli(capsys, "plan", str(path), "--arcs", "oblique")
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1
    assert "--arcs oblique needs thruster.mode = 'finite'" in err


def test_a_window_too_short_for_the_preferred_arcs_is_planned_with_wider_ones(capsys, tmp_path):
    """2 days do not fit the default 2 x 7.5 deg arcs (the shortest window for them is 2.96 d)
    but fit 2 x 11.25 deg ones, the planner's first wider step: the plan says so, and it is the
    plan asked for at 11.25 deg (docs/planner.md "Arc width")."""
    _, out, _ = run_cli(capsys, "plan", str(DEFAULT_SCENARIO), "--json")
    default = json.loads(out)
    assert default["arc_half_angle_deg"] == default["preferred_arc_half_angle_deg"] == 7.5
    two_days = DEFAULT_SCENARIO.read_text().replace("days = 30.0", "days = 2.0")
    assert "days = 2.0" in two_days
    path = tmp_path / "two_days.toml"
    path.write_text(two_days)
    code, out, err = run_cli(capsys, "plan", str(path), "--json")
    assert code == 0 and err == ""
    widened = json.loads(out)
    assert widened["preferred_arc_half_angle_deg"] == default["preferred_arc_half_angle_deg"]
    assert widened["arc_half_angle_deg"] == 11.25
    path.write_text(two_days + "\n[planner]\narc_half_angle_deg = 11.25\n")
    _, out, _ = run_cli(capsys, "plan", str(path), "--json")
    asked = json.loads(out)
    assert asked["total_dv_mps"] == widened["total_dv_mps"]
    assert asked["arc_half_angle_deg"] == asked["preferred_arc_half_angle_deg"]
    path.write_text(two_days)
    _, out, _ = run_cli(capsys, "plan", str(path))
    assert "split to 2 x 11.25 deg (widened from 7.50 deg" in out
