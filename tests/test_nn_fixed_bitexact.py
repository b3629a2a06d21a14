"""The C++ fixed-point network against the NumPy reference (ground/fixed_point_ref.py), bit for bit.

Issue 8, "Done when": bit-exact over 10,000 random steps with the state carried. Random
weights (PyTorch's default initialisation) and random features: size does not matter for the
arithmetic's definition, so the 10,000-step runs use 2 x 32 networks; the paper-sized 3 x 128
network is checked over 1,000 steps on full-range int16 inputs (accumulator bounds).
"""

import numpy as np
import pytest

from flight import _core
from flight.inference import FixedNetwork
from ground import fixed_point_ref as ref
from ground.flight_blob import read_fixed_blob, write_fixed_blob
from ground.nn_synthetic import N_FEATURES, feature_sequences, random_weights
from ground.quantize import QuantConfig, quantize

KERNELS = ("avx512_vnni", "avx2", "portable")  # a kernel the CPU lacks falls back


def _model(cell, hidden, layers, *, lbr=True, relu=False, seed=0, weight_bits=8):
    rng = np.random.default_rng(seed)
    w = random_weights(rng, cell, N_FEATURES, hidden, 4, layers, linear_before_reset=lbr,
                       head_relu=relu)
    cfg = QuantConfig(weight_bits=weight_bits)
    blob = write_fixed_blob(quantize(w, feature_sequences(rng, 2, 500), cfg))
    return blob, read_fixed_blob(blob)


def test_tables_are_the_documented_formula():
    # C++ literals == T[k] = clamp(floor(f(-8 + k/16) 2^15 + 1/2), -32767, 32767).
    assert np.array_equal(_core.nn_sigmoid_table(), ref.activation_table("sigmoid"))
    assert np.array_equal(_core.nn_tanh_table(), ref.activation_table("tanh"))
    assert ref.SIGMOID_TABLE[128] == 16384 and ref.TANH_TABLE[128] == 0


def test_activations_match_on_every_int16_input():
    x = np.arange(-32768, 32768, dtype=np.int16)
    assert np.array_equal(_core.nn_activation_q15(x, False), ref.sigmoid_q15(x))
    assert np.array_equal(_core.nn_activation_q15(x, True), ref.tanh_q15(x))
    # Interpolation error against the exact functions, over the whole Q3.12 range (LSB = 2^-15).
    xr = x.astype(np.float64) / 4096.0
    err_s = np.abs(ref.sigmoid_q15(x) / 32768.0 - 1.0 / (1.0 + np.exp(-xr))).max() * 32768
    err_t = np.abs(ref.tanh_q15(x) / 32768.0 - np.tanh(xr)).max() * 32768
    print(f"table error: sigmoid {err_s:.2f} LSB, tanh {err_t:.2f} LSB")
    assert err_s < 2.5 and err_t < 13.0  # h^2/8 max|f''| with h = 1/16, plus rounding


@pytest.mark.parametrize("bits", [8, 16])
@pytest.mark.parametrize(("cell", "lbr", "relu"), [("lstm", False, True), ("gru", True, False),
                                                   ("gru", False, True)])
def test_bitexact_10000_random_steps(cell, lbr, relu, bits):
    """bits 16: the int16-weight option (blob dtype 2), two int8 planes per matrix, the hi
    plane's shift 8 shorter (lstm_fixed.hpp); the VNNI kernel is int8-only, so a request for it
    gets AVX2 (or portable), and every request must give the reference."""
    blob, model = _model(cell, 32, 2, lbr=lbr, relu=relu, seed=1, weight_bits=bits)
    if bits == 16:
        assert model.layers[0].w.dtype == np.int16 and blob[13] == 2
        lo = (model.layers[1].r.astype(np.int64) + 128) % 256 - 128
        assert np.count_nonzero(lo) > lo.size // 2  # the lo plane carries most of the weights
    rng = np.random.default_rng(2)
    # Random features, wider than the calibration data: some inputs clamp (counted).
    xs = rng.normal(0.0, 0.8, (10_000, N_FEATURES))
    r = ref.FixedRnnRef(model)
    y_ref = r.run(xs)
    for kernel in KERNELS:
        net = FixedNetwork(blob)
        net._core.kernel = kernel
        assert bits == 8 or net._core.kernel != "avx512_vnni"
        assert net.info.dtype == f"int{bits}"
        y = net.run(xs)
        assert np.array_equal(y, y_ref), kernel
        s = net.state()
        assert np.array_equal(s.h_raw, r.h) and np.array_equal(s.c_raw, r.c)
    assert net.counters["inputs_clamped"] > 0  # the clamping path was exercised
    assert np.array_equal(net.quantize(xs[0]), r.quantize(xs[0]))


