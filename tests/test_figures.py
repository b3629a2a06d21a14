"""ground/figures.py: every figure is a valid, non-blank PNG and its CSV holds exactly the numbers
it was drawn from (the store's rows, the simulation's series).

What it adds: the figures of the Closed-loop issue (miss and dv against alpha, element
histories) and of the demo (latency against a budget) are checked against their sources, and
``cubecorr montecarlo --figures`` against the rows of the campaign it just ran.
"""

from __future__ import annotations

import csv
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from figure_checks import assert_valid_png

import ground.cli as cli
from ground import figures
from ground.campaign_store import CampaignStore
from ground.scenario import scenario_from_dict
from ground.simulation import simulate

from scenarios import SHORT_J2J6_MISSION


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def fake_result(rng: np.random.Generator, alpha: float) -> dict:
    """A mission result with the fields the figures read (values drawn, not physics)."""
    return {"miss_distance_m": float(rng.lognormal(math.log(1e3 + 1e3 * alpha), 0.5)),
            "min_distance_to_orbit_m": float(rng.uniform(20.0, 200.0)),
            "dv_used_mps": float(37.9 + 0.2 * alpha * rng.uniform()),
            "dv_planned_mps": 37.883}


@pytest.fixture
def store_with_campaign(tmp_path):
    rng = np.random.default_rng(5)
    store = CampaignStore(tmp_path / "c.sqlite")
    store.ensure_campaign("cid", {"kind": "mission"})
    store.ensure_campaign("other", {"kind": "mission"})
    k = 0
    for controller in ("open-loop", "feedback"):
        for alpha in (0.0, 10.0, 20.0):
            for seed in range(7):
                params = {"controller": controller, "alpha_deg": alpha, "seed": seed}
                store.record("cid", k, params, fake_result(rng, alpha), 1.0)
                k += 1
    # Rows of another campaign in the same file must not leak into the figures.
    store.record("other", 0, {"controller": "feedback", "alpha_deg": 10.0, "seed": 0},
                 {**fake_result(rng, 10.0), "miss_distance_m": 1e12}, 1.0)
    yield store
    store.close()


def test_campaign_figures_hold_the_store_numbers(store_with_campaign, tmp_path):
    out = tmp_path / "figs"
    files = figures.campaign_figures(store_with_campaign, "cid", out)
    assert [f.png.name for f in files] == ["miss_vs_alpha.png", "dv_vs_alpha.png"]
    rows = store_with_campaign.runs("cid")
    for f in files:
        assert_valid_png(f.png)
        assert f.csv == f.png.with_suffix(".csv")
        table = read_csv(f.csv)
        assert len(table) == 6
        for line in table:
            sel = [r.result for r in rows if r.params["controller"] == line["controller"]
                   and r.params["alpha_deg"] == float(line["alpha_deg"])]
            miss = np.array([r["miss_distance_m"] for r in sel])
            dv = np.array([r["dv_used_mps"] for r in sel])
            assert int(line["runs"]) == len(sel) == 7
            # Exactly the store's numbers (the CSV writes floats as repr).
            assert float(line["mean_miss_m"]) == float(miss.mean())
            assert float(line["p5_miss_m"]) == float(np.percentile(miss, 5))
            assert float(line["p50_miss_m"]) == float(np.median(miss))
            assert float(line["p95_miss_m"]) == float(np.percentile(miss, 95))
            assert float(line["mean_dv_mps"]) == float(dv.mean())
            assert float(line["p95_dv_mps"]) == float(np.percentile(dv, 95))
            assert float(line["mean_min_distance_to_orbit_m"]) == float(
                np.mean([r["min_distance_to_orbit_m"] for r in sel]))


