"""The int16-weight option of the flight blob (dtype 2), Python side: writer/reader, quantiser,
NumPy reference and the export CLI's ``--weight-bits`` (pure Python; the C++ loader and kernel
are held to the reference by tests/test_nn_fixed_bitexact.py).

- int16 blob round trip, field for field; mixed or other weight types refused by the writer;
- the split w = 256 hi + lo (exact, both parts int8-sized) that hosts keep as two planes, the
  term as one rounding of the exact sum (Fraction arithmetic), and an int16 model whose
  weights fit int8 gives the int8 model's integers;
- accuracy against float64 (the reference, not C++): 2 x 32 LSTM and GRU (both
  linear_before_reset values) and the 3 x 128 LSTM of tests/test_nn_fixed_vs_float.py (PyTorch
  default init, seed 21), int8 against int16 weights, max |fixed - float| / output range
  (printed with -s);
- corrupted int16 blobs (weight 32640, shift 23, dtype 3, truncation) refused with a message
  naming the problem; QuantConfig(weight_bits=12) and ``cubecorr export --weight-bits 12``
  refused (the latter exit code 2, one line).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import struct
from fractions import Fraction

import numpy as np
import pytest

from ground.fixed_point_ref import FixedRnnRef, _Mat, _term, rescale, split_int16
from ground.flight_blob import (
    DTYPE_INT8,
    DTYPE_INT16,
    HEADER_SIZE,
    INT16W_MAX,
    FixedLayer,
    FixedRnnModel,
    RnnWeights,
    read_fixed_blob,
    read_header,
    reseal,
    write_fixed_blob,
)
from ground.nn_synthetic import N_FEATURES, N_OUTPUTS, feature_sequences, random_weights
from ground.quantize import QuantConfig, float_forward, quantize

_DTYPE_OFFSET = 13  # header byte of the weight type (docs/flight-blob.md)


@functools.cache
def _small(cell: str, lbr: bool = True, bits: int = 16) -> tuple[RnnWeights, FixedRnnModel]:
    rng = np.random.default_rng(41)
    w = random_weights(rng, cell, N_FEATURES, 32, N_OUTPUTS, 2, linear_before_reset=lbr,
                       head_relu=cell == "lstm")
    return w, quantize(w, feature_sequences(rng, 4, 300), QuantConfig(weight_bits=bits))


def _models_equal(a: FixedRnnModel, b: FixedRnnModel) -> None:
    for name in ("cell", "cell_frac", "head_relu", "linear_before_reset"):
        assert getattr(a, name) == getattr(b, name), name
    for name in ("in_offset", "in_scale", "head_w", "head_b", "head_scale"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and np.array_equal(x, y), name
    assert len(a.layers) == len(b.layers)
    for la, lb in zip(a.layers, b.layers, strict=True):
        for name in FixedLayer.__dataclass_fields__:
            x, y = getattr(la, name), getattr(lb, name)
            assert x.dtype == y.dtype and np.array_equal(x, y), name


# ---- (a) round trip --------------------------------------------------------------------------


@pytest.mark.parametrize(("cell", "lbr"), [("lstm", True), ("gru", True), ("gru", False)])
def test_int16_blob_round_trip(cell, lbr):
    _, m = _small(cell, lbr)
    assert m.head_w.dtype == np.int16
    assert all(lay.w.dtype == lay.r.dtype == np.int16 for lay in m.layers)
    blob = write_fixed_blob(m)
    assert read_header(blob).dtype == DTYPE_INT16
    back = read_fixed_blob(blob)
    _models_equal(back, m)
    assert write_fixed_blob(back) == blob
    # The payload is the int8 blob's with every W, R and head weight two bytes wide.
    m8 = _small(cell, lbr, 8)[1]
    blob8 = write_fixed_blob(m8)
    assert read_header(blob8).dtype == DTYPE_INT8
    n_weights = sum(lay.w.size + lay.r.size for lay in m.layers) + m.head_w.size
    assert len(blob) == len(blob8) + n_weights


def test_writer_refuses_mixed_or_other_weight_types():
    _, m = _small("lstm")
    mixed = dataclasses.replace(m, head_w=m.head_w.astype(np.int8))
    with pytest.raises(ValueError, match="all int8, all int16 or int8 with an int16 layer-0 w"):
        write_fixed_blob(mixed)
    wide = dataclasses.replace(m, head_w=m.head_w.astype(np.int32))
    with pytest.raises(ValueError, match="all int8, all int16 or int8 with an int16 layer-0 w"):
        write_fixed_blob(wide)


# ---- (b) the split ---------------------------------------------------------------------------


def test_split_is_exact_and_int8_sized():
    rng = np.random.default_rng(42)
    w = np.concatenate([rng.integers(-INT16W_MAX, INT16W_MAX + 1, 100_000),
                        [-INT16W_MAX, INT16W_MAX, -32640 + 1, 0, -128, 127, 128, -129, 255]])
    lo, hi = split_int16(w.astype(np.int16))
    assert np.array_equal(256 * hi + lo, w)
    assert lo.min() >= -128 and lo.max() <= 127
    assert hi.min() >= -127 and hi.max() <= 127


def test_int16_term_is_the_exact_rounding_of_the_exact_sum():
    """t = floor(S m / 2^sh + 1/2), S = W x: one rounding of the exact sum (|S m| up to 2^68,
    beyond int64), checked here with Fraction arithmetic, and half-up at exact ties."""
    rng = np.random.default_rng(43)
    w = rng.integers(-INT16W_MAX, INT16W_MAX + 1, (64, 128)).astype(np.int16)
    x = rng.integers(-32768, 32768, 128)
    w[0] = INT16W_MAX * np.where(x < 0, -1, 1)  # the largest sums: sum |x| 32639
    m = rng.integers(2**30, 2**31, 64)
    sh = rng.integers(24, 63, 64)
    t = _term(_Mat.of(w), x, m, sh)
    acc = [int(v) for v in w.astype(np.int64) @ x]  # exact, Python ints
    want = [math.floor(Fraction(a * int(mi), 2 ** int(s)) + Fraction(1, 2))
            for a, mi, s in zip(acc, m, sh, strict=True)]
    assert t.tolist() == want
    assert max(abs(a * int(mi)) for a, mi in zip(acc, m, strict=True)) > 2**63  # beyond int64
    # A tie, S m = (2k + 1) 2^(sh-1), rounds up: S = 3, m = 2^30, sh = 31 gives 1.5 -> 2.
    one = np.zeros((1, 128), np.int16)
    one[0, 0] = 3
    xs = np.zeros(128, np.int64)
    xs[0] = 1
    assert _term(_Mat.of(one), xs, np.array([2**30]), np.array([31])).tolist() == [2]
    assert _term(_Mat.of(-one), xs, np.array([2**30]), np.array([31])).tolist() == [-1]
    # int8 matrices take the one-term int64 path.
    w8 = rng.integers(-127, 128, (64, 128)).astype(np.int8)
    assert np.array_equal(_term(_Mat.of(w8), x, m, sh), rescale(w8.astype(np.int64) @ x, m, sh))


def test_int16_model_with_int8_sized_weights_gives_the_int8_integers():
    """hi = 0 for |w| <= 127, and rescale(0, m, sh - 8) = 0: the int8 model's integers."""
    rng = np.random.default_rng(44)
    for cell, lbr in (("lstm", True), ("gru", True), ("gru", False)):
        _, m8 = _small(cell, lbr, 8)
        assert min(int(min(lay.shift_x.min(), lay.shift_h.min())) for lay in m8.layers) >= 24
        m16 = dataclasses.replace(
            m8, head_w=m8.head_w.astype(np.int16),
            layers=tuple(dataclasses.replace(lay, w=lay.w.astype(np.int16),
                                             r=lay.r.astype(np.int16)) for lay in m8.layers))
        read_fixed_blob(write_fixed_blob(m16))  # a valid int16 blob
        xq = rng.integers(-32768, 32768, (200, N_FEATURES))
        r8, r16 = FixedRnnRef(m8), FixedRnnRef(m16)
        assert np.array_equal(r8.run_q(xq), r16.run_q(xq))
        assert np.array_equal(r8.h, r16.h) and np.array_equal(r8.c, r16.c)