@pytest.mark.parametrize(("cell", "steps"), [("lstm", 1000), ("gru", 400)])
def test_bitexact_paper_size_full_range_inputs(cell, steps):
    blob, model = _model(cell, 128, 3, relu=False, seed=3)
    rng = np.random.default_rng(4)
    xq = rng.integers(-32768, 32768, (steps, N_FEATURES), dtype=np.int16)
    a_ref = ref.FixedRnnRef(model).run_q(xq)
    a = FixedNetwork(blob).run_quantized(xq)
    assert a.dtype == np.int64  # int16 weights need the width (lstm_fixed.hpp, head)
    assert np.array_equal(a, a_ref)
    assert np.unique(a[:, 0]).size > steps // 2  # the outputs are not stuck


@pytest.mark.parametrize("cell", ["lstm", "gru"])
def test_bitexact_short_shifts_partial_blocks(cell):
    """Both forms of the SIMD kernel's rescale (lstm_fixed.cpp): a layer whose shifts are all
    >= 33 takes the 32-bit form, any shorter shift the 64-bit one. The random networks above
    have shifts >= 34 everywhere; here some rows of layer 0 get shifts 16..32 (huge terms that
    saturate the pre-activations too), layer 1 keeps the 32-bit form, and hidden = 40 leaves a
    partial 8-block group and partial 32-lane cell vectors. State carried, both kernels."""
    blob, model = _model(cell, 40, 2, seed=5)
    rng = np.random.default_rng(6)
    lay = model.layers[0]
    rows = rng.choice(lay.shift_x.size, lay.shift_x.size // 4, replace=False)
    lay.shift_x[rows] = rng.integers(16, 33, rows.size)
    lay.shift_h[rows[::2]] = rng.integers(16, 33, rows[::2].size)
    assert lay.shift_x.min() < 33 and model.layers[1].shift_x.min() >= 33
    blob = write_fixed_blob(model)
    xs = rng.normal(0.0, 0.8, (2_000, N_FEATURES))
    r = ref.FixedRnnRef(read_fixed_blob(blob))
    y_ref = r.run(xs)
    for kernel in KERNELS:
        net = FixedNetwork(blob)
        net._core.kernel = kernel
        assert np.array_equal(net.run(xs), y_ref), kernel
        s = net.state()
        assert np.array_equal(s.h_raw, r.h) and np.array_equal(s.c_raw, r.c)


@pytest.mark.parametrize("cell", ["lstm", "gru"])
def test_bitexact_shipped_models(cell):
    """The shipped trained blobs (layer 0 has shifts of 32: the 64-bit rescale form there, the
    32-bit one below) on their calibration episodes, concatenated with the state carried."""
    from ground.learned import model_path

    blob = model_path(cell).read_bytes()
    cal = np.load(model_path(cell, name="calibration.npz"))
    xs = np.concatenate([cal[k] for k in sorted(cal.files) if k.startswith("x")])
    r = ref.FixedRnnRef(read_fixed_blob(blob))
    y_ref = r.run(xs)
    for kernel in KERNELS:
        net = FixedNetwork(blob)
        net._core.kernel = kernel
        assert np.array_equal(net.run(xs), y_ref), kernel


@pytest.mark.parametrize(("cell", "steps"), [("lstm", 600), ("gru", 300)])
def test_bitexact_paper_size_full_range_inputs_int16_weights(cell, steps):
    """3 x 128 int16 weights on full-range int16 inputs: head sums beyond int32 reach."""
    blob, model = _model(cell, 128, 3, relu=False, seed=3, weight_bits=16)
    rng = np.random.default_rng(4)
    xq = rng.integers(-32768, 32768, (steps, N_FEATURES), dtype=np.int16)
    a_ref = ref.FixedRnnRef(model).run_q(xq)
    a = FixedNetwork(blob).run_quantized(xq)
    assert np.array_equal(a, a_ref)
    assert np.unique(a[:, 0]).size > steps // 2
