"""``cubecorr demo --quick``: the reduced end-to-end run writes a report whose every figure is a
valid PNG, whose numbers are the run's own (the plan, the missions, the campaign store), and
which holds no placeholder text.

What it adds: the whole chain planner -> closed loop -> campaign engine -> bench -> report runs
from the CLI in one process on the shipped default scenario (about 15-30 s on 2 cores).
"""

from __future__ import annotations

import contextlib
import io
import json
import re
from pathlib import Path

import numpy as np
import pytest
from figure_checks import assert_valid_png

import ground.cli as cli
from ground.campaign_store import CampaignStore
from ground.cli.montecarlo_cmd import build_spec
from ground.demo import DemoSettings, controller_availability, sweep_spec
from ground.planning import plan_scenario
from ground.scenario import load_scenario

PLACEHOLDERS = re.compile(r"TODO|TBD|XXX|FIXME|placeholder|lorem|\bnan\b|\bNone\b|[{}]",
                          re.IGNORECASE)


@pytest.fixture(scope="module")
def quick_demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    buf_out, buf_err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(buf_out), contextlib.redirect_stderr(buf_err):
        code = cli.main(["demo", "--quick", "--out", str(out), "--json"])
    assert code == 0, buf_err.getvalue()
    return out, json.loads(buf_out.getvalue())


def test_quick_demo_writes_the_report_and_every_figure(quick_demo):
    out, doc = quick_demo
    md = (out / "report.md").read_text()
    html = (out / "report.html").read_text()
    assert doc["report_md"] == str(out / "report.md")
    assert len(doc["figures"]) == 5
    for png in doc["figures"]:
        assert_valid_png(Path(png))
        assert Path(png).with_suffix(".csv").is_file()
    # Every image the report shows exists, and the HTML copy shows the same ones.
    linked = re.findall(r"!\[[^\]]*\]\(([^)]+\.png)\)", md)
    assert sorted(linked) == sorted(str(Path(p).relative_to(out)) for p in doc["figures"])
    assert sorted(re.findall(r'<img alt="[^"]*" src="([^"]+)"', html)) == sorted(linked)
    n_tables = sum(1 for line in md.splitlines() if line.startswith("|---"))
    assert html.count("<table>") == n_tables >= 5
    assert not PLACEHOLDERS.search(md), PLACEHOLDERS.search(md)


def test_report_numbers_are_the_runs_own(quick_demo):
    out, doc = quick_demo
    md = (out / "report.md").read_text()
    plan = plan_scenario(load_scenario(None))
    assert doc["plan"]["total_dv_mps"] == plan.total_dv_mps
    assert f"**{plan.total_dv_mps:.3f} m/s**" in md
    assert f"**{plan.baseline.total_dv_mps:.3f} m/s**" in md
    for name, res in doc["simulate"]["results"].items():
        assert f"| {name} | {res['miss_distance_m'] / 1e3:.3f} |" in md
    # The sweep's table is the store's rows.
    sweep = doc["sweep"]
    with CampaignStore(sweep["db"]) as store:
        rows = store.runs(sweep["campaign_id"])
    assert len(rows) == sweep["runs_completed"] == 4
    for p in sweep["points"]:
        miss = [r.result["miss_distance_m"] for r in rows
                if r.params["controller"] == p["controller"]
                and r.params["alpha_deg"] == p["alpha_deg"]]
        assert p["mean_miss_m"] == float(np.mean(miss))
        assert f"| {p['controller']} | {p['alpha_deg']:g} | {p['runs']} | " \
               f"{p['mean_miss_m'] / 1e3:.3f} |" in md
    # Timing: a row per flight function with a positive host median.
    rows_t = {r["function"]: r for r in doc["timing"]["rows"]}
    assert set(rows_t) >= {"lstm_step_fixed", "ekf_cycle", "plan_solve", "fsw_tick"}
    assert all(r["host_median_us"] > 0 for r in rows_t.values())


def test_learned_correctors_fly_when_available(quick_demo):
    _, doc = quick_demo
    avail = controller_availability()
    flown = set(doc["simulate"]["results"])
    assert flown == {c for c, why in avail.items() if not why and c != "oracle"}
    assert {"open-loop", "feedback"} <= flown


def test_sweep_is_the_montecarlo_campaign():
    """The demo's sweep is exactly ``cubecorr montecarlo`` with the same flags (same id)."""
    import argparse

    s = DemoSettings.quick_settings()
    mine = sweep_spec(list(s.sweep_alphas_deg), list(s.sweep_controllers), s.sweep_runs, s.seed)
    args = argparse.Namespace(scenario=None, alpha="0,10", runs=1,
                              controllers="open-loop,feedback", seed=1)
    assert mine.campaign_id == build_spec(args).campaign_id
    assert mine.runs == build_spec(args).runs


@pytest.mark.parametrize(("argv", "fragment"), [
    (["--alpha", "nan"], "--alpha"), (["--alpha", "-1"], "--alpha"),
    (["--workers", "0"], "--workers"), (["--seed", "-3"], "--seed")])
def test_bad_demo_options_exit_2(capsys, tmp_path, argv, fragment):
    code = cli.main(["demo", "--quick", "--out", str(tmp_path / "o"), *argv, "--json"])
    out = capsys.readouterr()
    assert code == 2 and out.out == "" and fragment in out.err and out.err.count("\n") == 1