def test_montecarlo_figures_flag_reads_the_campaign_just_run(capsys, tmp_path):
    scen = tmp_path / "short.toml"
    scen.write_text(SHORT_J2J6_MISSION)
    db = tmp_path / "mc.sqlite"
    fig_dir = tmp_path / "mc"
    code = cli.main(["montecarlo", str(scen), "--alpha", "0,5", "--runs", "2", "--controllers",
                     "open-loop", "--seed", "3", "--db", str(db), "--figures", str(fig_dir),
                     "--json"])
    out = capsys.readouterr()
    assert code == 0, out.err
    doc = json.loads(out.out)
    assert doc["figures"] == [str(fig_dir / "miss_vs_alpha.png"), str(fig_dir / "dv_vs_alpha.png")]
    for png in doc["figures"]:
        assert_valid_png(Path(png))
    with CampaignStore(db) as store:
        rows = store.runs(doc["campaign_id"])
    table = read_csv(fig_dir / "miss_vs_alpha.csv")
    assert [(t["controller"], float(t["alpha_deg"])) for t in table] == [("open-loop", 0.0),
                                                                          ("open-loop", 5.0)]
    for t, summary in zip(table, doc["summary"], strict=True):
        miss = [r.result["miss_distance_m"] for r in rows
                if r.params["alpha_deg"] == float(t["alpha_deg"])]
        assert float(t["mean_miss_m"]) == float(np.mean(miss)) == summary["mean_miss_m"]
        assert float(t["p95_miss_m"]) == summary["p95_miss_m"]


def test_figures_dir_that_is_a_file_exits_2(capsys, tmp_path):
    clash = tmp_path / "file"
    clash.write_text("x")
    code = cli.main(["montecarlo", "--figures", str(clash), "--db", str(tmp_path / "c.sqlite"),
                     "--json"])
    err = capsys.readouterr().err
    assert code == 2 and "--figures" in err and err.count("\n") == 1


@pytest.fixture(scope="module")
def short_runs():
    sc = scenario_from_dict(tomllib.loads(SHORT_J2J6_MISSION), "short")
    return {c: simulate(sc, c, seed=2, alpha_deg=5.0) for c in ("open-loop", "feedback")}


def test_mission_figures_hold_the_series(short_runs, tmp_path):
    series = {c: r.series for c, r in short_runs.items()}
    dist = figures.distance_to_slot(series, tmp_path)
    hist = figures.element_histories(series, tmp_path, r_earth_m=6378136.3)
    for f in (dist, hist):
        assert_valid_png(f.png)
    table = read_csv(dist.csv)
    for c, s in series.items():
        mine = [t for t in table if t["controller"] == c]
        assert [float(t["t_s"]) for t in mine] == s["t_s"]
        assert [float(t["dist_to_slot_m"]) for t in mine] == s["dist_to_slot_m"]
    table = read_csv(hist.csv)
    keys = [k for k, _, _ in figures.ELEMENT_PANELS]
    for c, s in series.items():
        mine = [t for t in table if t["controller"] == c]
        for k in keys:
            assert [float(t[k]) for t in mine] == s[k], k
    # The history is spacecraft - slot: one hour in (before the inclination arcs), the RAAN
    # error is still the scenario's initial offset, 30.0 - 30.02 deg.
    fb = short_runs["feedback"]
    assert fb.series["t_s"][0] == 3600.0
    assert fb.series["err_raan_rad"][0] == pytest.approx(math.radians(-0.02), abs=1e-5)


def test_latency_figure_keeps_missing_estimates_empty(tmp_path):
    rows = [figures.LatencyRow("lstm_step_fixed", 7.7, 60.0, 9301.0, 2500.0),
            figures.LatencyRow("ekf_cycle", 2.6, 3.4, None, None)]
    f = figures.latency_vs_budget(rows, tmp_path, "stm32f7")
    assert_valid_png(f.png)
    table = read_csv(f.csv)
    assert table[0]["target_us"] == "9301.0" and table[0]["budget_us"] == "2500.0"
    assert table[1]["target_us"] == "" and table[1]["budget_us"] == ""


def test_wrapped_angles_break_instead_of_jumping():
    t = np.arange(6.0)
    u = np.array([3.0, 3.1, -3.1, -3.0, 3.1, 3.0])
    t2, u2 = figures.break_at_wraps(t, u)
    assert np.isnan(u2).sum() == 2 and len(t2) == len(u2) == 8
    assert list(t2[~np.isnan(u2)]) == list(t) and list(u2[~np.isnan(u2)]) == list(u)
    assert t2[np.isnan(u2)].tolist() == [1.5, 3.5]
