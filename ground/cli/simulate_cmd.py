"""``cubecorr simulate``: one closed-loop mission of a scenario (docs/closed-loop.md)."""

from __future__ import annotations

import argparse
import math
import sys

from flight.errors import InputError
from ground.cli.argtypes import float_arg
from ground.scenario import load_scenario
from ground.simulation import CONTROLLERS, LATER_CONTROLLERS, SimulationSettings, simulate
from ground.units import KM

#: Progress bar for runs longer than this many simulated days.
PROGRESS_MIN_DAYS = 1.0


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate",
        help="fly one closed-loop mission (truth model <-> flight-software tick)",
        description="Plan the scenario's J2 sequence onboard, fly it in the truth model with "
        "GNSS, the EKF and the chosen corrector, and report the miss distance to the target "
        "slot, the distance to the target orbit, the final mean-element errors, dv and "
        "propellant.",
    )
    p.add_argument("scenario", help="scenario TOML file (docs/scenario.md)")
    p.add_argument("--controller", default=None,
                   help=f"corrector: {', '.join(CONTROLLERS)} (default: the scenario's "
                   "[controller] name)")
    p.add_argument("--seed", type=int, default=None, help="random seed (default: [run] seed)")
    p.add_argument("--alpha", type=float_arg, default=None,
                   help="pointing error sigma [deg], 0..90 (default: the scenario's "
                   "errors.pointing_sigma_deg)")
    p.add_argument("--model-dir", default="",
                   help="lstm/gru/lstm-float: model directory (default: the shipped models, "
                   "ground/data/models)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def run(args: argparse.Namespace) -> dict:
    sc = load_scenario(args.scenario)
    controller = args.controller if args.controller is not None else sc.controller
    if controller not in CONTROLLERS:
        later = " (not built yet)" if controller in LATER_CONTROLLERS else ""
        raise InputError(f"--controller must be one of {', '.join(CONTROLLERS)} "
                         f"(got {controller!r}{later})")
    if args.alpha is not None and not (math.isfinite(args.alpha) and 0.0 <= args.alpha <= 90.0):
        raise InputError(f"--alpha must be a finite pointing sigma in [0, 90] deg "
                         f"(got {args.alpha})")
    if args.seed is not None and args.seed < 0:
        raise InputError(f"--seed must be >= 0 (got {args.seed})")

    bar = None
    progress = None
    if sc.window_s / 86400.0 >= PROGRESS_MIN_DAYS and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=1000, desc=f"simulate {controller}", unit="‰", file=sys.stderr,
                   leave=False)

        def progress(frac: float) -> None:
            bar.update(round(frac * 1000) - bar.n)
    try:
        res = simulate(sc, controller, seed=args.seed, alpha_deg=args.alpha,
                       on_progress=progress,
                       settings=SimulationSettings(model_dir=args.model_dir))
    finally:
        if bar is not None:
            bar.close()
    out = res.as_dict()
    out.pop("series")
    out["scenario"] = sc.source
    return out


def render(out: dict) -> str:
    err = out["final_mean_element_errors"]
    rtn = out["miss_rtn_m"]
    return "\n".join([
        f"{out['controller']} (seed {out['seed']}, alpha {out['alpha_deg']:g} deg): "
        f"{out['arcs_flown']} arcs, {out['replans']} re-plans, {out['wall_s']:.2f} s",
        f"  miss distance to the slot   {out['miss_distance_m'] / KM:12.3f} km "
        f"(RTN {rtn[0]:.0f}, {rtn[1]:.0f}, {rtn[2]:.0f} m)",
        f"  min distance to the orbit   {out['min_distance_to_orbit_m']:12.1f} m "
        f"(at {out['min_distance_to_orbit_t_s'] / 86400.0:.2f} d; "
        f"{out['final_distance_to_orbit_m']:.1f} m at the end)",
        f"  final mean-element errors   a {err['a_m']:.2f} m, i {err['i_rad']:.3e} rad, "
        f"RAAN {err['raan_rad']:.3e} rad, u {err['u_rad']:.3e} rad",
        f"  dv used / planned           {out['dv_used_mps']:.3f} / {out['dv_planned_mps']:.3f} m/s",
        f"  propellant                  {out['propellant_kg'] * 1e3:.1f} g"
        + (" (tank ran dry)" if out.get("propellant_exhausted") else ""),
        f"  terminal trims              {out['fsw_counters'].get('trims', 0)} "
        f"({out['fsw_counters'].get('dv_trims_mps', 0.0):.3f} m/s)",
    ] + ([f"  ended by re-entry            at {out['end_t_s'] / 86400.0:.3f} d"]
         if out.get("status") == "reentry" else []))
