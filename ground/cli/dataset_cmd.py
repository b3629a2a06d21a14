"""``cubecorr dataset OUT_DIR``: oracle-labelled episodes for the correction network (labels:
the expected residual on feedback by default, or the clairvoyant oracle's corrections).

Episodes (ground/dataset.py) run as an ``oracle_episode`` campaign (ground/campaign.py) into the
SQLite store, so the command is parallel (``--workers``), resumable (rerun: finished episodes
are skipped) and can go to a Dask cluster (``--scheduler``). Then every finished episode is
written to OUT_DIR as Parquet with normalisation statistics and a manifest (docs/learning.md).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from flight.errors import InputError
from ground.campaign import CampaignSpec, run_campaign
from ground.campaign_store import CampaignStore
from ground.cli.montecarlo_cmd import _scenario_doc
from ground.dataset import DatasetConfig, config_dict, episode_params, write_dataset
from ground.learned import model_arc_half_angle_rad, model_fingerprints
from ground.scenario import load_scenario


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("dataset", help="oracle-labelled learning dataset (Parquet)",
                       description=__doc__)
    p.add_argument("out_dir", help="output directory (dataset.parquet, normalization.json, "
                                   "dataset.json)")
    p.add_argument("--scenario", default=None, help="scenario TOML (default: the shipped one)")
    p.add_argument("--episodes", type=int, default=DatasetConfig.episodes,
                   help="episodes (default %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="dataset seed (default 0)")
    p.add_argument("--labels", default=DatasetConfig.labels, choices=("residual", "oracle"),
                   help="residual: feedback-flown episodes, expected residual on feedback "
                        "(the residual lstm/gru); oracle: oracle-flown, clairvoyant "
                        "corrections (default %(default)s)")
    p.add_argument("--draws", type=int, default=DatasetConfig.draws,
                   help="residual: execution-error draws per label (default %(default)s)")
    p.add_argument("--policy-model-dir", default="",
                   help="residual: fly this residual lstm model dir instead of feedback "
                        "(DAgger iteration)")
    p.add_argument("--label-target", default=DatasetConfig.label_target,
                   choices=("waypoint", "nominal"),
                   help="residual: what each label aims at: the plan's next waypoint (default, "
                        "the session-4 models') or feedback's own error-free outcome (nominal, "
                        "the shipped models' since session 11)")
    p.add_argument("--legacy-feedback", action="store_true",
                   help="residual: fly and label on the pre-session-9 feedback (no e-vector "
                        "re-targeting on the closing manoeuvres), the session-4 models' base")
    p.add_argument("--db", default=None,
                   help="SQLite campaign store (default OUT_DIR/campaign.sqlite)")
    p.add_argument("--workers", type=int, default=2, help="local worker processes (default 2)")
    p.add_argument("--scheduler", default=None, help="Dask scheduler tcp://HOST:PORT")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def run(args: argparse.Namespace) -> dict:
    cfg = DatasetConfig(episodes=args.episodes, seed=args.seed, labels=args.labels,
                        draws=args.draws, policy_model_dir=args.policy_model_dir,
                        label_target=args.label_target,
                        feedback_retarget_e=not args.legacy_feedback)
    cfg.validate()
    scenario = load_scenario(args.scenario)  # a bad scenario fails before any episode runs
    doc = _scenario_doc(args.scenario)
    runs = [episode_params(cfg, k, doc) for k in range(cfg.episodes)]
    meta = {"command": "dataset", **config_dict(cfg)}
    arc_deg = round(math.degrees(scenario.arc_half_angle_rad), 12)
    if cfg.policy_model_dir:  # the episodes fly that model: its content is part of the id
        meta["policy_model"] = model_fingerprints(["lstm"], cfg.policy_model_dir)["lstm"]
        # The policy flies inside feedback's plan, which is the scenario's: a model trained
        # on other arcs would act on arc sizes it never saw (ground/learned.py).
        policy_rad = model_arc_half_angle_rad("lstm", cfg.policy_model_dir)
        if policy_rad != scenario.arc_half_angle_rad:
            policy_deg = round(math.degrees(policy_rad), 12)
            raise InputError(f"--policy-model-dir: the model flies {policy_deg:g} deg arcs, the "
                             f"scenario {arc_deg:g} deg; set [planner] arc_half_angle_deg = "
                             f"{policy_deg:g} for a DAgger round of this model")
    spec = CampaignSpec("oracle_episode", runs, meta)
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    db = args.db or str(out / "campaign.sqlite")
    from tqdm import tqdm

    bar = tqdm(total=len(runs), desc="dataset", unit="episode", file=sys.stderr, leave=False,
               disable=not sys.stderr.isatty())

    def progress(done: int, todo: int) -> None:
        bar.total = todo
        bar.update(done - bar.n)

    t0 = time.perf_counter()
    with CampaignStore(db) as store:
        try:
            outcome = run_campaign(spec, store, workers=args.workers, scheduler=args.scheduler,
                                   on_progress=progress)
        finally:
            bar.close()
        rows = store.runs(outcome.campaign_id)
    wall = time.perf_counter() - t0
    manifest = {"campaign_id": outcome.campaign_id, "config": config_dict(cfg),
                "scenario": doc, "arc_half_angle_deg": arc_deg,
                "command": " ".join(["cubecorr", "dataset", *sys.argv[2:]])}
    ds = write_dataset(out, [(r.params, r.result) for r in rows], manifest)
    return {"out_dir": str(out), "db": db, "campaign_id": outcome.campaign_id,
            "episodes": len(ds.x), "rows": ds.n_rows, "runs_completed": outcome.runs_completed,
            "runs_skipped": outcome.runs_skipped, "wall_s": wall,
            "mean_oracle_miss_m": float(sum(e["miss_m"] for e in ds.episodes) / len(ds.x))}


def render(out: dict) -> str:
    return (f"dataset {out['out_dir']}: {out['episodes']} episodes, {out['rows']} decisions "
            f"({out['runs_completed']} run now, {out['runs_skipped']} from the store, "
            f"{out['wall_s']:.0f} s); episodes' mean miss {out['mean_oracle_miss_m']:.1f} m")
