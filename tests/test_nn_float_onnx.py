"""The C++ float path against ONNX Runtime on ONNX exported from PyTorch (issue 8).

A small PyTorch LSTM / GRU (fixed seed) is exported with explicit state inputs and outputs, one
step per call, as the Learning issue will export; ground.flight_blob.weights_from_onnx reads
its W, R, B initialisers and head (the gate-order conversion under test), the float blob runs in
C++, and both are stepped 2,000 times with the state carried. A hand-built ONNX GRU covers
linear_before_reset = 0, which PyTorch never exports.
"""

import io
import warnings

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch
from onnx import TensorProto, helper, numpy_helper

from flight.inference import FloatNetwork, load_network
from ground.flight_blob import weights_from_onnx, write_float_blob
from ground.nn_synthetic import N_FEATURES, feature_sequences

HIDDEN, LAYERS, OUT, STEPS = 32, 2, 4, 2000


class _Net(torch.nn.Module):
    def __init__(self, cell: str, relu: bool) -> None:
        super().__init__()
        rnn = torch.nn.LSTM if cell == "lstm" else torch.nn.GRU
        self.cell = cell
        self.rnn = rnn(N_FEATURES, HIDDEN, num_layers=LAYERS)
        self.head = torch.nn.Linear(HIDDEN, OUT)
        self.relu = relu

    def forward(self, x, h, c=None):
        if self.cell == "lstm":
            y, (h1, c1) = self.rnn(x, (h, c))
        else:
            y, h1 = self.rnn(x, h)
        y = self.head(y)
        y = torch.relu(y) if self.relu else y
        return (y, h1, c1) if self.cell == "lstm" else (y, h1)


def _export(cell: str, relu: bool) -> tuple[bytes, _Net]:
    torch.manual_seed(8)
    net = _Net(cell, relu).eval()
    x = torch.zeros(1, 1, N_FEATURES)
    h = torch.zeros(LAYERS, 1, HIDDEN)
    args = (x, h, torch.zeros(LAYERS, 1, HIDDEN)) if cell == "lstm" else (x, h)
    names_in = ["x", "h0", "c0"][: len(args)]
    names_out = ["y", "h1", "c1"][: len(args)]
    f = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation notice
        torch.onnx.export(net, args, f, dynamo=False, input_names=names_in,
                          output_names=names_out, opset_version=17)
    return f.getvalue(), net


def _session(model: bytes) -> ort.InferenceSession:
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    return ort.InferenceSession(model, so, providers=["CPUExecutionProvider"])


def _ort_stream(sess: ort.InferenceSession, xs: np.ndarray, lstm: bool) -> np.ndarray:
    h = np.zeros((LAYERS, 1, HIDDEN), np.float32)
    c = np.zeros_like(h)
    ys = np.zeros((len(xs), OUT))
    for t, x in enumerate(xs.astype(np.float32)):
        feed = {"x": x.reshape(1, 1, -1), "h0": h}
        if lstm:
            feed["c0"] = c
            y, h, c = sess.run(None, feed)
        else:
            y, h = sess.run(None, feed)
        ys[t] = y.reshape(-1)
    return ys


@pytest.mark.parametrize(("cell", "relu"), [("lstm", True), ("gru", False)])
def test_float_path_matches_onnxruntime(cell, relu):
    model, _ = _export(cell, relu)
    xs = feature_sequences(np.random.default_rng(9), 1, STEPS)[0]
    y_ort = _ort_stream(_session(model), xs, cell == "lstm")
    w = weights_from_onnx(model)
    assert w.head_relu == relu and w.linear_before_reset == (cell == "gru")
    fl = load_network(write_float_blob(w))
    assert isinstance(fl, FloatNetwork)
    y = fl.run(xs)
    err = np.abs(y - y_ort).max()
    print(f"{cell}: max |C++ float - ORT| over {STEPS} steps = {err:.2e}")
    assert err <= 1e-5
    assert np.ptp(y_ort, axis=0).min() > 1e-3  # a live sequence, not a constant


