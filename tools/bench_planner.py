#!/usr/bin/env python3
"""Benchmark one J2 plan solve (a benchmark, not a test).

The default scenario (ground/data/default_scenario.toml), finite and impulsive burns, for the
planner's default choice (``cheapest``: the hybrid sequence here) and, as the in-run peer, the
paper's node sequence (``nodes``):
  - native: every sample is one ``flight._core.plan_bench(request, config, 1)`` call, i.e. one
    solve timed inside C++ (std::chrono::steady_clock, no Python in the timed region);
  - bindings: ``flight._core.Planner.plan`` called from Python (argument conversion, the solve,
    and the returned Plan object).
The samples of all rows are taken interleaved, round-robin in chunks, so that load from other
jobs on the machine hits every row alike. Best, median and mean per solve are reported; the
median is held against the target, because on a shared machine the mean follows the load.
Target: < 100 us per native solve. The Cortex-M7 instruction count comes with the Timing issue;
``cubecorr bench`` reports the host callgrind count of the same solve.

    python tools/bench_planner.py [--n 2000] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

from flight import _core
from ground.scenario import load_scenario

TARGET_US = 100.0
CHUNKS = 10


def _config(mode: str, plane_change: str) -> _core.PlannerConfig:
    sc = load_scenario(None)
    cfg = _core.PlannerConfig()
    cfg.mass_kg = sc.spacecraft.mass_kg
    cfg.thrust_n = sc.thruster.thrust_n
    cfg.isp_s = sc.thruster.isp_s
    cfg.mode = _core.ThrustMode.impulsive if mode == "impulsive" else _core.ThrustMode.finite
    cfg.plane_change = getattr(_core.PlaneChange, plane_change)
    return cfg


def _stats(samples_s: list[float]) -> tuple[float, float, float]:
    us = [x * 1e6 for x in samples_s]
    return min(us), statistics.median(us), sum(us) / len(us)


def bench(n: int) -> list[dict]:
    sc = load_scenario(None)
    req = _core.PlanRequest(sc.initial.elements, sc.target.elements, sc.window_s)
    rows = [(mode, pc) for mode in ("finite", "impulsive") for pc in ("cheapest", "nodes")]
    cfgs = {row: _config(*row) for row in rows}
    planners = {row: _core.Planner(cfgs[row]) for row in rows}
    native: dict[tuple[str, str], list[float]] = {row: [] for row in rows}
    bindings: dict[tuple[str, str], list[float]] = {row: [] for row in rows}
    per_chunk = max(1, n // CHUNKS)
    for _ in range(CHUNKS):
        for row in rows:
            _core.plan_bench(req, cfgs[row], 1)  # re-warm after the other rows
            for _ in range(per_chunk):
                native[row].append(_core.plan_bench(req, cfgs[row], 1)[1])
            for _ in range(per_chunk):
                t0 = time.perf_counter()
                planners[row].plan(req)
                bindings[row].append(time.perf_counter() - t0)
    out = []
    for row in rows:
        plan = planners[row].plan(req)
        nb, nm, na = _stats(native[row])
        bb, bm, ba = _stats(bindings[row])
        out.append({
            "mode": row[0],
            "plane_change": row[1],
            "hybrid": plan.transfer.hybrid,
            "n": len(native[row]),
            "native_best_us": nb,
            "native_median_us": nm,
            "native_mean_us": na,
            "bindings_best_us": bb,
            "bindings_median_us": bm,
            "bindings_mean_us": ba,
            "n_arcs": plan.n_arcs,
            "newton_iterations": plan.residuals.newton_iterations,
            "passes": plan.residuals.passes,
            "total_dv_mps": plan.total_dv_mps,
            "target_us": TARGET_US,
            "meets_target": nm < TARGET_US,
        })
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2000, help="solves per row and measurement")
    ap.add_argument("--json", action="store_true", help="print one JSON object only")
    args = ap.parse_args(argv)
    rows = bench(args.n)
    if args.json:
        print(json.dumps({"planner": rows}))
        return 0
    print(f"J2 plan solve, default scenario, {rows[0]['n']} solves per row, interleaved "
          f"(target: native median < {TARGET_US:.0f} us)")
    for r in rows:
        print(f"  {r['mode']:9s} {r['plane_change']:8s}: native best {r['native_best_us']:6.1f}"
              f" median {r['native_median_us']:6.1f} mean {r['native_mean_us']:6.1f} us | "
              f"bindings best {r['bindings_best_us']:6.1f} median {r['bindings_median_us']:6.1f}"
              f" us | {r['n_arcs']} arcs, {r['newton_iterations']} Newton, {r['passes']} pass, "
              f"{r['total_dv_mps']:.2f} m/s{'' if r['meets_target'] else '  (MISSES TARGET)'}")
    by = {(r["mode"], r["plane_change"]): r for r in rows}
    for mode in ("finite", "impulsive"):
        ratio = by[(mode, "cheapest")]["native_median_us"] / by[(mode, "nodes")]["native_median_us"]
        print(f"  {mode}: default / node-sequence median time = {ratio:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
