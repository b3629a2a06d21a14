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


def test_campaign_id_carries_the_learned_models(tmp_path):
    """A learned controller's result depends on the model file, which is not a run parameter:
    the campaign id carries each flown file's fingerprint (blob or ONNX, then export.json),
    so a campaign with another model is another campaign. Classical-only campaigns keep
    their ids (no "models" key)."""
    import argparse
    import hashlib
    import shutil

    from ground.cli.montecarlo_cmd import build_spec
    from ground.learned import SHIPPED_MODELS, model_fingerprints

    def spec(controllers: str):
        return build_spec(argparse.Namespace(scenario=None, alpha="20", runs=1,
                                             controllers=controllers, seed=1000))

    classical = spec("open-loop,feedback")
    assert "models" not in classical.meta
    learned = spec("feedback,lstm,lstm-float")
    d = SHIPPED_MODELS / "lstm"
    export = (d / "export.json").read_bytes()
    assert learned.meta["models"] == {
        "lstm": hashlib.sha256((d / "flight.blob").read_bytes() + export).hexdigest()[:16],
        "lstm-float": hashlib.sha256((d / "model.onnx").read_bytes() + export).hexdigest()[:16]}
    # The same blob with another export.json (e.g. another feedback base) is another model.
    other = tmp_path / "lstm"
    shutil.copytree(d, other)
    info = json.loads(export)
    (other / "export.json").write_text(json.dumps({**info, "feedback_base": {"retarget_e": False}}))
    assert model_fingerprints(["lstm"], other)["lstm"] != learned.meta["models"]["lstm"]
    assert model_fingerprints(["feedback", "oracle"]) == {}


def test_dataset_id_carries_the_policy_model(tmp_path, capsys):
    """cubecorr dataset --policy-model-dir: the episodes fly that model, so its fingerprint is
    in the dataset campaign's id (and a directory without a model is refused, exit 2, as is a
    model trained on other arcs than the scenario's: the shipped ones fly the default 7.5 deg
    arcs, so a 15 deg scenario is refused)."""
    import shutil

    from ground.learned import SHIPPED_MODELS, model_fingerprints

    scen = tmp_path / "short.toml"
    scen.write_text(SHORT + "\n[planner]\narc_half_angle_deg = 15.0\n")
    policy_dir = tmp_path / "policy"
    shutil.copytree(SHIPPED_MODELS / "lstm", policy_dir / "lstm")
    assert cli.main(["dataset", str(tmp_path / "ds0"), "--scenario", str(scen), "--episodes",
                     "1", "--policy-model-dir", str(policy_dir), "--workers", "1"]) == 2
    assert "set [planner] arc_half_angle_deg = 7.5" in capsys.readouterr().err
    scen.write_text(SHORT)
    policy = policy_dir / "lstm"
    db = tmp_path / "d.sqlite"
    argv = ["dataset", str(tmp_path / "ds"), "--scenario", str(scen), "--episodes", "1",
            "--policy-model-dir", str(policy.parent), "--db", str(db), "--workers", "1", "--json"]
    import sqlite3

    assert cli.main(argv) == 0
    with sqlite3.connect(db) as con:
        (config,), = con.execute("SELECT config_json FROM campaigns").fetchall()
    meta = json.loads(config)["meta"]
    assert meta["policy_model"] == model_fingerprints(["lstm"], policy.parent)["lstm"]
    empty = tmp_path / "empty"
    empty.mkdir()
    argv[argv.index(str(policy.parent))] = str(empty)
    assert cli.main(argv) == 2
