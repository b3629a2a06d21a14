"""``cubecorr montecarlo``: a resumable Monte Carlo campaign of closed-loop missions.

Each run is a ``mission`` (ground/run_kinds.py): the scenario with the initial mean altitude
drawn uniformly from 700-800 km (the paper's setting; the target keeps the scenario's offsets),
one controller, one pointing sigma alpha and one seed. Run k of every (controller, alpha) point
uses seed ``--seed + k``, so the points are compared on common random numbers. Results go to
the SQLite campaign store (ground/campaign_store.py) as they finish; a rerun skips them.
"""

from __future__ import annotations

import argparse
import math
import sys
import tomllib
from pathlib import Path

import numpy as np

from flight.errors import InputError
from ground.campaign import CampaignSpec, mission_meta, run_campaign
from ground.campaign_store import CampaignStore
from ground.scenario import load_scenario
from ground.simulation import CONTROLLERS

DEFAULT_ALPHAS = "0,5,10,15,20"
ALT_RANGE_KM = (700.0, 800.0)  # the paper's Monte Carlo: initial altitude uniform in 700-800 km


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "montecarlo",
        help="run a resumable Monte Carlo campaign of closed-loop missions",
        description="Fly --runs missions per (controller, alpha) point, initial altitude uniform "
        "in 700-800 km, and summarise the miss distance and dv per point.",
    )
    p.add_argument("scenario", nargs="?", default=None,
                   help="scenario TOML file (default: the shipped default scenario)")
    p.add_argument("--alpha", default=DEFAULT_ALPHAS,
                   help="comma-separated pointing sigmas [deg], each in [0, 90] "
                   "(default %(default)s)")
    p.add_argument("--runs", type=int, default=10, help="runs per point, >= 1 (default 10)")
    p.add_argument("--controllers", default="open-loop,feedback",
                   help="comma-separated controllers (default %(default)s)")
    p.add_argument("--seed", type=int, default=None,
                   help="base seed (default: the scenario's [run] seed); run k uses seed + k")
    p.add_argument("--db", default="cubecorr_campaigns.sqlite",
                   help="SQLite campaign store (default %(default)s)")
    p.add_argument("--workers", type=int, default=1, help="local worker processes (default 1)")
    p.add_argument("--scheduler", default=None, help="Dask scheduler tcp://HOST:PORT")
    p.add_argument("--figures", default=None, metavar="DIR",
                   help="write the campaign's figures (PNG + CSV: miss and dv against alpha) "
                   "from the store into DIR")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def parse_alpha_grid(text: str) -> list[float]:
    """'0,5,10' -> [0.0, 5.0, 10.0]; every value finite and in [0, 90] deg."""
    parts = [t.strip() for t in text.split(",")]
    if not parts or any(t == "" for t in parts):
        raise InputError(f"--alpha must be a comma-separated list of degrees (got {text!r})")
    out = []
    for t in parts:
        try:
            value = float(t)
        except ValueError as err:
            raise InputError(f"--alpha: {t!r} is not a number") from err
        if not (math.isfinite(value) and 0.0 <= value <= 90.0):
            raise InputError(f"--alpha values must be finite and in [0, 90] deg (got {t})")
        out.append(value)
    return out


def parse_controllers(text: str) -> list[str]:
    names = [t.strip() for t in text.split(",")]
    for n in names:
        if n not in CONTROLLERS:
            raise InputError(f"--controllers must name {', '.join(CONTROLLERS)} (got {n!r})")
    return names


def _scenario_doc(path: str | None) -> dict:
    if path is None:
        return {}
    load_scenario(path)  # validates (and names the bad key) before any run starts
    return tomllib.loads(Path(path).read_text(encoding="utf-8"))


def build_spec(args: argparse.Namespace) -> CampaignSpec:
    alphas = parse_alpha_grid(args.alpha)
    controllers = parse_controllers(args.controllers)
    if args.runs < 1:
        raise InputError(f"--runs must be >= 1 (got {args.runs})")
    sc = load_scenario(args.scenario)
    base = sc.seed if args.seed is None else args.seed
    if base < 0:
        raise InputError(f"--seed must be >= 0 (got {base})")
    doc = _scenario_doc(args.scenario)
    runs = [{"scenario": doc, "controller": c, "alpha_deg": a, "seed": base + k,
             "alt_min_km": ALT_RANGE_KM[0], "alt_max_km": ALT_RANGE_KM[1]}
            for c in controllers for a in alphas for k in range(args.runs)]
    return CampaignSpec("mission", runs, mission_meta(alphas, controllers, args.runs, base))


def summarise(rows: list) -> list[dict]:
    points: dict[tuple[str, float], list] = {}
    for row in rows:
        key = (row.params["controller"], float(row.params["alpha_deg"]))
        points.setdefault(key, []).append(row.result)
    out = []
    for (controller, alpha), results in sorted(points.items()):
        miss = np.array([r["miss_distance_m"] for r in results])
        dv = np.array([r["dv_used_mps"] for r in results])
        out.append({"controller": controller, "alpha_deg": alpha, "runs": len(results),
                    "mean_miss_m": float(miss.mean()),
                    "p5_miss_m": float(np.percentile(miss, 5)),
                    "p50_miss_m": float(np.percentile(miss, 50)),
                    "p95_miss_m": float(np.percentile(miss, 95)),
                    "mean_dv_mps": float(dv.mean())})
    return out


def figures_dir(text: str | None) -> Path | None:
    """--figures DIR: None when not given; refused when it names an existing non-directory."""
    if text is None:
        return None
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise InputError(f"--figures {text}: exists and is not a directory")
    return path


def run(args: argparse.Namespace) -> dict:
    spec = build_spec(args)
    fig_dir = figures_dir(args.figures)
    bar = None
    progress = None
    if sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=len(spec.runs), desc="montecarlo", unit="run", file=sys.stderr,
                   leave=False)

        def progress(done: int, todo: int) -> None:
            bar.total = todo
            bar.update(done - bar.n)
    with CampaignStore(args.db) as store:
        try:
            outcome = run_campaign(spec, store, workers=args.workers,
                                   scheduler=args.scheduler, on_progress=progress)
        finally:
            if bar is not None:
                bar.close()
        rows = store.runs(outcome.campaign_id)
        figures = []
        if fig_dir is not None:
            from ground.figures import campaign_figures  # matplotlib only when asked for

            figures = campaign_figures(store, outcome.campaign_id, fig_dir)
    return {"campaign_id": outcome.campaign_id, "db": str(args.db),
            "runs_completed": outcome.runs_completed, "runs_skipped": outcome.runs_skipped,
            "runs_total": len(spec.runs), "summary": summarise(rows),
            "figures": [str(f.png) for f in figures]}


def render(out: dict) -> str:
    lines = [f"campaign {out['campaign_id']} in {out['db']}: {out['runs_completed']} runs "
             f"completed, {out['runs_skipped']} already in the store",
             "  controller   alpha [deg]  runs  mean miss [km]  p50 [km]  p95 [km]  mean dv [m/s]"]
    for p in out["summary"]:
        lines.append(f"  {p['controller']:<12} {p['alpha_deg']:11.1f} {p['runs']:5d} "
                     f"{p['mean_miss_m'] / 1e3:15.3f} {p['p50_miss_m'] / 1e3:9.3f} "
                     f"{p['p95_miss_m'] / 1e3:9.3f} {p['mean_dv_mps']:14.3f}")
    lines += [f"  figure {png}" for png in out.get("figures", [])]
    return "\n".join(lines)
