"""The cheapest first-order transfer of a scenario against its plan, and the pointing bound.

    .venv/bin/python tools/transfer_bound.py [SCENARIO.toml] [--bin-s 300] [--alpha 0,10,20]
        [--window-days D] [--json]

For every alpha: the cheapest transfer whose mean achieved impulses reach the slot when every
arc's direction carries N(0, alpha) per axis (``ground/transfer_bound.py``: an LP over impulse
bins with the thruster's capacity, re-linearised about its own path until it flies to the
slot), on each of the three revolution branches nearest the free coast's phase gap, next to
the planner's plan. Any causal controller needs at least the cheapest such transfer in the
mean; the one found is a transfer that exists, so ``bound / plan`` is an upper bound on that
lower bound, relative to the plan (docs/closed-loop.md, "Session 10"). Needs ~0.5-2 min per
(alpha, branch) at 300 s bins on one core.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace

import numpy as np

from flight.constants import G0
from flight.errors import InputError
from ground import transfer_bound as tb
from ground.planning import plan_scenario
from ground.scenario import load_scenario

#: The capacity is the thruster's acceleration at the mass left after spending this many
#: times the plan (Tsiolkovsky): the acceleration only grows as the tank empties, and a larger
#: capacity only lowers the bound, so the bound holds for missions that spend up to twice the
#: plan (the closed loop spends 1.04-1.53 x, docs/closed-loop.md).
_SPENT_OVER_PLAN_FOR_CAPACITY = 2.0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default=None)
    ap.add_argument("--bin-s", type=float, default=300.0)
    ap.add_argument("--alpha", default="0,10,20", help="pointing sigma per axis [deg]")
    ap.add_argument("--window-days", type=float, default=None,
                    help="window (default the scenario's)")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    try:
        sc = load_scenario(args.scenario)
        try:
            alphas = [float(a) for a in args.alpha.split(",")]
        except ValueError:
            raise InputError(f"--alpha must be a comma-separated list of degrees (got "
                             f"{args.alpha!r})") from None
        if any(not np.isfinite(a) or a < 0 for a in alphas):
            raise InputError(f"--alpha must be angles >= 0 deg (got {args.alpha})")
        window = sc.window_s if args.window_days is None else args.window_days * 86400.0
        if args.window_days is not None:
            sc = replace(sc, window_s=window)
        plan = plan_scenario(sc)
        m_min = sc.spacecraft.mass_kg * np.exp(
            -_SPENT_OVER_PLAN_FOR_CAPACITY * plan.total_dv_mps / (sc.thruster.isp_s * G0))
        accel = sc.thruster.thrust_n / m_min
        rows = []
        for alpha in alphas:
            factor = tb.pointing_factor(np.deg2rad(alpha))
            for revs in (-1, 0, 1):
                f = tb.flyable_transfer(sc.initial.elements, sc.target.elements, window,
                                        args.bin_s, accel, revs, factor, args.rounds)
                rows.append({"alpha_deg": alpha, "revolutions": revs, "cost_mps": f.cost_mps,
                             "bound_over_plan": f.cost_mps / plan.total_dv_mps,
                             "rounds_mps": list(f.costs_mps),
                             "final_error": f.final_error.tolist()})
                print(f"alpha {alpha:4.1f} deg, branch {revs:+d}: {f.cost_mps:7.3f} m/s "
                      f"({f.cost_mps / plan.total_dv_mps:.3f} x plan), flown to "
                      f"da {f.final_error[0]:+.1f} m, du {f.final_error[5]:+.1e} rad",
                      file=sys.stderr, flush=True)
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    out = {"plan_dv_mps": plan.total_dv_mps, "window_s": window, "bin_s": args.bin_s,
           "accel_max_mps2": accel, "rows": rows}
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    print(f"plan: {plan.total_dv_mps:.3f} m/s (transfer k = {plan.transfer.k}, "
          f"a_t - a0 = {(plan.transfer.a_m - sc.initial.elements.a) / 1e3:+.2f} km)")
    print("| alpha [deg] | branch | cheapest mean-reaching transfer [m/s] | / plan |")
    print("|---|---|---|---|")
    for r in rows:
        print(f"| {r['alpha_deg']:g} | {r['revolutions']:+d} | {r['cost_mps']:.2f} | "
              f"{r['bound_over_plan']:.3f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
