"""The flight blob: writer and reader of the file that carries a correction network onboard.

Format (version 1, little-endian; byte layout in ``docs/flight-blob.md``): a 64-byte header
(magic ``CCNN``, version, total size, cell, weight type, layers, flags, input/hidden/output
sizes, cell fraction bits per layer), then the payload sections in a fixed order that the
dimensions determine, then a CRC-32 (zlib) over all preceding bytes. The fixed-point blob holds
its W, R and head weights as int8 (dtype 1) or, the int16-weight option, as little-endian int16
(dtype 2, values in [-32639, 32639], multiplier shifts in 24..62); every other section has the
same type and order in both. The C++ loaders are
``FixedRnn::load`` and ``FloatRnn::load`` (``core_cpp/src/lstm_fixed.cpp``, ``rnn_float.cpp``).

The ONNX export is the hand-off file of record: :func:`weights_from_onnx` reads the W, R, B
initialisers of the graph's LSTM/GRU nodes and the head's Gemm or MatMul(+Add) weights, and
converts ONNX's gate order to the internal one here, in one place:

- LSTM: ONNX blocks ``i, o, f, c`` -> internal ``i, f, g, o`` (:data:`ONNX_TO_INTERNAL_LSTM`);
- GRU: ONNX blocks ``z, r, h`` -> internal ``r, z, n`` (:data:`ONNX_TO_INTERNAL_GRU`);
  ``linear_before_reset`` is carried as a header flag (PyTorch exports 1, ONNX's default is 0).

:class:`RnnWeights` (float, internal order) is also built directly from NumPy for tests.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

MAGIC = b"CCNN"
VERSION = 1
HEADER_SIZE = 64
CRC_SIZE = 4

CELL_CODES = {"lstm": 1, "gru": 2}
DTYPE_INT8 = 1
DTYPE_INT16 = 2  # the int16-weight option: W, R and head weights "<i2"
DTYPE_FLOAT32 = 3
FLAG_HEAD_RELU = 0x01
FLAG_LINEAR_BEFORE_RESET = 0x02
#: An int8 blob whose layer-0 W alone is int16 ("<i2", the dtype-2 rules for that matrix and
#: its shift_x): flight_blob.hpp kFlagInt16InputWeights.
FLAG_INT16_INPUT_WEIGHTS = 0x04
#: Every flag bit a loader knows (flight_blob.hpp kKnownFlags); any other is refused.
KNOWN_FLAGS = FLAG_HEAD_RELU | FLAG_LINEAR_BEFORE_RESET | FLAG_INT16_INPUT_WEIGHTS
#: The NumPy type of the W, R and head weights per fixed-point weight type (in the blob:
#: little-endian, "i1" / "<i2").
WEIGHT_DTYPES = {DTYPE_INT8: np.dtype(np.int8), DTYPE_INT16: np.dtype(np.int16)}
#: int16 weights: |w| <= 127 * 256 + 127, so that w = 256 hi + lo with hi, lo int8-sized.
INT16W_MAX = 32639
#: Multiplier shifts of an int16 blob (the hi term is rescaled by sh - 8 >= kMinShift).
INT16_SHIFT_RANGE = (24, 62)

#: Capacity of the flight build (core_cpp/include/cubecorr/flight_blob.hpp).
MAX_LAYERS = 3
MAX_HIDDEN = 128
MAX_INPUT = 32
MAX_OUTPUT = 8

GATES = {"lstm": 4, "gru": 3}
#: Internal block k is ONNX block ONNX_TO_INTERNAL_*[k].
ONNX_TO_INTERNAL_LSTM = (0, 2, 3, 1)  # internal i, f, g, o <- ONNX i, o, f, c
ONNX_TO_INTERNAL_GRU = (1, 0, 2)  # internal r, z, n <- ONNX z, r, h

# Header: magic, version, header size, total size, cell, dtype, layers, flags, input, hidden,
# output, reserved u16, cell_frac[4], 36 reserved bytes (docs/flight-blob.md, "Header").
_HEADER = struct.Struct("<4sHHIBBBBHHHH4s36x")
assert _HEADER.size == HEADER_SIZE


@dataclass(frozen=True)
class RnnWeights:
    """Float weights of an LSTM/GRU stack with a linear head, internal gate order.

    Per layer ``li``: ``w[li]`` (gates*hidden, n_in), ``r[li]`` (gates*hidden, hidden), biases
    ``b_x[li]`` (ONNX Wb) and ``b_h[li]`` (ONNX Rb), each (gates*hidden,). Head: ``head_w``
    (output, hidden), ``head_b`` (output,), then ReLU when ``head_relu``.
    """

    cell: str
    w: tuple[np.ndarray, ...]
    r: tuple[np.ndarray, ...]
    b_x: tuple[np.ndarray, ...]
    b_h: tuple[np.ndarray, ...]
    head_w: np.ndarray
    head_b: np.ndarray
    head_relu: bool = False
    linear_before_reset: bool = True  # GRU only (PyTorch's GRU is linear_before_reset = 1)

    @property
    def gates(self) -> int:
        return GATES[self.cell]

    @property
    def layers(self) -> int:
        return len(self.w)

    @property
    def input_size(self) -> int:
        return int(self.w[0].shape[1])

    @property
    def hidden_size(self) -> int:
        return int(self.r[0].shape[1])

    @property
    def output_size(self) -> int:
        return int(self.head_w.shape[0])

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first field with a wrong shape or value."""
        if self.cell not in GATES:
            raise ValueError(f"cell must be 'lstm' or 'gru', got {self.cell!r}")
        n = self.layers
        if not 1 <= n <= MAX_LAYERS:
            raise ValueError(f"layers must be in 1..{MAX_LAYERS}, got {n}")
        if not (len(self.r) == len(self.b_x) == len(self.b_h) == n):
            raise ValueError("w, r, b_x, b_h must have one entry per layer")
        hid, rows = self.hidden_size, self.gates * self.hidden_size
        _check_dims(self.input_size, hid, self.output_size)
        for li in range(n):
            n_in = self.input_size if li == 0 else hid
            checks = (("w", self.w[li], (rows, n_in)), ("r", self.r[li], (rows, hid)),
                      ("b_x", self.b_x[li], (rows,)), ("b_h", self.b_h[li], (rows,)))
            for name, arr, shape in checks:
                if arr.shape != shape:
                    raise ValueError(f"{name}[{li}] must have shape {shape}, got {arr.shape}")
                if not np.all(np.isfinite(arr)):
                    raise ValueError(f"{name}[{li}] must be finite")
        if self.head_w.shape != (self.output_size, hid) or self.head_b.shape != (self.output_size,):
            raise ValueError(f"head_w must be (output, {hid}) and head_b (output,)")
        if not (np.all(np.isfinite(self.head_w)) and np.all(np.isfinite(self.head_b))):
            raise ValueError("head_w and head_b must be finite")
        if self.linear_before_reset and self.cell != "gru":
            raise ValueError("linear_before_reset applies to a GRU only")


