"""ground/feature_tap.py: the tap flies feedback unchanged and keeps exactly the rows a residual
network is stepped on (one 30-day dataset episode, ~5 s per flight)."""

import tomllib
from pathlib import Path

import numpy as np
import pytest

from flight import _core
from ground.dataset import DatasetConfig, episode_params, episode_scenario
from ground.feature_tap import FeatureTap, feedback_flown_episode
from ground.learned import model_arc_half_angle_rad, model_feedback_base
from ground.simulation import SimulationSettings, feedback_config, simulate

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def episode():
    """Episode 0 of seed 3 on the scenario the recorder flies (default_scenario.toml)."""
    doc = tomllib.loads((ROOT / "ground" / "data" / "default_scenario.toml").read_text())
    return episode_params(DatasetConfig(seed=3), 0, doc)


def test_the_tap_does_not_change_the_flight(episode):
    settings = SimulationSettings()
    tap = FeatureTap(_core.FeedbackCorrector(feedback_config(settings)))
    sc = episode_scenario(episode)
    kw = {"seed": int(episode["seed"]), "alpha_deg": episode["alpha_deg"], "settings": settings}
    tapped = simulate(sc, "feedback", corrector_factory=lambda _t, _s: tap, **kw)
    plain = simulate(sc, "feedback", **kw)
    assert tapped.miss_distance_m == plain.miss_distance_m
    assert tapped.dv_used_mps == plain.dv_used_mps
    # One row per before-arc decision: feedback flies at least the plan's arcs.
    assert len(tap.features) >= plain.arcs_flown - plain.dv_breakdown["n_trims"] - \
        plain.dv_breakdown["n_coast_burns"] > 0
    assert all(f.shape == (_core.NN_FEATURES,) and np.all(np.isfinite(f)) for f in tap.features)


def test_the_recorded_feedback_sequence_starts_with_this_episode(episode):
    """tests/data/nn_closed_loop_feedback.npz (tools/record_nn_sequences.py --feedback) holds
    seed 3's episodes in order, flown by feedback on the shipped residual models' base and
    arcs (ground/learned.py model_feedback_base, model_arc_half_angle_rad: 7.5 deg since session
    15, their training episodes'); its first episode is this flight's rows."""
    rows = feedback_flown_episode(episode, model_feedback_base("lstm"),
                                  model_arc_half_angle_rad("lstm"))
    rec = np.load(ROOT / "tests" / "data" / "nn_closed_loop_feedback.npz")
    assert int(rec["seed"]) == 3
    n = int(rec["episode_start"][1])
    assert rows.shape == (n, _core.NN_FEATURES)
    # Stored as float32: equal to its rounding, relative to each feature's scale.
    err = np.abs(rows - rec["features"][:n].astype(np.float64))
    assert np.all(err <= 1e-6 * (np.abs(rows) + np.abs(rows).max(0)))
