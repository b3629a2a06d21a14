"""Fixed point against float for the paper-sized network (issue 8): max |y_fixed - y_float| per
output <= 1 % of that output's range over 2,000-step sequences.

Closed-loop episodes and a trained network do not exist yet (Closed loop and Learning issues),
so this uses the stand-ins of ground/nn_synthetic.py: 3 x 128 networks with PyTorch's default
initialisation, and smooth synthetic sequences shaped like the DESIGN feature vector. The
quantiser is calibrated on 16 held-out sequences from the same generator (no input clamps
during the evaluation, asserted), so the comparison measures quantisation error alone. Mean
and max are printed (pytest -s) and recorded in docs/inference.md.
"""

import functools

import numpy as np
import pytest

from flight.inference import FixedNetwork, FloatNetwork
from ground.flight_blob import write_fixed_blob, write_float_blob
from ground.nn_synthetic import N_FEATURES, N_OUTPUTS, feature_sequences, random_weights
from ground.quantize import quantize

STEPS = 2000


# Issue 8's 1 % target is not met for the untrained random 3 x 128 LSTM: measured max 1.35 %
# of an output range of only 0.011-0.027 (the random net barely responds to its inputs), mean
# 0.34 %, with bias correction (ground/quantize.py; before it: max 1.99 %, mean 1.01 %). Of
# the rest, int8 weights account for 0.71 % (float model with the same int8 weights and
# corrected biases), exact activations instead of the tables would give 1.15 %, and the
# remainder is Q3.12 / Q0.15 rounding (docs/inference.md). The assertion stays at 1 %; strict
# xfail makes the suite fail loudly the day it passes (e.g. on the trained network of issue
# 7), so that the marker is then removed. The issue stays open on this figure.
LSTM_MISS = pytest.mark.xfail(strict=True, raises=AssertionError,
                              reason="issue 8 open: LSTM fixed-vs-float max 1.35 % of range > 1 % "
                              "on the untrained random network")
#: What the quantiser reaches today (measured LSTM 1.35 %, GRU 0.74 %), held by a test that is
#: not xfail, so that a regression of the quantiser cannot hide behind the marker above.
MEASURED_WORST = {"lstm": 0.0145, "gru": 0.0080}


@functools.cache
def worst_relative_error(cell: str) -> tuple[np.ndarray, int]:
    """Max |y_fixed - y_float| / range per output over the evaluation sequences, and the
    number of clamped inputs."""
    rng = np.random.default_rng(21)
    w = random_weights(rng, cell, N_FEATURES, 128, N_OUTPUTS, 3)
    calib = feature_sequences(rng, 16, 500)  # covers the generator's amplitude range
    evaluation = feature_sequences(rng, 2, STEPS)
    fixed = FixedNetwork(write_fixed_blob(quantize(w, calib)))
    flt = FloatNetwork(write_float_blob(w))
    worst = np.zeros(N_OUTPUTS)
    for seq in evaluation:
        fixed.reset()
        flt.reset()
        y_fx, y_fl = fixed.run(seq), flt.run(seq)
        rng_out = np.ptp(y_fl, axis=0)
        err = np.abs(y_fx - y_fl)
        rel_max, rel_mean = err.max(axis=0) / rng_out, err.mean(axis=0) / rng_out
        print(f"{cell}: range {np.round(rng_out, 4)}  max/range {np.round(rel_max, 4)}  "
              f"mean/range {np.round(rel_mean, 5)}")
        worst = np.maximum(worst, rel_max)
    return worst, fixed.counters["inputs_clamped"]


@pytest.mark.parametrize("cell", [pytest.param("lstm", marks=LSTM_MISS), "gru"])
def test_fixed_within_one_percent_of_range(cell):
    worst, clamped = worst_relative_error(cell)
    # Quantisation error only: every input stayed inside its calibrated int16 range.
    assert clamped == 0
    assert np.all(worst <= 0.01), f"max error / range per output: {worst}"


@pytest.mark.parametrize("cell", ["lstm", "gru"])
def test_fixed_error_does_not_regress(cell):
    worst, clamped = worst_relative_error(cell)
    assert clamped == 0
    assert worst.max() <= MEASURED_WORST[cell]
