"""The campaign engine: SQLite WAL store, resume after SIGKILL, and a Dask LocalCluster."""

import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time

import pytest

from ground.campaign import CampaignSpec, run_campaign
from ground.campaign_store import CampaignStore

RUNS = [{"seed": i, "alt_min_km": 700.0, "alt_max_km": 800.0, "duration_s": 10 * 86400.0}
        for i in range(12)]


def spec():
    return CampaignSpec("dispersion", RUNS, meta={"test": "campaign"})


def results(db):
    with CampaignStore(db) as st:
        return {r.run_index: r.result for r in st.runs(spec().campaign_id)}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    db = tmp_path_factory.mktemp("ref") / "ref.db"
    with CampaignStore(db) as st:
        out = run_campaign(spec(), st, workers=1)
    assert out.runs_completed == len(RUNS) and out.runs_skipped == 0
    return results(db)


def test_store_is_wal_and_a_rerun_skips_finished_runs(tmp_path, reference):
    db = tmp_path / "c.db"
    with CampaignStore(db) as st:
        assert st.journal_mode() == "wal"
        first = run_campaign(CampaignSpec("dispersion", RUNS[:5], meta={"test": "x"}), st)
        again = run_campaign(CampaignSpec("dispersion", RUNS[:5], meta={"test": "x"}), st)
    assert (first.runs_completed, first.runs_skipped) == (5, 0)
    assert (again.runs_completed, again.runs_skipped) == (0, 5)
    assert first.campaign_id == again.campaign_id
    # A different configuration is a different campaign.
    assert CampaignSpec("dispersion", RUNS[:4]).campaign_id != first.campaign_id


def test_the_id_carries_the_flown_behaviour(monkeypatch):
    """Runs of older code are not resumed as this code's: the id changes with FLOWN_BEHAVIOUR."""
    import ground.campaign as campaign

    spec = CampaignSpec("dispersion", RUNS[:2], meta={"test": "x"})
    now = spec.campaign_id
    assert spec.config()["behaviour"] == campaign.FLOWN_BEHAVIOUR
    monkeypatch.setattr(campaign, "FLOWN_BEHAVIOUR", campaign.FLOWN_BEHAVIOUR - 1)
    assert spec.campaign_id != now


def test_results_do_not_depend_on_the_worker_count(tmp_path, reference):
    db = tmp_path / "w2.db"
    with CampaignStore(db) as st:
        run_campaign(spec(), st, workers=2)
    assert results(db) == reference


def test_sigkill_mid_campaign_then_restart_loses_and_duplicates_nothing(tmp_path, reference):
    db = tmp_path / "killed.db"
    script = textwrap.dedent(f"""
        from ground.campaign import run_campaign
        from ground.campaign_store import CampaignStore
        import test_campaign as t
        with CampaignStore({str(db)!r}) as st:
            run_campaign(t.spec(), st, workers=2)
    """)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([os.path.dirname(__file__),
                                                       os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.Popen([sys.executable, "-c", script], env=env, start_new_session=True)
    # Kill the whole process group (parent and workers) once some, not all, runs are stored.
    deadline = time.time() + 120.0
    stored = 0
    while time.time() < deadline:
        time.sleep(0.05)
        if db.exists():
            try:
                con = sqlite3.connect(db, timeout=1.0)
                stored = con.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
                con.close()
            except sqlite3.OperationalError:
                continue
        if stored >= 3:
            break
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert 3 <= stored < len(RUNS), "the kill must land mid-campaign"
    before = results(db)
    assert len(before) >= 3
    with CampaignStore(db) as st:
        out = run_campaign(spec(), st, workers=2)
    after = results(db)
    assert out.runs_skipped == len(before)
    assert out.runs_completed == len(RUNS) - len(before)
    assert after == reference  # nothing lost, nothing duplicated, same numbers
    con = sqlite3.connect(db)
    assert con.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == len(RUNS)
    con.close()


def test_dask_local_cluster_gives_the_local_results(tmp_path, reference):
    from distributed import LocalCluster

    db = tmp_path / "dask.db"
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, CampaignStore(db) as st:
        out = run_campaign(spec(), st, scheduler=cluster.scheduler_address)
    assert out.runs_completed == len(RUNS)
    assert results(db) == reference


def test_export_csv_and_parquet(tmp_path, reference):
    import pyarrow.parquet as pq

    db = tmp_path / "e.db"
    with CampaignStore(db) as st:
        run_campaign(CampaignSpec("dispersion", RUNS[:3]), st)
        cid = CampaignSpec("dispersion", RUNS[:3]).campaign_id
        csv_path = st.export_csv(cid, tmp_path / "runs.csv")
        pq_path = st.export_parquet(cid, tmp_path / "runs.parquet")
    lines = csv_path.read_text().splitlines()
    assert lines[0].startswith("run_index,wall_s,") and len(lines) == 4
    table = pq.read_table(pq_path)
    assert table.num_rows == 3 and "drag_shift_m" in table.column_names


def test_bad_store_and_bad_scheduler_are_clear_errors(tmp_path):
    bad = tmp_path / "not.db"
    bad.write_bytes(b"this is not sqlite" * 100)
    with pytest.raises(ValueError, match="not a usable SQLite"):
        CampaignStore(bad).finished_indices("x")
    with pytest.raises(ValueError, match="kind must be one of"):
        CampaignSpec("nope", [])
    with CampaignStore(tmp_path / "ok.db") as st:
        for workers in (0, 100000):
            with pytest.raises(ValueError, match="--workers"):
                run_campaign(spec(), st, workers=workers)
        with pytest.raises(ValueError, match="--scheduler garbage"):
            run_campaign(spec(), st, scheduler="garbage")
