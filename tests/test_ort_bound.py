"""ground/ort_bound.py: ONNX Runtime stepped through IO binding (the benchmarks' ORT call).

It must be the same computation as ``sess.run`` with the state fed back (OnnxStepper), or the
benchmark's ORT figure would time something else: bit-identical outputs over a sequence with
the state carried, for the LSTM (h and c double-buffered) and the GRU (h only); a reset that
returns to the zero state; and the bound buffers really carrying the state (the same input
twice gives different outputs).
"""

from __future__ import annotations

import numpy as np
import pytest

from ground.dataset import FEATURES, LABELS
from ground.export import OnnxStepper, folded_module, ort_session, random_sequences, to_onnx
from ground.ort_bound import BoundOnnxStepper
from ground.train import TrainConfig, build_model


def _norm(rng):  # a made-up standardisation (as tests/test_nn_export.py)
    return {"feature_mean": rng.normal(0, 1, len(FEATURES)).tolist(),
            "feature_std": rng.uniform(0.1, 5.0, len(FEATURES)).tolist(),
            "label_mean": [0.0, 0.01, 0.0, 60.0], "label_std": [0.2, 0.1, 0.2, 100.0],
            "features": list(FEATURES), "labels": list(LABELS)}


def _session(arch: str, hidden: int = 32):
    import torch

    torch.set_num_threads(1)
    torch.manual_seed(11)
    rng = np.random.default_rng(11)
    norm = _norm(rng)
    cfg = TrainConfig(arch=arch, layers=2, hidden=hidden)
    plain = folded_module(build_model(cfg, norm).eval())
    return ort_session(to_onnx(plain, cfg.layers, cfg.hidden)), norm


@pytest.mark.parametrize("arch", ["lstm", "gru"])
def test_bound_stepper_is_sess_run_bit_for_bit(arch):
    sess, norm = _session(arch)
    xs = random_sequences(norm, 1, 40, 3)[0]
    ref = OnnxStepper(sess).run(xs)
    bound = BoundOnnxStepper(sess)
    assert bound.lstm == (arch == "lstm")
    got = []
    for x in xs:
        bound.step(x)
        got.append(bound.y.reshape(-1).astype(np.float64))
    assert np.array_equal(np.stack(got), ref)
    assert bound.max_diff_from_run(xs) == 0.0


def test_bound_stepper_reset_and_state():
    sess, norm = _session("lstm")
    x = random_sequences(norm, 1, 1, 5)[0][0]
    bound = BoundOnnxStepper(sess)
    bound.step(x)
    y1 = bound.y.copy()
    bound.step(x)
    assert np.max(np.abs(bound.y - y1)) > 1e-6  # the state moved between the two calls
    bound.reset()
    bound.step(x)
    assert np.array_equal(bound.y, y1)  # reset = the zero state of a fresh stepper
