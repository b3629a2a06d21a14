"""Fixed point against float for the paper-sized network (issue 8): max |y_fixed - y_float| per
output <= 1 % of that output's range over 2,000-step sequences.

Two kinds of input:

- Closed-loop episodes (the issue's test): the shipped trained models (ground/data/models) on
  recorded feature sequences (tests/data, tools/record_nn_sequences.py), fixed point (the
  flight blob, C++) against the float model of record (model.onnx in ONNX Runtime), 2,000
  consecutive steps with the state carried. One episode has only 21-26 decisions (the network
  decides once per arc), so a sequence is consecutive episodes, the state carried across their
  boundaries (as onboard over a long mission). The episodes are flown (a) by ``feedback``, i.e.
  the closed loop the residual networks were trained on (the dataset's conditions, seed 3, none
  of them a training or calibration episode: those are seed 0), and (b) by the learned
  corrector itself (feedback + its float model in the loop, seed 1). 2,059 steps each.
- Synthetic stand-ins (ground/nn_synthetic.py): 3 x 128 networks with PyTorch's default
  initialisation on smooth sequences shaped like the DESIGN feature vector, calibrated on 16
  held-out sequences from the same generator (no input clamps during the evaluation,
  asserted), so that comparison measures quantisation error alone.

Mean and max are printed (pytest -s) and recorded in docs/inference.md.
"""

import functools
from pathlib import Path

import numpy as np
import pytest

from flight.inference import FixedNetwork, FloatNetwork
from ground.export import (
    OnnxStepper,
    calibration_sets,
    export_quant,
    ort_session,
    stack_sequences,
)
from ground.flight_blob import weights_from_onnx, write_fixed_blob, write_float_blob
from ground.learned import SHIPPED_MODELS, model_dropped_outputs
from ground.nn_synthetic import N_FEATURES, N_OUTPUTS, feature_sequences, random_weights
from ground.quantize import quantize

STEPS = 2000


# Issue 8's 1 % target is not met for the untrained random 3 x 128 LSTM: measured max 1.35 %
# of an output range of only 0.011-0.027 (the random net barely responds to its inputs), mean
# 0.34 %, with bias correction (ground/quantize.py; before it: max 1.99 %, mean 1.01 %). Of
# the rest, int8 weights account for 0.71 % (float model with the same int8 weights and
# corrected biases), exact activations instead of the tables would give 1.15 %, and the
# remainder is Q3.12 / Q0.15 rounding (docs/inference.md); int16 head weights alone, measured
# on the NumPy reference, would give 1.25 %. The assertion stays at 1 %; strict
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


# ---- closed-loop episodes ---------------------------------------------------------------------
DATA = Path(__file__).parent / "data"


@functools.cache
def requantized_blob(cell: str, weight_bits: int, input_weight_bits: int | None) -> bytes:
    """The shipped model re-quantised (``cubecorr export --requantize --weight-bits B
    [--input-weight-bits 16]``: the same calibration and margins as the shipped blob)."""
    d = SHIPPED_MODELS / cell
    seqs, _, _ = calibration_sets(d)
    weights = weights_from_onnx((d / "model.onnx").read_bytes())
    return write_fixed_blob(quantize(weights, stack_sequences(seqs),
                                     export_quant(weight_bits, input_weight_bits)))


#: closed_loop_errors' blobs: the one that ships (int8 with int16 input weights, both cells
#: since session 11), and the model re-quantised all int8, all int16, or int8 with int16 input
#: weights ("8+16").
_BLOBS = {"shipped": lambda d, cell: (d / "flight.blob").read_bytes(),
          8: lambda d, cell: requantized_blob(cell, 8, None),
          16: lambda d, cell: requantized_blob(cell, 16, None),
          "8+16": lambda d, cell: requantized_blob(cell, 8, 16)}


def test_shipped_blobs_are_the_export_of_record():
    """Both networks ship with int16 input weights (their all-int8 blobs read 1.30 % and
    1.47 % on their own episodes): each flight.blob is exactly that re-quantisation."""
    for cell, blob in (("lstm", "8+16"), ("gru", "8+16")):
        assert _BLOBS["shipped"](SHIPPED_MODELS / cell, cell) == _BLOBS[blob](None, cell), cell


@functools.cache
def closed_loop_errors(
        cell: str, flown_by: str,
        weight_bits: int | str = "shipped") -> tuple[np.ndarray, np.ndarray, int, int]:
    """Max and mean |y_fixed - y_float| / range per kept output (the dropped ones are asserted
    exactly 0 in both) over the recorded sequence of
    episodes flown by ``flown_by`` ("feedback", or the cell's own corrector), the number of
    clamped inputs and of steps; the shipped blob, or a re-quantisation (_BLOBS)."""
    rec = np.load(DATA / f"nn_closed_loop_{flown_by}.npz")
    xs = rec["features"].astype(np.float64)
    d = SHIPPED_MODELS / cell
    blob = _BLOBS[weight_bits](d, cell)
    fixed = FixedNetwork(blob)
    y_fx = fixed.run(xs)
    y_fl = OnnxStepper(ort_session(d / "model.onnx")).run(xs)
    dropped = list(model_dropped_outputs(cell))  # exactly 0 in both; no range to divide by
    assert np.all(y_fx[:, dropped] == 0.0) and np.all(y_fl[:, dropped] == 0.0)
    kept = np.setdiff1d(np.arange(y_fl.shape[1]), dropped)
    span = np.ptp(y_fl[:, kept], axis=0)
    err = np.abs(y_fx - y_fl)[:, kept]
    rel_max, rel_mean = err.max(axis=0) / span, err.mean(axis=0) / span
    label = weight_bits if weight_bits == "shipped" else f"int{weight_bits}"
    print(f"{cell} {label} on {len(xs)} steps ({len(rec['episode_start'])} episodes "
          f"flown by {flown_by}): "
          f"range {np.round(span, 3)}  max/range % {np.round(100 * rel_max, 3)}  "
          f"mean/range % {np.round(100 * rel_mean, 3)}  "
          f"inputs clamped {fixed.counters['inputs_clamped']}")
    return rel_max, rel_mean, fixed.counters["inputs_clamped"], len(xs)


