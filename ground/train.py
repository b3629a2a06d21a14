"""Training of the correction network (``cubecorr train``; docs/learning.md).

PyTorch, the paper's Table 1 as defaults: 3 layers of 128 LSTM (or GRU) units, Adam at 1e-3,
batch 64 sequences, dropout 0.4 between the recurrent layers, gradient-norm clipping at 0.5,
and the weighted MSE of eq. 14, ``L = sum_j lambda_j mean_t (y_p - y_t)_j^2`` over the four
outputs in normalised units (``loss_weights`` = the lambdas). Table 1's "ReLU" is not applied
to the output: eq. 13 is linear and a correction is signed.

Data: the dataset's episodes are sequences (one step per arc decision). A fixed fraction of the
episodes (``holdout_fraction``, chosen by the seed) is held out: it is the test set and the
error reference of the quantised blob (``cubecorr export``), whose input ranges are calibrated
on all episodes (``calibration_all.npz``). The rest goes through k-fold
cross-validation (per-fold and mean +- std metrics), then one final model is trained on all of
it for ``final_epochs`` (default: the folds' median best epoch). Inputs and labels are
standardised with the dataset's statistics inside the model (``NormalisedRnn``), which the
export folds into the weights.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from flight.errors import InputError
from ground.dataset import FEATURES, LABELS, Dataset

CHECKPOINT = "model.pt"
CONFIG_FILE = "train.json"
METRICS_FILE = "metrics.json"
CURVE_FILE = "training_curve.png"
CALIB_FILE = "calibration.npz"
#: Every episode of the dataset (training and held-out): the quantiser's input ranges, cell
#: scales and bias-correction means (``cubecorr export``, docs/learning.md). The 5 held-out
#: episodes alone span too little: closed-loop features of other episodes left their ranges
#: and clamped (docs/inference.md, "Fixed vs float on closed-loop episodes").
CALIB_ALL_FILE = "calibration_all.npz"


@dataclass(frozen=True)
class TrainConfig:
    """Table 1 defaults; loss_weights are eq. 14's lambdas (dv_r, dv_t, dv_n, shift)."""

    arch: str = "lstm"
    layers: int = 3
    hidden: int = 128
    lr: float = 1e-3
    batch: int = 64
    dropout: float = 0.4
    grad_clip: float = 0.5
    epochs: int = 150
    folds: int = 5
    holdout_fraction: float = 0.2
    loss_weights: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 0.25)
    seed: int = 0
    #: epochs of the final model; 0: the median over the CV folds of the epoch with the
    #: lowest validation loss (early stopping chosen by cross-validation: on the default 24
    #: episodes the validation loss is lowest after a few epochs and rises after)
    final_epochs: int = 0

    def validate(self) -> None:
        if self.arch not in ("lstm", "gru"):
            raise InputError(f"--arch must be lstm or gru (got {self.arch!r})")
        for name, lo, hi in (("layers", 1, 3), ("hidden", 1, 128), ("batch", 1, 4096),
                             ("epochs", 1, 100_000), ("folds", 2, 20),
                             ("final_epochs", 0, 100_000)):
            v = getattr(self, name)
            if not (isinstance(v, int) and lo <= v <= hi):
                raise InputError(f"--{name} must be an integer in [{lo}, {hi}] (got {v!r})")
        for name in ("lr", "grad_clip"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise InputError(f"--{name.replace('_', '-')} must be finite and > 0 "
                                 f"(got {v!r})")
        if not 0.0 <= self.dropout < 1.0:
            raise InputError(f"--dropout must be in [0, 1) (got {self.dropout!r})")
        if not 0.0 < self.holdout_fraction < 1.0:
            raise InputError(f"holdout_fraction must be in (0, 1) (got {self.holdout_fraction})")
        if len(self.loss_weights) != len(LABELS) or not all(
                math.isfinite(w) and w >= 0.0 for w in self.loss_weights):
            raise InputError(f"--loss-weights must be {len(LABELS)} finite values >= 0 "
                             f"(got {self.loss_weights!r})")


def device():
    """The GPU when there is one; else the CPU with one intra-op thread (the networks are small
    and sequences short: more threads only contend with the campaign workers)."""
    import torch

    if torch.cuda.is_available():
        return torch.device("cuda")
    torch.set_num_threads(1)
    return torch.device("cpu")


def _module_class():
    import torch

    class NormalisedRnn(torch.nn.Module):
        """Standardise inputs, LSTM/GRU stack, linear head, de-standardise outputs."""

        def __init__(self, cfg: TrainConfig, norm: dict) -> None:
            super().__init__()
            rnn = torch.nn.LSTM if cfg.arch == "lstm" else torch.nn.GRU
            self.arch = cfg.arch
            self.rnn = rnn(len(FEATURES), cfg.hidden, num_layers=cfg.layers,
                           dropout=cfg.dropout if cfg.layers > 1 else 0.0)
            self.head = torch.nn.Linear(cfg.hidden, len(LABELS))
            for key in ("feature_mean", "feature_std", "label_mean", "label_std"):
                self.register_buffer(key, torch.tensor(norm[key], dtype=torch.float32))

        def forward_normalised(self, xn, state=None):
            y, state = self.rnn(xn, state)
            return self.head(y), state

        def forward(self, x, state=None):
            """x (T, B, 27) raw features -> (T, B, 4) physical outputs and the final state."""
            xn = (x - self.feature_mean) / self.feature_std
            yn, state = self.forward_normalised(xn, state)
            return yn * self.label_std + self.label_mean, state

    return NormalisedRnn


def build_model(cfg: TrainConfig, norm: dict):
    return _module_class()(cfg, norm)


def split_episodes(n: int, cfg: TrainConfig) -> tuple[np.ndarray, list[np.ndarray]]:
    """(held-out episode indices, k folds of the rest), shuffled by the seed."""
    order = np.random.default_rng(cfg.seed).permutation(n)
    n_hold = max(1, round(cfg.holdout_fraction * n))
    if n - n_hold < cfg.folds:
        raise InputError(f"dataset: {n} episodes leave {n - n_hold} after the hold-out, fewer "
                         f"than --folds {cfg.folds}")
    return np.sort(order[:n_hold]), [np.sort(f) for f in np.array_split(order[n_hold:],
                                                                        cfg.folds)]


def _pad(seqs: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(T_max, B, d) zero-padded and the (T_max, B) mask of real steps."""
    t_max = max(len(s) for s in seqs)
    out = np.zeros((t_max, len(seqs), seqs[0].shape[1]), np.float32)
    mask = np.zeros((t_max, len(seqs)), np.float32)
    for b, s in enumerate(seqs):
        out[: len(s), b] = s
        mask[: len(s), b] = 1.0
    return out, mask


@dataclass
class _Batches:
    xn: object  # torch tensors on the device
    yn: object
    mask: object


def _tensors(ds: Dataset, idx: np.ndarray, norm: dict, dev) -> _Batches:
    import torch

    fm, fs = np.asarray(norm["feature_mean"]), np.asarray(norm["feature_std"])
    lm, ls = np.asarray(norm["label_mean"]), np.asarray(norm["label_std"])
    x, mask = _pad([(ds.x[i] - fm) / fs for i in idx])
    y, _ = _pad([(ds.y[i] - lm) / ls for i in idx])
    return _Batches(torch.tensor(x, device=dev), torch.tensor(y, device=dev),
                    torch.tensor(mask, device=dev))


def weighted_mse(pred, target, mask, weights):
    """Eq. 14 over the real steps: sum_j lambda_j mean_t (pred - target)_j^2."""
    err = (pred - target) ** 2 * mask[..., None]
    per_output = err.sum(dim=(0, 1)) / mask.sum().clamp(min=1.0)
    return (per_output * weights).sum()


@dataclass
class FitResult:
    model: object
    train_loss: list[float] = field(default_factory=list)
    val_loss: list[float] = field(default_factory=list)
    epoch_s: list[float] = field(default_factory=list)


def fit(cfg: TrainConfig, norm: dict, train: _Batches, val: _Batches | None, dev,
        on_epoch=None, epochs: int | None = None) -> FitResult:
    """Adam on eq. 14 with gradient clipping, minibatches of ``batch`` episodes, for
    ``epochs`` (default cfg.epochs)."""
    import torch

    torch.manual_seed(cfg.seed)
    model = build_model(cfg, norm).to(dev)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    w = torch.tensor(cfg.loss_weights, dtype=torch.float32, device=dev)
    n = train.xn.shape[1]
    gen = torch.Generator().manual_seed(cfg.seed)
    out = FitResult(model)
    for _ in range(cfg.epochs if epochs is None else epochs):
        t0 = time.perf_counter()
        model.train()
        total, batches = 0.0, 0
        for b in torch.randperm(n, generator=gen).split(cfg.batch):
            b = b.to(dev)
            pred, _ = model.forward_normalised(train.xn[:, b])
            loss = weighted_mse(pred, train.yn[:, b], train.mask[:, b], w)
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
            opt.step()
            total += float(loss.detach())
            batches += 1
        if dev.type == "cuda":
            torch.cuda.synchronize()
        out.epoch_s.append(time.perf_counter() - t0)
        out.train_loss.append(total / batches)
        if val is not None:
            out.val_loss.append(evaluate(model, val, w))
        if on_epoch is not None:
            on_epoch()
    return out


def evaluate(model, data: _Batches, weights) -> float:
    import torch

    model.eval()
    with torch.no_grad():
        pred, _ = model.forward_normalised(data.xn)
        return float(weighted_mse(pred, data.yn, data.mask, weights))


def label_metrics(model, data: _Batches, norm: dict) -> dict:
    """RMSE per label in physical units, and R^2 against predicting the label mean."""
    import torch

    model.eval()
    with torch.no_grad():
        pred, _ = model.forward_normalised(data.xn)
    m = data.mask.cpu().numpy().astype(bool)
    p = pred.cpu().numpy()[m] * np.asarray(norm["label_std"]) + np.asarray(norm["label_mean"])
    t = data.yn.cpu().numpy()[m] * np.asarray(norm["label_std"]) + np.asarray(norm["label_mean"])
    rmse = np.sqrt(np.mean((p - t) ** 2, axis=0))
    var = np.var(t, axis=0)
    r2 = 1.0 - np.mean((p - t) ** 2, axis=0) / np.where(var > 0, var, 1.0)
    return {"rmse": dict(zip(LABELS, rmse.tolist(), strict=True)),
            "r2": dict(zip(LABELS, r2.tolist(), strict=True))}


def prediction_time_per_step_s(model, dev, steps: int = 200) -> float:
    """Median wall time of one streaming step (batch 1, state carried) [s]."""
    import torch

    model.eval()
    x = torch.zeros(1, 1, len(FEATURES), device=dev)
    times = []
    state = None
    with torch.no_grad():
        for _ in range(steps):
            t0 = time.perf_counter()
            _, state = model(x, state)
            if dev.type == "cuda":
                torch.cuda.synchronize()
            times.append(time.perf_counter() - t0)
    return float(np.median(times))


def save_curve(path: Path, curves: list[tuple[str, list[float], list[float]]], title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for k, (name, tr, va) in enumerate(curves):
        color = f"C{k}"
        ax.plot(tr, color=color, lw=1.0, label=f"{name} train")
        if va:
            ax.plot(va, color=color, lw=1.0, ls="--", label=f"{name} validation")
    ax.set_yscale("log")
    ax.set_xlabel("epoch")
    ax.set_ylabel("weighted MSE (eq. 14, normalised)")
    ax.set_title(title)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def train_model(ds: Dataset, cfg: TrainConfig, out_dir: Path, dataset_path: str,
                command: str, progress=None) -> dict:
    """Cross-validate, train the final model, write the model directory; returns metrics."""
    import torch

    cfg.validate()
    dev = device()
    norm = ds.norm
    hold, folds = split_episodes(len(ds.x), cfg)
    w = torch.tensor(cfg.loss_weights, dtype=torch.float32, device=dev)
    fold_metrics, curves = [], []
    for k in range(cfg.folds):
        val_idx = folds[k]
        tr_idx = np.concatenate([folds[j] for j in range(cfg.folds) if j != k])
        res = fit(cfg, norm, _tensors(ds, tr_idx, norm, dev), _tensors(ds, val_idx, norm, dev),
                  dev, progress)
        val = _tensors(ds, val_idx, norm, dev)
        fold_metrics.append({"fold": k, "val_loss": res.val_loss[-1],
                             "best_val_loss": min(res.val_loss),
                             "best_epoch": int(np.argmin(res.val_loss)) + 1,
                             **label_metrics(res.model, val, norm)})
        curves.append((f"fold {k}", res.train_loss, res.val_loss))
    rest = np.concatenate(folds)
    final_epochs = cfg.final_epochs or int(np.median([f["best_epoch"] for f in fold_metrics]))
    final = fit(cfg, norm, _tensors(ds, rest, norm, dev), _tensors(ds, hold, norm, dev), dev,
                progress, epochs=final_epochs)
    model = final.model
    test = _tensors(ds, hold, norm, dev)
    vals = np.array([f["val_loss"] for f in fold_metrics])
    metrics = {
        "arch": cfg.arch, "device": str(dev), "episodes": len(ds.x), "rows": ds.n_rows,
        "final_epochs": final_epochs,
        "folds": fold_metrics,
        "cv_val_loss_mean": float(vals.mean()), "cv_val_loss_std": float(vals.std(ddof=1)),
        "cv_rmse_mean": {lab: float(np.mean([f["rmse"][lab] for f in fold_metrics]))
                         for lab in LABELS},
        "cv_rmse_std": {lab: float(np.std([f["rmse"][lab] for f in fold_metrics], ddof=1))
                        for lab in LABELS},
        "test_loss": evaluate(model, test, w), "test": label_metrics(model, test, norm),
        "holdout_episodes": [int(ds.episodes[i]["episode"]) for i in hold],
        "train_time_per_epoch_s": float(np.median(final.epoch_s)),
        "prediction_time_per_step_s": prediction_time_per_step_s(model, dev),
    }
    curves.append(("final", final.train_loss, final.val_loss))
    out_dir.mkdir(parents=True, exist_ok=True)
    torch.save({"config": asdict(cfg), "norm": norm, "state_dict": model.cpu().state_dict()},
               out_dir / CHECKPOINT)
    np.savez_compressed(out_dir / CALIB_FILE,
                        **{f"x{j}": ds.x[i] for j, i in enumerate(hold)},
                        **{f"y{j}": ds.y[i] for j, i in enumerate(hold)})
    write_calibration_all(ds, out_dir)
    (out_dir / CONFIG_FILE).write_text(json.dumps(
        {"config": asdict(cfg), "dataset": dataset_path, "command": command,
         "dataset_manifest": ds.manifest}, indent=1))
    (out_dir / METRICS_FILE).write_text(json.dumps(metrics, indent=1))
    save_curve(out_dir / CURVE_FILE, curves,
               f"{cfg.arch.upper()} {cfg.layers}x{cfg.hidden}, {len(ds.x)} episodes")
    return metrics


def load_checkpoint(model_dir: str | Path):
    """(model, config, norm) from a model directory; clear errors for a missing/corrupt one."""
    import torch

    d = Path(model_dir)
    path = d / CHECKPOINT
    if not path.is_file():
        raise InputError(f"model_dir {str(d)!r}: {CHECKPOINT} is missing (run cubecorr train)")
    try:
        ck = torch.load(path, map_location="cpu", weights_only=False)
        cfg = TrainConfig(**{**ck["config"], "loss_weights": tuple(ck["config"]["loss_weights"])})
        model = build_model(cfg, ck["norm"])
        model.load_state_dict(ck["state_dict"])
    except (RuntimeError, KeyError, TypeError, EOFError, ValueError, OSError) as err:
        raise InputError(f"model_dir {str(d)!r}: {CHECKPOINT} is corrupt or truncated "
                         f"({type(err).__name__}: {str(err)[:120]})") from err
    model.eval()
    return model, cfg, ck["norm"]


def write_calibration_all(ds: Dataset, model_dir: str | Path) -> Path:
    """``calibration_all.npz``: every episode's features (x0, x1, ... in dataset order), the
    quantiser's calibration set. ``cubecorr train`` writes it; for a model directory trained
    before it existed, call this with the same dataset (docs/learning.md)."""
    path = Path(model_dir) / CALIB_ALL_FILE
    np.savez_compressed(path, **{f"x{i}": x for i, x in enumerate(ds.x)})
    return path


def load_calibration(model_dir: str | Path, name: str = CALIB_FILE) -> list[np.ndarray]:
    """The feature sequences x0, x1, ... of ``calibration.npz`` (held-out episodes) or of
    ``name`` (``CALIB_ALL_FILE``: every episode of the dataset)."""
    d = Path(model_dir)
    try:
        z = np.load(d / name)
        return [z[f"x{j}"] for j in range(sum(1 for k in z.files if k.startswith("x")))]
    except (OSError, ValueError, KeyError) as err:
        raise InputError(f"model_dir {str(d)!r}: {name} is missing or corrupt "
                         f"({err})") from err
