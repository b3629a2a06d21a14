"""Onboard inference: the correction network's forward pass over the C++ flight core.

Two engines read the same flight blob format (``docs/flight-blob.md``):

- :class:`FixedNetwork` -- int8 (or, the option, int16) weights, Q0.15 state, integer-only
  and bit-exact (``core_cpp/include/cubecorr/lstm_fixed.hpp``); this is what flies;
- :class:`FloatNetwork` -- float32 reference path (``rnn_float.hpp``).

Usage::

    from flight.inference import load_network
    net = load_network(Path("model.blob").read_bytes())   # FixedNetwork or FloatNetwork
    net.reset()                                            # zero state, as right after loading
    y = net.step(features)                                 # (input_size,) -> (output_size,)
    ys = net.run(feature_sequence)                         # (T, input_size) -> (T, output_size)
    s = net.state()                                        # h (and c) of every layer

A corrupted, truncated or mismatched blob raises :class:`flight.errors.InputError` naming the
check that failed (magic, version, size, CRC-32, kind, dimensions, values); so does a
non-finite feature or a wrong shape. Nothing here imports torch or onnxruntime.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flight import _core
from flight.errors import InputError

MAX_LAYERS: int = _core.NN_MAX_LAYERS
MAX_HIDDEN: int = _core.NN_MAX_HIDDEN
MAX_INPUT: int = _core.NN_MAX_INPUT
MAX_OUTPUT: int = _core.NN_MAX_OUTPUT
BLOB_VERSION: int = _core.NN_BLOB_VERSION

_DTYPE_OFFSET = 13  # header byte holding the weight type (docs/flight-blob.md)
_DTYPE_FLOAT32 = 3


@dataclass(frozen=True)
class NetworkInfo:
    """What the blob header says about the network."""

    cell: str  #: "lstm" or "gru"
    dtype: str  #: "int8" or "int16" (fixed point), or "float32"
    layers: int
    input_size: int
    hidden_size: int
    output_size: int
    head_relu: bool
    linear_before_reset: bool  #: GRU only
    cell_frac: tuple[int, ...]  #: fixed-point LSTM: cell scale 2^-cell_frac per layer
    #: int8 blob with layer 0's W int16 (flag 0x04, docs/flight-blob.md)
    int16_input_weights: bool = False

    @classmethod
    def from_header(cls, h: dict) -> NetworkInfo:
        return cls(cell=h["cell"], dtype=h["dtype"], layers=h["layers"],
                   input_size=h["input_size"], hidden_size=h["hidden_size"],
                   output_size=h["output_size"], head_relu=h["head_relu"],
                   linear_before_reset=h["linear_before_reset"], cell_frac=tuple(h["cell_frac"]),
                   int16_input_weights=h["int16_input_weights"])


@dataclass(frozen=True)
class NetworkState:
    """Recurrent state of every layer, shape (layers, hidden), in real units.

    ``h_raw``/``c_raw`` are the stored values: int16 (h in Q0.15, c in 2^-cell_frac) for the
    fixed engine, float32 for the float engine. A GRU has no cell: ``c`` is all zeros.
    """

    h: np.ndarray
    c: np.ndarray
    h_raw: np.ndarray
    c_raw: np.ndarray


def _blob_bytes(blob: bytes | bytearray | memoryview | Path | str) -> bytes:
    if isinstance(blob, (str, Path)):
        return Path(blob).read_bytes()
    return bytes(blob)


class _Network:
    _engine: type

    def __init__(self, blob: bytes | bytearray | memoryview | Path | str) -> None:
        self._core = self._engine()
        self._core.load(_blob_bytes(blob))
        self.info = NetworkInfo.from_header(self._core.header)

    def reset(self) -> None:
        """Zero state h = c = 0 in every layer (identical to the state right after loading)."""
        self._core.reset()

    def step(self, x: np.ndarray) -> np.ndarray:
        """One decision epoch: features (input_size,) -> output (output_size,)."""
        return self._core.step(np.asarray(x, dtype=np.float64))

    def run(self, xs: np.ndarray) -> np.ndarray:
        """A sequence from the current state: (T, input_size) -> (T, output_size)."""
        return self._core.run(np.asarray(xs, dtype=np.float64))

    def time_steps(self, n: int, xs: np.ndarray) -> float:
        """Benchmark: wall time [s] of n native steps cycling over the rows of xs."""
        return self._core.time_steps(int(n), np.asarray(xs, dtype=np.float64))


class FixedNetwork(_Network):
    """Fixed-point LSTM/GRU + head from an int8 or int16 flight blob (the flight engine)."""

    _engine = _core.FixedRnn

    def quantize(self, x: np.ndarray) -> np.ndarray:
        """The int16 input steps the network sees for features x."""
        return self._core.quantize(np.asarray(x, dtype=np.float64))

    def run_quantized(self, xq: np.ndarray) -> np.ndarray:
        """int16 steps (T, input_size) -> head accumulators int64 (T, output_size)."""
        return self._core.run_q(np.ascontiguousarray(xq, dtype=np.int16))

    @property
    def output_scale(self) -> np.ndarray:
        """y = accumulator * output_scale."""
        return self._core.output_scale

    @property
    def counters(self) -> dict[str, int]:
        c = self._core.counters
        return {"steps": c.steps, "inputs_clamped": c.inputs_clamped,
                "steps_rejected": c.steps_rejected}

    def state(self) -> NetworkState:
        h_raw, c_raw = self._core.h_state(), self._core.c_state()
        frac = np.array([*self.info.cell_frac] if self.info.cell == "lstm"
                        else [0] * self.info.layers, dtype=np.float64)
        return NetworkState(h=h_raw / 32768.0, c=c_raw * np.exp2(-frac)[:, None],
                            h_raw=h_raw, c_raw=c_raw)


class FloatNetwork(_Network):
    """Float32 LSTM/GRU + head from a float32 flight blob (the reference path)."""

    _engine = _core.FloatRnn

    def state(self) -> NetworkState:
        h_raw, c_raw = self._core.h_state(), self._core.c_state()
        return NetworkState(h=h_raw.astype(np.float64), c=c_raw.astype(np.float64),
                            h_raw=h_raw, c_raw=c_raw)


def load_network(blob: bytes | bytearray | memoryview | Path | str) -> FixedNetwork | FloatNetwork:
    """Load a flight blob into the engine its weight type calls for (int8, int16 -> fixed)."""
    data = _blob_bytes(blob)
    if len(data) > _DTYPE_OFFSET and data[_DTYPE_OFFSET] == _DTYPE_FLOAT32:
        return FloatNetwork(data)
    return FixedNetwork(data)  # every other byte value is checked (and rejected) by the loader


__all__ = [
    "BLOB_VERSION",
    "MAX_HIDDEN",
    "MAX_INPUT",
    "MAX_LAYERS",
    "MAX_OUTPUT",
    "FixedNetwork",
    "FloatNetwork",
    "InputError",
    "NetworkInfo",
    "NetworkState",
    "load_network",
]
