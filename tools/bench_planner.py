#!/usr/bin/env python3
"""Benchmark one J2 plan solve (a benchmark, not a test).

The default scenario (ground/data/default_scenario.toml), finite and impulsive burns:
  - native: flight._core.plan_bench runs N solves in one call (no Python in the loop) and
    reports the best and mean time per solve (std::chrono::steady_clock);
  - bindings: flight._core.Planner.plan called from Python (argument conversion, the solve,
    and the returned Plan object), best and mean of N calls.
Target: < 100 us per native solve. The Cortex-M7 instruction count comes with the Timing issue.

    python tools/bench_planner.py [--n 2000] [--json]
"""

from __future__ import annotations

import argparse
import json
import time

from flight import _core
from ground.scenario import load_scenario

TARGET_US = 100.0


def bench(mode: str, n: int) -> dict:
    sc = load_scenario(None)
    cfg = _core.PlannerConfig()
    cfg.mass_kg = sc.spacecraft.mass_kg
    cfg.thrust_n = sc.thruster.thrust_n
    cfg.isp_s = sc.thruster.isp_s
    cfg.mode = _core.ThrustMode.impulsive if mode == "impulsive" else _core.ThrustMode.finite
    req = _core.PlanRequest(sc.initial.elements, sc.target.elements, sc.window_s)
    native_best, native_mean = _core.plan_bench(req, cfg, n)
    planner = _core.Planner(cfg)
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        plan = planner.plan(req)
        times.append(time.perf_counter() - t0)
    return {
        "mode": mode,
        "n": n,
        "native_best_us": native_best * 1e6,
        "native_mean_us": native_mean * 1e6,
        "bindings_best_us": min(times) * 1e6,
        "bindings_mean_us": sum(times) / n * 1e6,
        "n_arcs": plan.n_arcs,
        "newton_iterations": plan.residuals.newton_iterations,
        "passes": plan.residuals.passes,
        "total_dv_mps": plan.total_dv_mps,
        "target_us": TARGET_US,
        "meets_target": native_mean * 1e6 < TARGET_US,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2000, help="solves per measurement")
    ap.add_argument("--json", action="store_true", help="print one JSON object only")
    args = ap.parse_args(argv)
    rows = [bench(mode, args.n) for mode in ("finite", "impulsive")]
    if args.json:
        print(json.dumps({"planner": rows}))
        return 0
    print(f"J2 plan solve, default scenario, {args.n} solves each (target < {TARGET_US:.0f} us "
          "native)")
    for r in rows:
        print(f"  {r['mode']:9s}: native best {r['native_best_us']:7.1f} us, mean "
              f"{r['native_mean_us']:7.1f} us | bindings best {r['bindings_best_us']:7.1f} us, "
              f"mean {r['bindings_mean_us']:7.1f} us | {r['n_arcs']} arcs, "
              f"{r['newton_iterations']} Newton steps, {r['passes']} pass(es)"
              f"{'' if r['meets_target'] else '  (MISSES TARGET)'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