# ---- (c) accuracy against float64 ------------------------------------------------------------

#: Networks: name -> (cell, hidden, layers, linear_before_reset, seed, eval sequences x steps).
#: The 3 x 128 LSTM is tests/test_nn_fixed_vs_float.py's (seed 21, 16 x 500 calibration,
#: 2 x 2000 evaluation), so its int8 figure is the 1.35 % recorded there.
NETS = {
    "lstm-2x32": ("lstm", 32, 2, True, 5, 2, 1000),
    "gru-2x32": ("gru", 32, 2, True, 5, 2, 1000),
    "gru-2x32-lbr0": ("gru", 32, 2, False, 5, 2, 1000),
    "lstm-3x128": ("lstm", 128, 3, True, 21, 2, 2000),
}
#: Measured max over the outputs of max |fixed - float64| / range (NumPy reference, default
#: QuantConfig, i.e. with bias correction): int8 and int16 weights.
MEASURED = {
    "lstm-2x32": (0.0085, 0.0038),
    "gru-2x32": (0.0067, 0.0012),
    "gru-2x32-lbr0": (0.0065, 0.0013),
    "lstm-3x128": (0.0135, 0.0127),
}


@functools.cache
def worst_error(net: str, bits: int) -> np.ndarray:
    """Max |y_fixed - y_float64| / range per output over the evaluation sequences."""
    cell, hidden, layers, lbr, seed, n_seq, steps = NETS[net]
    rng = np.random.default_rng(seed)
    w = random_weights(rng, cell, N_FEATURES, hidden, N_OUTPUTS, layers,
                       linear_before_reset=lbr)
    calib = feature_sequences(rng, 16, 500)
    evaluation = feature_sequences(rng, n_seq, steps)
    ref = FixedRnnRef(read_fixed_blob(write_fixed_blob(
        quantize(w, calib, QuantConfig(weight_bits=bits)))))
    worst = np.zeros(N_OUTPUTS)
    for seq in evaluation:
        ref.reset()
        y_fx = ref.run(seq)
        y_fl, _ = float_forward(w, seq)
        worst = np.maximum(worst, np.abs(y_fx - y_fl).max(axis=0) / np.ptp(y_fl, axis=0))
    print(f"{net} int{bits}: max/range % {np.round(100 * worst, 3)}")
    return worst


