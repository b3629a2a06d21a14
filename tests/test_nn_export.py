"""ONNX export against PyTorch (ground/export.py): the paper's 3 x 128 LSTM and GRU with the
dataset standardisation folded into the weights, exported with explicit state, stepped one call
at a time in ONNX Runtime with the state carried, against the trained-form PyTorch module.

Random weights (PyTorch's initialisation) and a made-up standardisation with the feature scales
of nn_features.hpp; random sequences within +-2 std. Measured when written: LSTM 3e-8, GRU
2e-6 (m/s or ks) max over 4 x 50 steps.
"""

from __future__ import annotations

import numpy as np
import pytest

from ground.dataset import FEATURES, LABELS
from ground.export import (
    OUTPUT_SCALE,
    OnnxStepper,
    folded_module,
    ort_session,
    plain_stream,
    random_sequences,
    to_onnx,
    torch_stream,
)
from ground.flight_blob import weights_from_onnx
from ground.train import TrainConfig, build_model


def _norm(rng):
    return {"feature_mean": rng.normal(0, 1, len(FEATURES)).tolist(),
            "feature_std": rng.uniform(0.1, 5.0, len(FEATURES)).tolist(),
            "label_mean": [0.0, 0.01, 0.0, 60.0], "label_std": [0.2, 0.1, 0.2, 100.0],
            "features": list(FEATURES), "labels": list(LABELS)}


@pytest.mark.parametrize("arch", ["lstm", "gru"])
def test_onnx_matches_pytorch_with_state_carried(arch):
    import torch

    torch.set_num_threads(1)  # a 1-step 3 x 128 network: more threads only contend
    torch.manual_seed(7)
    rng = np.random.default_rng(7)
    norm = _norm(rng)
    cfg = TrainConfig(arch=arch)
    model = build_model(cfg, norm).eval()
    plain = folded_module(model)
    onnx_bytes = to_onnx(plain, cfg.layers, cfg.hidden)
    sess = ort_session(onnx_bytes)
    worst = fold = 0.0
    for xs in random_sequences(norm, 4, 50, 1):
        y = OnnxStepper(sess).run(xs)
        worst = max(worst, float(np.max(np.abs(y - plain_stream(plain, xs)))))
        fold = max(fold, float(np.max(np.abs(y - OUTPUT_SCALE * torch_stream(model, xs)))))
    print(f"{arch}: ORT vs exported module {worst:.2e}, vs trained form {fold:.2e}")
    assert worst <= 1e-5
    assert fold <= 1e-4  # float32 rounding of the folded standardisation
    # The state matters: the same input twice gives different outputs once state is carried.
    st = OnnxStepper(sess)
    x = random_sequences(norm, 1, 1, 2)[0][0]
    assert np.max(np.abs(st.step(x) - st.step(x))) > 1e-6
    # The quantiser reads this ONNX: its weights are the torch weights, gate order converted.
    w = weights_from_onnx(onnx_bytes)
    assert w.cell == arch and w.layers == 3 and w.hidden_size == 128
    assert np.allclose(w.r[1], plain.rnn.weight_hh_l1.detach().numpy(), atol=0, rtol=0)
