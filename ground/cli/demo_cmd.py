"""``cubecorr demo``: the main job end to end on the shipped default scenario (docs/demo.md)."""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import replace
from pathlib import Path

from flight.errors import InputError
from ground.cli.argtypes import float_arg


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo",
        help="plan, simulate, sweep alpha and time the flight functions on the default "
        "scenario; write a report with figures",
        description="On the shipped default scenario: (1) plan the J2 sequence next to the "
        "direct baseline, (2) fly the 30-day correction with every available controller, "
        "(3) run a small Monte Carlo sweep over alpha, (4) time the flight functions against "
        "a CPU budget, (5) write OUT/report.md and OUT/report.html with PNG figures (and a CSV "
        "of the numbers beside each). About 2-3 minutes on 2 cores; --quick is a reduced run.",
    )
    p.add_argument("--quick", action="store_true",
                   help="reduced run: sweep of 2 alphas x 1 run (open-loop, feedback), few "
                   "timing samples, no peers, callgrind or PIL")
    p.add_argument("--out", default="out/demo", help="output directory (default %(default)s)")
    p.add_argument("--alpha", type=float_arg, default=10.0,
                   help="pointing error sigma of the single missions [deg] (default 10)")
    p.add_argument("--seed", type=int, default=1, help="base seed (default 1)")
    p.add_argument("--workers", type=int, default=2,
                   help="local worker processes of the sweep (default 2)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def run(args: argparse.Namespace) -> dict:
    from ground.demo import DemoSettings, run_demo

    if not math.isfinite(args.alpha):
        raise InputError(f"--alpha must be a finite pointing sigma in [0, 90] deg "
                         f"(got {args.alpha})")
    out = Path(args.out)
    base = DemoSettings.quick_settings(out) if args.quick else DemoSettings(out_dir=out)
    settings = replace(base, alpha_deg=args.alpha, seed=args.seed, workers=args.workers)

    def step(label: str) -> None:
        sys.stderr.write(f"demo: {label}\n")
        sys.stderr.flush()

    res = run_demo(settings, step)
    return to_dict(res)


def to_dict(res) -> dict:
    """The JSON view of a DemoResult (the summary rows ride along for the text view)."""
    from ground.report import summary_rows

    sims = {c: {k: v for k, v in r.as_dict().items() if k != "series"}
            for c, r in res.simulate.results.items()}
    t = res.timing
    return {
        "quick": res.settings.quick,
        "out_dir": str(res.settings.out_dir),
        "report_md": str(res.report_md),
        "report_html": str(res.report_html),
        "wall_s": res.wall_s,
        "plan": res.plan.__dict__,
        "simulate": {"alpha_deg": res.simulate.alpha_deg, "seed": res.simulate.seed,
                     "results": sims, "skipped": res.simulate.skipped,
                     "wall_s": res.simulate.wall_s},
        "sweep": {"campaign_id": res.sweep.campaign_id, "db": str(res.sweep.db),
                  "alphas_deg": res.sweep.alphas_deg, "controllers": res.sweep.controllers,
                  "runs_per_point": res.sweep.runs_per_point,
                  "runs_completed": res.sweep.runs_completed,
                  "points": [p.__dict__ for p in res.sweep.points],
                  "command": res.sweep.command, "wall_s": res.sweep.wall_s},
        "timing": {"profile": t.budget.profile, "budget_source": t.budget.source,
                   "mode": t.mode, "rows": [r.__dict__ for r in t.rows],
                   "verdicts": t.verdicts, "host_instructions": t.host_instructions,
                   "peers": t.peers, "pil": None if t.pil is None else t.pil.__dict__,
                   "pil_note": t.pil_note, "wall_s": t.wall_s},
        "figures": [str(f.png) for f in (*res.mission_figures, *res.sweep.figures,
                                         t.figure)],
        "_summary": summary_rows(res),
    }


def render(out: dict) -> str:
    rows = out["_summary"]
    w0 = max(len(r[0]) for r in rows)
    w1 = max(len(r[1]) for r in rows)
    lines = [f"{'step':<{w0}}  {'result':<{w1}}  wall [s]"]
    lines += [f"{a:<{w0}}  {b:<{w1}}  {c:>8}" for a, b, c in rows]
    lines.append(f"report: {out['report_md']} (HTML: {out['report_html']})")
    return "\n".join(lines)