@pytest.mark.parametrize("net", list(NETS))
def test_int16_weights_are_more_accurate_than_int8(net):
    e8, e16 = worst_error(net, 8), worst_error(net, 16)
    m8, m16 = MEASURED[net]
    assert e8.max() <= m8 * 1.05  # int8 as measured (no regression hiding in the comparison)
    assert e16.max() <= m16 * 1.1
    assert e16.max() < e8.max()
    if net != "lstm-3x128":  # the small networks: the weights were the main term
        assert e16.max() <= 0.01
        assert e16.max() <= 0.6 * e8.max()


# int16 weights do not bring the random 3 x 128 LSTM within 1 %: measured max 1.265 % of range
# (int8 1.354 %). The weights' share is gone (float64 with the int16-rounded W, R and head:
# <= 0.005 % of range; int8-rounded: 1.75 %); what is left is the activation tables and the
# Q3.12 / Q0.15 rounding (docs/inference.md: exact activations alone would give 1.15 %). Strict
# xfail, so that the marker goes the day it passes.
@pytest.mark.xfail(strict=True, raises=AssertionError,
                   reason="int16 weights: 3 x 128 random LSTM max 1.27 % of range > 1 %")
def test_int16_3x128_lstm_within_one_percent():
    assert worst_error("lstm-3x128", 16).max() <= 0.01


# ---- (d) corrupted int16 blobs ---------------------------------------------------------------


def _offsets(m: FixedRnnModel, width: int = 2) -> tuple[int, int]:
    """Byte offsets of layer 0's first W weight and of its first shift_x (weights of
    ``width`` bytes)."""
    rows, n_in, hid = m.gates * m.hidden_size, m.input_size, m.hidden_size
    w0 = HEADER_SIZE + 8 * n_in
    return w0, w0 + width * (rows * n_in + rows * hid) + 4 * rows


