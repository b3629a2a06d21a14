"""Fly the same missions with several correctors and compare them pairwise with the first.

Each mission is the shipped default scenario (ground/data/default_scenario.toml) with its
initial altitude drawn as ``cubecorr montecarlo`` draws it, U(700, 800) km from
``default_rng([seed, 1])`` (ground/run_kinds.py), the full force model and the pointing sigma
``--alpha``; every variant flies the same seeds (common random numbers), so the per-mission
differences against the first variant carry far less noise than the two means do. The
montecarlo campaigns fly the code's default scenario instead of the TOML file (3 km apart in a,
docs/inference.md), so their missions are not these.

A variant is a controller name (``feedback``, ``lstm``, ``gru``, ``lstm-float``, ...) or
``NAME:MODEL_DIR`` for a learned controller flown with another model directory
(ground/learned.py), optionally followed by ``@oblique`` (or ``@separate``, the default) for
the plan's arcs (scenario planner.arcs, docs/planner.md "Oblique arcs"). Printed per variant:
mean and p95 miss, mean dv, and against the first variant the paired mean difference +- its
standard error and the number of missions it is better in; ``--json FILE`` keeps every
mission's (miss, dv). docs/learning.md, "Session 11".

Usage: python tools/paired_missions.py --alpha 20 --runs 100 --seed 1000 feedback lstm lstm-float
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from tqdm import tqdm

from flight.errors import InputError
from ground.cli.montecarlo_cmd import parse_alpha_grid

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "ground" / "data" / "default_scenario.toml"


ARCS = ("separate", "oblique")


def parse_variant(text: str) -> tuple[str, str, str]:
    """("lstm", "/path", "oblique") for "lstm:/path@oblique"; model_dir "" and arcs "separate"
    where not given."""
    from ground.simulation import CONTROLLERS

    base, arcs = text, ""
    head, at, tail = text.rpartition("@")
    # A suffix names the arcs; after a model directory an unknown one is part of its name.
    if at and (tail in ARCS or ":" not in text):
        if tail not in ARCS:
            raise InputError(f"variant {text!r}: arcs after @ must be one of {', '.join(ARCS)}")
        base, arcs = head, tail
    name, _, model_dir = base.partition(":")
    if name not in CONTROLLERS:
        raise InputError(f"variant {text!r}: controller must be one of {', '.join(CONTROLLERS)}")
    return name, model_dir, arcs or "separate"


def fly(job: tuple[int, float, str, str, str]) -> tuple[float, float]:
    """(miss [m], dv used [m/s]) of one mission."""
    from ground.run_kinds import _shift_altitude
    from ground.scenario import load_scenario
    from ground.simulation import SimulationSettings, simulate

    seed, alpha_deg, name, model_dir, arcs = job
    alt_km = float(np.random.default_rng([seed, 1]).uniform(700.0, 800.0))
    sc = _shift_altitude(dataclasses.replace(load_scenario(SCENARIO), arcs=arcs), alt_km)
    settings = dataclasses.replace(SimulationSettings(), model_dir=model_dir)
    r = simulate(sc, name, seed=seed, alpha_deg=alpha_deg, settings=settings)
    return float(r.miss_distance_m), float(r.dv_used_mps)


def report(label: str, x: np.ndarray, ref: np.ndarray | None) -> str:
    """One line: means, and the paired comparison with ``ref`` (missions x (miss, dv))."""
    line = (f"{label:40s} miss {x[:, 0].mean():7.1f} m  p95 {np.percentile(x[:, 0], 95):7.1f} m  "
            f"dv {x[:, 1].mean():.3f} m/s")
    if ref is not None:
        d = x - ref
        se = d.std(axis=0, ddof=1) / np.sqrt(len(d))
        line += (f" | vs first: miss {d[:, 0].mean():+.1f} +- {se[0]:.1f} m "
                 f"(better in {int((d[:, 0] < 0).sum())}/{len(d)}), "
                 f"dv {d[:, 1].mean():+.3f} +- {se[1]:.3f} m/s")
    return line


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("variants", nargs="+", help="controller or controller:MODEL_DIR, optionally "
                                                "@oblique or @separate; the first is the "
                                                "reference")
    ap.add_argument("--alpha", type=float, default=20.0, help="pointing sigma [deg] (20)")
    ap.add_argument("--runs", type=int, default=100, help="missions per variant (100)")
    ap.add_argument("--seed", type=int, default=1000, help="first seed (1000)")
    ap.add_argument("--workers", type=int, default=2, help="local processes (2)")
    ap.add_argument("--json", type=Path, default=None, help="write every mission's (miss, dv)")
    args = ap.parse_args(argv)
    try:
        variants = [parse_variant(v) for v in args.variants]
        parse_alpha_grid(str(args.alpha))  # montecarlo's check: finite, in [0, 90] deg
        if args.runs < 2 or args.seed < 0 or args.workers < 1:
            raise InputError("--runs must be >= 2, --seed >= 0 and --workers >= 1 "
                             f"(got {args.runs}, {args.seed}, {args.workers})")
    except InputError as err:
        print(f"paired_missions: {err}", file=sys.stderr)
        return 2
    jobs = [(args.seed + k, args.alpha, name, d, arcs) for name, d, arcs in variants
            for k in range(args.runs)]
    bar = {"total": len(jobs), "desc": "missions", "unit": "mission"}
    if args.workers == 1:  # in-process (also: no pickling of this script's functions)
        flown = [fly(job) for job in tqdm(jobs, **bar)]
    else:
        with ProcessPoolExecutor(max_workers=args.workers) as pool:
            flown = list(tqdm(pool.map(fly, jobs), **bar))
    results = np.array(flown).reshape(len(variants), args.runs, 2)
    for k, label in enumerate(args.variants):
        print(report(label, results[k], results[0] if k else None))
    if args.json:
        args.json.write_text(json.dumps({"alpha_deg": args.alpha, "seed": args.seed,
                                         "variants": args.variants,
                                         "missions": results.tolist()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
