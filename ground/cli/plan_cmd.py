"""``cubecorr plan``: the J2-optimised manoeuvre plan of a scenario, next to the direct baseline."""

from __future__ import annotations

import argparse
import dataclasses
import math

from flight import constants
from flight.errors import InputError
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
    p.add_argument("--plane-change", choices=("cheapest", "nodes"), default="cheapest",
                   help="cheapest: the paper's node sequence or the hybrid (M2/M4 off the nodes, "
                   "taking part of the RAAN gap), whichever is cheaper (default); nodes: the "
                   "paper's sequence only")
    p.add_argument("--arcs", choices=("separate", "oblique"), default=None,
                   help="separate: M1 and M3 in tangential pairs of their own (the paper's); "
                   "oblique: flown as the tangential component of M2's and M4's arcs (finite "
                   "burns only). Default: the scenario's planner.arcs")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def _finite_or_none(x: float) -> float | None:
    """JSON has no NaN: None where the planner reports none."""
    return x if math.isfinite(x) else None


def run(args: argparse.Namespace) -> dict:
    sc = load_scenario(args.scenario)
    if getattr(args, "arcs", None) is not None:
        if args.arcs == "oblique" and sc.thruster.mode != "finite":
            raise InputError(f"--arcs oblique needs thruster.mode = 'finite' ({sc.source} has "
                             f"{sc.thruster.mode!r})")
        sc = dataclasses.replace(sc, arcs=args.arcs)
    p = plan_scenario(sc, getattr(args, "plane_change", "cheapest"))
    r = p.residuals
    t = p.transfer
    return {
        "scenario": sc.source,
        "mode": p.mode,
        "sequence": "hybrid" if t.hybrid else "nodes",
        "arcs": sc.arcs,
        # The half-width the arcs were split to, and the scenario's preferred one: they differ
        # where the burns fit the window only with wider arcs (docs/planner.md "Arc width").
        # None for impulsive burns, which have no width. Rounded as cubecorr dataset rounds it.
        "arc_half_angle_deg": _finite_or_none(round(rad_to_deg(p.arc_half_angle_rad), 12)),
        "preferred_arc_half_angle_deg": round(rad_to_deg(sc.arc_half_angle_rad), 12),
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
                "phase_rad": m.phase_rad,
                "raan_jump_rad": m.raan_jump_rad,
                "waypoint": qns_dict(m.waypoint),
            }
            for m in p.maneuvers
        ],
        "total_dv_mps": p.total_dv_mps,
        # None when no phasing orbit stays above the minimum perigee.
        "baseline_dv_mps": _finite_or_none(p.baseline.total_dv_mps),
        "transfer": {
            "a_m": t.a_m,
            "i_rad": t.i_rad,
            "k": t.k,
            "hybrid": t.hybrid,
            "split_raan_rad": t.split_raan_rad,
        },
        # Closed-form eq. 8 estimates that chose the sequence (None: no feasible candidate).
        "estimates": {
            "nodes_dv_mps": _finite_or_none(t.pure_estimate_mps),
            "hybrid_dv_mps": _finite_or_none(t.hybrid_estimate_mps),
        },
        "residuals": {
            "raan_rad": r.raan_rad,
            "u_rad": r.u_rad,
            "a_m": r.a_m,
            "i_rad": r.i_rad,
            "newton_iterations": r.newton_iterations,
        },
        "final_mass_kg": p.final_mass_kg,
    }


def _mps(x: float | None) -> str:
    return f"{x:.3f} m/s" if x is not None else "n/a"


def _split(out: dict) -> str:
    half, pref = out["arc_half_angle_deg"], out["preferred_arc_half_angle_deg"]
    if half is None:  # impulsive burns
        return ""
    text = f", split to 2 x {half:.2f} deg"
    if half > pref:
        text += (f" (widened from {pref:.2f} deg: the burns do not fit the window with "
                 "narrower arcs)")
    return text


def render(out: dict) -> str:
    tr = out["transfer"]
    base = out["baseline_dv_mps"]
    est = out["estimates"]
    if tr["hybrid"]:
        sequence = (f"hybrid: M2/M4 off the nodes take {rad_to_deg(tr['split_raan_rad']):.4f} deg "
                    "of the RAAN gap, drift the rest")
    else:
        sequence = "the paper's: M2/M4 at the nodes, RAAN by drift alone"
    lines = [
        f"J2 plan ({out['mode']} burns, window {out['window_s'] / DAY_S:.2f} days): "
        f"total dv {out['total_dv_mps']:.3f} m/s; direct baseline {_mps(base)}",
        f"  sequence {sequence} (closed-form estimates: nodes {_mps(est['nodes_dv_mps'])}, "
        f"hybrid {_mps(est['hybrid_dv_mps'])})",
        "  arcs " + ("oblique: M1 flown inside M2's arcs, M3 inside M4's"
                     if out["arcs"] == "oblique"
                     else "separate: M1 and M3 in tangential pairs of their own") + _split(out),
        f"  transfer orbit: mean altitude {(tr['a_m'] - constants.R_EARTH) / KM:.3f} km, "
        f"i {rad_to_deg(tr['i_rad']):.5f} deg, k = {tr['k']} revolutions",
        "  manoeuvre   arcs   start [d]    end [d]   burn [s]   dv [m/s]  u mod 180 [deg]",
    ]
    for m in out["maneuvers"]:
        lines.append(f"  {m['name']:<10} {m['n_arcs']:5d} {m['t_start_s'] / DAY_S:10.4f} "
                     f"{m['t_end_s'] / DAY_S:10.4f} {m['burn_time_s']:10.1f} {m['dv_mps']:10.4f}"
                     f" {rad_to_deg(m['phase_rad']):8.2f}")
    res = out["residuals"]
    lines.append(f"  model residuals at the window end: RAAN {res['raan_rad']:.2e} rad, "
                 f"u {res['u_rad']:.2e} rad, a {res['a_m']:.2e} m "
                 f"({res['newton_iterations']} Newton steps)")
    if base is None:
        lines.append("  (no direct baseline: no phasing orbit above the minimum perigee)")
    return "\n".join(lines)
