"""Write a shipped model's quantiser calibration set (``calibration_all.npz``) from the
feature sequences its policy meets today, without the labels (docs/inference.md, "Calibration").

``cubecorr train`` writes ``calibration_all.npz`` from every episode of its dataset. This tool
was written for the session-4 models (shipped until session 10); the models shipped since
session 11 have their own set (thinned by tools/thin_calibration.py) and do not need it. The
session-4 models' training dataset was not kept, and regenerated today its rows would not be
the training rows anyway, since ``feedback`` changed after training (session
4: spread corrections). The quantiser needs only the inputs, not the labels (K + 4 shadow
flights per arc): this tool flies the training dataset's episode conditions
(``episode_params`` of the same seed and count) with the policy that generated them --
``feedback`` for a residual dataset -- and keeps the feature vector of every before-arc
decision, the rows the labeller would have labelled (ground/feature_tap.py). The 5 held-out
episodes as trained (``calibration.npz``) are appended, as ``cubecorr train`` does.

The closed-loop test data (tools/record_nn_sequences.py: seeds 1 and 3) stays disjoint: seed 0
here.

Usage: python tools/calibration_features.py --cell lstm,gru [--seed 0] [--episodes 24]
       then: cubecorr export ground/data/models/<cell> --requantize
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
from tqdm import tqdm

from ground.dataset import DatasetConfig, episode_params
from ground.feature_tap import feedback_flown_episode
from ground.learned import model_arc_half_angle_rad, model_feedback_base, model_path
from ground.train import CALIB_ALL_FILE, load_calibration


def feedback_flown_features(seed: int, episodes: int, base: dict[str, bool],
                            arc_half_angle_rad: float) -> list[np.ndarray]:
    """The before-arc feature rows of ``episodes`` dataset episodes flown by feedback on
    ``base`` with the models' arcs (the shipped residual models' own base and arc half-width,
    ground/learned.py)."""
    cfg = DatasetConfig(seed=seed, episodes=episodes)
    rows = (feedback_flown_episode(episode_params(cfg, k, {}), base, arc_half_angle_rad)
            for k in tqdm(range(episodes), desc="feedback-flown episodes", unit="ep"))
    return [x for x in rows if len(x)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cell", default="lstm,gru")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--episodes", type=int, default=24)
    args = ap.parse_args(argv)
    cells = args.cell.split(",")
    bases = {cell: (model_feedback_base(cell), model_arc_half_angle_rad(cell)) for cell in cells}
    base, arcs = bases[cells[0]]
    if any(b != (base, arcs) for b in bases.values()):
        raise SystemExit(f"the models fly on different feedback bases or arcs: {bases}")
    seqs = feedback_flown_features(args.seed, args.episodes, base, arcs)
    for cell in cells:
        d = model_path(cell, "").parent
        allseq = seqs + load_calibration(d)
        np.savez_compressed(d / CALIB_ALL_FILE, **{f"x{i}": x for i, x in enumerate(allseq)})
        print(f"{d / CALIB_ALL_FILE}: {len(seqs)} flown + {len(allseq) - len(seqs)} held-out "
              f"episodes, {sum(len(x) for x in allseq)} rows")
    return 0


if __name__ == "__main__":
    sys.exit(main())
