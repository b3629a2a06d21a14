"""The feature sequences ``feedback`` meets in flight: the inputs a residual network sees.

A residual ``lstm`` / ``gru`` (ground/learned.py, policy "residual-feedback") adds its output to
``feedback``'s at every before-arc decision, so the closed loop it was trained on is
feedback-flown (ground/residual_labels.py). The quantiser's calibration set and the
fixed-vs-float test data need those inputs without the labels' shadow flights:
``FeatureTap`` flies ``feedback`` unchanged and keeps the feature vector
(``flight._core.nn_features``) of every decision the labeller labels (before an arc, not a
trim), and ``feedback_flown_episode`` flies one episode of ``cubecorr dataset``'s conditions.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from flight import _core


class FeatureTap(_core.Corrector):
    """``feedback`` unchanged, keeping the features of each before-arc, non-trim decision."""

    def __init__(self, feedback: _core.FeedbackCorrector) -> None:
        super().__init__("feedback")
        self._feedback = feedback
        self.features: list[np.ndarray] = []

    def reset(self) -> None:
        self._feedback.reset()

    def decide(self, inp: _core.DecisionInput) -> _core.Adjustment | None:
        if inp.before_arc and not inp.trim and inp.arc_index >= 0:
            self.features.append(np.asarray(_core.nn_features(inp), dtype=np.float64))
        return self._feedback.decide(inp)


def feedback_flown_episode(params: dict, base: dict[str, bool] | None = None,
                           arc_half_angle_rad: float | None = None) -> np.ndarray:
    """One episode of ``ground.dataset.episode_params`` flown by ``feedback`` (the default
    simulation settings, with ``base``'s FeedbackConfig settings written in: a residual model's
    base, ground/learned.py; planned with ``arc_half_angle_rad`` when given: the model's arcs,
    ground/learned.py model_arc_half_angle_rad) -> its (T, n_features) before-arc feature
    rows."""
    from ground.dataset import episode_scenario
    from ground.learned import apply_feedback_base
    from ground.simulation import SimulationSettings, feedback_config, simulate

    settings = SimulationSettings()
    cfg = apply_feedback_base(feedback_config(settings), base or {})
    tap = FeatureTap(_core.FeedbackCorrector(cfg))
    sc = episode_scenario(params)
    if arc_half_angle_rad is not None:
        sc = replace(sc, arc_half_angle_rad=arc_half_angle_rad)
    simulate(sc, "feedback", seed=int(params["seed"]),
             alpha_deg=params["alpha_deg"], settings=settings,
             corrector_factory=lambda _truth, _sc: tap)
    return np.stack(tap.features) if tap.features else np.zeros((0, _core.NN_FEATURES))