def test_corrupted_int16_blobs_are_refused():
    _, m = _small("lstm")
    blob = write_fixed_blob(m)
    w0, sx0 = _offsets(m)
    assert struct.unpack_from("<h", blob, w0)[0] == m.layers[0].w[0, 0]
    assert blob[sx0] == m.layers[0].shift_x[0]
    for value in (32640, -32640, 32767, -32768):
        bad = bytearray(blob)
        struct.pack_into("<h", bad, w0, value)
        with pytest.raises(ValueError, match=rf"w\[0\].*\[-32639, 32639\], got {value}"):
            read_fixed_blob(reseal(bytes(bad)))
    head = len(blob) - 4 - 8 * m.output_size - 2 * m.head_w.size  # head_w's first weight
    assert struct.unpack_from("<h", blob, head)[0] == m.head_w[0, 0]
    bad = bytearray(blob)
    struct.pack_into("<h", bad, head, 32640)
    with pytest.raises(ValueError, match=r"head_w.*\[-32639, 32639\]"):
        read_fixed_blob(reseal(bytes(bad)))
    for shift in (23, 16, 63):
        bad = bytearray(blob)
        bad[sx0] = shift
        with pytest.raises(ValueError, match=rf"shift_x\[0\].*24\.\.62, got {shift}"):
            read_fixed_blob(reseal(bytes(bad)))
    for dtype in (0, 3, 4):
        bad = bytearray(blob)
        bad[_DTYPE_OFFSET] = dtype
        with pytest.raises(ValueError, match=rf"weight type must be 1 \(int8\) or 2 \(int16\), "
                                             rf"got {dtype}"):
            read_fixed_blob(reseal(bytes(bad)))
    for n in (0, 10, HEADER_SIZE):
        with pytest.raises(ValueError, match="truncated"):
            read_fixed_blob(blob[:n])
    for n in (len(blob) // 2, len(blob) - 1):
        with pytest.raises(ValueError, match="size"):
            read_fixed_blob(blob[:n])
    # Cut inside the payload with a consistent header and CRC: the sections run past its end.
    cut = bytearray(blob[: len(blob) // 2])
    struct.pack_into("<I", cut, 8, len(cut) + 4)
    with pytest.raises(ValueError, match="truncated"):
        read_fixed_blob(reseal(bytes(cut) + b"\0\0\0\0"))
    # An int8 blob's shifts keep 16..23 legal (the range check is the int16 blob's).
    _, m8 = _small("lstm", True, 8)
    blob8 = bytearray(write_fixed_blob(m8))
    sx8 = _offsets(m8, 1)[1]
    assert blob8[sx8] == m8.layers[0].shift_x[0]
    blob8[sx8] = 16
    assert read_fixed_blob(reseal(bytes(blob8))).layers[0].shift_x[0] == 16


# ---- (e) the quantiser -----------------------------------------------------------------------


def test_quant_config_weight_bits():
    assert QuantConfig().weight_bits == 8
    for bits in (12, 0, 32, 4):
        with pytest.raises(ValueError, match=r"weight_bits must be one of \{8, 16\}, got"):
            QuantConfig(weight_bits=bits)


def test_int16_quantiser_ranges_and_zero_rows():
    w, m = _small("gru")
    for lay in m.layers:
        for arr in (lay.w, lay.r):
            assert np.abs(arr.astype(np.int32)).max() == INT16W_MAX  # every row reaches qmax
        assert min(lay.shift_x.min(), lay.shift_h.min()) >= 24
    assert np.abs(m.head_w.astype(np.int32)).max() == INT16W_MAX
    # A zero row: multiplier 0 with shift 24, the smallest an int16 blob allows.
    r0 = w.r[1].copy()
    r0[5] = 0.0
    z = dataclasses.replace(w, r=(w.r[0], r0))
    mz = quantize(z, feature_sequences(np.random.default_rng(45), 1, 100),
                  QuantConfig(weight_bits=16))
    assert mz.layers[1].mult_h[5] == 0 and mz.layers[1].shift_h[5] == 24
    read_fixed_blob(write_fixed_blob(mz))


def test_int16_quantiser_refuses_shifts_below_24():
    """R rows with max |r| 140,000: real multiplier 140000 / 32639 * 2^5 = 137 >= 2^7 -> shift
    23 (the int8 quantiser refuses these rows too, its limit being 2^15)."""
    w, _ = _small("lstm")
    big = w.r[0].copy()
    big[3, 0] = 140_000.0
    z = dataclasses.replace(w, r=(big, w.r[1]))
    calib = feature_sequences(np.random.default_rng(46), 1, 50)
    with (np.errstate(over="ignore"),  # the float calibration run's saturated sigmoids
          pytest.raises(ValueError, match=r"r\[0\] row 3: multiplier shift 23 < 24 with 16-bit")):
        quantize(z, calib, QuantConfig(weight_bits=16))


# ---- (f) the export CLI ----------------------------------------------------------------------


def test_export_cli_refuses_weight_bits_12(capsys, tmp_path):
    from ground.cli import build_parser, main

    for argv in (["export", str(tmp_path), "--weight-bits", "12"],
                 ["export", str(tmp_path), "--requantize", "--weight-bits", "12"],
                 ["export", str(tmp_path), "--weight-bits", "sixteen"]):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2
        out = capsys.readouterr()
        assert out.out == ""
        assert out.err.count("\n") == 1, out.err
        assert "--weight-bits" in out.err
    parser = build_parser()
    assert parser.parse_args(["export", "d"]).weight_bits == 8
    assert parser.parse_args(["export", "d", "--weight-bits", "16"]).weight_bits == 16


def test_export_functions_refuse_weight_bits_12(tmp_path):
    from flight.errors import InputError
    from ground.export import EXPORT_QUANT, export_quant, requantize_model

    assert export_quant(16) == QuantConfig(input_margin=8.0, bias_correction=False,
                                           weight_bits=16)
    assert export_quant() == EXPORT_QUANT
    with pytest.raises(InputError, match=r"weight_bits must be one of \{8, 16\}"):
        requantize_model(tmp_path, weight_bits=12)


def test_writer_refuses_int16_values_the_loaders_refuse():
    """-32768 is a valid int16 but not a valid int16 weight (hi would leave int8): the writer
    says so instead of writing a blob that every loader rejects."""
    _, model = _small("lstm", lbr=False)
    bad_w = model.layers[0].w.copy()
    bad_w[0, 0] = -32768
    bad = dataclasses.replace(model, layers=(dataclasses.replace(model.layers[0], w=bad_w),
                                             *model.layers[1:]))
    with pytest.raises(ValueError, match=r"w\[0\].*\[-32639, 32639\].*-32768"):
        write_fixed_blob(bad)