@dataclass(frozen=True)
class FixedLayer:
    """One quantised layer (internal gate order; formats in docs/inference.md)."""

    w: np.ndarray  # int8 or int16 (rows, n_in); layer 0: input scales folded in
    r: np.ndarray  # int8 or int16 (rows, hidden), the same type as w
    mult_x: np.ndarray  # int32 (rows,), Q31 multiplier of the W accumulator -> 2^-20 units
    shift_x: np.ndarray  # uint8 (rows,), right shift in 16..62 (int16 weights: 24..62)
    mult_h: np.ndarray  # int32 (rows,), same for the R accumulator
    shift_h: np.ndarray  # uint8 (rows,)
    bias_x: np.ndarray  # int32 (rows,), units 2^-20 (ONNX Wb, + W @ input offset on layer 0)
    bias_h: np.ndarray  # int32 (rows,), units 2^-20 (ONNX Rb)


@dataclass(frozen=True)
class FixedRnnModel:
    """A quantised network: what a fixed-point flight blob holds, field for field. The weight
    arrays (every layer's w, r and head_w) are all int8 (dtype 1) or all int16 (dtype 2), or
    all int8 except layer 0's w, int16 (dtype 1 with FLAG_INT16_INPUT_WEIGHTS)."""

    cell: str
    layers: tuple[FixedLayer, ...]
    in_offset: np.ndarray  # float32 (input,)
    in_scale: np.ndarray  # float32 (input,), real value per int16 step
    head_w: np.ndarray  # int8 or int16 (output, hidden), the same type as the layers' w, r
    head_b: np.ndarray  # int32 (output,), units of head_scale
    head_scale: np.ndarray  # float32 (output,), y = accumulator * head_scale
    cell_frac: tuple[int, ...]  # LSTM: cell scale 2^-cell_frac per layer; GRU: zeros
    head_relu: bool = False
    linear_before_reset: bool = True

    @property
    def gates(self) -> int:
        return GATES[self.cell]

    @property
    def input_size(self) -> int:
        return int(self.in_scale.shape[0])

    @property
    def hidden_size(self) -> int:
        return int(self.layers[0].r.shape[1])

    @property
    def output_size(self) -> int:
        return int(self.head_w.shape[0])

    @property
    def int16_input_weights(self) -> bool:
        """Layer 0's w is int16 and every other weight array int8."""
        rest = [self.layers[0].r, self.head_w] + [
            a for lay in self.layers[1:] for a in (lay.w, lay.r)]
        return (np.asarray(self.layers[0].w).dtype == np.int16
                and {np.asarray(a).dtype for a in rest} == {np.dtype(np.int8)})

    @property
    def weight_dtype(self) -> int:
        """DTYPE_INT8 or DTYPE_INT16, from the weight arrays (``ValueError`` when they are of
        another type or mixed other than by :attr:`int16_input_weights`)."""
        if self.int16_input_weights:
            return DTYPE_INT8
        arrays = [a for lay in self.layers for a in (lay.w, lay.r)] + [self.head_w]
        kinds = {np.asarray(a).dtype for a in arrays}
        for code, dt in WEIGHT_DTYPES.items():
            if kinds == {dt}:
                return code
        names = sorted(str(k) for k in kinds)
        raise ValueError(f"fixed-point weights (w, r, head_w) must be all int8, all int16 or "
                         f"int8 with an int16 layer-0 w, got {names}")


