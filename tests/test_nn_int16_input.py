"""Layer 0's W as int16 inside an int8 blob (flag 0x04; ``QuantConfig(input_weight_bits=16)``,
``cubecorr export --input-weight-bits 16``): the one matrix that holds most of the trained
networks' int8 error (docs/inference.md, "the floor is one matrix").

- writer / reader round trip, field for field; only layer 0's W is int16, the blob is larger
  by exactly rows x input bytes, the header keeps dtype 1 and sets the flag;
- C++ against the NumPy reference, bit for bit: 2 x 32 LSTM and GRU (both linear_before_reset
  values), 4,000 random steps with the state carried, every kernel; the 3 x 128 LSTM on
  full-range int16 inputs (accumulators);
- the quantiser changes layer 0's W, its multipliers and shifts and nothing else;
- bad input: QuantConfig and ``cubecorr export`` refuse widths they cannot write (exit code 2,
  one line); a layer-0 weight 32640, a layer-0 shift_x 23, the flag on an int16 blob and a
  payload of the wrong size are refused by the reader (ValueError) and by C++ (InputError).

The accuracy this buys on the shipped models: tests/test_nn_fixed_vs_float.py.
"""

from __future__ import annotations

import dataclasses
import functools
import struct

import numpy as np
import pytest
from numpy._core._multiarray_umath import __cpu_features__

from flight.errors import InputError
from flight.inference import FixedNetwork
from ground import fixed_point_ref as ref
from ground.flight_blob import (
    DTYPE_INT8,
    FLAG_INT16_INPUT_WEIGHTS,
    HEADER_SIZE,
    read_fixed_blob,
    read_header,
    reseal,
    write_fixed_blob,
)
from ground.nn_synthetic import N_FEATURES, feature_sequences, random_weights
from ground.quantize import QuantConfig, quantize

KERNELS = ("avx512_vnni", "avx2", "portable")  # a kernel the CPU lacks falls back
_FLAGS_OFFSET = 15  # header byte of the flags (docs/flight-blob.md)
_DTYPE_OFFSET = 13


@functools.cache
def _net(cell: str, hidden: int = 32, layers: int = 2, lbr: bool = True, relu: bool = False,
         seed: int = 1, input_bits: int | None = 16):
    rng = np.random.default_rng(seed)
    w = random_weights(rng, cell, N_FEATURES, hidden, 4, layers, linear_before_reset=lbr,
                       head_relu=relu)
    calib = feature_sequences(rng, 2, 400)
    m = quantize(w, calib, QuantConfig(input_weight_bits=input_bits))
    return w, calib, m, write_fixed_blob(m)


def _offsets(m) -> tuple[int, int, int]:
    """Byte offsets of layer 0's first W weight, its first shift_x and its first shift_h."""
    rows, n_in, hid = m.layers[0].w.shape[0], m.input_size, m.hidden_size
    w0 = HEADER_SIZE + 8 * m.input_size
    sx = w0 + 2 * rows * n_in + rows * hid + 4 * rows
    return w0, sx, sx + rows + 4 * rows


@pytest.mark.parametrize(("cell", "lbr"), [("lstm", True), ("gru", True), ("gru", False)])
def test_round_trip_only_layer0_w_is_int16(cell, lbr):
    _, _, m, blob = _net(cell, lbr=lbr)
    blob8 = _net(cell, lbr=lbr, input_bits=None)[3]
    h = read_header(blob)
    assert h.dtype == DTYPE_INT8 and h.flags & FLAG_INT16_INPUT_WEIGHTS
    assert not read_header(blob8).flags & FLAG_INT16_INPUT_WEIGHTS
    assert len(blob) == len(blob8) + m.layers[0].w.size
    back = read_fixed_blob(blob)
    assert back.int16_input_weights and write_fixed_blob(back) == blob
    assert back.layers[0].w.dtype == np.int16 and np.array_equal(back.layers[0].w, m.layers[0].w)
    kinds = {a.dtype for a in [back.layers[0].r, back.head_w]
             + [x for lay in back.layers[1:] for x in (lay.w, lay.r)]}
    assert kinds == {np.dtype(np.int8)}
    assert FixedNetwork(blob).info.int16_input_weights
    assert not FixedNetwork(blob8).info.int16_input_weights


