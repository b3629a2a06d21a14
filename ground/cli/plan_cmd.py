"""``cubecorr plan``: the J2-optimised manoeuvre plan of a scenario, next to the direct baseline."""

from __future__ import annotations

import argparse
import math

from flight import constants
from ground.planning import plan_scenario
from ground.scenario import load_scenario
from ground.serialize import qns_dict
from ground.units import KM, rad_to_deg

DAY_S = 86400.0


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "plan",
        help="plan the J2-optimised four-burn correction of a scenario",
        description="Plan the J2-optimised sequence (a0->a_t, i0->i_t at the nodes, coast, "
        "a_t->a_f, i_t->i_f) that brings the spacecraft to the target slot within the "
        "scenario window, and compare its dv with the direct (no-J2) baseline.",
    )
    p.add_argument("scenario", help="scenario TOML file (docs/scenario.md)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def run(args: argparse.Namespace) -> dict:
    sc = load_scenario(args.scenario)
    p = plan_scenario(sc)
    r = p.residuals
    return {
        "scenario": sc.source,
        "mode": p.mode,
        "window_s": p.window_s,
        "burns": [
            {
                "maneuver": arc.maneuver + 1,
                "axis": arc.axis,
                "t_start_s": arc.t_start_s,
                "duration_s": arc.duration_s,
                "dv_rtn_mps": list(arc.dv_rtn_mps),
                "waypoint": qns_dict(arc.waypoint),
            }
            for arc in p.arcs
        ],
        "maneuvers": [
            {
                "name": m.name,
                "n_arcs": m.n_arcs,
                "t_start_s": m.t_start_s,
                "t_end_s": m.t_end_s,
                "burn_time_s": m.burn_time_s,
                "dv_mps": m.dv_mps,
                "waypoint": qns_dict(m.waypoint),
            }
            for m in p.maneuvers
        ],
        "total_dv_mps": p.total_dv_mps,
        # None when no phasing orbit stays above the minimum perigee (JSON has no NaN).
        "baseline_dv_mps": (p.baseline.total_dv_mps
                            if math.isfinite(p.baseline.total_dv_mps) else None),
        "transfer": {"a_m": p.transfer.a_m, "i_rad": p.transfer.i_rad, "k": p.transfer.k},
        "residuals": {
            "raan_rad": r.raan_rad,
            "u_rad": r.u_rad,
            "a_m": r.a_m,
            "i_rad": r.i_rad,
            "newton_iterations": r.newton_iterations,
        },
        "final_mass_kg": p.final_mass_kg,
    }


def render(out: dict) -> str:
    tr = out["transfer"]
    base = out["baseline_dv_mps"]
    base_text = f"{base:.3f} m/s" if base is not None else "n/a"
    lines = [
        f"J2 plan ({out['mode']} burns, window {out['window_s'] / DAY_S:.2f} days): "
        f"total dv {out['total_dv_mps']:.3f} m/s; direct baseline {base_text}",
        f"  transfer orbit: mean altitude {(tr['a_m'] - constants.R_EARTH) / KM:.3f} km, "
        f"i {rad_to_deg(tr['i_rad']):.5f} deg, k = {tr['k']} revolutions",
        "  manoeuvre   arcs   start [d]    end [d]   burn [s]   dv [m/s]",
    ]
    for m in out["maneuvers"]:
        lines.append(f"  {m['name']:<10} {m['n_arcs']:5d} {m['t_start_s'] / DAY_S:10.4f} "
                     f"{m['t_end_s'] / DAY_S:10.4f} {m['burn_time_s']:10.1f} {m['dv_mps']:10.4f}")
    res = out["residuals"]
    lines.append(f"  model residuals at the window end: RAAN {res['raan_rad']:.2e} rad, "
                 f"u {res['u_rad']:.2e} rad, a {res['a_m']:.2e} m "
                 f"({res['newton_iterations']} Newton steps)")
    if base is None:
        lines.append("  (no direct baseline: no phasing orbit above the minimum perigee)")
    return "\n".join(lines)