def _check_dims(n_in: int, hidden: int, out: int) -> None:
    for name, v, hi in (("input_size", n_in, MAX_INPUT), ("hidden_size", hidden, MAX_HIDDEN),
                        ("output_size", out, MAX_OUTPUT)):
        if not 1 <= v <= hi:
            raise ValueError(f"{name} must be in 1..{hi}, got {v}")


def _header(cell: str, dtype: int, layers: int, flags: int, n_in: int, hidden: int, out: int,
            cell_frac: tuple[int, ...], total: int) -> bytes:
    cf = bytes([*cell_frac, *([0] * (4 - len(cell_frac)))])
    return _HEADER.pack(MAGIC, VERSION, HEADER_SIZE, total, CELL_CODES[cell], dtype, layers,
                        flags, n_in, hidden, out, 0, cf)


def _seal(header_fn, payload: bytes) -> bytes:
    total = HEADER_SIZE + len(payload) + CRC_SIZE
    body = header_fn(total) + payload
    return body + struct.pack("<I", zlib.crc32(body))


def reseal(blob: bytes) -> bytes:
    """Recompute the trailing CRC-32 (tests use it to build blobs with one bad field)."""
    body = blob[:-CRC_SIZE]
    return body + struct.pack("<I", zlib.crc32(body))


def _flags(head_relu: bool, linear_before_reset: bool, cell: str) -> int:
    return (FLAG_HEAD_RELU if head_relu else 0) | (
        FLAG_LINEAR_BEFORE_RESET if (cell == "gru" and linear_before_reset) else 0)


