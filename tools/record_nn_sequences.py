"""Record the learned corrector's feature sequences over closed-loop episodes (issue 8's
fixed-vs-float test data, tests/data/nn_closed_loop_<cell>.npz).

Each episode flies the shipped default scenario with the conditions of ``cubecorr dataset``
drawn from (seed, k) (ground/dataset.py ``episode_params``; seed 1 by default, so none of the
episodes is a training episode of the shipped models, which used seed 0), with the float model
of the cell (``model.onnx`` in ONNX Runtime, the ``lstm-float`` corrector's code path,
ground/onnx_corrector.py) in the loop. Every decision the network makes gives one row: the
feature vector ``flight._core.nn_features`` offered it, i.e. what the onboard network sees.

An episode has about 26 decisions (one per arc: the network decides only before arcs), so one
episode is far shorter than the issue's 2,000 steps. The file holds consecutive episodes until
there are at least ``--steps`` rows; the test feeds them as one sequence with the state
carried across the episode boundaries (consecutive steps of the network, as onboard over a
long mission), and keeps the boundaries (``episode_start``) for the record.

The oracle-flown sequence (the closed loop the networks were trained on) does not depend on the
network, so it is not re-flown: ``--from-dataset DIR`` reads a ``cubecorr dataset``'s Parquet,
whose rows are exactly the oracle-flown decision features, in order per episode (episodes in
dataset order until ``--steps`` rows; all are kept if there are fewer). The dataset must not be
the one the shipped models were trained on (checked against their train.json): the test data
would be calibration data. ``--from-campaign DB`` does the same from the campaign store of an
unfinished ``cubecorr dataset`` run.

The residual models (policy "residual-feedback", ground/learned.py) were trained on
feedback-flown episodes: ``--feedback`` records that closed loop (``feedback`` itself flown,
ground/feature_tap.py; seed 3 by default, disjoint from the calibration set's seed 0 and the
learned-flown seed 1) into ``nn_closed_loop_feedback.npz``.

When a new model is shipped, its learned-flown sequences change with it; one command re-records
both (``--cell lstm,gru``, about 2 x 94 episodes of the 30-day mission; minutes of CPU).

Usage: python tools/record_nn_sequences.py --cell lstm,gru [--steps 2000] [--seed 1]
       python tools/record_nn_sequences.py --feedback [--steps 2000] [--seed 3]
       python tools/record_nn_sequences.py --from-dataset DIR [--steps 2000] [--out F]
       python tools/record_nn_sequences.py --from-campaign DB [--steps 2000] [--out F]
"""

from __future__ import annotations

import argparse
import sys
from functools import partial
from pathlib import Path

import numpy as np
from tqdm import tqdm

from flight import _core
from ground.dataset import DatasetConfig, episode_params
from ground.feature_tap import feedback_flown_episode
from ground.learned import ONNX_NAME, model_arc_half_angle_rad, model_feedback_base, model_path
from ground.onnx_corrector import OnnxCorrector

DATA_DIR = Path(__file__).resolve().parents[1] / "tests" / "data"


class RecordingCorrector(OnnxCorrector):
    """The float ONNX corrector, keeping every feature vector it stepped the network on."""

    def __init__(self, onnx_path: Path, feedback: _core.FeedbackCorrector | None = None) -> None:
        super().__init__(onnx_path, feedback=feedback)
        self.features: list[np.ndarray] = []

    def decide(self, inp: _core.DecisionInput) -> _core.Adjustment | None:
        if inp.before_arc and not inp.trim and inp.arc_index >= 0:
            self.features.append(np.asarray(_core.nn_features(inp), dtype=np.float64))
        return super().decide(inp)


def record_episode(params: dict, onnx_path: Path) -> np.ndarray:
    """One closed-loop episode (the conditions of ground/dataset.py episode_run, the float
    model of the cell in the loop) -> its (T, n_features) feature rows."""
    from ground.dataset import episode_scenario
    from ground.learned import apply_feedback_base, is_residual_model
    from ground.simulation import SimulationSettings, feedback_config, simulate

    sc = episode_scenario(params)
    # A residual model flies on feedback (nn_corrector.hpp), as the lstm-float corrector does.
    residual = is_residual_model(onnx_path.parent.name, onnx_path.parent)
    fb = None
    if residual:  # on the model's own base (ground/learned.py model_feedback_base)
        base = model_feedback_base(onnx_path.parent.name, onnx_path.parent)
        fb = _core.FeedbackCorrector(apply_feedback_base(feedback_config(SimulationSettings()),
                                                         base))
    rec = RecordingCorrector(onnx_path, fb)

    def factory(cfg: _core.FswConfig, _corrector: _core.Corrector) -> _core.FlightSoftware:
        return _core.FlightSoftware(cfg, rec)

    simulate(sc, "lstm-float", seed=int(params["seed"]), alpha_deg=params["alpha_deg"],
             fsw_factory=factory)
    if rec.python_error:
        raise RuntimeError(f"recording corrector failed: {rec.python_error}")
    return np.stack(rec.features)


