"""Residual labels: what the learned corrector adds to ``feedback`` (docs/learning.md, "Residual
on feedback").

The residual ``lstm`` / ``gru`` (nn_corrector.hpp, ``NnCorrectorConfig::residual``) fly
feedback's answer plus the network's output. Feedback re-targets, at each arc, the waypoint
after it in a and i with a linearised GVE gain from the EKF estimate; it cannot know the
execution errors the arc will draw and uses a first-order model. The label is what should be
added to feedback's correction so that the arc reaches that waypoint *on average*: at each
decision before an arc of an episode flown by the policy (feedback, or a residual model: DAgger,
Ross et al. 2011, so that the labelled states are those the learned corrector visits),

    r* = argmin_r |E_k w_k(u_fb + r)|^2 / miss_scale^2 + |r_dv|^2 / dv_scale^2
                  + (r_t / shift_scale)^2

with u_fb feedback's correction at that decision and w_k = (da, a di) [m] the drift-consistent
mean a and i of a shadow of the truth (the true state, mass and force model now) after it
flies the arc with u_fb + r and the k-th of K *fresh* draws of the execution errors, minus the
plan's waypoint (``DecisionInput.next_waypoint``; a and i do not drift under the plan's
secular model, so the comparison holds at the arc's end). One Gauss-Newton step on the
forward-difference Jacobian of the first draw: with w linear in r over the draws this is the
mean of each draw's own solution, a K-sample estimate of the conditional expectation given the
present state -- what an MSE regression on the onboard features can learn. Cost: K + 4 shadow
flights of one arc each (the clairvoyant oracle's labels cost 7-9 flights of the whole
remaining window and are not a function of the features: hold-out R^2 <= 0).

Why this horizon: the label respects what feedback does next. A label against the end of the
window with the rest of the plan flown open loop (the oracle's shooting) asks the one arc to
cancel the whole remaining model error, which feedback's later arcs and re-plans cancel again:
measured on the first two feedback-flown episodes of the default dataset (73 arcs each), such
residuals were 0.28-0.87 m/s rms per axis with the timing at a clamp on 55-77 % of the arcs,
and cost 584 flights of up to 29 days per episode.

Simplification: the shadow flies without the fixed misalignment, because the tick flying
feedback compensates the EKF's estimate of it (fsw_tick.cpp ``compensate_bias``); the
misalignment left is the estimate's error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from flight import _core, constants
from flight.errors import InputError
from ground.oracle import OracleDecision, _Arc
from ground.scenario import Scenario
from ground.truth import TruthModel

_NS = 1_000_000_000


#: LabelConfig.target's choices.
LABEL_TARGETS: tuple[str, ...] = ("waypoint", "nominal")


@dataclass(frozen=True)
class LabelConfig:
    """The residual label's cost scales and finite-difference steps (SI)."""

    miss_scale_m: float = 10.0  #: waypoint error that costs as much as ...
    dv_scale_mps: float = 0.2  #: ... this much residual dv, and ...
    shift_scale_s: float = 300.0  #: ... this much residual timing shift
    fd_dv_mps: float = 1e-3
    fd_shift_s: float = 5.0
    cap_abs_mps: float = 0.5  #: largest |u_fb + r| = |dv_arc| + cap_abs_mps (the oracle's)
    #: What the arc should reach on average. "waypoint": the plan's next waypoint (the session-4
    #: models' labels). "nominal" (the shipped models' since session 11): where feedback's own
    #: correction takes the truth with no execution error (the same shadow, errors off), so
    #: that the label asks only for what the execution errors and the first-order model cost
    #: and not for feedback's spreading of corrections over the manoeuvre, which the
    #: "waypoint" label undoes (docs/learning.md, "One DAgger iteration").
    target: str = "waypoint"

    def __post_init__(self) -> None:
        if self.target not in LABEL_TARGETS:
            raise InputError(f"dataset.label_target must be one of {', '.join(LABEL_TARGETS)} "
                             f"(got {self.target!r})")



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
    config: LabelConfig = field(default_factory=LabelConfig)
    decision_lead_s: float = 10.0  #: the tick's clamp of the timing shift, low side [s]
    max_timing_shift_s: float = 300.0  #: and high side [s]
    decisions: list[OracleDecision] = field(default_factory=list)

    def __post_init__(self) -> None:
        _core.Corrector.__init__(self, "residual-labeller")
        if not (isinstance(self.draws, int) and 1 <= self.draws <= 64):
            raise InputError(f"dataset.draws must be an integer in [1, 64] (got {self.draws!r})")
        self._feedback = _core.FeedbackCorrector(self.feedback)
        # The shadow: the truth's scenario without the fixed misalignment (module docstring).
        shadow_sc = replace(self.scenario, errors=replace(self.scenario.errors,
                                                          misalignment_rad=0.0))
        self._shadow = TruthModel(shadow_sc, np.random.default_rng(0))
        # The "nominal" target's shadow: every execution error off.
        self._nominal = None
        if self.config.target == "nominal":
            exact = replace(shadow_sc.errors, pointing_sigma_rad=0.0, magnitude_sigma=0.0)
            self._nominal = TruthModel(replace(shadow_sc, errors=exact),
                                       np.random.default_rng(0))
        th = self.scenario.thruster
        self._ve = th.isp_s * constants.G0
        self._mdot = th.thrust_n / self._ve

    def waypoint_error(self, arc: _Arc, u: np.ndarray, mass0_kg: float, t_now_s: float,
                       waypoint: _core.MeanElements, draw_seed: tuple[int, ...],
                       nominal: bool = False) -> np.ndarray:
        """(da, a di) [m] after the shadow (``nominal``: the error-free one) flies ``arc`` with
        correction u (module docstring)."""
        sh = self._nominal if nominal else self._shadow
        sh.propagator.reset(self.truth.state(), self.truth.t_s)
        sh.force.mass_kg = self.truth.mass_kg
        sh.burns.clear()
        sh.rng.bit_generator.state = np.random.default_rng(draw_seed).bit_generator.state
        dv = arc.dv_rtn_mps + u[:3]
        start = arc.start_s + float(np.clip(u[3], -self.decision_lead_s,
                                            self.max_timing_shift_s))
        sh.coast_to(max(start, t_now_s, sh.t_s))
        size = float(np.linalg.norm(dv))
        if size > 0.0:
            m1 = mass0_kg * math.exp(-size / self._ve)
            sh.burn((mass0_kg - m1) / self._mdot, dv / size)
        s = sh.state()
        mean = _core.osculating_to_mean(_core.cartesian_to_qns(s))
        d, _ = _core.plan_drift_elements(mean, 6)
        return np.array([d.a - waypoint.a, waypoint.a * (d.i - waypoint.i)])

    def label(self, arc: _Arc, mass0_kg: float, t_now_s: float, base: np.ndarray,
              waypoint: _core.MeanElements, draw_seeds: list[tuple[int, ...]]
              ) -> tuple[np.ndarray, float, float, int]:
        """(r, |mean w| with base, predicted |mean w| with base + r, flights)."""
        c = self.config
        if not draw_seeds:
            raise InputError("residual label: draw_seeds must not be empty")
        base = np.asarray(base, float)
        ws = [self.waypoint_error(arc, base, mass0_kg, t_now_s, waypoint, sd)
              for sd in draw_seeds]
        w0 = ws[0]  # the Jacobian's reference flight
        flights = len(draw_seeds) + 4
        if self._nominal is not None:  # the target is feedback's own error-free outcome
            target = self.waypoint_error(arc, base, mass0_kg, t_now_s, waypoint, draw_seeds[0],
                                         nominal=True)
            ws = [w - target for w in ws]
            flights += 1
        w_mean = np.mean(ws, 0)
        steps = np.array([c.fd_dv_mps] * 3 + [c.fd_shift_s])
        jac = np.zeros((2, 4))
        for j in range(4):
            du = np.zeros(4)
            du[j] = steps[j]
            jac[:, j] = (self.waypoint_error(arc, base + du, mass0_kg, t_now_s, waypoint,
                                             draw_seeds[0]) - w0) / steps[j]
        w_m = 1.0 / c.miss_scale_m**2
        reg = np.diag([1.0 / c.dv_scale_mps**2] * 3 + [1.0 / c.shift_scale_s**2])
        r = np.linalg.solve(w_m * jac.T @ jac + reg, -w_m * jac.T @ w_mean)
        # What the tick can fly: |u_fb + r| capped like the oracle's, the shift clamped.
        total = base + r
        cap = float(np.linalg.norm(arc.dv_rtn_mps)) + c.cap_abs_mps
        size = float(np.linalg.norm(total[:3]))
        if size > cap:
            total[:3] *= cap / size
        total[3] = float(np.clip(total[3], -self.decision_lead_s, self.max_timing_shift_s))
        r = total - base
        return (r, float(np.linalg.norm(w_mean)), float(np.linalg.norm(w_mean + jac @ r)),
                flights)

    def decide(self, inp: _core.DecisionInput) -> _core.Adjustment | None:
        fb = self._feedback.decide(inp)
        adj = fb if self.policy is None else self.policy.decide(inp)
        if inp.trim or not inp.before_arc or inp.arc_index < 0:
            return adj
        t_now = inp.t_ns / _NS
        if abs(t_now - self.truth.t_s) > 1e-6:
            raise RuntimeError(f"residual labeller: truth at {self.truth.t_s} s, decision at "
                               f"{t_now} s (the loop must coast the truth to each event)")
        a = inp.plan.arcs[inp.arc_index]
        arc = _Arc(a.t_start_s + t_now - inp.t_plan_s, np.asarray(a.dv_rtn_mps))
        base = np.array([*np.asarray(fb.dv_correction_rtn_mps), fb.timing_shift_s], float)
        n = len(self.decisions)
        seeds = [(int(self.seed), n, k) for k in range(self.draws)]
        r, w0, w1, flights = self.label(arc, inp.mass_kg, t_now, base, inp.next_waypoint, seeds)
        if not np.all(np.isfinite(r)) or not math.isfinite(w1):
            raise RuntimeError(f"residual labeller: non-finite label at t = {t_now} s")
        self.decisions.append(OracleDecision(
            t_s=t_now, arc_index=inp.arc_index, features=np.asarray(_core.nn_features(inp)),
            label=r, miss_before_m=w0, miss_after_m=w1, flights=flights))
        return adj
