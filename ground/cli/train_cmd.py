"""``cubecorr train DATASET --arch lstm|gru|lstm,gru``: the correction network (PyTorch).

The paper's Table 1 as defaults, 5-fold cross-validation with per-fold and mean +- std metrics,
a GPU when one is present (else the CPU), a progress bar, ``metrics.json`` and
``training_curve.png`` per model in ``OUT/<arch>/`` (ground/train.py, docs/learning.md). With
both architectures in one run it also writes the Table 2 counterpart (training time per epoch
and prediction time per step, the same machine and run) to ``OUT/table2.md`` and ``.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from flight.errors import InputError
from ground.dataset import load_dataset
from ground.train import TrainConfig, train_model


def add_parser(sub: argparse._SubParsersAction) -> None:
    d = TrainConfig()
    p = sub.add_parser("train", help="train the LSTM/GRU correction network", description=__doc__)
    p.add_argument("dataset", help="dataset directory (cubecorr dataset)")
    p.add_argument("--out", default="models", help="output root; models go to OUT/<arch> "
                                                    "(default %(default)s)")
    p.add_argument("--arch", default="lstm", help="lstm, gru or lstm,gru (default lstm)")
    p.add_argument("--layers", type=int, default=d.layers)
    p.add_argument("--hidden", type=int, default=d.hidden)
    p.add_argument("--lr", type=float, default=d.lr)
    p.add_argument("--batch", type=int, default=d.batch)
    p.add_argument("--dropout", type=float, default=d.dropout)
    p.add_argument("--grad-clip", type=float, default=d.grad_clip)
    p.add_argument("--epochs", type=int, default=d.epochs)
    p.add_argument("--folds", type=int, default=d.folds)
    p.add_argument("--final-epochs", type=int, default=d.final_epochs,
                   help="epochs of the final model; 0: the CV folds' median best epoch "
                        "(default %(default)s)")
    p.add_argument("--loss-weights", default=",".join(str(w) for w in d.loss_weights),
                   help="eq. 14 lambdas for dv_r, dv_t, dv_n, shift (default %(default)s)")
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def _weights(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError as err:
        raise InputError(f"--loss-weights must be 4 comma-separated numbers (got {text!r})") \
            from err


def _table2(rows: dict[str, dict]) -> str:
    lines = ["| Method | Training time per epoch (s) | Prediction time per step (ms) |",
             "| --- | --- | --- |"]
    for arch, m in rows.items():
        lines.append(f"| {arch.upper()} | {m['train_time_per_epoch_s']:.4f} | "
                     f"{1e3 * m['prediction_time_per_step_s']:.3f} |")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> dict:
    arches = [a.strip() for a in args.arch.split(",") if a.strip()]
    if not arches or any(a not in ("lstm", "gru") for a in arches) or len(set(arches)) != \
            len(arches):
        raise InputError(f"--arch must be lstm, gru or lstm,gru (got {args.arch!r})")
    cfgs = {a: TrainConfig(arch=a, layers=args.layers, hidden=args.hidden, lr=args.lr,
                           batch=args.batch, dropout=args.dropout, grad_clip=args.grad_clip,
                           epochs=args.epochs, folds=args.folds,
                           final_epochs=args.final_epochs,
                           loss_weights=_weights(args.loss_weights), seed=args.seed)
            for a in arches}
    for c in cfgs.values():
        c.validate()
    if args.seed < 0:
        raise InputError(f"--seed must be >= 0 (got {args.seed})")
    ds = load_dataset(args.dataset)
    from tqdm import tqdm

    total = sum((c.folds + 1) * c.epochs for c in cfgs.values())  # final fit: at most epochs
    bar = tqdm(total=total, desc="train", unit="epoch", file=sys.stderr, leave=False,
               disable=not sys.stderr.isatty())
    out_root = Path(args.out)
    command = " ".join(["cubecorr", "train", *sys.argv[2:]])
    results, t0 = {}, time.perf_counter()
    try:
        for arch, cfg in cfgs.items():
            bar.set_description(f"train {arch}")
            results[arch] = train_model(ds, cfg, out_root / arch, str(args.dataset), command,
                                        progress=lambda: bar.update(1))
    finally:
        bar.close()
    out = {"out": str(out_root), "models": {a: str(out_root / a) for a in results},
           "wall_s": time.perf_counter() - t0,
           "metrics": {a: {k: m[k] for k in ("cv_val_loss_mean", "cv_val_loss_std",
                                             "cv_rmse_mean", "cv_rmse_std", "test_loss",
                                             "train_time_per_epoch_s",
                                             "prediction_time_per_step_s", "device")}
                       for a, m in results.items()}}
    if len(results) > 1:
        table = _table2(results)
        (out_root / "table2.md").write_text(table + "\n")
        (out_root / "table2.json").write_text(json.dumps(
            {a: {k: results[a][k] for k in ("train_time_per_epoch_s",
                                            "prediction_time_per_step_s", "device", "rows")}
             for a in results}, indent=1))
        out["_table2"] = table
    return out


def render(out: dict) -> str:
    lines = []
    for arch, m in out["metrics"].items():
        lines.append(f"{arch}: CV loss {m['cv_val_loss_mean']:.4f} +- {m['cv_val_loss_std']:.4f}"
                     f", test {m['test_loss']:.4f}, dv_t RMSE {m['cv_rmse_mean']['dv_t_mps']:.4f}"
                     f" m/s ({m['device']}) -> {out['models'][arch]}")
    if "_table2" in out:
        lines.append(out["_table2"])
    lines.append(f"wall {out['wall_s']:.0f} s")
    return "\n".join(lines)
