"""NumPy fixed-point reference: the bit-for-bit definition of the onboard network's arithmetic.

The C++ core (``core_cpp/include/cubecorr/lstm_fixed.hpp``, ``fixed_point.hpp``) must give the
identical integers; ``tests/test_nn_fixed_bitexact.py`` holds the two equal over 10,000 steps.
Formats and rules (``docs/inference.md``):

- input: int16, ``q = clamp(floor((x - offset) / scale + 1/2), -32768, 32767)`` in IEEE double;
- h and gate outputs: Q0.15; gate pre-activations: Q3.12, saturating; cell: int16 at 2^-cf;
- matvec accumulators: int32 (exact); rescaled terms and biases: int64 in units of 2^-20;
- rounding everywhere: round half up, ``(v + 2^(s-1)) >> s`` (arithmetic shift);
- saturation: clamp to [-32768, 32767];
- sigmoid/tanh: 257 breakpoints x_k = -8 + k/16 with linear interpolation on the low 8 bits;
- int16 weights (blob dtype 2, and layer 0's W with int16 input weights): the term is one
  rounding of the exact sum, ``floor(S m / 2^sh + 1/2)`` with ``S = W x`` (|S| < 2^37, so
  ``S m`` needs up to 68 bits: computed here with Python's unbounded integers, in C++ from
  32-bit pieces, ``rescale_wide``); the head accumulates in int64 (|a| < 2^38).

All integer work is int64 NumPy; every intermediate is bounded well inside int64 (bounds in
``fixed_point.hpp``), so NumPy's wrap-around never occurs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ground.flight_blob import FixedRnnModel

Q15 = 15  # h, gate outputs
PRE_FRAC = 12  # gate pre-activations Q3.12
SUM_FRAC = 20  # rescaled terms and biases
SUM_TO_PRE = SUM_FRAC - PRE_FRAC
INT16_MIN, INT16_MAX = -32768, 32767
TABLE_INTERVALS = 256


def activation_table(kind: str) -> np.ndarray:
    """The 257 Q0.15 breakpoints T[k] = clamp(floor(f(x_k) 2^15 + 1/2), -32767, 32767)."""
    f = {"sigmoid": lambda x: 1.0 / (1.0 + math.exp(-x)), "tanh": math.tanh}[kind]
    vals = [math.floor(f((k - 128) / 16.0) * 32768.0 + 0.5) for k in range(TABLE_INTERVALS + 1)]
    return np.clip(np.array(vals, dtype=np.int64), -32767, 32767)


SIGMOID_TABLE = activation_table("sigmoid")
TANH_TABLE = activation_table("tanh")


def sat16(v: np.ndarray) -> np.ndarray:
    return np.clip(v, INT16_MIN, INT16_MAX)


def round_shift(v: np.ndarray, s) -> np.ndarray:
    """floor(v / 2^s + 1/2) on int64, s >= 1 (scalar or per element)."""
    s = np.asarray(s, dtype=np.int64)
    return (v + np.left_shift(np.int64(1), s - 1)) >> s


def rescale(acc: np.ndarray, m: np.ndarray, sh: np.ndarray) -> np.ndarray:
    """acc * m / 2^sh rounded half up (int64; |acc * m| < 2^62)."""
    return round_shift(acc * m, sh)


def table_lookup(table: np.ndarray, x_q12: np.ndarray) -> np.ndarray:
    u = x_q12.astype(np.int64) + 32768
    k = u >> 8
    t = u & 255
    y0 = table[k]
    return y0 + (((table[k + 1] - y0) * t + 128) >> 8)


def sigmoid_q15(x_q12: np.ndarray) -> np.ndarray:
    return table_lookup(SIGMOID_TABLE, x_q12)


def tanh_q15(x_q12: np.ndarray) -> np.ndarray:
    return table_lookup(TANH_TABLE, x_q12)


def mul_q15(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return sat16(round_shift(a * b, Q15))


def cell_to_q12(c: np.ndarray, cell_frac: int) -> np.ndarray:
    if cell_frac > PRE_FRAC:
        return round_shift(c, cell_frac - PRE_FRAC)
    return sat16(c * (1 << (PRE_FRAC - cell_frac)))


def quantize_input(x: np.ndarray, offset: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """Features -> int16 steps, exactly as the C++ ``quantize_input`` (IEEE double)."""
    v = np.floor((np.asarray(x, np.float64) - offset.astype(np.float64))
                 / scale.astype(np.float64) + 0.5)
    return np.clip(v, INT16_MIN, INT16_MAX).astype(np.int64)


@dataclass(frozen=True)
class _Mat:
    """A weight matrix in int64: ``lo`` is the matrix itself (int8 weights, ``hi`` None) or
    its low part, w = 256 hi + lo (int16 weights)."""

    lo: np.ndarray
    hi: np.ndarray | None = None

    @classmethod
    def of(cls, w: np.ndarray) -> _Mat:
        if w.dtype == np.int8:
            return cls(w.astype(np.int64))
        lo, hi = split_int16(w)
        return cls(lo, hi)

    def __getitem__(self, rows: slice) -> _Mat:
        return _Mat(self.lo[rows], None if self.hi is None else self.hi[rows])


def split_int16(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) int64 with w = 256 hi + lo, lo in [-128, 127], hi in [-127, 127] for
    |w| <= 32639."""
    w = np.asarray(w, np.int64)
    lo = ((w + 128) & 255) - 128
    return lo, (w - lo) >> 8