def write_float_blob(weights: RnnWeights) -> bytes:
    """A float32 blob (dtype 3) for the C++ float path ``FloatRnn``."""
    weights.validate()
    parts: list[bytes] = []
    for li in range(weights.layers):
        for arr in (weights.w[li], weights.r[li], weights.b_x[li], weights.b_h[li]):
            parts.append(np.ascontiguousarray(arr, dtype="<f4").tobytes())
    parts.append(np.ascontiguousarray(weights.head_w, dtype="<f4").tobytes())
    parts.append(np.ascontiguousarray(weights.head_b, dtype="<f4").tobytes())
    flags = _flags(weights.head_relu, weights.linear_before_reset, weights.cell)

    def header(total: int) -> bytes:
        return _header(weights.cell, DTYPE_FLOAT32, weights.layers, flags, weights.input_size,
                       weights.hidden_size, weights.output_size, (), total)

    return _seal(header, b"".join(parts))


def write_fixed_blob(model: FixedRnnModel) -> bytes:
    """A fixed-point blob for ``FixedRnn``: dtype 1 for int8 weight arrays, dtype 2 ("<i2")
    for int16 ones; sections as docs/flight-blob.md."""
    _check_dims(model.input_size, model.hidden_size, model.output_size)
    if not 1 <= len(model.layers) <= MAX_LAYERS:
        raise ValueError(f"layers must be in 1..{MAX_LAYERS}, got {len(model.layers)}")
    dtype = model.weight_dtype
    wide0 = model.int16_input_weights
    _check_int16(model, dtype, wide0)  # refuse here what every loader would refuse
    wt = WEIGHT_DTYPES[dtype].newbyteorder("<")
    parts = [np.asarray(model.in_offset, "<f4").tobytes(),
             np.asarray(model.in_scale, "<f4").tobytes()]
    for li, layer in enumerate(model.layers):
        wt_w = WEIGHT_DTYPES[DTYPE_INT16].newbyteorder("<") if (li == 0 and wide0) else wt
        parts += [
            np.ascontiguousarray(layer.w, wt_w).tobytes(),
            np.ascontiguousarray(layer.r, wt).tobytes(),
            np.asarray(layer.mult_x, "<i4").tobytes(),
            np.asarray(layer.shift_x, "u1").tobytes(),
            np.asarray(layer.mult_h, "<i4").tobytes(),
            np.asarray(layer.shift_h, "u1").tobytes(),
            np.asarray(layer.bias_x, "<i4").tobytes(),
            np.asarray(layer.bias_h, "<i4").tobytes(),
        ]
    parts += [np.ascontiguousarray(model.head_w, wt).tobytes(),
              np.asarray(model.head_b, "<i4").tobytes(),
              np.asarray(model.head_scale, "<f4").tobytes()]
    flags = _flags(model.head_relu, model.linear_before_reset, model.cell) | (
        FLAG_INT16_INPUT_WEIGHTS if wide0 else 0)
    cf = tuple(model.cell_frac) if model.cell == "lstm" else ()

    def header(total: int) -> bytes:
        return _header(model.cell, dtype, len(model.layers), flags, model.input_size,
                       model.hidden_size, model.output_size, cf, total)

    return _seal(header, b"".join(parts))


@dataclass(frozen=True)
class BlobHeader:
    """The decoded header of a flight blob."""

    version: int
    total_size: int
    cell: str
    dtype: int
    layers: int
    flags: int
    input_size: int
    hidden_size: int
    output_size: int
    cell_frac: tuple[int, ...]


def read_header(blob: bytes) -> BlobHeader:
    """Decode and check the header and CRC (``ValueError`` naming the problem)."""
    if len(blob) < HEADER_SIZE + CRC_SIZE:
        raise ValueError(f"flight blob truncated: {len(blob)} bytes < {HEADER_SIZE + CRC_SIZE}")
    (magic, version, hsize, total, cell, dtype, layers, flags, n_in, hid, out, _res,
     cf) = _HEADER.unpack_from(blob)
    if magic != MAGIC:
        raise ValueError(f"flight blob magic must be {MAGIC!r}, got {magic!r}")
    if version != VERSION or hsize != HEADER_SIZE:
        raise ValueError(f"flight blob version must be {VERSION}, got {version}")
    if total != len(blob):
        raise ValueError(f"flight blob size: header says {total} bytes, buffer has {len(blob)}")
    (crc,) = struct.unpack_from("<I", blob, len(blob) - CRC_SIZE)
    if crc != zlib.crc32(blob[:-CRC_SIZE]):
        raise ValueError("flight blob CRC-32 mismatch: the file is corrupted")
    names = {v: k for k, v in CELL_CODES.items()}
    if cell not in names:
        raise ValueError(f"flight blob cell must be 1 (LSTM) or 2 (GRU), got {cell}")
    if flags & ~KNOWN_FLAGS:
        raise ValueError(f"flight blob flags: only bits 0x{KNOWN_FLAGS:02x} are defined, got "
                         f"0x{flags:02x}")
    return BlobHeader(version, total, names[cell], dtype, layers, flags, n_in, hid, out,
                      tuple(cf[:layers]))


