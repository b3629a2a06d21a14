"""The ``oracle`` corrector: shooting on the truth model with the disturbances known.

Ground only and expensive; the upper bound of the correctors and the source of the learning
labels (docs/learning.md). It sees what no onboard corrector can: the true state, the truth
force model (drag, SRP, third bodies as the truth flies them) and the execution errors.

At every decision before an arc (coast decisions: no change) it finds the correction of that
arc -- a dv correction in RTN and a timing shift, ``u = (dv_r, dv_t, dv_n, shift)`` -- that
minimises the end-of-window miss to the target slot when the rest of the plan is flown as
planned from the true state:

- a *shadow* copy of the truth (same force model, the true state and mass now) flies the
  arc with ``u`` applied, then every later arc of the plan as the tick would command it
  (direction = planned dv, duration from the onboard mass by the rocket equation), and
  coasts to the window end; ``m(u) = r_end - r_slot_end`` (3 components);
- ``know_future_execution`` (the default, the clairvoyant upper bound): the shadow flies every
  arc with the execution errors the truth will draw (its generator state copied), so the
  correction pre-compensates them; otherwise the shadow flies without the random part (the
  fixed misalignment kept) and the correction cancels what has already happened;
- Gauss-Newton on the regularised cost
  ``J(u) = |m|^2 / miss_scale^2 + |dv|^2 / dv_scale^2 + (shift / shift_scale)^2`` with a
  forward-difference Jacobian of ``m`` (4 shadow flights), ``newton_steps`` steps reusing that
  Jacobian (one shadow flight each; a step that does not lower J is not taken). The
  regularisation keeps late arcs, whose leverage on the miss is small, from burning metres per
  second for a few hundred metres.

The last ``last_arcs`` (4) arcs get a lighter dv weight (``dv_scale_last_mps``, 1 m/s): with
the one weight the regularised cost stopped late arcs short of a large error
(docs/learning.md). A variant that trimmed in feedback's reserve instead (each trim fired only
when the shadow said it lowered the true miss) was measured worse and removed: 1.6 km / 6.1 km
mean miss at alpha = 10 / 20 deg (3 runs, seeds 1000-1002), the plain oracle 0.65 km at 10 deg.

Cost: (5 + newton_steps) shadow flights over the remaining window per arc decision, about
8 x 23 flights of half a window on average per 30-day mission (measured in docs/learning.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from flight import _core, constants
from flight.errors import InputError
from ground.scenario import Scenario
from ground.slot import slot_propagator
from ground.truth import TruthModel

_NS = 1_000_000_000


@dataclass(frozen=True)
class OracleConfig:
    """Shooting settings (SI)."""

    know_future_execution: bool = True  #: shadow flies the truth's future execution draws
    newton_steps: int = 2  #: Gauss-Newton steps on one Jacobian
    fd_dv_mps: float = 1e-3  #: forward-difference step of the dv controls [m/s]
    fd_shift_s: float = 5.0  #: forward-difference step of the timing shift [s]
    miss_scale_m: float = 100.0  #: miss that costs as much as ...
    dv_scale_mps: float = 0.2  #: ... this much dv correction, and ...
    #: the dv scale of the last ``last_arcs`` arcs of the plan [m/s]: a 5x lighter dv weight
    #: (25x in the cost) lets late arcs, whose leverage on the miss is small, close a large
    #: error (alpha = 20 deg, default TOML scenario, seeds 1000-1002: 0.0 m each; docs/learning.md)
    dv_scale_last_mps: float = 1.0
    last_arcs: int = 4
    shift_scale_s: float = 300.0  #: ... this much timing shift
    cap_abs_mps: float = 0.5  #: largest |correction| = |dv_arc| + cap_abs_mps

    def validate(self) -> None:
        if not (isinstance(self.newton_steps, int) and 0 <= self.newton_steps <= 5):
            raise InputError(f"oracle.newton_steps must be an integer in 0..5 "
                             f"(got {self.newton_steps!r})")
        if not (isinstance(self.last_arcs, int) and 0 <= self.last_arcs <= 1000):
            raise InputError(f"oracle.last_arcs must be an integer in 0..1000 "
                             f"(got {self.last_arcs!r})")
        for name in ("fd_dv_mps", "fd_shift_s", "miss_scale_m", "dv_scale_mps",
                     "dv_scale_last_mps",
                     "shift_scale_s", "cap_abs_mps"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise InputError(f"oracle.{name} must be finite and > 0 (got {v!r})")


@dataclass
class OracleDecision:
    """One decision: the features the tick offered and the oracle's label."""

    t_s: float
    arc_index: int
    features: np.ndarray  #: nn_features(DecisionInput), (27,)
    label: np.ndarray  #: dv_r, dv_t, dv_n [m/s], timing shift [s]
    miss_before_m: float  #: shadow miss with no correction
    miss_after_m: float  #: shadow miss with the label applied
    flights: int  #: shadow flights spent


