"""``cubecorr montecarlo``: a small campaign, its resume, the summary and bad grids (exit 2).

The SIGKILL resume test and the Dask LocalCluster test of the Closed-loop issue are later work.
"""

from __future__ import annotations

import json

import pytest

import ground.cli as cli

from scenarios import SHORT_J2J6_MISSION

SHORT = SHORT_J2J6_MISSION


def run_cli(capsys, *argv):
    code = cli.main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_campaign_summary_and_resume(capsys, tmp_path):
    scen = tmp_path / "short.toml"
    scen.write_text(SHORT)
    db = tmp_path / "c.sqlite"
    argv = ("montecarlo", str(scen), "--alpha", "0,5", "--runs", "2", "--controllers",
            "open-loop,feedback", "--seed", "11", "--db", str(db), "--json")
    code, out, err = run_cli(capsys, *argv)
    assert code == 0, err
    first = json.loads(out)
    assert first["runs_completed"] == 8 and first["runs_skipped"] == 0
    pts = {(p["controller"], p["alpha_deg"]): p for p in first["summary"]}
    assert set(pts) == {("open-loop", 0.0), ("open-loop", 5.0), ("feedback", 0.0),
                        ("feedback", 5.0)}
    for p in pts.values():
        assert p["runs"] == 2
        assert p["p50_miss_m"] <= p["p95_miss_m"]
        assert p["mean_dv_mps"] > 0.0
        assert set(p) >= {"mean_miss_m", "p50_miss_m", "p95_miss_m", "mean_dv_mps"}
    # The same command again: nothing re-run, the same summary.
    code, out, _ = run_cli(capsys, *argv)
    again = json.loads(out)
    assert again["runs_completed"] == 0 and again["runs_skipped"] == 8
    assert again["campaign_id"] == first["campaign_id"]
    assert again["summary"] == first["summary"]


@pytest.mark.parametrize(("grid", "fragment"), [("-1", "[0, 90]"), ("0,nan", "[0, 90]"),
                                                ("5,", "comma-separated"), ("x", "not a number")])
def test_bad_alpha_grid_exits_2(capsys, tmp_path, grid, fragment):
    code, out, err = run_cli(capsys, "montecarlo", "--alpha", grid, "--db",
                             str(tmp_path / "c.sqlite"), "--json")
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "--alpha" in err and fragment in err


def test_bad_scenario_exits_2(capsys, tmp_path):
    scen = tmp_path / "bad.toml"
    scen.write_text("[initial]\nbogus = 1\n")
    code, out, err = run_cli(capsys, "montecarlo", str(scen), "--db",
                             str(tmp_path / "c.sqlite"), "--json")
    assert code == 2 and out == "" and "unknown key" in err and err.count("\n") == 1