class _Cursor:
    def __init__(self, blob: bytes) -> None:
        self._b = blob
        self._p = HEADER_SIZE

    def take(self, dtype: str, count: int, shape: tuple[int, ...] | None = None) -> np.ndarray:
        if self._p + np.dtype(dtype).itemsize * count > len(self._b) - CRC_SIZE:
            raise ValueError("flight blob truncated: its sections end past the payload "
                             "(size does not match its dimensions)")
        a = np.frombuffer(self._b, dtype=dtype, count=count, offset=self._p)
        self._p += a.nbytes
        return a.reshape(shape) if shape else a.copy()

    def done(self) -> bool:
        return self._p == len(self._b) - CRC_SIZE


def read_fixed_blob(blob: bytes) -> FixedRnnModel:
    """Decode an int8 (dtype 1) or int16 (dtype 2) blob into the :class:`FixedRnnModel` that
    the NumPy reference runs; an int16 blob's weights and shifts are range-checked."""
    h = read_header(blob)
    if h.dtype not in WEIGHT_DTYPES:
        raise ValueError(f"flight blob weight type must be {DTYPE_INT8} (int8) or "
                         f"{DTYPE_INT16} (int16), got {h.dtype}")
    _check_dims(h.input_size, h.hidden_size, h.output_size)
    if not 1 <= h.layers <= MAX_LAYERS:
        raise ValueError(f"flight blob layers must be in 1..{MAX_LAYERS}, got {h.layers}")
    wide0 = bool(h.flags & FLAG_INT16_INPUT_WEIGHTS)
    if wide0 and h.dtype != DTYPE_INT8:
        raise ValueError(f"flight blob flag 0x{FLAG_INT16_INPUT_WEIGHTS:02x} (int16 input "
                         f"weights) needs weight type {DTYPE_INT8} (int8), got {h.dtype}")
    wt, native = WEIGHT_DTYPES[h.dtype].newbyteorder("<"), WEIGHT_DTYPES[h.dtype]
    wt16 = WEIGHT_DTYPES[DTYPE_INT16]
    rows = GATES[h.cell] * h.hidden_size
    c = _Cursor(blob)
    in_offset = c.take("<f4", h.input_size)
    in_scale = c.take("<f4", h.input_size)
    layers = []
    for li in range(h.layers):
        n_in = h.input_size if li == 0 else h.hidden_size
        w_le, w_native = (wt16.newbyteorder("<"), wt16) if (li == 0 and wide0) else (wt, native)
        layers.append(FixedLayer(
            w=c.take(w_le, rows * n_in, (rows, n_in)).astype(w_native),
            r=c.take(wt, rows * h.hidden_size, (rows, h.hidden_size)).astype(native),
            mult_x=c.take("<i4", rows), shift_x=c.take("u1", rows),
            mult_h=c.take("<i4", rows), shift_h=c.take("u1", rows),
            bias_x=c.take("<i4", rows), bias_h=c.take("<i4", rows)))
    head_w = c.take(wt, h.output_size * h.hidden_size,
                    (h.output_size, h.hidden_size)).astype(native)
    head_b = c.take("<i4", h.output_size)
    head_scale = c.take("<f4", h.output_size)
    if not c.done():
        raise ValueError("flight blob size does not match its dimensions")
    model = FixedRnnModel(
        cell=h.cell, layers=tuple(layers), in_offset=in_offset, in_scale=in_scale,
        head_w=head_w, head_b=head_b, head_scale=head_scale,
        cell_frac=h.cell_frac if h.cell == "lstm" else (0,) * h.layers,
        head_relu=bool(h.flags & FLAG_HEAD_RELU),
        linear_before_reset=bool(h.flags & FLAG_LINEAR_BEFORE_RESET))
    _check_int16(model, h.dtype, wide0)
    return model


