"""``cubecorr hil``: one mission with the flight software as its own process, over the CCSDS
packet link, optionally with injected faults (docs/hil.md)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from flight.errors import InputError
from ground.cli import simulate_cmd
from ground.cli.argtypes import float_arg
from ground.hil.faults import PRESETS, parse_faults
from ground.hil.runner import HilSettings, run_hil
from ground.scenario import load_scenario
from ground.simulation import CONTROLLERS, LATER_CONTROLLERS
from ground.units import KM

#: The correctors the flight software process flies (the others are ground-only: the ONNX
#: Runtime lstm-float and the clairvoyant oracle).
HIL_CONTROLLERS = ("open-loop", "feedback", "lstm", "gru")
#: ``--faults sweep``: the fault-free run and then each preset, one at a time.
SWEEP = tuple(PRESETS)


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "hil",
        help="fly one mission with cubecorr-fsw as its own process (HIL, CCSDS link)",
        description="Start the cubecorr-fsw flight-software process, fly the scenario in the "
        "truth model here and exchange CCSDS Space Packets with it in lockstep; report the "
        "same figures as `cubecorr simulate`, plus the link counters. --faults injects link "
        "and hardware faults (docs/hil.md); --faults sweep runs each preset next to the "
        "fault-free run.",
    )
    p.add_argument("scenario", help="scenario TOML file (docs/scenario.md)")
    p.add_argument("--controller", default=None,
                   help=f"corrector: {', '.join(HIL_CONTROLLERS)} (lstm, gru: the shipped "
                   "flight blob, uploaded to the FSW; default: the scenario's)")
    p.add_argument("--seed", type=int, default=None, help="random seed (default: [run] seed)")
    p.add_argument("--alpha", type=float_arg, default=None,
                   help="pointing error sigma [deg], 0..90 (default: the scenario's)")
    p.add_argument("--faults", default="none",
                   help="fault spec: key=value items loss, corrupt, duplicate, reorder, "
                   "gnss-outage=D@T, thruster-fail=K, seed; or a preset "
                   f"({', '.join(PRESETS)}); or 'sweep' (default: none)")
    p.add_argument("--fsw", default=None,
                   help="path of the cubecorr-fsw binary (default: $CUBECORR_FSW, then the "
                   "installed flight/bin, then build/dev)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def _check(args: argparse.Namespace, controller: str) -> None:
    if controller not in HIL_CONTROLLERS:
        why = (" (not built yet)" if controller in LATER_CONTROLLERS else
               " (ground-only: it does not run in the flight software)"
               if controller in CONTROLLERS else "")
        raise InputError(f"--controller must be one of {', '.join(HIL_CONTROLLERS)} "
                         f"(got {controller!r}{why})")
    if args.alpha is not None and not (0.0 <= args.alpha <= 90.0):
        raise InputError(f"--alpha must be a finite pointing sigma in [0, 90] deg "
                         f"(got {args.alpha})")
    if args.seed is not None and args.seed < 0:
        raise InputError(f"--seed must be >= 0 (got {args.seed})")


def run(args: argparse.Namespace) -> dict:
    sc = load_scenario(args.scenario)
    controller = args.controller if args.controller is not None else sc.controller
    _check(args, controller)
    names = SWEEP if args.faults.strip() == "sweep" else (args.faults,)
    specs = [(name, parse_faults(name)) for name in names]  # all parsed before any run
    settings = HilSettings(binary=Path(args.fsw) if args.fsw else None)
    runs = []
    for name, spec in specs:
        if len(specs) > 1:
            sys.stderr.write(f"cubecorr hil: faults {name} ...\n")
        res = run_hil(sc, controller, seed=args.seed, alpha_deg=args.alpha, faults=spec,
                      settings=settings)
        out = res.as_dict()
        out.pop("series")
        out["faults_name"] = name
        runs.append(out)
    base = runs[0]
    if len(runs) == 1:
        base["scenario"] = sc.source
        return base
    return {
        "scenario": sc.source, "controller": controller, "seed": base["seed"],
        "alpha_deg": base["alpha_deg"],
        "fault_free_miss_m": base["miss_distance_m"],
        "sweep": [{"faults": r["faults_name"], "spec": r["hil"]["faults"],
                   "miss_distance_m": r["miss_distance_m"],
                   "miss_change_m": r["miss_distance_m"] - base["miss_distance_m"],
                   "dv_used_mps": r["dv_used_mps"], "arcs_flown": r["arcs_flown"],
                   "finite": all(abs(x) < float("inf") for x in r["final_r_eci_m"]),
                   "link": r["hil"]["link"], "fsw_link_counters": r["hil"]["fsw_link_counters"],
                   "wall_s": r["hil"]["wall_s"]} for r in runs],
    }


def _render_one(out: dict) -> str:
    h = out["hil"]
    c = h["fsw_link_counters"]
    lk = h["link"]
    lines = [simulate_cmd.render(out),
             f"  HIL link ({h['faults']})        {lk['sent']} packets, "
             f"{lk['retransmissions']} retransmissions, real-time factor "
             f"{h['real_time_factor']:.0f}",
             f"  FSW counters                rx {c['rx_datagrams']}, accepted "
             f"{c['rx_accepted']}, CRC errors {c['rx_crc_errors']}, malformed "
             f"{c['rx_malformed']}, duplicates {c['seq_duplicates']}, out of order "
             f"{c['seq_out_of_order']}, thruster failures {c['thruster_failures']}"]
    return "\n".join(lines)


def render(out: dict) -> str:
    if "sweep" not in out:
        return _render_one(out)
    lines = [f"{out['controller']} (seed {out['seed']}, alpha {out['alpha_deg']:g} deg), "
             f"fault-free miss {out['fault_free_miss_m'] / KM:.3f} km",
             f"  {'faults':<15}{'miss [km]':>12}{'change [m]':>14}{'dv [m/s]':>10}"
             f"{'arcs':>6}{'retx':>7}{'CRC':>6}{'dup':>6}{'ooo':>6}"]
    for r in out["sweep"]:
        c = r["fsw_link_counters"]
        lines.append(f"  {r['faults']:<15}{r['miss_distance_m'] / KM:12.3f}"
                     f"{r['miss_change_m']:14.1f}{r['dv_used_mps']:10.3f}{r['arcs_flown']:6d}"
                     f"{r['link']['retransmissions']:7d}{c['rx_crc_errors']:6d}"
                     f"{c['seq_duplicates']:6d}{c['seq_out_of_order']:6d}")
    return "\n".join(lines)
