"""argparse value types shared by the subcommands."""

from __future__ import annotations

import argparse


def float_arg(text: str) -> float:
    """A float for argparse: a non-number is a usage error (one line, exit 2), not a traceback.
    Range checks stay with the code that owns the value, which names the allowed range."""
    try:
        return float(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from err