def _check_int16(model: FixedRnnModel, dtype: int, wide0: bool) -> None:
    """The value ranges of the int16 matrices (C++ kNnBlobBadValue): every matrix of a
    dtype-2 blob, or layer 0's W of an int8 blob with int16 input weights; their weights and
    the multiplier shifts that rescale them."""
    lo, hi = INT16_SHIFT_RANGE
    every = dtype == DTYPE_INT16
    for li, lay in enumerate(model.layers):
        mats = (("w", lay.w, "shift_x", lay.shift_x), ("r", lay.r, "shift_h", lay.shift_h))
        for name, arr, sname, shifts in mats:
            if not (every or (wide0 and li == 0 and name == "w")):
                continue
            if np.any(np.abs(arr.astype(np.int32)) > INT16W_MAX):
                raise ValueError(f"flight blob {name}[{li}]: int16 weights must be in "
                                 f"[-{INT16W_MAX}, {INT16W_MAX}], got {_worst(arr)}")
            bad = (shifts < lo) | (shifts > hi)
            if np.any(bad):
                raise ValueError(f"flight blob {sname}[{li}]: shifts of int16 weights must be "
                                 f"in {lo}..{hi}, got {int(shifts[np.argmax(bad)])}")
    if every and np.any(np.abs(model.head_w.astype(np.int32)) > INT16W_MAX):
        raise ValueError(f"flight blob head_w: int16 weights must be in "
                         f"[-{INT16W_MAX}, {INT16W_MAX}], got {_worst(model.head_w)}")


def _worst(arr: np.ndarray) -> int:
    flat = arr.astype(np.int32).reshape(-1)
    return int(flat[np.argmax(np.abs(flat))])


# ---- ONNX, the hand-off file of record -----------------------------------------------------


def _permute_blocks(a: np.ndarray, order: tuple[int, ...], hidden: int) -> np.ndarray:
    """Reorder the gate blocks (rows of ``hidden``) of ``a`` along axis 0."""
    return np.concatenate([a[k * hidden:(k + 1) * hidden] for k in order], axis=0)


def _attrs(node) -> dict:
    from onnx import helper

    return {a.name: helper.get_attribute_value(a) for a in node.attribute}


