"""``cubecorr pil``: processor-in-the-loop timing on an emulated Cortex-M7 (docs/pil.md)."""

from __future__ import annotations

import argparse
from pathlib import Path

from flight.errors import InputError
from ground import cpu_profiles, pil


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "pil",
        help="cross-build the flight core for Cortex-M7, run it on qemu, count instructions",
        description="Cross-compiles the fixed-point inference core, the EKF, the planner and the "
        "full flight-software tick (LSTM corrector) with arm-none-eabi-gcc, runs them on "
        "qemu-system-arm -M mps2-an500 with -icount shift=0, checks their outputs bit for bit "
        "against the host module and reports instructions per function (and per tick class), "
        "estimated time on a CPU profile, and the flash/RAM footprint. Needs a source checkout.",
    )
    p.add_argument("--profile", choices=cpu_profiles.names(),
                   default=cpu_profiles.DEFAULT_PROFILE,
                   help="CPU budget profile from ground/data/cpu_profiles.toml (default stm32f7)")
    p.add_argument("--small-only", action="store_true",
                   help="only the small (2 x 32) network cases, no EKF or planner + tick image")
    p.add_argument("--build-dir", type=Path, default=pil.ROOT / "build" / "pil",
                   help="where the generated vectors and the image go")
    p.add_argument("--timeout", type=float, default=300.0, help="qemu timeout [s]")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def run(args: argparse.Namespace) -> dict:
    if not pil.TARGET_DIR.is_dir():
        raise InputError(f"pil needs the source checkout's {pil.TARGET_DIR} (not installed with "
                         "the package): run it from a clone")
    if not args.timeout > 0:
        raise InputError(f"--timeout must be > 0 s (got {args.timeout})")
    specs = pil.TEST_CASES if args.small_only else pil.ALL_CASES
    try:
        result = pil.run_pil(specs, args.build_dir, args.profile, args.timeout,
                             with_core=not args.small_only)
    except pil.ToolchainMissingError as err:
        raise InputError(f"pil: {err}") from err
    out = pil.to_json(result)
    out["_table"] = pil.render_table(result)
    return out


def render(out: dict) -> str:
    return out["_table"]
