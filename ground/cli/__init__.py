"""The ``cubecorr`` command line.

Every subcommand accepts ``--json`` (one JSON object on stdout, nothing else there). Bad input
exits with code 2 and a single line on stderr that names the problem.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

from flight.errors import InputError
from ground.cli import (
    bench_cmd,
    dataset_cmd,
    demo_cmd,
    export_cmd,
    hil_cmd,
    montecarlo_cmd,
    pil_cmd,
    plan_cmd,
    propagate_cmd,
    simulate_cmd,
    train_cmd,
)

EXIT_OK = 0
EXIT_BAD_INPUT = 2

#: Subcommand modules: each has ``add_parser(subparsers)``, ``run(args) -> dict`` and
#: ``render(result) -> str``. Keys of the result that start with ``_`` feed the text view only
#: and are left out of ``--json``.
COMMANDS = {
    "propagate": propagate_cmd,
    "plan": plan_cmd,
    "simulate": simulate_cmd,
    "montecarlo": montecarlo_cmd,
    "bench": bench_cmd,
    "pil": pil_cmd,
    "hil": hil_cmd,
    "demo": demo_cmd,
    "dataset": dataset_cmd,
    "train": train_cmd,
    "export": export_cmd,
}


class OneLineErrorParser(argparse.ArgumentParser):
    """argparse prints usage plus an error; the CLI contract is one line and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(EXIT_BAD_INPUT)


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineErrorParser(
        prog="cubecorr",
        description="Onboard orbit correction for CubeSats: J2-optimised planning, EKF, LSTM.",
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=OneLineErrorParser)
    for module in COMMANDS.values():
        module.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    module = COMMANDS[args.command]
    try:
        result = module.run(args)
    except InputError as err:
        sys.stderr.write(f"cubecorr {args.command}: error: {err}\n")
        return EXIT_BAD_INPUT
    if args.json:
        public = {k: v for k, v in result.items() if not k.startswith("_")}
        sys.stdout.write(json.dumps(public, allow_nan=False) + "\n")
    else:
        sys.stdout.write(module.render(result) + "\n")
    return EXIT_OK


if __name__ == "__main__":
    raise SystemExit(main())