def test_quantiser_changes_layer0_w_alone():
    """Against the int8 model of the same weights and calibration (bias correction off, as in
    `cubecorr export`): layer 0's W, mult_x and shift_x change, nothing else; the int16 W is
    the float one to half an int16 step of its row."""
    rng = np.random.default_rng(5)
    w = random_weights(rng, "lstm", N_FEATURES, 32, 4, 2)
    calib = feature_sequences(rng, 2, 300)
    m8 = quantize(w, calib, QuantConfig(bias_correction=False))
    m16 = quantize(w, calib, QuantConfig(bias_correction=False, input_weight_bits=16))
    changed = {"w", "mult_x", "shift_x"}
    for li, (a, b) in enumerate(zip(m8.layers, m16.layers, strict=True)):
        for name in a.__dataclass_fields__:
            same = np.array_equal(getattr(a, name), getattr(b, name))
            assert same == (li > 0 or name not in changed), (li, name)
    for name in ("in_offset", "in_scale", "head_w", "head_b", "head_scale"):
        assert np.array_equal(getattr(m8, name), getattr(m16, name)), name
    w_eff = w.w[0] * m16.in_scale.astype(np.float64)[None, :]  # layer 0 acts on int16 steps
    s = np.abs(w_eff).max(axis=1) / 32639
    assert np.abs(m16.layers[0].w / 1.0 - w_eff / s[:, None]).max() <= 0.5 + 1e-9
    assert np.abs(m16.layers[0].w).max() == 32639


@pytest.mark.parametrize(("cell", "lbr", "relu"), [("lstm", True, True), ("gru", True, False),
                                                   ("gru", False, True)])
def test_bitexact_4000_random_steps_every_kernel(cell, lbr, relu):
    _, _, m, blob = _net(cell, lbr=lbr, relu=relu)
    rng = np.random.default_rng(2)
    xs = rng.normal(0.0, 0.8, (4000, N_FEATURES))  # wider than the calibration: some clamp
    r = ref.FixedRnnRef(m)
    y_ref = r.run(xs)
    for kernel in KERNELS:
        net = FixedNetwork(blob)
        net._core.kernel = kernel
        assert net._core.kernel != "avx512_vnni"  # two planes in layer 0: not the VNNI path
        assert np.array_equal(net.run(xs), y_ref), kernel
        s = net.state()
        assert np.array_equal(s.h_raw, r.h) and np.array_equal(s.c_raw, r.c)
    assert net.counters["inputs_clamped"] > 0


def test_bitexact_paper_size_lstm_full_range_inputs():
    _, _, m, blob = _net("lstm", hidden=128, layers=3, seed=3)
    xq = np.random.default_rng(4).integers(-32768, 32768, (300, N_FEATURES), dtype=np.int16)
    a_ref = ref.FixedRnnRef(m).run_q(xq)
    a = FixedNetwork(blob).run_quantized(xq)
    assert np.array_equal(a, a_ref)
    assert np.unique(a[:, 0]).size > 150  # the outputs move


def test_bitexact_saturating_int16_input_terms_every_kernel():
    """Layer 0's W scaled by 3000: its terms reach |tx + b| > 2^29 (float pre-activations in the
    hundreds), where the AVX2 kernel's fused path clamps them in int32 (pre_w16_avx2) and the
    Q3.12 saturation must hide the clamp; every kernel against the reference."""
    w, calib, _, _ = _net("lstm")
    big = dataclasses.replace(w, w=(w.w[0] * 3000.0, *w.w[1:]))
    with np.errstate(over="ignore"):  # the float calibration's sigmoid of pre-activations ~500
        m = quantize(big, calib, QuantConfig(input_weight_bits=16))
    xs = np.random.default_rng(5).normal(0.0, 0.8, (600, N_FEATURES))
    r = ref.FixedRnnRef(m)
    y_ref = r.run(xs)
    lay = r._layers[0]
    tx = np.stack([ref._term(lay.w, r.quantize(x), lay.mx, lay.sx) + lay.bx + lay.bh
                   for x in xs[:50]])
    assert np.abs(tx).max() > 2**29  # the clamp acts
    assert min(int(la.shift_h.min()) for la in m.layers) >= 33  # R fused: pre_w16_avx2 runs
    ran = set()
    for kernel in KERNELS:
        net = FixedNetwork(write_fixed_blob(m))
        net._core.kernel = kernel
        ran.add(net._core.kernel)  # what actually runs (a kernel the CPU lacks falls back)
        assert np.array_equal(net.run(xs), y_ref), kernel
        s = net.state()
        assert np.array_equal(s.h_raw, r.h) and np.array_equal(s.c_raw, r.c), kernel
    assert "portable" in ran
    if __cpu_features__.get("AVX2", False):
        assert "avx2" in ran  # pre_w16_avx2's path


def test_quant_config_input_weight_bits():
    assert QuantConfig().input_weight_bits is None and QuantConfig().w0_bits == 8
    assert QuantConfig(input_weight_bits=16).w0_bits == 16
    assert QuantConfig(weight_bits=16, input_weight_bits=16).w0_bits == 16
    for kw in ({"input_weight_bits": 12}, {"input_weight_bits": 4},
               {"weight_bits": 16, "input_weight_bits": 8}):
        with pytest.raises(ValueError, match=r"input_weight_bits must be None(, 8)? or 16 with "
                                             r"weight_bits (8|16), got"):
            QuantConfig(**kw)
    # input_weight_bits = weight_bits is the plain blob, byte for byte.
    w, calib, _, _ = _net("lstm")
    assert (write_fixed_blob(quantize(w, calib, QuantConfig(input_weight_bits=8)))
            == _net("lstm", input_bits=None)[3])


