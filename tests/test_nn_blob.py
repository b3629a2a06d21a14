"""Flight blob round trip and rejection, streaming semantics, through flight.inference (issue 8).

Corrupted blobs -- a flipped byte anywhere, a truncated file, a wrong version, absurd
dimensions -- each raise flight.errors.InputError naming the check, never crash; the same
object loads a good blob afterwards. Reset semantics: two resets give identical sequences.
"""

import struct

import numpy as np
import pytest

from flight.errors import InputError
from flight.inference import FixedNetwork, FloatNetwork, load_network
from ground.flight_blob import (
    HEADER_SIZE,
    read_fixed_blob,
    read_header,
    reseal,
    write_fixed_blob,
    write_float_blob,
)
from ground.nn_synthetic import N_FEATURES, feature_sequences, random_weights
from ground.quantize import quantize


@pytest.fixture(scope="module")
def blobs():
    rng = np.random.default_rng(31)
    w = random_weights(rng, "lstm", N_FEATURES, 16, 4, 2, head_relu=True)
    return write_fixed_blob(quantize(w, feature_sequences(rng, 1, 300))), write_float_blob(w)


def test_round_trip_and_header(blobs):
    fixed, flt = blobs
    m = read_fixed_blob(fixed)
    assert write_fixed_blob(m) == fixed  # the reader and writer are exact inverses
    h = read_header(fixed)
    assert (h.cell, h.layers, h.input_size, h.hidden_size, h.output_size) == ("lstm", 2, 23, 16, 4)
    net = load_network(fixed)
    assert isinstance(net, FixedNetwork) and net.info.head_relu and net.info.dtype == "int8"
    assert net.info.cell_frac == m.cell_frac
    assert isinstance(load_network(flt), FloatNetwork)


def _expect(blob: bytes, words: str, engine=FixedNetwork) -> None:
    with pytest.raises(InputError, match=words):
        engine(blob)


def test_every_flipped_byte_is_rejected(blobs):
    fixed, _ = blobs
    for pos in range(0, len(fixed), 7):
        bad = bytearray(fixed)
        bad[pos] ^= 0x10
        with pytest.raises(InputError, match="flight blob"):
            FixedNetwork(bytes(bad))
    bad = bytearray(fixed)
    bad[HEADER_SIZE + 100] ^= 0x01  # inside the weights
    _expect(bytes(bad), "CRC-32 mismatch")


def test_truncated_wrong_version_absurd_dims(blobs):
    fixed, flt = blobs
    for n in (0, 10, HEADER_SIZE, len(fixed) // 2, len(fixed) - 1):
        _expect(fixed[:n], "truncated")
    _expect(fixed + b"\0", "size")
    version = bytearray(fixed)
    struct.pack_into("<H", version, 4, 2)
    _expect(reseal(bytes(version)), "version must be 1")
    for offset, value in ((18, 60000), (16, 0), (20, 9)):  # hidden, input, output sizes
        absurd = bytearray(fixed)
        struct.pack_into("<H", absurd, offset, value)
        _expect(reseal(bytes(absurd)), "dimensions")
    layers = bytearray(fixed)
    layers[14] = 200
    _expect(reseal(bytes(layers)), "dimensions")
    _expect(b"XXXX" + fixed[4:], "magic")
    _expect(flt, "kind")  # a float32 blob into the fixed engine
    _expect(fixed, "kind", FloatNetwork)
    with pytest.raises(ValueError, match="CRC"):
        read_header(fixed[:-1] + bytes([fixed[-1] ^ 1]))


def test_reset_gives_identical_sequences_and_nan_is_rejected(blobs):
    fixed, flt = blobs
    xs = feature_sequences(np.random.default_rng(32), 1, 300)[0]
    for net in (FixedNetwork(fixed), FloatNetwork(flt)):
        y0 = net.run(xs)
        assert np.abs(net.state().h).max() > 0.0
        net.reset()
        assert not net.state().h.any() and not net.state().c.any()
        y1 = net.run(xs[:150])
        net.reset()
        y2 = np.stack([net.step(x) for x in xs])  # streaming steps == sequence call
        assert np.array_equal(y0, y2) and np.array_equal(y0[:150], y1)
        assert (y0 >= 0.0).all()  # ReLU head
        before = net.state().h_raw.copy()
        bad = xs[0].copy()
        bad[3] = np.nan
        with pytest.raises(InputError, match="finite"):
            net.step(bad)
        assert np.array_equal(net.state().h_raw, before)  # state unchanged
        with pytest.raises(InputError, match="shape"):
            net.step(xs[0][:5])
    fx = FixedNetwork(fixed)
    fx.run(xs[:10])
    assert fx.counters["steps"] == 10