def _slot_frame(r: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rows: the slot's radial, transverse and normal unit vectors."""
    rh = r / np.linalg.norm(r)
    nh = np.cross(r, v)
    nh /= np.linalg.norm(nh)
    return np.stack([rh, np.cross(nh, rh), nh])


def _curvilinear_miss(r: np.ndarray, r_slot: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """Miss in the slot's curvilinear frame [m]: radius difference, along-track arc length
    |r_slot| x (in-plane angle), cross-track height. Unlike the Cartesian difference it stays
    linear in the phase error beyond a fraction of a radian, so Gauss-Newton converges from
    thousands of km along-track."""
    x, y, z = frame @ r
    rs = float(np.linalg.norm(r_slot))
    return np.array([math.hypot(x, y) - rs, rs * math.atan2(y, x), z])


@dataclass
class _Arc:
    start_s: float
    dv_rtn_mps: np.ndarray


@dataclass
class OracleCorrector(_core.Corrector):
    """``oracle``: shooting on a shadow of the truth (see the module docstring)."""

    scenario: Scenario
    truth: TruthModel
    config: OracleConfig = field(default_factory=OracleConfig)
    decision_lead_s: float = 10.0  #: the tick's clamp of the timing shift, low side [s]
    max_timing_shift_s: float = 300.0  #: and high side [s]
    decisions: list[OracleDecision] = field(default_factory=list)

    def __post_init__(self) -> None:
        _core.Corrector.__init__(self, "oracle")
        self.config.validate()
        sc = self.scenario
        if not self.config.know_future_execution:
            sc = replace(sc, errors=replace(sc.errors, pointing_sigma_rad=0.0,
                                            magnitude_sigma=0.0))
        self._shadow = TruthModel(sc, np.random.default_rng(0))
        slot = slot_propagator(self.scenario)
        slot.propagate_to(self.scenario.window_s)
        q = slot.state()
        self._r_slot_end = np.asarray(q.r_eci)
        self._frame = _slot_frame(self._r_slot_end, np.asarray(q.v_eci))
        th = self.scenario.thruster
        self._ve = th.isp_s * constants.G0
        self._mdot = th.thrust_n / self._ve

    # --- the shadow flight -------------------------------------------------------------------
    def _fly(self, arcs: list[_Arc], u: np.ndarray, mass0_kg: float, t_now_s: float
             ) -> np.ndarray:
        """End-of-window miss vector [m] with correction u on arcs[0], the rest as planned."""
        sh = self._shadow
        sh.propagator.reset(self.truth.state(), self.truth.t_s)
        sh.force.mass_kg = self.truth.mass_kg
        sh.burns.clear()
        if self.config.know_future_execution:
            sh.rng.bit_generator.state = self.truth.rng.bit_generator.state
        m_onboard = mass0_kg
        for k, arc in enumerate(arcs):
            dv = arc.dv_rtn_mps + (u[:3] if k == 0 else 0.0)
            start = arc.start_s
            if k == 0:
                start += float(np.clip(u[3], -self.decision_lead_s, self.max_timing_shift_s))
            start = max(start, t_now_s, sh.t_s)
            size = float(np.linalg.norm(dv))
            if not size > 0.0:
                continue
            sh.coast_to(start)
            m1 = m_onboard * math.exp(-size / self._ve)
            sh.burn((m_onboard - m1) / self._mdot, dv / size)
            m_onboard = m1
        sh.coast_to(self.scenario.window_s)
        return _curvilinear_miss(np.asarray(sh.state().r_eci), self._r_slot_end, self._frame)

    def _cost(self, m: np.ndarray, u: np.ndarray, dv_scale: float) -> float:
        c = self.config
        return float(m @ m / c.miss_scale_m**2 + u[:3] @ u[:3] / dv_scale**2
                     + (u[3] / c.shift_scale_s)**2)

    def _cap(self, u: np.ndarray, arc_dv: np.ndarray) -> np.ndarray:
        cap = float(np.linalg.norm(arc_dv)) + self.config.cap_abs_mps
        size = float(np.linalg.norm(u[:3]))
        out = u.copy()
        if size > cap:
            out[:3] *= cap / size
        out[3] = float(np.clip(out[3], -self.decision_lead_s, self.max_timing_shift_s))
        return out

    def solve(self, arcs: list[_Arc], mass0_kg: float, t_now_s: float
              ) -> tuple[np.ndarray, float, float, int]:
        """(u, miss before, miss after, flights) for the next arc arcs[0]."""
        c = self.config
        u0 = np.zeros(4)
        m0 = self._fly(arcs, u0, mass0_kg, t_now_s)
        steps = np.array([c.fd_dv_mps] * 3 + [c.fd_shift_s])
        jac = np.zeros((3, 4))
        for j in range(4):
            du = np.zeros(4)
            du[j] = steps[j]
            jac[:, j] = (self._fly(arcs, du, mass0_kg, t_now_s) - m0) / steps[j]
        flights = 5
        # Normal equations of the regularised cost in scaled variables.
        w_m = 1.0 / c.miss_scale_m**2
        dv_scale = c.dv_scale_last_mps if len(arcs) <= c.last_arcs else c.dv_scale_mps
        reg = np.diag([1.0 / dv_scale**2] * 3 + [1.0 / c.shift_scale_s**2])
        lhs = w_m * jac.T @ jac + reg
        u, m, cost = u0, m0, self._cost(m0, u0, dv_scale)
        for _ in range(c.newton_steps):
            rhs = -(w_m * jac.T @ m + reg @ u)
            trial = self._cap(u + np.linalg.solve(lhs, rhs), arcs[0].dv_rtn_mps)
            m_trial = self._fly(arcs, trial, mass0_kg, t_now_s)
            flights += 1
            c_trial = self._cost(m_trial, trial, dv_scale)
            if not c_trial < cost:  # one halved step, then stop
                trial = self._cap(0.5 * (u + trial), arcs[0].dv_rtn_mps)
                m_trial = self._fly(arcs, trial, mass0_kg, t_now_s)
                flights += 1
                c_trial = self._cost(m_trial, trial, dv_scale)
                if not c_trial < cost:
                    break
            u, m, cost = trial, m_trial, c_trial
        return u, float(np.linalg.norm(m0)), float(np.linalg.norm(m)), flights

    # --- the Corrector interface -------------------------------------------------------------
    def decide(self, inp: _core.DecisionInput) -> _core.Adjustment | None:
        if not inp.before_arc or inp.arc_index < 0:
            return None
        t_now = inp.t_ns / _NS
        if abs(t_now - self.truth.t_s) > 1e-6:
            raise RuntimeError(f"oracle: truth at {self.truth.t_s} s, decision at {t_now} s "
                               "(the loop must coast the truth to each event)")
        offset_s = t_now - inp.t_plan_s
        plan_arcs = inp.plan.arcs
        arcs = [_Arc(a.t_start_s + offset_s, np.asarray(a.dv_rtn_mps))
                for a in plan_arcs[inp.arc_index:]]
        u, miss0, miss1, flights = self.solve(arcs, inp.mass_kg, t_now)
        self.decisions.append(OracleDecision(
            t_s=t_now, arc_index=inp.arc_index, features=np.asarray(_core.nn_features(inp)),
            label=u.copy(), miss_before_m=miss0, miss_after_m=miss1, flights=flights))
        adj = _core.Adjustment()
        adj.dv_correction_rtn_mps = u[:3]
        adj.timing_shift_s = float(u[3])
        adj.predicted_miss_m = miss1
        return adj