def from_campaign(db: Path, steps: int) -> tuple[list[np.ndarray], int]:
    """Finished oracle episodes of a ``cubecorr dataset`` store, in run order, until ``steps``
    rows; and the dataset seed."""
    import json
    import sqlite3

    con = sqlite3.connect(db)
    rows: list[np.ndarray] = []
    seed = -1
    for params, result in con.execute(
            "SELECT params_json, result_json FROM runs WHERE result_json IS NOT NULL "
            "ORDER BY run_index"):
        res = json.loads(result)
        seed = int(json.loads(params)["seed"]) // 100_003
        rows.append(np.asarray(res["features"], np.float64))
        if sum(len(r) for r in rows) >= steps:
            break
    return rows, seed


def from_dataset(path: Path, steps: int) -> tuple[list[np.ndarray], int]:
    """The oracle-flown episodes of a dataset's Parquet in dataset order, until ``steps`` rows;
    and the dataset seed. Refuses the shipped models' own training dataset."""
    import json

    from ground.dataset import load_dataset
    from ground.learned import SHIPPED_MODELS

    ds = load_dataset(path)
    cid = ds.manifest.get("campaign_id")
    for cell in ("lstm", "gru"):
        rec = json.loads((SHIPPED_MODELS / cell / "train.json").read_text())
        if cid is not None and rec["dataset_manifest"].get("campaign_id") == cid:
            raise SystemExit(f"{path}: campaign {cid} is the training dataset of the shipped "
                             f"{cell} model; record from a dataset with another seed")
    rows: list[np.ndarray] = []
    for x in ds.x:
        rows.append(np.asarray(x, np.float64))
        if sum(len(r) for r in rows) >= steps:
            break
    return rows, int(ds.manifest["config"]["seed"])


def save(out: Path, rows: list[np.ndarray], seed: int, flown_by: str) -> None:
    starts = np.cumsum([0] + [len(r) for r in rows[:-1]]).astype(np.int32)
    np.savez_compressed(out, features=np.concatenate(rows).astype(np.float32),
                        episode_start=starts, seed=np.int64(seed), episodes=np.int64(len(rows)),
                        flown_by=np.str_(flown_by))
    print(f"{out}: {sum(len(r) for r in rows)} rows from {len(rows)} episodes flown by "
          f"{flown_by} (seed {seed})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cell", help="lstm, gru or lstm,gru")
    ap.add_argument("--from-dataset", type=Path, default=None)
    ap.add_argument("--from-campaign", type=Path, default=None)
    ap.add_argument("--feedback", action="store_true",
                    help="record feedback-flown episodes (the residual models' closed loop)")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=None, help="dataset seed (1; 3 with --feedback)")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    if args.feedback:
        seed = 3 if args.seed is None else args.seed
        # The closed loop the shipped residual models were trained in: feedback on their base.
        base = model_feedback_base("lstm")
        arcs = model_arc_half_angle_rad("lstm")
        if model_feedback_base("gru") != base or model_arc_half_angle_rad("gru") != arcs:
            raise SystemExit("the shipped lstm and gru fly on different feedback bases or arcs")
        rows = record_rows(partial(feedback_flown_episode, base=base, arc_half_angle_rad=arcs),
                           args.steps, seed, "feedback")
        save(args.out or DATA_DIR / "nn_closed_loop_feedback.npz", rows, seed, "feedback")
        return
    seed = 1 if args.seed is None else args.seed
    if args.from_campaign is not None:
        rows, seed = from_campaign(args.from_campaign, args.steps)
        save(args.out or DATA_DIR / "nn_closed_loop_oracle.npz", rows, seed, "oracle")
        return
    if args.from_dataset is not None:
        rows, seed = from_dataset(args.from_dataset, args.steps)
        save(args.out or DATA_DIR / "nn_closed_loop_oracle.npz", rows, seed, "oracle")
        return
    cells = (args.cell or "").split(",")
    if not args.cell or any(c not in ("lstm", "gru") for c in cells):
        ap.error("--cell lstm|gru|lstm,gru, --feedback, --from-dataset or --from-campaign is "
                 "required")
    if args.out is not None and len(cells) > 1:
        ap.error("--out names one file: give one --cell")
    for cell in cells:
        onnx_path = model_path(cell, "", ONNX_NAME)
        rows = record_rows(lambda params, p=onnx_path: record_episode(params, p), args.steps,
                           seed, cell)
        save(args.out or DATA_DIR / f"nn_closed_loop_{cell}.npz", rows, seed, cell)


def record_rows(fly, steps: int, seed: int, label: str) -> list[np.ndarray]:
    """Episodes k = 0, 1, ... of the dataset's conditions (seed), each flown by ``fly(params)``
    -> its feature rows, until ``steps`` rows."""
    import tomllib

    root = Path(__file__).resolve().parents[1]
    doc = tomllib.loads((root / "ground" / "data" / "default_scenario.toml").read_text())
    cfg = DatasetConfig(seed=seed)
    rows: list[np.ndarray] = []
    n = 0
    with tqdm(total=steps, file=sys.stderr, desc=f"{label} decisions") as bar:
        while n < steps:
            xs = fly(episode_params(cfg, len(rows), doc))
            rows.append(xs)
            n += len(xs)
            bar.update(len(xs))
    return rows


if __name__ == "__main__":
    main()