# Issue 8's target on the episodes a network flies itself is missed by all-int8 blobs: the
# session-4 LSTM read 1.006 % of the dv_t range, the session-11 models (the 1,000-episode
# dataset, timing output dropped) 2.95 % (LSTM, dv_n) and 1.15 % (GRU, dv_n), no clamped input,
# and session 15's (the same recipe on 7.5 deg plans) 1.30 % (LSTM, dv_r) and 1.47 % (GRU, dv_r).
# The figure sits on the int8 rounding of layer 0's W, not on the calibration (docs/inference.md,
# "the floor is one matrix"), so both ship with that matrix int16 (on the Cortex-M7 the step
# costs no more than int8's).
#: What the shipped blobs give there today, held so that the margin cannot erode unseen: max
#: over the kept outputs, LSTM 0.400 %, GRU 0.507 %, for the models of session 15 (retrained
#: on 7.5 deg plans, ground/data/models/README.md) on their own sequences re-recorded with them.
#: The session-11 models read 0.395 % and 0.346 % on session 13's sequences (0.569 / 0.310 % on
#: session 12's, 0.475 / 0.268 % on session 11's); the bound follows the model it guards.
LEARNED_WORST = {"lstm": 0.0044, "gru": 0.0055}


@pytest.mark.parametrize("cell", ["lstm", "gru"])
def test_closed_loop_feedback_episodes_within_one_percent(cell):
    """Feedback-flown episodes of the dataset's conditions (the residual models' training
    distribution), none of them in the calibration set (seed 3; the blobs are calibrated on
    seed 0's): every input inside its int16 range, max error <= 1 % of each output's range."""
    rel_max, _, clamped, steps = closed_loop_errors(cell, "feedback")
    assert steps >= STEPS
    assert clamped == 0
    assert np.all(rel_max <= 0.01), f"max error / range per output: {rel_max}"


@pytest.mark.parametrize("cell", ["lstm", "gru"])
def test_closed_loop_learned_episodes_within_one_percent(cell):
    rel_max, _, clamped, steps = closed_loop_errors(cell, cell)
    assert steps >= STEPS
    assert clamped == 0
    assert np.all(rel_max <= 0.01), f"max error / range per output: {rel_max}"


@pytest.mark.parametrize("cell", ["lstm", "gru"])
def test_closed_loop_learned_episodes_do_not_regress(cell):
    rel_max, _, clamped, steps = closed_loop_errors(cell, cell)
    assert steps >= STEPS and clamped == 0
    assert rel_max.max() <= LEARNED_WORST[cell]


#: int16 weights (the option; measured session 15, max over the kept outputs): LSTM 0.25 % on
#: the feedback-flown episodes and 0.20 % on its own, GRU 0.13 / 0.10 %; int8 1.98 / 1.30 % and
#: 1.03 / 1.47 % (session 11's models: int16 0.15 / 0.28 and 0.13 / 0.15 %). Held here so that
#: the option's margin cannot erode unseen.
INT16_WORST = 0.0035


@pytest.mark.parametrize("cell", ["lstm", "gru"])
@pytest.mark.parametrize("flown_by", ["feedback", "own"])
def test_closed_loop_int16_weights_within_one_percent(cell, flown_by):
    """The int16-weight option on the same closed-loop sequences: the 1 % target with room,
    and below the int8 blob's error on every output."""
    who = cell if flown_by == "own" else flown_by
    rel16, _, clamped, steps = closed_loop_errors(cell, who, 16)
    rel8, _, _, _ = closed_loop_errors(cell, who, 8)
    assert steps >= STEPS and clamped == 0
    assert np.all(rel16 <= 0.01), f"max error / range per output: {rel16}"
    assert rel16.max() <= INT16_WORST
    assert np.all(rel16 < rel8)


#: int8 with layer 0's W int16 (QuantConfig(input_weight_bits=16), both shipped blobs since
#: session 11; max over the kept outputs, session 15's models): LSTM 0.35 % on the
#: feedback-flown episodes and 0.40 % on its own, GRU 0.54 / 0.51 % (session 11's models: 0.40 /
#: 0.48 and 0.30 / 0.27 %).
INT16_INPUT_WORST = 0.0060


@pytest.mark.parametrize("cell", ["lstm", "gru"])
@pytest.mark.parametrize("flown_by", ["feedback", "own"])
def test_closed_loop_int16_input_weights_within_one_percent(cell, flown_by):
    """Layer 0's W alone in int16 (+4 % weight memory) on the same closed-loop sequences: the
    1 % target with room, and below the int8 blob's error on every output."""
    who = cell if flown_by == "own" else flown_by
    rel, _, clamped, steps = closed_loop_errors(cell, who, "8+16")
    rel8, _, _, _ = closed_loop_errors(cell, who, 8)
    assert steps >= STEPS and clamped == 0
    assert np.all(rel <= 0.01), f"max error / range per output: {rel}"
    assert rel.max() <= INT16_INPUT_WORST
    assert np.all(rel < rel8)