def _both_refuse(blob: bytes, words: str) -> None:
    with pytest.raises(ValueError, match=words):
        read_fixed_blob(blob)
    with pytest.raises(InputError, match="flight blob"):
        FixedNetwork(blob)


def test_corrupted_blobs_are_refused():
    _, _, m, blob = _net("lstm")
    w0, sx, shh = _offsets(m)
    assert struct.unpack_from("<h", blob, w0)[0] == m.layers[0].w[0, 0]
    assert blob[sx] == m.layers[0].shift_x[0] and blob[shh] == m.layers[0].shift_h[0]
    for value in (32640, -32768):
        bad = bytearray(blob)
        struct.pack_into("<h", bad, w0, value)
        _both_refuse(reseal(bytes(bad)), rf"w\[0\].*\[-32639, 32639\], got {value}")
    bad = bytearray(blob)
    bad[sx] = 23
    _both_refuse(reseal(bytes(bad)), r"shift_x\[0\].*24\.\.62, got 23")
    # Layer 0's R stays int8: its shifts keep 16..23 legal.
    ok = bytearray(blob)
    ok[shh] = 16
    assert read_fixed_blob(reseal(bytes(ok))).layers[0].shift_h[0] == 16
    FixedNetwork(reseal(bytes(ok)))
    # The flag on an int16 blob: a kind the engine does not have.
    b16 = bytearray(write_fixed_blob(quantize(*_net("lstm")[:2], QuantConfig(weight_bits=16))))
    b16[_FLAGS_OFFSET] |= FLAG_INT16_INPUT_WEIGHTS
    _both_refuse(reseal(bytes(b16)), r"flag 0x04 \(int16 input weights\) needs weight type 1")
    # The flag cleared (or set on an int8 payload): the sections no longer fit the size.
    cleared = bytearray(blob)
    cleared[_FLAGS_OFFSET] &= ~FLAG_INT16_INPUT_WEIGHTS & 0xFF
    _both_refuse(reseal(bytes(cleared)), "size")
    set8 = bytearray(_net("lstm", input_bits=None)[3])
    set8[_FLAGS_OFFSET] |= FLAG_INT16_INPUT_WEIGHTS
    _both_refuse(reseal(bytes(set8)), "truncated|size")
    assert blob[_DTYPE_OFFSET] == DTYPE_INT8
    # An undefined flag bit: refused by the reader as by the loader.
    odd = bytearray(blob)
    odd[_FLAGS_OFFSET] |= 0x08
    _both_refuse(reseal(bytes(odd)), r"flags: only bits 0x07 are defined, got 0x0c")


def test_writer_refuses_what_the_loaders_refuse():
    _, _, m, _ = _net("gru")
    bad_w = m.layers[0].w.copy()
    bad_w[2, 1] = -32768
    bad = dataclasses.replace(m, layers=(dataclasses.replace(m.layers[0], w=bad_w),
                                         *m.layers[1:]))
    with pytest.raises(ValueError, match=r"w\[0\]: int16 weights .* got -32768"):
        write_fixed_blob(bad)
    # An int16 W on layer 1 instead of layer 0 is no blob kind.
    odd = dataclasses.replace(m, layers=(m.layers[0], dataclasses.replace(
        m.layers[1], w=m.layers[1].w.astype(np.int16))))
    with pytest.raises(ValueError, match="int8 with an int16 layer-0 w"):
        write_fixed_blob(odd)


def test_export_cli_refuses_input_weight_bits_it_cannot_write(capsys, tmp_path):
    from ground.cli import build_parser, main

    with pytest.raises(SystemExit) as exc:  # argparse: not a choice
        main(["export", str(tmp_path), "--input-weight-bits", "12"])
    assert exc.value.code == 2
    assert capsys.readouterr().err.count("\n") == 1
    for argv in (["export", str(tmp_path), "--weight-bits", "16", "--input-weight-bits", "8"],
                 ["export", str(tmp_path), "--requantize", "--weight-bits", "16",
                  "--input-weight-bits", "8"]):
        assert main(argv) == 2, argv
        out = capsys.readouterr()
        assert out.out == ""
        assert out.err.count("\n") == 1, out.err
        assert "input-weight-bits" in out.err or "input_weight_bits" in out.err
    parser = build_parser()
    assert parser.parse_args(["export", "d"]).input_weight_bits is None
    assert parser.parse_args(["export", "d", "--input-weight-bits", "16"]).input_weight_bits == 16
