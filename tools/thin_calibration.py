"""Thin a model directory's calibration sets to a size that can ship with the package.

``cubecorr train`` writes every episode of its dataset into ``calibration_all.npz`` (the
quantiser's calibration set) and the held-out episodes into ``calibration.npz`` (the export's
error reference, with labels). For the 1,000-episode models of session 11 these are 13 MB and
3 MB, against the 1 MB blob they describe; the shipped model directory keeps a deterministic
subset instead (docs/learning.md, "Session 11"):

- ``calibration_all.npz``: every ``--every``-th episode in dataset order (x0, x_every, ...),
  so training and held-out episodes stay in their proportion;
- ``calibration.npz``: the first ``--held`` held-out episodes, with their labels.

Run ``cubecorr export MODEL_DIR --requantize`` afterwards, so that the blob is calibrated on
exactly the files that ship (tests/test_nn_fixed_vs_float.py::
test_shipped_blobs_are_the_export_of_record). The files are rewritten in place.

Usage: python tools/thin_calibration.py MODEL_DIR [--every 10] [--held 20]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from flight.errors import InputError
from ground.train import CALIB_ALL_FILE, CALIB_FILE


def thinned(z: np.lib.npyio.NpzFile, keep: list[int]) -> dict[str, np.ndarray]:
    """Sequences ``keep`` of an x0, y0, x1, ... archive, renumbered from 0 (labels ``y`` kept
    where the archive has them)."""
    out: dict[str, np.ndarray] = {}
    for new, old in enumerate(keep):
        for key in ("x", "y"):
            if f"{key}{old}" in z.files:
                out[f"{key}{new}"] = z[f"{key}{old}"]
    return out


def count(z: np.lib.npyio.NpzFile) -> int:
    return sum(1 for k in z.files if k.startswith("x"))


def thin(model_dir: Path, every: int, held: int) -> tuple[int, int]:
    """Rewrite both calibration files of ``model_dir``; (sequences kept in each)."""
    if every < 1:
        raise InputError(f"every: {every} must be >= 1")
    if held < 1:
        raise InputError(f"held: {held} must be >= 1")
    try:
        z_all, z_held = np.load(model_dir / CALIB_ALL_FILE), np.load(model_dir / CALIB_FILE)
        keep_all = list(range(0, count(z_all), every))
        keep_held = list(range(min(held, count(z_held))))
        all_kept, held_kept = thinned(z_all, keep_all), thinned(z_held, keep_held)
    except (OSError, ValueError, KeyError) as err:
        raise InputError(f"model_dir {str(model_dir)!r}: calibration files missing or corrupt "
                         f"({err})") from err
    np.savez_compressed(model_dir / CALIB_ALL_FILE, **all_kept)
    np.savez_compressed(model_dir / CALIB_FILE, **held_kept)
    return len(keep_all), len(keep_held)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("model_dir", type=Path)
    ap.add_argument("--every", type=int, default=10, help="keep every N-th calibration episode")
    ap.add_argument("--held", type=int, default=20, help="held-out episodes to keep")
    args = ap.parse_args(argv)
    try:
        n_all, n_held = thin(args.model_dir, args.every, args.held)
    except InputError as err:
        print(f"thin_calibration: {err}", file=sys.stderr)
        return 2
    print(f"{args.model_dir}: {CALIB_ALL_FILE} {n_all} episodes, {CALIB_FILE} {n_held}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
