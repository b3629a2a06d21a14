"""Benchmark: the closed loop's wall time and the campaign engine's throughput.

Two figures, each with a peer measured in the same run (docs/closed-loop.md "Performance"):

- **One mission**: the wall time of one 30-day ``feedback`` run in the default scenario with the
  full force model (J2-J6, Harris-Priester drag, SRP, Sun and Moon) at alpha = 20 deg, best and
  median over ``--repeats``; the peer is the ``open-loop`` run with the same seed (same truth,
  same fixes, no trims or re-plans). Target of the Closed-loop issue: < 5 s.
- **Campaign throughput**: runs per minute of ``--runs`` feedback missions through
  :func:`ground.campaign.run_campaign` into a fresh SQLite store, with 1 and with 2 local
  worker processes (process start-up and store commits included); the ratio is the parallel
  speed-up on this machine.

The machine is shared: the load average is printed with the figures, since a busy neighbour
stretches every wall time.

Usage: python tools/bench_closed_loop.py [--repeats R] [--runs N] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from ground.campaign import CampaignSpec, run_campaign
from ground.campaign_store import CampaignStore
from ground.cli.montecarlo_cmd import ALT_RANGE_KM
from ground.scenario import load_scenario
from ground.simulation import simulate

ALPHA_DEG = 20.0


def time_missions(controller: str, repeats: int, seed: int) -> list[float]:
    sc = load_scenario(None)
    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        simulate(sc, controller, seed=seed, alpha_deg=ALPHA_DEG)
        walls.append(time.perf_counter() - t0)
    return walls


def campaign_rate(runs: int, workers: int) -> float:
    """Runs per minute of a fresh feedback campaign with ``workers`` local processes."""
    spec = CampaignSpec("mission", [
        {"scenario": {}, "controller": "feedback", "alpha_deg": ALPHA_DEG, "seed": 1 + k,
         "alt_min_km": ALT_RANGE_KM[0], "alt_max_km": ALT_RANGE_KM[1]} for k in range(runs)],
        {"command": "bench_closed_loop", "workers": workers})
    with tempfile.TemporaryDirectory() as tmp, CampaignStore(Path(tmp) / "bench.db") as store:
        t0 = time.perf_counter()
        outcome = run_campaign(spec, store, workers=workers)
        wall = time.perf_counter() - t0
    if outcome.runs_completed != runs:
        raise RuntimeError(f"campaign completed {outcome.runs_completed} of {runs} runs")
    return 60.0 * runs / wall


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="missions timed per controller")
    ap.add_argument("--runs", type=int, default=6, help="missions per campaign")
    ap.add_argument("--json", action="store_true", help="one JSON object on stdout")
    args = ap.parse_args(argv)
    if args.repeats < 1 or args.runs < 1:
        print("--repeats and --runs must be >= 1", file=sys.stderr)
        return 2
    load = os.getloadavg()[0]
    fb = time_missions("feedback", args.repeats, seed=1)
    ol = time_missions("open-loop", args.repeats, seed=1)
    rate1 = campaign_rate(args.runs, 1)
    rate2 = campaign_rate(args.runs, 2)
    out = {
        "cpu_count": os.cpu_count(), "load_average_1min": load,
        "mission_feedback_best_s": min(fb), "mission_feedback_median_s": statistics.median(fb),
        "mission_open_loop_best_s": min(ol), "mission_open_loop_median_s": statistics.median(ol),
        "feedback_over_open_loop": min(fb) / min(ol),
        "mission_target_s": 5.0,
        "campaign_runs": args.runs,
        "campaign_runs_per_min_1_worker": rate1,
        "campaign_runs_per_min_2_workers": rate2,
        "speedup_2_over_1_workers": rate2 / rate1,
    }
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"machine: {out['cpu_count']} cores, load average {load:.1f} at the start")
    print(f"one 30-day full-force mission, alpha = {ALPHA_DEG:g} deg (best / median of "
          f"{args.repeats}):")
    print(f"  feedback   {min(fb):6.2f} s / {statistics.median(fb):6.2f} s  (target < 5 s)")
    print(f"  open-loop  {min(ol):6.2f} s / {statistics.median(ol):6.2f} s")
    print(f"  feedback / open-loop: {out['feedback_over_open_loop']:.2f}")
    print(f"campaign of {args.runs} feedback missions (fresh SQLite store):")
    print(f"  1 worker   {rate1:6.1f} runs/min")
    print(f"  2 workers  {rate2:6.1f} runs/min  (speed-up {out['speedup_2_over_1_workers']:.2f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
