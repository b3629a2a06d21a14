"""Benchmark: the HIL real-time factor (simulated seconds per wall-clock second) of a mission
with the flight software in its own process (cubecorr-fsw, CCSDS packets over loopback UDP in
lockstep), against the in-process closed loop (`cubecorr simulate`) run in the same process
on the same scenario and seed.

Both runs fly the same mission through ground.simulation.simulate; the HIL one drives the
ground.hil proxy, one packet exchange per tick. The script checks that both end at the same
final state (bit for bit) before it prints the wall times, the two real-time factors and their
ratio (the cost of the process boundary and the packet codec). Repeats: best and median.

Usage: python tools/bench_hil.py [SCENARIO.toml] [--controller NAME] [--seed N]
                                 [--repeats R] [--json]
(default: ground/data/default_scenario.toml, the 30-day scenario, its controller, seed 1)
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

from ground.hil.runner import run_hil
from ground.scenario import load_scenario
from ground.simulation import simulate

DEFAULT = Path(__file__).resolve().parents[1] / "ground" / "data" / "default_scenario.toml"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default=str(DEFAULT))
    ap.add_argument("--controller", default=None)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    sc = load_scenario(args.scenario)
    controller = args.controller or sc.controller
    walls_in, walls_hil = [], []
    same = True
    packets = 0
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        ref = simulate(sc, controller, seed=args.seed)
        walls_in.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        hil = run_hil(sc, controller, seed=args.seed)
        walls_hil.append(time.perf_counter() - t0)
        same = same and hil.simulation.final_r_eci_m == ref.final_r_eci_m
        packets = hil.link.sent
    window = sc.window_s
    out = {
        "scenario": sc.source, "controller": controller, "seed": args.seed,
        "window_s": window, "repeats": args.repeats, "packets_per_run": packets,
        "final_state_identical": same,
        "in_process_wall_s": {"best": min(walls_in), "median": statistics.median(walls_in)},
        "hil_wall_s": {"best": min(walls_hil), "median": statistics.median(walls_hil)},
        "in_process_real_time_factor": window / min(walls_in),
        "hil_real_time_factor": window / min(walls_hil),
        "hil_over_in_process_wall": min(walls_hil) / min(walls_in),
        "hil_us_per_packet": 1e6 * min(walls_hil) / max(packets, 1),
    }
    if args.json:
        print(json.dumps(out))
        return
    print(f"{controller}, {window / 86400:.0f} days, seed {args.seed}, {args.repeats} repeats; "
          f"final state identical: {same}")
    print(f"  in-process simulate  best {min(walls_in):7.2f} s  median "
          f"{statistics.median(walls_in):7.2f} s  real-time factor {window / min(walls_in):10.0f}")
    rtf_hil = window / min(walls_hil)
    print(f"  HIL (cubecorr-fsw)   best {min(walls_hil):7.2f} s  median "
          f"{statistics.median(walls_hil):7.2f} s  real-time factor {rtf_hil:10.0f}")
    print(f"  HIL / in-process wall time {min(walls_hil) / min(walls_in):.1f}x; "
          f"{packets} packet exchanges, {out['hil_us_per_packet']:.1f} us each")


if __name__ == "__main__":
    main()
