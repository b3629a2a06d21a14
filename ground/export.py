"""Export of a trained model (``cubecorr export MODEL_DIR``; docs/learning.md).

1. **ONNX**, the hand-off file of record: one step per call with explicit state inputs and
   outputs (``x`` (1, 1, 27), ``h0``/``c0`` (layers, 1, hidden) -> ``y`` (1, 1, 4), ``h1``/``c1``).
   The dataset's standardisation is folded into the weights first -- layer 0
   ``W' = W diag(1/s_x)``, ``b' = b - W (m_x / s_x)``; head ``W' = diag(s_y) W``,
   ``b' = s_y b + m_y`` -- so the exported network takes the raw feature vector of
   nn_features.hpp and returns physical units (dv [m/s], timing shift [ks]), as the onboard
   corrector needs. ONNX Runtime is checked against the exported PyTorch module over random
   feature sequences with the state carried across calls: max |difference| <= 1e-5 in those
   units; the folding's own float32 rounding against the trained module is reported beside it.
2. **Flight blob**: the quantiser reads the ONNX initialisers (W, R, B of the LSTM/GRU nodes and
   the head; ``ground.flight_blob.weights_from_onnx`` converts the gate order), not the
   checkpoint. ``ground.quantize.quantize`` calibrates the input ranges and cell scales
   on every episode of the dataset (``calibration_all.npz``, training
   and held-out, written by ``cubecorr train``) with an input margin of
   :data:`EXPORT_QUANT` (8: each feature's int16 range is 8x its calibrated half-range). The
   blob's fixed-point outputs are compared with ONNX Runtime on the held-out sequences
   (``calibration.npz``; error / output range and clamped inputs, reported).

``--weight-bits 16`` quantises W, R and the head to int16 instead of int8 (blob dtype 2,
``QuantConfig.weight_bits``; twice the weight memory), recorded in export.json's
``quantisation.weight_bits``. ``--input-weight-bits 16`` makes layer 0's W alone int16 in an
int8 blob (flag 0x04, ``QuantConfig.input_weight_bits``; +4 % weight memory), recorded as
``quantisation.input_weight_bits``.

``cubecorr export MODEL_DIR --requantize`` redoes step 2 alone from the directory's
``model.onnx`` (no checkpoint needed; the ONNX checks of the last full export are kept, and
the ONNX file must be the one that export recorded): how the shipped blobs are re-made when
only the quantiser changes.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import warnings
from pathlib import Path

import numpy as np

from flight.errors import InputError
from ground.dataset import FEATURES, LABELS
from ground.quantize import QuantConfig
from ground.train import CALIB_ALL_FILE, CALIB_FILE, load_calibration, load_checkpoint

ONNX_FILE = "model.onnx"
BLOB_FILE = "flight.blob"
FLOAT_BLOB_FILE = "flight_float.blob"
EXPORT_FILE = "export.json"
ONNX_TOL = 1e-5  #: max |ORT - PyTorch| in the network's output units (m/s, ks)
#: Network output units per label unit: dv in m/s, the timing shift in ks (s / 1000), so that
#: all four outputs are O(0.01-0.3) and one absolute tolerance means the same for each.
OUTPUT_SCALE = np.array([1.0, 1.0, 1.0, 1e-3])
#: Quantiser settings of the exported blob (docs/inference.md, "Calibration"). Input margin 8:
#: closed-loop features of episodes outside the calibration set leave its ranges, and a clamped
#: input is a different input (errors of tens of % of the output range). The shipped residual
#: LSTM flying itself reaches 5.5x the calibrated half-range (dv_cmd_r_mps; 3 clamps at margin
#: 4, float64 with those inputs clamped alone 1.8 % of range off); 8 covers that with headroom,
#: and the coarser int16 step costs nothing measurable (margins 4, 6, 8, 16 within 0.05 % of
#: range of each other on every sequence without clamps).
#: No bias correction: its means are those of the calibration set's feature distribution, and
#: the flown distribution moves whenever the mission code does (the residual models' held-out
#: rows are from the feedback of their training; today's feedback spreads its corrections).
#: Calibrated on both, bias correction gave 1.06 % (GRU dv_t, held-out) and 0.93 % (LSTM dv_n,
#: feedback-flown seed 3) of range; without it 0.98 % and 0.92 %.
EXPORT_QUANT = QuantConfig(input_margin=8.0, bias_correction=False)


def folded_module(model):
    """A plain one-step LSTM/GRU + head with the standardisation folded into its weights."""
    import copy

    import torch

    rnn = copy.deepcopy(model.rnn).float()
    head = copy.deepcopy(model.head).float()
    fm, fs = model.feature_mean.double(), model.feature_std.double()
    scale = torch.tensor(OUTPUT_SCALE, dtype=torch.float64)
    lm, ls = model.label_mean.double() * scale, model.label_std.double() * scale
    with torch.no_grad():
        w = rnn.weight_ih_l0.double()
        rnn.bias_ih_l0.copy_((rnn.bias_ih_l0.double() - w @ (fm / fs)).float())
        rnn.weight_ih_l0.copy_((w / fs[None, :]).float())
        head.bias.copy_((ls * head.bias.double() + lm).float())
        head.weight.copy_((ls[:, None] * head.weight.double()).float())

    class Plain(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.rnn, self.head, self.arch = rnn, head, model.arch

        def forward(self, x, h, c=None):
            if self.arch == "lstm":
                y, (h1, c1) = self.rnn(x, (h, c))
                return self.head(y), h1, c1
            y, h1 = self.rnn(x, h)
            return self.head(y), h1

    return Plain().eval()


def to_onnx(plain, layers: int, hidden: int) -> bytes:
    import torch

    lstm = plain.arch == "lstm"
    x = torch.zeros(1, 1, len(FEATURES))
    h = torch.zeros(layers, 1, hidden)
    args = (x, h, torch.zeros(layers, 1, hidden)) if lstm else (x, h)
    f = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation notice
        torch.onnx.export(plain, args, f, dynamo=False,
                          input_names=["x", "h0", "c0"][: len(args)],
                          output_names=["y", "h1", "c1"][: len(args)], opset_version=17)
    return f.getvalue()


def ort_session(model: bytes | str | Path):
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.inter_op_num_threads = 1
    src = str(model) if isinstance(model, (str, Path)) else model
    try:
        return ort.InferenceSession(src, so, providers=["CPUExecutionProvider"])
    except Exception as err:  # onnxruntime raises its own (non-ValueError) types
        raise InputError(f"ONNX model {str(model)[:80] if not isinstance(model, bytes) else ''}"
                         f" cannot be loaded ({type(err).__name__}: {str(err)[:120]})") from err


class OnnxStepper:
    """One ONNX Runtime step per call with the state carried (the lstm-float path)."""

    def __init__(self, sess) -> None:
        self.sess = sess
        ins = {i.name: i.shape for i in sess.get_inputs()}
        self.lstm = "c0" in ins
        self.state_shape = tuple(int(d) for d in ins["h0"])
        self.reset()

    def reset(self) -> None:
        self.h = np.zeros(self.state_shape, np.float32)
        self.c = np.zeros(self.state_shape, np.float32)

    def step(self, x: np.ndarray) -> np.ndarray:
        feed = {"x": np.asarray(x, np.float32).reshape(1, 1, -1), "h0": self.h}
        if self.lstm:
            feed["c0"] = self.c
            y, self.h, self.c = self.sess.run(None, feed)
        else:
            y, self.h = self.sess.run(None, feed)
        return y.reshape(-1).astype(np.float64)

    def run(self, xs: np.ndarray) -> np.ndarray:
        return np.stack([self.step(x) for x in xs])


def torch_stream(model, xs: np.ndarray) -> np.ndarray:
    """The trained (unfolded) model over one raw feature sequence, one step per call."""
    import torch

    state, out = None, []
    with torch.no_grad():
        for x in xs:
            y, state = model(torch.tensor(x, dtype=torch.float32).reshape(1, 1, -1), state)
            out.append(y.reshape(-1).double().numpy())
    return np.stack(out)


def plain_stream(plain, xs: np.ndarray) -> np.ndarray:
    """The exported (folded) module over one raw feature sequence, one step per call."""
    import torch

    layers, hidden = plain.rnn.num_layers, plain.rnn.hidden_size
    h = torch.zeros(layers, 1, hidden)
    c = torch.zeros(layers, 1, hidden)
    out = []
    with torch.no_grad():
        for x in xs:
            xt = torch.tensor(x, dtype=torch.float32).reshape(1, 1, -1)
            if plain.arch == "lstm":
                y, h, c = plain(xt, h, c)
            else:
                y, h = plain(xt, h)
            out.append(y.reshape(-1).double().numpy())
    return np.stack(out)


def random_sequences(norm: dict, n: int, steps: int, seed: int) -> list[np.ndarray]:
    """Random raw feature sequences, each feature uniform within +-2 std of the dataset mean
    (the features the network was trained on; a feature that is zero on most steps would
    otherwise be drawn tens of std away)."""
    fm, fs = np.asarray(norm["feature_mean"]), np.asarray(norm["feature_std"])
    rng = np.random.default_rng(seed)
    return [fm + fs * rng.uniform(-2.0, 2.0, (steps, len(FEATURES))) for _ in range(n)]


def output_rows(names: tuple[str, ...] | list[str]) -> list[int]:
    """Head rows of the label ``names`` (``InputError`` for a name that is not a label, or for
    all of them: a network with no output is not a corrector)."""
    bad = [n for n in names if n not in LABELS]
    if bad:
        raise InputError(f"drop_outputs: {', '.join(bad)} is not an output (one of "
                         f"{', '.join(LABELS)})")
    rows = sorted({LABELS.index(n) for n in names})
    if len(rows) == len(LABELS):
        raise InputError("drop_outputs: at least one output must stay")
    return rows


def drop_head_rows(plain, rows: list[int]) -> None:
    """Hold the outputs ``rows`` of a folded module at exactly zero: their head weights and
    bias are zeroed, so ONNX, the float blob and the quantised blob all give 0.0 there (the
    int head of a zero row is zero whatever its scale)."""
    import torch

    with torch.no_grad():
        plain.head.weight[rows] = 0.0
        plain.head.bias[rows] = 0.0


def export_model(model_dir: str | Path, weight_bits: int = 8,
                 input_weight_bits: int | None = None,
                 drop_outputs: tuple[str, ...] = ()) -> dict:
    """Write model.onnx, flight.blob, flight_float.blob and export.json into model_dir;
    ``weight_bits`` (8 or 16) and ``input_weight_bits`` (None or 16) are those of
    :class:`QuantConfig`. ``drop_outputs``: label names (``shift_s``, ...) the exported network
    holds at zero, e.g. the residual's timing shift, whose learned form costs dv
    (docs/learning.md, "Session 10"); recorded in export.json ``"dropped_outputs"``, and
    ``onnx_vs_trained_unfolded_max_abs`` then covers the kept outputs only."""
    from ground.flight_blob import weights_from_onnx, write_float_blob

    d = Path(model_dir)
    quant_cfg = export_quant(weight_bits, input_weight_bits)  # fail early, before any work
    rows = output_rows(drop_outputs)
    model, cfg, norm = load_checkpoint(d)
    calib = calibration_sets(d)  # fail early, before the ONNX work
    plain = folded_module(model)
    drop_head_rows(plain, rows)
    kept = [j for j in range(len(LABELS)) if j not in rows]
    onnx_bytes = to_onnx(plain, cfg.layers, cfg.hidden)
    sess = ort_session(onnx_bytes)
    # 1. ONNX vs the exported PyTorch module (gated), and the folding's own float32 rounding
    # against the trained module (reported), on random sequences with the state carried.
    worst = fold = 0.0
    for xs in random_sequences(norm, 4, 50, cfg.seed):
        y_ort = OnnxStepper(sess).run(xs)
        worst = max(worst, float(np.max(np.abs(y_ort - plain_stream(plain, xs)))))
        trained = OUTPUT_SCALE * torch_stream(model, xs)
        fold = max(fold, float(np.max(np.abs(y_ort - trained)[..., kept])))
        if rows and np.any(y_ort[..., rows] != 0.0):
            raise RuntimeError("export: a dropped output is not exactly zero in ONNX Runtime")
    if not worst <= ONNX_TOL:
        raise RuntimeError(f"export: ONNX Runtime differs from PyTorch by {worst:.2e} "
                           f"(> {ONNX_TOL:g} m/s or ks)")
    (d / ONNX_FILE).write_bytes(onnx_bytes)
    (d / FLOAT_BLOB_FILE).write_bytes(write_float_blob(weights_from_onnx(onnx_bytes)))
    policy = model_policy_of_training(d)
    info = {"arch": cfg.arch, "policy": policy,
            **({"feedback_base": feedback_base_of_training(d)}
               if policy == "residual-feedback" else {}),
            "arc_half_angle_deg": arc_half_angle_of_training(d),
            "onnx_file": ONNX_FILE, "blob_file": BLOB_FILE,
            "output_units": ["m/s", "m/s", "m/s", "ks"],
            "onnx_vs_torch_max_abs": worst, "onnx_tolerance": ONNX_TOL,
            "onnx_vs_trained_unfolded_max_abs": fold,
            "onnx_sha256": hashlib.sha256(onnx_bytes).hexdigest(),
            **({"dropped_outputs": [LABELS[j] for j in rows]} if rows else {})}
    # 2. Quantise what was exported.
    info.update(_quantise_to_blob(d, onnx_bytes, sess, calib, quant_cfg))
    check_dropped_outputs(info)
    (d / EXPORT_FILE).write_text(json.dumps(info, indent=1))
    return info


def check_dropped_outputs(info: dict) -> None:
    """ONNX holds the dropped outputs at 0 (zero head rows), so the blob quantised from it
    must too: its recorded error against ONNX there is exactly 0."""
    from ground.learned import dropped_rows

    err = info["quantisation"]["max_abs_error"]
    if any(err[LABELS[j]] != 0.0 for j in dropped_rows(info, "export.json")):
        raise RuntimeError("export: a dropped output is not exactly zero in the flight blob")


def export_quant(weight_bits: int = 8, input_weight_bits: int | None = None) -> QuantConfig:
    """:data:`EXPORT_QUANT` with the given weight widths (``InputError`` unless 8 or 16, and
    layer 0's None or 16)."""
    try:
        return dataclasses.replace(EXPORT_QUANT, weight_bits=weight_bits,
                                   input_weight_bits=input_weight_bits)
    except ValueError as err:
        raise InputError(str(err)) from err


def requantize_model(model_dir: str | Path, weight_bits: int = 8,
                     input_weight_bits: int | None = None) -> dict:
    """Step 2 of the export alone: re-make flight.blob from model.onnx (``--requantize``)."""
    d = Path(model_dir)
    quant_cfg = export_quant(weight_bits, input_weight_bits)
    try:
        onnx_bytes = (d / ONNX_FILE).read_bytes()
        info = json.loads((d / EXPORT_FILE).read_text())
    except (OSError, ValueError) as err:
        raise InputError(f"model_dir {str(d)!r}: --requantize needs {ONNX_FILE} and "
                         f"{EXPORT_FILE} of a full export ({err})") from err
    if info.get("onnx_sha256") != hashlib.sha256(onnx_bytes).hexdigest():
        raise InputError(f"model_dir {str(d)!r}: {ONNX_FILE} is not the file {EXPORT_FILE} "
                         "recorded (run a full cubecorr export)")
    calib = calibration_sets(d)
    if info.get("policy") == "residual-feedback" and "feedback_base" not in info:
        info["feedback_base"] = feedback_base_of_training(d)  # exports from before the key
    info.setdefault("arc_half_angle_deg", arc_half_angle_of_training(d))  # the same
    info.update(_quantise_to_blob(d, onnx_bytes, ort_session(onnx_bytes), calib, quant_cfg))
    check_dropped_outputs(info)
    (d / EXPORT_FILE).write_text(json.dumps(info, indent=1))
    return info


def calibration_sets(d: Path) -> tuple[list[np.ndarray], list[np.ndarray], str]:
    """(calibration sequences, held-out sequences, the calibration file's name). A model
    directory from before calibration_all.npz existed calibrates on its held-out episodes."""
    held = load_calibration(d)
    if (d / CALIB_ALL_FILE).exists():
        return load_calibration(d, CALIB_ALL_FILE), held, CALIB_ALL_FILE
    return held, held, CALIB_FILE


def _quantise_to_blob(d: Path, onnx_bytes: bytes, sess,
                      calib: tuple[list[np.ndarray], list[np.ndarray], str],
                      config: QuantConfig = EXPORT_QUANT) -> dict:
    """Quantise the ONNX weights, write flight.blob; the fixed-vs-float
    record of export.json (on the held-out episodes, state reset per episode)."""
    from flight.inference import load_network
    from ground.flight_blob import weights_from_onnx, write_fixed_blob
    from ground.quantize import quantize

    seqs, held, source = calib
    blob = write_fixed_blob(quantize(weights_from_onnx(onnx_bytes), stack_sequences(seqs), config))
    (d / BLOB_FILE).write_bytes(blob)
    fixed = load_network(blob)
    for xs in seqs:  # by construction none clamps; counted so that the record shows it
        fixed.run(xs)
    calib_clamps = fixed.counters["inputs_clamped"]
    fixed = load_network(blob)
    err, rng_out = [], []
    for xs in held:
        fixed.reset()
        y_q = fixed.run(xs) / OUTPUT_SCALE  # physical units (m/s, s)
        y_f = OnnxStepper(sess).run(xs) / OUTPUT_SCALE
        err.append(np.abs(y_q - y_f).max(0))
        rng_out.append(np.ptp(y_f, 0))
    out_range = np.maximum(np.max(rng_out, 0), 1e-12)
    quant = {"max_abs_error": dict(zip(LABELS, np.max(err, 0).tolist(), strict=True)),
             "max_error_over_range": dict(zip(LABELS, (np.max(err, 0) / out_range).tolist(),
                                              strict=True)),
             "evaluated_on": CALIB_FILE, "calibration_episodes": len(held),
             "inputs_clamped": int(fixed.counters["inputs_clamped"]),
             "calibrated_on": source, "calibration_sequences": len(seqs),
             "calibration_rows": int(sum(len(s) for s in seqs)),
             "calibration_inputs_clamped": int(calib_clamps),
             "input_margin": config.input_margin, "cell_margin": config.cell_margin,
             "bias_correction": config.bias_correction, "weight_bits": config.weight_bits,
             "input_weight_bits": config.w0_bits}
    return {"blob_bytes": len(blob), "blob_sha256": hashlib.sha256(blob).hexdigest(),
            "quantisation": quant}


def _training_manifest(model_dir: Path) -> dict:
    try:
        manifest = json.loads((model_dir / "train.json").read_text()).get("dataset_manifest", {})
    except (OSError, json.JSONDecodeError, UnicodeDecodeError, AttributeError):
        manifest = {}
    return manifest if isinstance(manifest, dict) else {}


def model_policy_of_training(model_dir: Path) -> str:
    """export.json "policy" (ground/learned.py): "residual-feedback" for a network trained on
    residual labels (ground/residual_labels.py), "direct" otherwise."""
    from ground.dataset import label_kind

    return ("residual-feedback" if label_kind(_training_manifest(model_dir)) == "residual"
            else "direct")


def feedback_base_of_training(model_dir: Path) -> dict[str, bool]:
    """export.json "feedback_base" (ground/learned.py): the feedback the training dataset's
    residual labels were taken against."""
    from ground.dataset import feedback_base_of

    return feedback_base_of(_training_manifest(model_dir))


def arc_half_angle_of_training(model_dir: Path) -> float:
    """export.json "arc_half_angle_deg" (ground/learned.py): the planner arc half-width the
    training dataset's episodes flew [deg]."""
    from ground.dataset import arc_half_angle_of

    return arc_half_angle_of(_training_manifest(model_dir))


def stack_sequences(seqs: list[np.ndarray]) -> np.ndarray:
    """(S, T_max, 27) for the quantiser: shorter sequences padded by repeating their last row
    (padding with zeros would widen the calibrated input ranges)."""
    t_max = max(len(s) for s in seqs)
    return np.stack([np.concatenate([s, np.repeat(s[-1:], t_max - len(s), 0)]) for s in seqs])