def rescale_exact(acc: np.ndarray, m: np.ndarray, sh: np.ndarray) -> np.ndarray:
    """floor(acc m / 2^sh + 1/2) in unbounded integers (an int16 matrix's |acc m| < 2^68)."""
    a, mm, s = (np.asarray(v, np.int64).astype(object) for v in (acc, m, sh))
    return ((a * mm + (1 << (s - 1))) >> s).astype(np.int64)


def _term(mat: _Mat, x: np.ndarray, m: np.ndarray, sh: np.ndarray) -> np.ndarray:
    """The rescaled matvec term in 2^-20 units: rescale(W x, m, sh); for an int16 matrix one
    rounding of the exact sum 256 (W_hi x) + W_lo x."""
    if mat.hi is None:
        return rescale(mat.lo @ x, m, sh)
    return rescale_exact((mat.hi @ x) * 256 + mat.lo @ x, m, sh)


@dataclass
class _Layer:
    w: _Mat
    r: _Mat
    mx: np.ndarray
    sx: np.ndarray
    mh: np.ndarray
    sh: np.ndarray
    bx: np.ndarray
    bh: np.ndarray


@dataclass
class FixedRnnRef:
    """Streaming fixed-point LSTM/GRU + head: ``reset()``, then ``step(x) -> y``."""

    model: FixedRnnModel
    h: np.ndarray = field(init=False)
    c: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self._layers = [
            _Layer(_Mat.of(lay.w), _Mat.of(lay.r), *(np.asarray(a, np.int64) for a in (
                lay.mult_x, lay.shift_x, lay.mult_h, lay.shift_h, lay.bias_x, lay.bias_h)))
            for lay in self.model.layers]
        self._head_w = self.model.head_w.astype(np.int64)
        self._head_b = self.model.head_b.astype(np.int64)
        self.reset()

    def reset(self) -> None:
        n, hid = len(self.model.layers), self.model.hidden_size
        self.h = np.zeros((n, hid), np.int64)
        self.c = np.zeros((n, hid), np.int64)

    def quantize(self, x: np.ndarray) -> np.ndarray:
        return quantize_input(x, self.model.in_offset, self.model.in_scale)

    def step(self, x: np.ndarray) -> np.ndarray:
        """Float features -> dequantised head output (float64)."""
        a = self.step_q(self.quantize(x))
        return a.astype(np.float64) * self.model.head_scale.astype(np.float64)

    def step_q(self, xq: np.ndarray) -> np.ndarray:
        """int16 features -> head accumulators (int64; int32 values for int8 weights)."""
        x = np.asarray(xq, np.int64)
        for li, lay in enumerate(self._layers):
            if self.model.cell == "lstm":
                self._lstm(li, lay, x)
            else:
                self._gru(li, lay, x)
            x = self.h[li]
        a = self._head_w @ x + self._head_b
        if self.model.head_relu:
            a = np.maximum(a, 0)
        return a

    def run(self, xs: np.ndarray) -> np.ndarray:
        return np.stack([self.step(x) for x in xs])

    def run_q(self, xq: np.ndarray) -> np.ndarray:
        return np.stack([self.step_q(x) for x in xq])

    def _lstm(self, li: int, lay: _Layer, x: np.ndarray) -> None:
        hid = self.model.hidden_size
        tx = _term(lay.w, x, lay.mx, lay.sx)
        th = _term(lay.r, self.h[li], lay.mh, lay.sh)
        pre = sat16(round_shift(tx + th + lay.bx + lay.bh, SUM_TO_PRE))
        i = sigmoid_q15(pre[:hid])
        f = sigmoid_q15(pre[hid:2 * hid])
        g = tanh_q15(pre[2 * hid:3 * hid])
        o = sigmoid_q15(pre[3 * hid:])
        cf = self.model.cell_frac[li]
        c = sat16(round_shift(f * self.c[li], Q15) + round_shift(i * g, 2 * Q15 - cf))
        self.c[li] = c
        self.h[li] = sat16(round_shift(o * tanh_q15(cell_to_q12(c, cf)), Q15))

    def _gru(self, li: int, lay: _Layer, x: np.ndarray) -> None:
        hid = self.model.hidden_size
        lbr = self.model.linear_before_reset
        h = self.h[li]
        tx = _term(lay.w, x, lay.mx, lay.sx)
        rows = slice(None) if lbr else slice(0, 2 * hid)
        th = np.zeros_like(tx)
        th[rows] = _term(lay.r[rows], h, lay.mh[rows], lay.sh[rows])
        rz = sigmoid_q15(sat16(round_shift(tx[:2 * hid] + th[:2 * hid] + lay.bx[:2 * hid]
                                           + lay.bh[:2 * hid], SUM_TO_PRE)))
        r, z = rz[:hid], rz[hid:]
        n_rows = slice(2 * hid, 3 * hid)
        if lbr:
            s = tx[n_rows] + lay.bx[n_rows] + round_shift((th[n_rows] + lay.bh[n_rows]) * r, Q15)
        else:
            rh = mul_q15(r, h)
            th_n = _term(lay.r[n_rows], rh, lay.mh[n_rows], lay.sh[n_rows])
            s = tx[n_rows] + th_n + lay.bx[n_rows] + lay.bh[n_rows]
        n = tanh_q15(sat16(round_shift(s, SUM_TO_PRE)))
        self.h[li] = sat16(n + round_shift(z * (h - n), Q15))
