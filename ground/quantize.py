"""Post-training quantisation of a float LSTM/GRU + head into the fixed-point flight model.

Scheme (after CMSIS-NN / TFLM's int16-activation LSTM; rules in ``docs/inference.md``):

- **Inputs.** Per feature, ``offset = (min + max) / 2`` and ``scale = margin (max - min) / 2 /
  32767`` over the calibration data, as float32. The scale is folded into layer 0's W
  (``W[:, j] * scale[j]``) and the offset into its bias (``b_x += W @ offset``), so the int16
  steps ``q = (x - offset) / scale`` enter the matvec directly.
- **Weights.** int8, symmetric per row (``s = max|row| / 127``, values in [-127, 127]), W and R
  separately. Each row's accumulator is rescaled to units of 2^-20 by a Q31 multiplier
  ``m * 2^-sh`` (TFLM's QuantizeMultiplier convention). With ``QuantConfig(weight_bits=16)``
  (the int16-weight option, blob dtype 2): int16 with ``s = max|row| / 32639`` (values in
  [-32639, 32639], so that the split w = 256 hi + lo of ``fixed_point_ref`` stays int8-sized),
  the multipliers as before (shifts about 8 larger; every shift must be >= 24). With
  ``QuantConfig(input_weight_bits=16)`` only layer 0's W is int16 (an int8 blob with flag
  0x04): the matrix that holds most of the int8 error of the trained networks.
- **Biases.** int32 in units of 2^-20 (range +-2048).
- **Cell.** int16 at a power-of-two scale ``2^-cf`` per layer: the largest ``cf`` in 0..15
  with ``margin * max|c| <= 2^(15 - cf)`` over a float run on the calibration data.
- **Head.** int8 (or int16, as the weights) per row, int32 bias, float32 output scale.

The calibration data are passed in (held-out feature sequences). :func:`float_forward` is the
NumPy float64 forward pass used for the cell calibration and as a ground-side reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ground.flight_blob import (
    INT16_SHIFT_RANGE,
    INT16W_MAX,
    FixedLayer,
    FixedRnnModel,
    RnnWeights,
)

SUM_FRAC = 20  # rescaled terms and biases: units 2^-20 (fixed_point.hpp kSumFrac)
Q15 = 15
MIN_SHIFT, MAX_SHIFT = 16, 62  # fixed_point.hpp kMinShift, kMaxShift
INT8_MAX = 127  # symmetric int8: [-127, 127] (CMSIS-NN / TFLM symmetric weights)
INT16_MAX = 32767
INT32_MAX = 2**31 - 1
HEAD_BIAS_MAX = 2**30  # loader bound, keeps the head's int32 accumulator from overflowing
MAX_CELL_FRAC = 15
#: Symmetric weight range and storage type per QuantConfig.weight_bits.
WEIGHT_QMAX = {8: INT8_MAX, 16: INT16W_MAX}
WEIGHT_TYPE = {8: np.int8, 16: np.int16}


@dataclass(frozen=True)
class QuantConfig:
    """Calibration margins (>= 1: headroom beyond the largest calibration value)."""

    input_margin: float = 1.25
    cell_margin: float = 1.25
    #: Bias correction (Nagel et al. 2019, "Data-Free Quantization Through Weight Equalization
    #: and Bias Correction", section 4.2, here with the calibration data): each bias absorbs
    #: -(W_q - W) E[input], the mean output shift that rounding the weights causes.
    bias_correction: bool = True
    #: Weight width: 8 (int8, blob dtype 1) or 16 (int16 in [-32639, 32639], blob dtype 2) for
    #: W, R and the head.
    weight_bits: int = 8
    #: Width of layer 0's W alone: None (= weight_bits) or 16 with weight_bits 8, the int8 blob
    #: with int16 input weights (flag 0x04, docs/flight-blob.md): the one matrix that holds
    #: most of the trained networks' int8 error (docs/inference.md), 4 % of the weights.
    input_weight_bits: int | None = None

    def __post_init__(self) -> None:
        if self.weight_bits not in WEIGHT_QMAX:
            raise ValueError(f"weight_bits must be one of {{8, 16}}, got {self.weight_bits!r}")
        if self.input_weight_bits not in (None, self.weight_bits, 16):
            allowed = "None, 8 or 16" if self.weight_bits == 8 else "None or 16"
            raise ValueError(f"input_weight_bits must be {allowed} with weight_bits "
                             f"{self.weight_bits}, got {self.input_weight_bits!r}")

    @property
    def w0_bits(self) -> int:
        """The width of layer 0's W."""
        return self.input_weight_bits or self.weight_bits

    @property
    def qmax(self) -> int:
        """The largest |weight| of a row (127 or 32639)."""
        return WEIGHT_QMAX[self.weight_bits]