def weights_from_onnx(model) -> RnnWeights:
    """Read an exported LSTM/GRU + linear head from an ONNX model (path, bytes or ModelProto).

    Accepts the graphs ``torch.onnx.export`` writes for ``nn.LSTM``/``nn.GRU`` (one node per
    layer, forward direction, default activations, no peepholes or clipping) followed by
    ``nn.Linear`` (MatMul + Add, or Gemm) and an optional Relu. Anything else raises
    ``ValueError`` naming what is not supported.
    """
    import onnx
    from onnx import numpy_helper

    if isinstance(model, (str, Path)):
        model = onnx.load(str(model))
    elif isinstance(model, (bytes, bytearray)):
        model = onnx.load_from_string(bytes(model))
    graph = model.graph
    consts = {i.name: numpy_helper.to_array(i) for i in graph.initializer}
    for node in graph.node:
        if node.op_type == "Constant":
            consts[node.output[0]] = numpy_helper.to_array(_attrs(node)["value"])
    rnn = [n for n in graph.node if n.op_type in ("LSTM", "GRU")]
    if not rnn:
        raise ValueError("ONNX graph has no LSTM or GRU node")
    op = rnn[0].op_type
    if any(n.op_type != op for n in rnn):
        raise ValueError("ONNX graph mixes LSTM and GRU nodes")
    cell = op.lower()
    order = ONNX_TO_INTERNAL_LSTM if cell == "lstm" else ONNX_TO_INTERNAL_GRU
    g = GATES[cell]
    ws, rs, bxs, bhs = [], [], [], []
    lbr_values = set()
    for n in rnn:
        at = _attrs(n)
        hid = int(at["hidden_size"])
        direction = at.get("direction", b"forward")
        if direction not in (b"forward", "forward"):
            raise ValueError(f"{n.name}: direction must be forward, got {direction!r}")
        for bad in ("clip", "activation_alpha", "activation_beta"):
            if bad in at:
                raise ValueError(f"{n.name}: attribute {bad} is not supported")
        if at.get("input_forget", 0) or at.get("layout", 0):
            raise ValueError(f"{n.name}: input_forget and layout must be 0")
        acts = [a.decode() if isinstance(a, bytes) else a for a in at.get("activations", [])]
        default = ["Sigmoid", "Tanh", "Tanh"] if cell == "lstm" else ["Sigmoid", "Tanh"]
        if acts and acts != default:
            raise ValueError(f"{n.name}: activations must be {default}, got {acts}")
        lbr_values.add(int(at.get("linear_before_reset", 0)))
        if len(n.input) > 7 and n.input[7] and np.any(consts.get(n.input[7], 1) != 0):
            raise ValueError(f"{n.name}: peepholes (P) are not supported")
        try:
            w = consts[n.input[1]][0].astype(np.float64)
            r = consts[n.input[2]][0].astype(np.float64)
        except KeyError as e:
            raise ValueError(f"{n.name}: W and R must be initialisers") from e
        b = (consts[n.input[3]][0].astype(np.float64) if len(n.input) > 3 and n.input[3]
             else np.zeros(2 * g * hid))
        if w.shape[0] != g * hid or r.shape != (g * hid, hid) or b.shape != (2 * g * hid,):
            raise ValueError(f"{n.name}: W, R, B shapes do not match hidden_size {hid}")
        ws.append(_permute_blocks(w, order, hid))
        rs.append(_permute_blocks(r, order, hid))
        bxs.append(_permute_blocks(b[: g * hid], order, hid))
        bhs.append(_permute_blocks(b[g * hid:], order, hid))
    if len(lbr_values) != 1:
        raise ValueError("GRU layers disagree on linear_before_reset")
    head_w, head_b, relu = _onnx_head(graph, rnn[-1], consts, rs[-1].shape[1])
    weights = RnnWeights(cell=cell, w=tuple(ws), r=tuple(rs), b_x=tuple(bxs), b_h=tuple(bhs),
                         head_w=head_w, head_b=head_b, head_relu=relu,
                         linear_before_reset=cell == "gru" and lbr_values.pop() == 1)
    weights.validate()
    return weights


def _onnx_head(graph, last_rnn, consts: dict, hidden: int) -> tuple[np.ndarray, np.ndarray, bool]:
    """The linear head after the last recurrent node: (W (out, hidden), b (out,), relu)."""
    nodes = list(graph.node)
    consumers: dict[str, list] = {}
    for n in nodes:
        for i in n.input:
            consumers.setdefault(i, []).append(n)
    start = nodes.index(last_rnn)
    for n in nodes[start + 1:]:
        if n.op_type == "Gemm":
            at = _attrs(n)
            if at.get("alpha", 1.0) != 1.0 or at.get("beta", 1.0) != 1.0 or at.get("transA", 0):
                raise ValueError("head Gemm must have alpha = beta = 1 and transA = 0")
            b = consts[n.input[1]].astype(np.float64)
            w = b if at.get("transB", 0) else b.T
            bias = (consts[n.input[2]].astype(np.float64).reshape(-1) if len(n.input) > 2
                    else np.zeros(w.shape[0]))
            out = n.output[0]
        elif n.op_type == "MatMul" and n.input[1] in consts:
            w = consts[n.input[1]].astype(np.float64).T
            out = n.output[0]
            bias = np.zeros(w.shape[0])
            for c in consumers.get(out, []):
                if c.op_type == "Add":
                    other = c.input[0] if c.input[1] == out else c.input[1]
                    if other in consts:
                        bias = consts[other].astype(np.float64).reshape(-1)
                        out = c.output[0]
                        break
        else:
            continue
        if w.shape[1] != hidden:
            raise ValueError(f"head weight must have {hidden} columns, got {w.shape}")
        relu = any(c.op_type == "Relu" for c in consumers.get(out, []))
        return w, bias, relu
    raise ValueError("ONNX graph has no Gemm or MatMul head after the last recurrent node")