@pytest.mark.parametrize("cell", ["lstm", "gru"])
def test_onnx_gate_order_converts_back_to_internal(cell):
    # PyTorch's gate order (LSTM i, f, g, o; GRU r, z, n) is the internal one, so reading the
    # exported ONNX (LSTM i, o, f, c; GRU z, r, h) must give torch's matrices back exactly.
    model, net = _export(cell, False)
    w = weights_from_onnx(model)
    for li in range(LAYERS):
        p = {k: v.detach().numpy() for k, v in net.rnn.named_parameters()}
        assert np.array_equal(w.w[li], p[f"weight_ih_l{li}"])
        assert np.array_equal(w.r[li], p[f"weight_hh_l{li}"])
        assert np.array_equal(w.b_x[li], p[f"bias_ih_l{li}"])
        assert np.array_equal(w.b_h[li], p[f"bias_hh_l{li}"])
    assert np.array_equal(w.head_w, net.head.weight.detach().numpy())


def _onnx_gru_lbr0(rng: np.random.Generator) -> bytes:
    """One ONNX GRU node (linear_before_reset = 0, ONNX gate order z, r, h) + MatMul + Add."""
    k = 1.0 / np.sqrt(HIDDEN)
    wts = {
        "W": rng.uniform(-k, k, (1, 3 * HIDDEN, N_FEATURES)),
        "R": rng.uniform(-k, k, (1, 3 * HIDDEN, HIDDEN)),
        "B": rng.uniform(-k, k, (1, 6 * HIDDEN)),
        "Wo": rng.uniform(-k, k, (HIDDEN, OUT)),
        "bo": rng.uniform(-k, k, (OUT,)),
        "axes": np.array([1], np.int64),
    }
    inits = [numpy_helper.from_array(v.astype(np.float32) if v.dtype != np.int64 else v, n)
             for n, v in wts.items()]
    nodes = [
        helper.make_node("GRU", ["x", "W", "R", "B", "", "h0"], ["Y", "h1"],
                         hidden_size=HIDDEN, linear_before_reset=0),
        helper.make_node("Squeeze", ["Y", "axes"], ["Ys"]),
        helper.make_node("MatMul", ["Ys", "Wo"], ["Yh"]),
        helper.make_node("Add", ["Yh", "bo"], ["y"]),
    ]
    f32 = TensorProto.FLOAT
    graph = helper.make_graph(
        nodes, "gru_lbr0",
        [helper.make_tensor_value_info("x", f32, [1, 1, N_FEATURES]),
         helper.make_tensor_value_info("h0", f32, [1, 1, HIDDEN])],
        [helper.make_tensor_value_info("y", f32, [1, 1, OUT]),
         helper.make_tensor_value_info("h1", f32, [1, 1, HIDDEN])], inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    onnx.checker.check_model(model)
    return model.SerializeToString()


def test_gru_linear_before_reset_0_matches_onnxruntime():
    model = _onnx_gru_lbr0(np.random.default_rng(10))
    sess = _session(model)
    xs = feature_sequences(np.random.default_rng(11), 1, STEPS)[0]
    h = np.zeros((1, 1, HIDDEN), np.float32)
    y_ort = np.zeros((STEPS, OUT))
    for t, x in enumerate(xs.astype(np.float32)):
        y, h = sess.run(None, {"x": x.reshape(1, 1, -1), "h0": h})
        y_ort[t] = y.reshape(-1)
    w = weights_from_onnx(model)
    assert not w.linear_before_reset
    y = load_network(write_float_blob(w)).run(xs)
    err = np.abs(y - y_ort).max()
    print(f"gru lbr=0: max |C++ float - ORT| = {err:.2e}")
    assert err <= 1e-5
    # The same weights read as linear_before_reset = 1 would differ: the flag matters.
    w1 = type(w)(**{**w.__dict__, "linear_before_reset": True})
    assert np.abs(load_network(write_float_blob(w1)).run(xs) - y_ort).max() > 1e-3
