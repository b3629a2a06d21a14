"""The shipped models (ground/data/models, docs/learning.md): they load with no training step,
match their export record, and the quantised network stays within bounds of the float one.

Quantised vs float: the flight blob (fixed point, C++) against the float32 network read from the
same ONNX (C++ FloatRnn), on the 5 held-out episodes (part of the quantiser's calibration set,
calibration_all.npz). Max error over each output's range on those episodes, against ONNX Runtime
(export.json): the LSTM's blob with int16 input weights (session 8) 0.37 % (its int8 blob read
0.51 %), the GRU's int8 0.99 %; the bound is the inference core's 1 % target
(docs/inference.md).
"""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from flight import _core
from flight.inference import FixedNetwork, FloatNetwork, load_network
from ground.flight_blob import weights_from_onnx, write_float_blob
from ground.learned import SHIPPED_MODELS, make_learned_corrector, model_dropped_outputs
from ground.train import load_calibration


@pytest.mark.parametrize("cell", ["lstm", "gru"])
def test_shipped_model_matches_its_record(cell):
    d = SHIPPED_MODELS / cell
    blob, onnx_bytes = (d / "flight.blob").read_bytes(), (d / "model.onnx").read_bytes()
    rec = json.loads((d / "export.json").read_text())
    assert len(blob) <= 1_000_000
    assert hashlib.sha256(blob).hexdigest() == rec["blob_sha256"]
    assert hashlib.sha256(onnx_bytes).hexdigest() == rec["onnx_sha256"]
    assert rec["onnx_vs_torch_max_abs"] <= 1e-5
    net = load_network(blob)
    assert isinstance(net, FixedNetwork) and net.info.cell == cell
    assert (net.info.layers, net.info.hidden_size) == (3, 128)  # Table 1
    assert make_learned_corrector(cell).name == cell
    assert (d / "README.md").exists() or (SHIPPED_MODELS / "README.md").exists()


@pytest.mark.parametrize("cell", ["lstm", "gru"])
def test_quantised_within_one_percent_of_float(cell):
    d = SHIPPED_MODELS / cell
    fixed = load_network((d / "flight.blob").read_bytes())
    flt = FloatNetwork(write_float_blob(weights_from_onnx((d / "model.onnx").read_bytes())))
    worst = np.zeros(_core.NN_OUTPUTS)
    span = np.zeros(_core.NN_OUTPUTS)
    for xs in load_calibration(d):
        fixed.reset()
        flt.reset()
        y_q, y_f = fixed.run(xs), flt.run(xs)
        worst = np.maximum(worst, np.abs(y_q - y_f).max(0))
        span = np.maximum(span, np.ptp(y_f, 0))
    dropped = list(model_dropped_outputs(cell))
    assert np.all(worst[dropped] == 0.0) and np.all(span[dropped] == 0.0)  # exactly 0 in both
    kept = np.setdiff1d(np.arange(_core.NN_OUTPUTS), dropped)
    rel = worst[kept] / span[kept]
    print(cell, "max |fixed - float| / range:", np.round(100 * rel, 3), "% (outputs", kept, ")")
    assert np.all(rel <= 0.01)
    assert fixed.counters["inputs_clamped"] == 0
