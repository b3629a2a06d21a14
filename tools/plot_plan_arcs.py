"""The separate-arc and the oblique-arc plans of a scenario, arc by arc (docs/planner.md
"Oblique arcs"; ground/plan_figure.py). Prints both totals and their ratio, and checks that
the oblique plan is the cheaper one and that each figure's CSV sums to its plan's total.

Usage: python tools/plot_plan_arcs.py [SCENARIO.toml] [--out docs/img]
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import math
import sys
from pathlib import Path

from flight.errors import InputError
from ground.plan_figure import plan_arcs
from ground.planning import plan_scenario
from ground.scenario import DEFAULT_SCENARIO, load_scenario

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default=str(DEFAULT_SCENARIO))
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "img")
    args = ap.parse_args(argv)
    try:
        sc = load_scenario(args.scenario)
        plans = {arcs: plan_scenario(dataclasses.replace(sc, arcs=arcs))
                 for arcs in ("separate", "oblique")}
    except InputError as err:
        print(f"plot_plan_arcs: {err}", file=sys.stderr)
        return 2
    files = plan_arcs(plans, args.out, "plan_arcs")
    sums = dict.fromkeys(plans, 0.0)
    with files.csv.open(encoding="utf-8") as fh:
        for row in csv.DictReader(fh):
            sums[row["plan"]] += math.hypot(float(row["dv_r_mps"]), float(row["dv_t_mps"]),
                                            float(row["dv_n_mps"]))
    bad = [label for label, p in plans.items()
           if not math.isclose(sums[label], p.total_dv_mps, rel_tol=1e-9)]
    if bad:
        print(f"plot_plan_arcs: the CSV of {', '.join(bad)} does not sum to its plan's dv",
              file=sys.stderr)
        return 1
    sep, obl = plans["separate"].total_dv_mps, plans["oblique"].total_dv_mps
    if not obl < sep:
        print(f"plot_plan_arcs: the oblique plan ({obl:.3f} m/s) is not below the separate one "
              f"({sep:.3f} m/s)", file=sys.stderr)
        return 1
    print(f"separate arcs {sep:.3f} m/s, oblique arcs {obl:.3f} m/s ({obl / sep:.3f} x): "
          f"{files.png}, {files.csv}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
