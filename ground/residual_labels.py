"""Residual labels: what the learned corrector adds to ``feedback`` (docs/learning.md, "Residual
on feedback").

The residual ``lstm`` / ``gru`` (nn_corrector.hpp, ``NnCorrectorConfig::residual``) fly
feedback's answer plus the network's output. The network is trained on labels that are a
function of what it sees: at each decision before an arc of an episode flown by the policy
(feedback, or a residual model: DAgger, Ross et al. 2011, so that the labelled states are those
the learned corrector visits), the label is

    r* = argmin_r |E_k m_k(u_fb + r)|^2 / miss_scale^2 + |r_dv|^2 / dv_scale^2
                  + (r_t / shift_scale)^2

with u_fb feedback's correction at that decision and m_k the end-of-window miss of a shadow of
the truth (the true state and force model now) that flies the next arc with u_fb + r and the
rest of the plan as planned, with the k-th of K *fresh* draws of the execution errors
(ground/oracle.py ``OracleCorrector.expected_residual``). The mean over draws makes r* a K-sample
estimate of the conditional expectation of the clairvoyant correction given the present state
-- the target an MSE regression can learn -- instead of the clairvoyant oracle's label, which
pre-compensates the truth's own future draws and is not a function of the features.

Simplifications (measured effects in docs/learning.md): the shadow flies the later arcs as
planned, not with feedback's later corrections; and it flies without the fixed misalignment,
because the tick flying feedback compensates the EKF's estimate of it (fsw_tick.cpp
``compensate_bias``), so the misalignment left is the estimate's error, not the full angle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from flight import _core
from flight.errors import InputError
from ground.oracle import OracleConfig, OracleCorrector, OracleDecision, _Arc
from ground.scenario import Scenario
from ground.truth import TruthModel

_NS = 1_000_000_000


@dataclass
class ResidualLabeller(_core.Corrector):
    """Flies ``policy`` (default: feedback) and records (features, residual label) at every
    decision before an arc."""

    scenario: Scenario
    truth: TruthModel
    feedback: _core.FeedbackConfig
    draws: int = 4  #: K fresh draws of the execution errors per label
    seed: int = 0  #: draws of decision n use the generators (seed, n, k)
    policy: _core.Corrector | None = None  #: the flown corrector; None: feedback
    oracle: OracleConfig = field(default_factory=OracleConfig)
    decision_lead_s: float = 10.0
    decisions: list[OracleDecision] = field(default_factory=list)

    def __post_init__(self) -> None:
        _core.Corrector.__init__(self, "residual-labeller")
        if not (isinstance(self.draws, int) and 1 <= self.draws <= 64):
            raise InputError(f"dataset.draws must be an integer in [1, 64] (got {self.draws!r})")
        self._feedback = _core.FeedbackCorrector(self.feedback)
        # The shadow: the truth's scenario without the fixed misalignment (module docstring).
        shadow_sc = replace(self.scenario, errors=replace(self.scenario.errors,
                                                          misalignment_rad=0.0))
        self._shadow = OracleCorrector(shadow_sc, self.truth,
                                       replace(self.oracle, know_future_execution=True),
                                       decision_lead_s=self.decision_lead_s)

    def decide(self, inp: _core.DecisionInput) -> _core.Adjustment | None:
        fb = self._feedback.decide(inp)
        adj = fb if self.policy is None else self.policy.decide(inp)
        if inp.trim or not inp.before_arc or inp.arc_index < 0:
            return adj
        t_now = inp.t_ns / _NS
        if abs(t_now - self.truth.t_s) > 1e-6:
            raise RuntimeError(f"residual labeller: truth at {self.truth.t_s} s, decision at "
                               f"{t_now} s (the loop must coast the truth to each event)")
        offset_s = t_now - inp.t_plan_s
        arcs = [_Arc(a.t_start_s + offset_s, np.asarray(a.dv_rtn_mps))
                for a in inp.plan.arcs[inp.arc_index:]]
        base = np.array([*np.asarray(fb.dv_correction_rtn_mps), fb.timing_shift_s], float)
        n = len(self.decisions)
        seeds = [(int(self.seed), n, k) for k in range(self.draws)]
        r, miss0, miss1, flights = self._shadow.expected_residual(arcs, inp.mass_kg, t_now,
                                                                  base, seeds)
        if not np.all(np.isfinite(r)) or not math.isfinite(miss1):
            raise RuntimeError(f"residual labeller: non-finite label at t = {t_now} s")
        self.decisions.append(OracleDecision(
            t_s=t_now, arc_index=inp.arc_index, features=np.asarray(_core.nn_features(inp)),
            label=r, miss_before_m=miss0, miss_after_m=miss1, flights=flights))
        return adj
