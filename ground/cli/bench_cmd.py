"""``cubecorr bench``: host latencies of the flight functions, their peers and instruction counts.

Method and figures: docs/bench.md; measurement code: ground/bench.py.
"""

from __future__ import annotations

import argparse
import sys

from ground import bench


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "bench",
        help="host latency (median, p99) and callgrind instructions per flight function",
        description="Time one LSTM step (fixed and float), one GRU step, one EKF cycle, one "
        "plan solve and one flight-software tick (median and p99 over many calls after "
        "warm-up), the peers (ONNX Runtime and PyTorch eager, 1 thread, for the LSTM step; "
        "filterpy for the EKF cycle) in the same run with the ratios, and the instructions "
        "per call counted by valgrind --tool=callgrind.",
    )
    p.add_argument("--quick", action="store_true",
                   help="few samples and a short callgrind loop (about 15 s; figures are "
                        "noisier, the instruction counts are exact for the smaller loop)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def _progress_bar(stages: int):
    """tqdm on stderr, one tick per stage; None when tqdm is missing."""
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency of the ground tools
        return None
    return tqdm(total=stages, file=sys.stderr, desc="bench", leave=False,
                bar_format="{desc}: {n_fmt}/{total_fmt} {postfix}")


def run(args: argparse.Namespace) -> dict:
    settings = bench.BenchSettings.quick_settings() if args.quick else bench.BenchSettings()
    bar = _progress_bar(3 + settings.rounds)  # fixtures, set-up, the rounds, callgrind
    first = [True]

    def progress(label: str) -> None:
        if bar is None:
            return
        if not first[0]:
            bar.update(1)
        first[0] = False
        bar.set_postfix_str(label)

    try:
        result = bench.run_bench(settings, progress)
    finally:
        if bar is not None:
            bar.update(bar.total - bar.n)
            bar.close()
    out = result.as_dict()
    out["_result"] = result
    return out


def render(out: dict) -> str:
    fns, peers = out["functions"], out["peers"]
    lines = [
        f"host latency per call (median / p99 over many calls after warm-up), "
        f"{'quick' if out['quick'] else 'full'} run; fixed-point kernel {out['fixed_kernel']}",
        f"  {'function':18s} {'median us':>10s} {'p99 us':>10s} {'instructions':>13s}  timer",
    ]
    for name, f in fns.items():
        lines.append(f"  {name:18s} {f['median_us']:10.2f} {f['p99_us']:10.2f} "
                     f"{f['instructions']:13,d}  {f['timer']}, {f['samples']} calls")
    lines.append(f"  instructions: callgrind, inclusive count of the C++ entry point over "
                 f"{out['callgrind_iterations']} calls / calls "
                 f"(fixed-point kernel {out['callgrind_kernel']} under valgrind)")
    lines.append("peers (same work, same run; ratio = peer median / ours)")
    for name, p in peers.items():
        ratios = ", ".join(f"{r:.1f}x {k}" for k, r in p["ratios"].items())
        lines.append(f"  {name:18s} {p['median_us']:10.2f} {p['p99_us']:10.2f}  -> {ratios}")
    return "\n".join(lines)