def _sigmoid(v: np.ndarray) -> np.ndarray:
    # e^-v overflows to inf for v < -709, which gives the right limit 0; the form is kept
    # (rather than a mirrored one) because the shipped blobs' calibration was computed with it.
    with np.errstate(over="ignore"):
        return 1.0 / (1.0 + np.exp(-v))


@dataclass(frozen=True)
class ForwardStats:
    """What a float64 calibration run records: the largest |c| per layer (zeros for a GRU)
    and the mean of every layer's input and of the last h, (x, h_0, ..., h_{n-1})."""

    c_max: np.ndarray
    input_means: tuple[np.ndarray, ...]


def float_forward(weights: RnnWeights, xs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Float64 forward pass from the zero state over ``xs`` (T, input) or (S, T, input).

    Returns the head outputs (same leading shape, output) and the largest |c| per layer
    (zeros for a GRU). Equations as ``core_cpp/include/cubecorr/rnn_float.hpp``.
    """
    ys, stats = float_forward_stats(weights, xs)
    return ys, stats.c_max


def float_forward_stats(weights: RnnWeights, xs: np.ndarray) -> tuple[np.ndarray, ForwardStats]:
    """:func:`float_forward` with the calibration statistics of :class:`ForwardStats`."""
    x = np.asarray(xs, np.float64)
    squeeze = x.ndim == 2
    if squeeze:
        x = x[None]
    s, t_len, _ = x.shape
    hid, n = weights.hidden_size, weights.layers
    h = np.zeros((n, s, hid))
    c = np.zeros((n, s, hid))
    c_max = np.zeros(n)
    sums = [np.zeros(weights.input_size)] + [np.zeros(hid) for _ in range(n)]
    ys = np.zeros((s, t_len, weights.output_size))
    for t in range(t_len):
        inp = x[:, t]
        sums[0] += inp.sum(axis=0)
        for li in range(n):
            gx = inp @ weights.w[li].T + weights.b_x[li]
            gh = h[li] @ weights.r[li].T + weights.b_h[li]
            if weights.cell == "lstm":
                g = gx + gh
                i, f = _sigmoid(g[:, :hid]), _sigmoid(g[:, hid:2 * hid])
                cand, o = np.tanh(g[:, 2 * hid:3 * hid]), _sigmoid(g[:, 3 * hid:])
                c[li] = f * c[li] + i * cand
                c_max[li] = max(c_max[li], float(np.max(np.abs(c[li]))))
                h[li] = o * np.tanh(c[li])
            else:
                rz = _sigmoid(gx[:, :2 * hid] + gh[:, :2 * hid])
                r, z = rz[:, :hid], rz[:, hid:]
                if weights.linear_before_reset:
                    nn_ = np.tanh(gx[:, 2 * hid:] + r * gh[:, 2 * hid:])
                else:
                    rn = weights.r[li][2 * hid:]
                    nn_ = np.tanh(gx[:, 2 * hid:] + (r * h[li]) @ rn.T + weights.b_h[li][2 * hid:])
                h[li] = (1.0 - z) * nn_ + z * h[li]
            inp = h[li]
            sums[li + 1] += inp.sum(axis=0)
        y = inp @ weights.head_w.T + weights.head_b
        ys[:, t] = np.maximum(y, 0.0) if weights.head_relu else y
    stats = ForwardStats(c_max=c_max, input_means=tuple(v / (s * t_len) for v in sums))
    return (ys[0] if squeeze else ys), stats


def _dequantized(q: np.ndarray, mat: np.ndarray, qmax: int = INT8_MAX) -> np.ndarray:
    """The real matrix the int8/int16 rows of _quantize_rows(mat, ..., qmax) stand for."""
    amax = np.max(np.abs(mat), axis=1)
    return q.astype(np.float64) * np.where(amax > 0.0, amax / qmax, 1.0)[:, None]


def quantize_multiplier(real: float) -> tuple[int, int]:
    """real = m 2^-sh with m in [2^30, 2^31) where possible, sh in [16, 62] (TFLM convention)."""
    if real < 0.0 or not math.isfinite(real):
        raise ValueError(f"multiplier must be finite and >= 0, got {real}")
    if real == 0.0:
        return 0, MIN_SHIFT
    frac, exp = math.frexp(real)  # real = frac 2^exp, frac in [0.5, 1)
    m = round(frac * 2**31)
    if m == 2**31:
        m //= 2
        exp += 1
    sh = 31 - exp
    if sh < MIN_SHIFT:
        raise ValueError(f"multiplier {real:g} >= 2^15: weights too large for the Q formats")
    if sh > MAX_SHIFT:  # tiny rows: keep the largest shift, fewer significant bits
        return round(real * 2.0**MAX_SHIFT), MAX_SHIFT
    return m, sh


def _quantize_rows(mat: np.ndarray, unit_in: float, bits: int = 8,
                   name: str = "W") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-row symmetric int8 (int16 for bits 16) and the Q31 multiplier taking an accumulator
    to 2^-20 units."""
    qmax = WEIGHT_QMAX[bits]
    amax = np.max(np.abs(mat), axis=1)
    scale = np.where(amax > 0.0, amax / qmax, 1.0)
    q = np.clip(np.rint(mat / scale[:, None]), -qmax, qmax).astype(WEIGHT_TYPE[bits])
    mult = np.zeros(mat.shape[0], np.int32)
    shift = np.zeros(mat.shape[0], np.uint8)
    min_shift = MIN_SHIFT if bits == 8 else INT16_SHIFT_RANGE[0]
    for k, (s, a) in enumerate(zip(scale, amax, strict=True)):
        if a == 0.0:  # a zero row: m = 0 with the smallest shift the blob allows
            continue
        m, sh = quantize_multiplier(float(s) * unit_in * 2.0**SUM_FRAC)
        if sh < min_shift:
            raise ValueError(f"{name} row {k}: multiplier shift {sh} < {min_shift} with "
                             f"{bits}-bit weights: weights too large for the Q formats")
        mult[k], shift[k] = m, sh
    shift[amax == 0.0] = min_shift
    return q, mult, shift


def _bias_q(b: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(b * 2.0**SUM_FRAC), -INT32_MAX, INT32_MAX).astype(np.int32)


def calibrate_inputs(xs: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-feature float32 offset and scale (real value per int16 step)."""
    flat = np.asarray(xs, np.float64).reshape(-1, np.shape(xs)[-1])
    lo, hi = flat.min(axis=0), flat.max(axis=0)
    offset = ((lo + hi) / 2.0).astype(np.float32)
    half = (hi - lo) / 2.0 * margin
    half = np.where(half > 0.0, half, np.maximum(np.abs(offset.astype(np.float64)), 1.0) * 1e-6)
    return offset, (half / INT16_MAX).astype(np.float32)


def cell_fraction(c_max: float, margin: float) -> int:
    """Largest cf in 0..15 with margin * c_max <= 2^(15 - cf)."""
    need = c_max * margin
    if need <= 0.0:
        return MAX_CELL_FRAC
    return int(np.clip(math.floor(15.0 - math.log2(need)), 0, MAX_CELL_FRAC))


def quantize(weights: RnnWeights, calib_xs: np.ndarray,
             config: QuantConfig | None = None) -> FixedRnnModel:
    """Quantise ``weights`` with input ranges and cell scales calibrated on ``calib_xs``.

    ``calib_xs`` is (T, input) or (S, T, input): held-out feature sequences, run from the zero
    state for the cell calibration.
    """
    cfg = config or QuantConfig()
    bits, qmax = cfg.weight_bits, cfg.qmax
    weights.validate()
    offset, scale = calibrate_inputs(calib_xs, cfg.input_margin)
    _, stats = float_forward_stats(weights, calib_xs)
    c_max = stats.c_max
    means = stats.input_means if cfg.bias_correction else None
    hid = weights.hidden_size
    layers = []
    for li in range(weights.layers):
        w = weights.w[li]
        bx = weights.b_x[li].astype(np.float64)
        bh = weights.b_h[li].astype(np.float64)
        if li == 0:
            bx = bx + w @ offset.astype(np.float64)
            w = w * scale.astype(np.float64)[None, :]
            unit_x = 1.0  # accumulator counts int16 input steps
        else:
            unit_x = 2.0**-Q15  # previous layer's h in Q0.15
        w_bits = cfg.w0_bits if li == 0 else bits
        wq, mx, sx = _quantize_rows(w, unit_x, w_bits, f"w[{li}]")
        rq, mh, sh = _quantize_rows(weights.r[li], 2.0**-Q15, bits, f"r[{li}]")
        if means is not None:
            # W acts on the layer input (layer 0: in int16 steps, x_q = (x - offset) / scale).
            x_mean = ((means[0] - offset.astype(np.float64)) / scale.astype(np.float64)
                      if li == 0 else means[li])
            bx = bx - (_dequantized(wq, w, WEIGHT_QMAX[w_bits]) - w) @ x_mean
            # R acts on h, except the GRU's n rows (there on r .* h or inside r .* (R h + b)),
            # which are left uncorrected.
            r_rows = 4 * hid if weights.cell == "lstm" else 2 * hid
            dr = (_dequantized(rq, weights.r[li], qmax) - weights.r[li]) @ means[li + 1]
            bh[:r_rows] = bh[:r_rows] - dr[:r_rows]
        layers.append(FixedLayer(w=wq, r=rq, mult_x=mx, shift_x=sx, mult_h=mh, shift_h=sh,
                                 bias_x=_bias_q(bx), bias_h=_bias_q(bh)))
    # Head: y = (sum_k Wq h_q + bq) * s_o, with s_o = s_row 2^-15; the row scale grows when the
    # bias would not fit |bq| <= 2^30.
    hw, hb = weights.head_w, weights.head_b
    s_row = np.max(np.abs(hw), axis=1) / qmax
    s_row = np.maximum(s_row, np.abs(hb) * 2.0**Q15 / HEAD_BIAS_MAX)
    s_row = np.where(s_row > 0.0, s_row, 1.0)
    head_scale = (s_row * 2.0**-Q15).astype(np.float32)
    s32 = head_scale.astype(np.float64) * 2.0**Q15
    head_w = np.clip(np.rint(hw / s32[:, None]), -qmax, qmax).astype(WEIGHT_TYPE[bits])
    if means is not None:
        hb = hb - (head_w.astype(np.float64) * s32[:, None] - hw) @ means[-1]
    head_b = np.clip(np.rint(hb / head_scale.astype(np.float64)), -HEAD_BIAS_MAX,
                     HEAD_BIAS_MAX).astype(np.int32)
    cell_frac = tuple(cell_fraction(float(cm), cfg.cell_margin) for cm in c_max)
    if weights.cell != "lstm":
        cell_frac = (0,) * weights.layers
    return FixedRnnModel(cell=weights.cell, layers=tuple(layers), in_offset=offset,
                         in_scale=scale, head_w=head_w, head_b=head_b, head_scale=head_scale,
                         cell_frac=cell_frac, head_relu=weights.head_relu,
                         linear_before_reset=weights.linear_before_reset)
