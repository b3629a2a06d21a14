"""The closed-loop mission simulation: truth environment <-> flight-software tick.

The loop (docs/closed-loop.md):

1. The flight software (``flight._core.FlightSoftware``, C++ ``fsw_tick.hpp``) plans the J2
   sequence and starts its EKF from the first GNSS fix.
2. Between the tick's events (decision epochs, arc starts; ``next_event_ns``) the truth model
   coasts through the GNSS fix times in one dense-output sweep (``propagate_through``), the
   receiver adds its noise, and the fixes go to the tick in one batch (``run_fixes``).
3. At an event the truth coasts to it and the tick runs; a thrust command is flown through
   :meth:`ground.truth.TruthModel.burn` (finite) or :meth:`~ground.truth.TruthModel.impulse`
   with the scenario's execution errors. Fixes that fall inside a burn are not delivered (the
   receiver model has no in-burn mode yet); the EKF sees the arc through its commanded thrust.
4. At the window end: the figures of merit against the target slot (:mod:`ground.slot`).

Random streams: one ``SeedSequence(seed)`` spawns independent generators for the thrust
errors, the GNSS noise and the initial fix, so that two controllers run with the same seed see
the same GNSS noise and the same per-arc execution draws (arc k gets draws k).

Controllers: ``open-loop`` and ``feedback`` (C++, corrector.hpp), ``oracle`` (shooting on the
truth model, :mod:`ground.oracle`), the learned ``lstm``/``gru`` (the flight blob in the C++
fixed-point core, nn_corrector.hpp) and ``lstm-float`` (the exported ONNX model in ONNX Runtime,
:mod:`ground.onnx_corrector`); docs/learning.md.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from flight import _core, constants
from flight.ekf import EkfSettings
from flight.errors import InputError
from ground.external_drift import external_drift_rates
from ground.frames import rtn_matrix
from ground.learned import (
    LEARNED_CONTROLLERS,
    is_residual_model,
    make_learned_corrector,
    model_arc_half_angle_rad,
)
from ground.oracle import OracleConfig, OracleCorrector
from ground.planning import config_from_scenario
from ground.scenario import Scenario
from ground.slot import distance_to_orbit, frozen_e_center, slot_propagator
from ground.truth import TruthModel

#: Controllers this loop can fly now.
CONTROLLERS: tuple[str, ...] = ("open-loop", "feedback", "oracle", "lstm", "gru", "lstm-float")
#: Controllers that trim in the reserve at the window's end (the others fly the plan to it).
#: The residual lstm / gru (ground/learned.py) join them by their model. Not the oracle: with
#: the reserve and gated trims it missed by 1.6 km at alpha = 10 deg against 0.65 km without
#: (3 runs each, the same seeds; ground/oracle.py).
TRIMMING_CONTROLLERS: tuple[str, ...] = ("feedback",)
#: Controllers the scenario schema knows but this increment does not build yet.
LATER_CONTROLLERS: tuple[str, ...] = ()

_NS = 1_000_000_000
_NEVER = 2**63 - 1
_TRIM_MANEUVER = 4  #: ThrustCommand.maneuver of a terminal-trim arc (fsw_tick.hpp)
_COAST_MANEUVER = 5  #: ThrustCommand.maneuver of a coast (phase-keeping) burn (fsw_tick.hpp)


@dataclass(frozen=True)
class SimulationSettings:
    """Loop settings beyond the scenario (SI)."""

    series_interval_s: float = 3600.0  #: thinning of the returned time series [s]
    #: Initial EKF 1-sigma of the pointing bias [rad] (1 deg: a design allowance, not the truth)
    #: and of the drag scale factor [-].
    bias_prior_sigma_rad: float = math.radians(1.0)
    drag_prior_sigma: float = 0.5
    #: Tick settings (fsw_tick.hpp FswConfig; defaults there).
    decision_lead_s: float = 10.0
    coast_decision_interval_s: float = 43200.0
    min_replan_window_s: float = 3.0 * 86400.0
    min_replan_interval_s: float = 0.0
    #: Pre-rotate commands by the EKF's pointing-bias estimate (FswConfig::compensate_bias; off
    #: by default since session 12, docs/closed-loop.md "Session 12").
    compensate_bias: bool = False
    replan_threshold_m: float = 500.0  #: feedback: re-plan threshold [m]
    #: Terminal trim (fsw_tick.hpp FswConfig::trim_*; docs/closed-loop.md "Terminal trim"):
    #: the reserve at the window's end, planned without manoeuvres, in which the trimming
    #: controllers close the last errors [s] (0: off), the trim decision spacing [s] and the
    #: margin before the window end after which no trim starts [s].
    trim_reserve_s: float = 86400.0
    trim_interval_s: float = 1500.0
    trim_end_margin_s: float = 600.0
    #: feedback: the latest trim opportunity its least-squares horizon uses [s]
    trim_horizon_s: float = 21600.0
    #: feedback: > 0 replaces the hard horizon by exp(tau / trim_weight_time_s) trim costs [s]
    trim_weight_time_s: float = 21600.0
    #: feedback and re-plans against the second-order target (fsw_tick.hpp
    #: FswConfig::second_order_reference). With the trim reserve it halves the trims at
    #: alpha = 0 and saves ~2 m/s at alpha = 10 deg (docs/closed-loop.md "Terminal trim").
    second_order_reference: bool = True
    #: feedback: re-target the plan-end cross-track error with the closing manoeuvres' arcs
    #: and keep the phase with tangential coast burns (corrector.hpp FeedbackConfig
    #: retarget_raan, coast_phase_keeping; docs/closed-loop.md "dv budget").
    retarget_raan: bool = True
    coast_phase_keeping: bool = True
    #: feedback: spread each re-targeting correction over the rest of its manoeuvre's arcs
    #: (corrector.hpp FeedbackConfig::spread_corrections; docs/closed-loop.md "dv budget").
    spread_corrections: bool = True
    #: feedback: the closing manoeuvres also re-target the plan-end e-vector
    #: (FeedbackConfig::retarget_e)
    retarget_e: bool = True
    #: feedback: model the spacecraft's secular drift from the Sun, the Moon and SRP
    #: (FswConfig::have_external_drift, the ground's fit ground.external_drift; docs/closed-loop.md
    #: "External drift"). On since session 13.
    external_drift: bool = True
    #: The run ends with status "reentry" when the truth's altitude above the equatorial
    #: radius falls below this [m] (100 km: the Karman line, where a CubeSat re-enters).
    altitude_floor_m: float = 100e3
    #: lstm / gru / lstm-float: directory holding lstm/ and gru/ model dirs ("" = shipped).
    model_dir: str = ""
    #: oracle: shooting settings (ground.oracle.OracleConfig; None = its defaults).
    oracle: OracleConfig | None = None

    def validate(self) -> None:
        for name in ("series_interval_s", "coast_decision_interval_s", "replan_threshold_m",
                     "trim_interval_s", "trim_horizon_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise InputError(f"simulation.{name} must be finite and > 0 (got {value!r})")
        for name in ("bias_prior_sigma_rad", "drag_prior_sigma", "decision_lead_s",
                     "min_replan_window_s", "min_replan_interval_s", "trim_reserve_s",
                     "trim_end_margin_s", "altitude_floor_m", "trim_weight_time_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise InputError(f"simulation.{name} must be finite and >= 0 (got {value!r})")


@dataclass
class SimulationResult:
    """Figures of merit of one run (definitions in docs/closed-loop.md)."""

    controller: str
    seed: int
    alpha_deg: float
    miss_distance_m: float  #: |r_sc - r_slot| at the window end
    miss_rtn_m: list[float]  #: the same vector in the slot's RTN frame
    min_distance_to_orbit_m: float  #: min over the window of the distance to the slot's orbit
    min_distance_to_orbit_t_s: float  #: when that minimum occurred
    final_distance_to_orbit_m: float  #: the same distance at the window end
    final_mean_element_errors: dict[str, float]  #: spacecraft - slot, mean elements at the end
    dv_used_mps: float  #: achieved dv in the truth (rocket equation over each arc)
    dv_commanded_mps: float  #: sum of |dv| the tick commanded
    dv_planned_mps: float  #: the initial plan's eq. 8 total
    propellant_kg: float  #: truth mass at the epoch minus at the window end
    final_r_eci_m: list[float]
    final_v_eci_mps: list[float]
    arcs_flown: int
    replans: int
    fsw_counters: dict[str, float]
    wall_s: float
    series: dict[str, list[float]] = field(default_factory=dict)
    #: "ok" (flown to the window end) or "reentry" (below the altitude floor at end_t_s)
    status: str = "ok"
    end_t_s: float = 0.0  #: when the run ended: the window end, or the re-entry time [s]
    propellant_exhausted: bool = False  #: a burn was cut short: the tank ran dry
    #: oracle: one OracleDecision per arc decision (features and label; not in as_dict)
    decisions: list = field(default_factory=list)
    #: where the commanded dv went (:class:`DvBreakdown`; docs/closed-loop.md "dv budget")
    dv_breakdown: dict[str, float] = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {
            "controller": self.controller,
            "seed": self.seed,
            "alpha_deg": self.alpha_deg,
            "miss_distance_m": self.miss_distance_m,
            "miss_rtn_m": self.miss_rtn_m,
            "min_distance_to_orbit_m": self.min_distance_to_orbit_m,
            "min_distance_to_orbit_t_s": self.min_distance_to_orbit_t_s,
            "final_distance_to_orbit_m": self.final_distance_to_orbit_m,
            "final_mean_element_errors": self.final_mean_element_errors,
            "dv_used_mps": self.dv_used_mps,
            "dv_commanded_mps": self.dv_commanded_mps,
            "dv_planned_mps": self.dv_planned_mps,
            "propellant_kg": self.propellant_kg,
            "final_r_eci_m": self.final_r_eci_m,
            "final_v_eci_mps": self.final_v_eci_mps,
            "arcs_flown": self.arcs_flown,
            "replans": self.replans,
            "fsw_counters": self.fsw_counters,
            "wall_s": self.wall_s,
            "series": self.series,
            "status": self.status,
            "end_t_s": self.end_t_s,
            "propellant_exhausted": self.propellant_exhausted,
            "dv_breakdown": self.dv_breakdown,
        }


@dataclass
class DvBreakdown:
    """Where the commanded dv of one run went [m/s] (docs/closed-loop.md "dv budget").

    ``planned + replan_delta - unflown = arcs_nominal``: each re-plan swaps what was left of the
    old plan for the new plan's total; ``arcs_nominal + corrections_net = arcs_commanded``; and
    ``arcs_commanded + coast_burns + trims = dv_commanded_mps`` of the result.
    """

    planned: float = 0.0  #: the first plan's total
    replan_delta: float = 0.0  #: sum over re-plans of (new plan total - old plan's remainder)
    replans: int = 0
    arcs_nominal: float = 0.0  #: sum |plan dv| of the planned arcs flown (plan at that time)
    arcs_commanded: float = 0.0  #: sum |plan dv + correction| of the planned arcs flown
    corrections_net: float = 0.0  #: arcs_commanded - arcs_nominal
    corrections_abs: float = 0.0  #: sum |correction| over the planned arcs
    trims: float = 0.0  #: sum |trim dv| commanded in the reserve
    n_trims: int = 0
    coast_burns: float = 0.0  #: sum |dv| of the coast (phase-keeping) burns
    n_coast_burns: int = 0
    unflown: float = 0.0  #: planned arcs of the last plan left unflown at the window end
    _remaining: float = 0.0  #: the current plan's dv not yet flown (bookkeeping)
    #: False when the flight software does not show its current plan (the HIL proxy): then
    #: replan_delta and unflown cannot be known and are left out of as_dict
    _plan_visible: bool = True

    def remaining_of(self, fsw: Any) -> float:
        self._plan_visible = hasattr(fsw, "plan") and hasattr(fsw, "next_arc")
        if not self._plan_visible:
            return 0.0
        return float(sum(np.linalg.norm(np.asarray(a.dv_rtn_mps))
                         for a in fsw.plan.arcs[int(fsw.next_arc):]))

    def after_tick(self, fsw: Any, cmd: Any) -> None:
        """Account one event tick (its command, and a re-plan it made)."""
        replans = int(fsw.counters.replans)
        if replans != self.replans:
            if self._plan_visible:
                self.replan_delta += float(fsw.plan.total_dv_mps) - self._remaining
            self.replans = replans
        if cmd.fire:
            dv = np.asarray(cmd.dv_rtn_mps)
            corr = np.asarray(cmd.dv_correction_rtn_mps)
            if int(cmd.maneuver) == _TRIM_MANEUVER:
                self.trims += float(np.linalg.norm(dv))
                self.n_trims += 1
            elif int(cmd.maneuver) == _COAST_MANEUVER:
                self.coast_burns += float(np.linalg.norm(dv))
                self.n_coast_burns += 1
            else:
                self.arcs_nominal += float(np.linalg.norm(dv - corr))
                self.arcs_commanded += float(np.linalg.norm(dv))
                self.corrections_abs += float(np.linalg.norm(corr))
        self._remaining = self.remaining_of(fsw)

    def as_dict(self) -> dict[str, float]:
        self.corrections_net = self.arcs_commanded - self.arcs_nominal
        hidden = () if self._plan_visible else ("replan_delta", "unflown")
        return {k: v for k, v in self.__dict__.items()
                if not k.startswith("_") and k not in hidden}


def with_alpha(scenario: Scenario, alpha_deg: float | None) -> Scenario:
    """The scenario with its pointing sigma replaced (None: unchanged). Negative/NaN refused."""
    if alpha_deg is None:
        return scenario
    if not isinstance(alpha_deg, int | float) or not math.isfinite(alpha_deg) \
            or not 0.0 <= alpha_deg <= 90.0:
        raise InputError(f"alpha must be a finite pointing sigma in [0, 90] deg "
                         f"(got {alpha_deg!r})")
    return replace(scenario, errors=replace(scenario.errors,
                                            pointing_sigma_rad=math.radians(alpha_deg)))


def make_corrector(name: str, settings: SimulationSettings, truth: TruthModel | None = None,
                   scenario: Scenario | None = None) -> _core.Corrector:
    """The corrector ``name``; the oracle needs the run's truth model and scenario."""
    if name == "oracle":
        if truth is None or scenario is None:
            raise InputError("controller 'oracle' needs the run's truth model and scenario")
        return OracleCorrector(scenario, truth, settings.oracle or OracleConfig(),
                               decision_lead_s=settings.decision_lead_s)
    if name in LEARNED_CONTROLLERS:
        return make_learned_corrector(name, settings.model_dir, feedback_config(settings))
    if name == "open-loop":
        return _core.OpenLoopCorrector()
    if name == "feedback":
        return _core.FeedbackCorrector(feedback_config(settings))
    if name in LATER_CONTROLLERS:
        raise InputError(f"controller {name!r} is not built yet (this increment flies "
                         f"{' and '.join(CONTROLLERS)})")
    raise InputError(f"controller must be one of {', '.join(CONTROLLERS)} (got {name!r})")


def feedback_config(settings: SimulationSettings) -> _core.FeedbackConfig:
    """The ``feedback`` corrector's settings (also the residual lstm / gru's and the oracle's
    trims)."""
    cfg = _core.FeedbackConfig()
    cfg.replan_threshold_m = settings.replan_threshold_m
    cfg.trim_horizon_s = settings.trim_horizon_s
    cfg.trim_weight_time_s = settings.trim_weight_time_s
    cfg.retarget_raan = settings.retarget_raan
    cfg.coast_phase_keeping = settings.coast_phase_keeping
    cfg.spread_corrections = settings.spread_corrections
    cfg.retarget_e = settings.retarget_e
    return cfg


def flies_as_feedback(controller: str, settings: SimulationSettings) -> bool:
    """True when the tick must be configured as for ``feedback`` (bias compensation, trim
    reserve): feedback itself and the residual learned correctors built on it."""
    return controller == "feedback" or (controller in LEARNED_CONTROLLERS
                                        and is_residual_model(controller, settings.model_dir))


def fsw_config(scenario: Scenario, settings: SimulationSettings,
                controller: str) -> _core.FswConfig:
    sc, gn = scenario.spacecraft, scenario.gnss
    ekf = EkfSettings(ballistic_m2kg=sc.cd * sc.area_m2 / sc.mass_kg,
                      sigma_pos_m=max(gn.pos_sigma_m, 1e-3),
                      sigma_vel_mps=max(gn.vel_sigma_mps, 1e-6))
    cfg = _core.FswConfig()
    cfg.ekf = ekf.to_core()
    cfg.planner = config_from_scenario(scenario).to_core()
    if controller in LEARNED_CONTROLLERS:  # the arcs of its training episodes (ground/learned.py)
        cfg.planner.arc_half_angle_rad = model_arc_half_angle_rad(controller, settings.model_dir)
    cfg.decision_lead_s = settings.decision_lead_s
    cfg.coast_decision_interval_s = settings.coast_decision_interval_s
    cfg.min_replan_window_s = settings.min_replan_window_s
    cfg.min_replan_interval_s = settings.min_replan_interval_s
    # open-loop flies the plan as is; the bias feedback is part of the feedback controller.
    as_feedback = flies_as_feedback(controller, settings)
    cfg.compensate_bias = settings.compensate_bias and as_feedback
    cfg.dry_mass_kg = sc.dry_mass_kg
    # The thruster's execution accuracy is a spec the flight software knows (the paper's
    # alpha): it widens the EKF's velocity covariance at each arc's end. 1 deg at least.
    er = scenario.errors
    cfg.arc_execution_sigma_rad = max(math.hypot(er.pointing_sigma_rad, er.misalignment_rad,
                                                 er.magnitude_sigma), math.radians(1.0))
    if (controller in TRIMMING_CONTROLLERS or as_feedback) and settings.trim_reserve_s > 0.0:
        if not settings.trim_reserve_s < scenario.window_s:
            raise InputError(f"simulation.trim_reserve_s must be shorter than the window "
                             f"({scenario.window_s} s; got {settings.trim_reserve_s})")
        cfg.trim_reserve_s = settings.trim_reserve_s
        cfg.trim_interval_s = settings.trim_interval_s
        cfg.trim_end_margin_s = settings.trim_end_margin_s
        cfg.second_order_reference = settings.second_order_reference
        # The target's e-vector model: the ground's fit of the slot's libration centre.
        cfg.have_target_e_center = True
        cfg.target_e_center_ex, cfg.target_e_center_ey = frozen_e_center(scenario)
        if settings.external_drift:
            cfg.have_external_drift = True
            cfg.external_rates = external_drift_rates(scenario).to_core()
    return cfg


def first_below_floor(states: np.ndarray, floor_m: float) -> int | None:
    """Index of the first state (N, >= 3) whose altitude above the equatorial radius is below
    floor_m, or None."""
    low = np.flatnonzero(np.linalg.norm(states[:, :3], axis=1) - constants.R_EARTH < floor_m)
    return int(low[0]) if low.size else None


def _mean_of(r: np.ndarray, v: np.ndarray) -> _core.MeanElements:
    return _core.osculating_to_mean(_core.cartesian_to_qns(_core.CartesianState(r, v)))


def final_element_errors(r: np.ndarray, v: np.ndarray, r_slot: np.ndarray,
                         v_slot: np.ndarray) -> dict[str, float]:
    """Spacecraft minus slot: drift-consistent mean a, mean e-vector, i, RAAN, u (wrapped)."""
    m_sc, m_sl = _mean_of(r, v), _mean_of(r_slot, v_slot)
    d_sc, _ = _core.plan_drift_elements(m_sc, 6)
    d_sl, _ = _core.plan_drift_elements(m_sl, 6)
    return {
        "a_m": d_sc.a - d_sl.a,
        "a_first_order_m": m_sc.a - m_sl.a,
        "ex": m_sc.ex - m_sl.ex,
        "ey": m_sc.ey - m_sl.ey,
        "i_rad": m_sc.i - m_sl.i,
        "raan_rad": _core.wrap_pi(m_sc.raan - m_sl.raan),
        "u_rad": _core.wrap_pi(m_sc.u - m_sl.u),
    }


def element_sample(x_sc: np.ndarray, x_slot: np.ndarray) -> dict[str, float]:
    """One sample of the element histories (``series``): the spacecraft's first-order mean a and
    i, and its mean-element errors to the slot (as :func:`final_element_errors`, keys
    ``err_*``). x_sc, x_slot: ECI (r, v) [m, m/s]."""
    m_sc = _mean_of(x_sc[:3], x_sc[3:])
    out = {"mean_a_m": m_sc.a, "mean_i_rad": m_sc.i}
    errors = final_element_errors(x_sc[:3], x_sc[3:], x_slot[:3], x_slot[3:])
    out.update({f"err_{k}": v for k, v in errors.items()})
    return out


def simulate(scenario: Scenario, controller: str, seed: int | None = None,
             alpha_deg: float | None = None, settings: SimulationSettings | None = None,
             on_progress: Callable[[float], None] | None = None,
             fsw_factory: Callable[[_core.FswConfig, _core.Corrector], Any] | None = None,
             corrector_factory: Callable[[TruthModel, Scenario], _core.Corrector] | None = None,
             ) -> SimulationResult:
    """Fly one mission; ``on_progress`` gets the simulated fraction of the window (0..1).

    ``corrector_factory(truth, scenario)`` replaces the corrector ``controller`` names (the
    tick is still configured for ``controller``): the dataset's labelling corrector
    (ground/residual_labels.py) flies feedback this way.

    ``fsw_factory(config, corrector)`` builds the flight software the loop drives (default
    ``_core.FlightSoftware``). The HIL run passes one that returns a proxy with the same methods
    talking to the ``cubecorr-fsw`` process over the packet link (ground/hil/proxy.py).
    """
    settings = settings or SimulationSettings()
    settings.validate()
    sc = with_alpha(scenario, alpha_deg)
    sc.require_thrust()
    seed = sc.seed if seed is None else int(seed)
    if seed < 0:
        raise InputError(f"seed must be >= 0 (got {seed})")
    if controller not in CONTROLLERS:
        make_corrector(controller, settings)  # raises the one-line error
    wall0 = time.perf_counter()

    rng_thrust, rng_gnss, rng_init = (np.random.default_rng(s)
                                      for s in np.random.SeedSequence(seed).spawn(3))
    truth = TruthModel(sc, rng_thrust)
    corrector = (corrector_factory(truth, sc) if corrector_factory is not None
                 else make_corrector(controller, settings, truth=truth, scenario=sc))
    slot = slot_propagator(sc)
    gn = sc.gnss
    window_s = sc.window_s
    window_end_ns = round(window_s * _NS)

    # The first fix seeds the EKF.
    s0 = truth.state()
    r0, v0 = np.asarray(s0.r_eci), np.asarray(s0.v_eci)
    noise0 = rng_init.standard_normal(6)
    x0 = np.zeros(9)
    x0[:3] = r0 + gn.pos_sigma_m * noise0[:3]
    x0[3:6] = v0 + gn.vel_sigma_mps * noise0[3:]
    x0[8] = 1.0
    sig_r, sig_v = max(gn.pos_sigma_m, 1e-3), max(gn.vel_sigma_mps, 1e-6)
    p0 = np.diag([sig_r**2] * 3 + [sig_v**2] * 3 + [settings.bias_prior_sigma_rad**2] * 2
                 + [settings.drag_prior_sigma**2])
    fsw = (fsw_factory or _core.FlightSoftware)(fsw_config(sc, settings, controller), corrector)
    fsw.start(_core.PlanRequest(sc.initial.elements, sc.target.elements, window_s), x0, p0, 0)
    dv_planned = float(fsw.initial_plan.total_dv_mps)
    mass0 = truth.mass_kg
    budget = DvBreakdown(planned=dv_planned)
    budget._remaining = budget.remaining_of(fsw)

    # Fix times (the receiver's grid after t = 0) and all their noise, drawn once.
    n_fix = math.floor(window_s / gn.interval_s + 1e-9)
    fix_ns = np.rint(np.arange(1, n_fix + 1) * gn.interval_s * _NS).astype(np.int64)
    fix_ns = fix_ns[fix_ns < window_end_ns]  # the window end itself is an event
    noise = rng_gnss.standard_normal((fix_ns.size, 6))
    noise[:, :3] *= gn.pos_sigma_m
    noise[:, 3:] *= gn.vel_sigma_mps
    next_sample_s = settings.series_interval_s

    series: dict[str, list[float]] = {k: [] for k in (
        "t_s", "dist_to_slot_m", "dist_to_orbit_m", "est_pos_err_m", "est_vel_err_mps",
        "bias1_rad", "bias2_rad", "mass_kg", "predicted_miss_m")}
    min_orbit = (math.inf, 0.0)
    i = 0
    arcs = 0
    reentry: tuple[float, np.ndarray, np.ndarray] | None = None  # (t, truth rv, slot rv)

    def sweep(j_end: int) -> None:
        """Truth and slot through fixes i..j_end-1, noise added, ticked in sub-batches that end
        at series samples."""
        nonlocal i, min_orbit, reentry
        nonlocal next_sample_s
        while i < j_end and reentry is None:
            # Batches end at the first fix at or after the next sample time.
            nxt = max(int(np.searchsorted(fix_ns, round(next_sample_s * _NS), side="left")) + 1,
                      i + 1)
            j = min(j_end, nxt)
            t_s = fix_ns[i:j] / _NS
            states = np.asarray(truth.propagator.propagate_through(t_s))
            slots = np.asarray(slot.propagate_through(t_s))
            low = first_below_floor(states, settings.altitude_floor_m)
            if low is not None:  # the run ends there (status "reentry")
                reentry = (float(t_s[low]), states[low].copy(), slots[low].copy())
                return
            d_orb = distance_to_orbit(states[:, :3], slots)
            k = int(np.argmin(d_orb))
            if d_orb[k] < min_orbit[0]:
                min_orbit = (float(d_orb[k]), float(t_s[k]))
            done = fsw.run_fixes(fix_ns[i:j], states + noise[i:j])
            if done != j - i:
                raise RuntimeError(f"run_fixes stopped at {done} of {j - i}: event inside "
                                   "a fix batch (loop bug)")
            if j == nxt:
                while next_sample_s <= t_s[-1]:
                    next_sample_s += settings.series_interval_s
                est = np.asarray(fsw.ekf.state)
                series["t_s"].append(float(t_s[-1]))
                series["dist_to_slot_m"].append(float(np.linalg.norm(states[-1, :3]
                                                                    - slots[-1, :3])))
                series["dist_to_orbit_m"].append(float(d_orb[-1]))
                series["est_pos_err_m"].append(float(np.linalg.norm(est[:3] - states[-1, :3])))
                series["est_vel_err_mps"].append(float(np.linalg.norm(est[3:6]
                                                                     - states[-1, 3:])))
                series["bias1_rad"].append(float(est[6]))
                series["bias2_rad"].append(float(est[7]))
                series["mass_kg"].append(float(truth.mass_kg))
                series["predicted_miss_m"].append(float(fsw.counters.last_predicted_miss_m))
                for key, value in element_sample(states[-1], slots[-1]).items():
                    series.setdefault(key, []).append(float(value))
                if on_progress is not None:
                    on_progress(float(t_s[-1]) / window_s)
            i = j

    while True:
        ev = int(fsw.next_event_ns())
        ev_capped = min(ev, window_end_ns)
        j_end = int(np.searchsorted(fix_ns, ev_capped, side="left"))  # fixes strictly before
        sweep(j_end)
        if ev >= window_end_ns or ev == _NEVER or reentry is not None:
            break
        t_ev = ev / _NS
        truth.coast_to(t_ev)
        slot.propagate_to(t_ev)
        fix_now = i < fix_ns.size and fix_ns[i] == ev
        if fix_now:
            s = truth.state()
            z = np.concatenate([np.asarray(s.r_eci), np.asarray(s.v_eci)]) + noise[i]
            cmd = fsw.tick(ev, z[:3], z[3:])
            i += 1
        else:
            cmd = fsw.tick(ev)
        if corrector.python_error:
            raise RuntimeError(f"corrector {controller!r} failed: {corrector.python_error}")
        budget.after_tick(fsw, cmd)
        if cmd.fire:
            arcs += 1
            if cmd.impulsive:
                truth.impulse(float(np.linalg.norm(cmd.dv_rtn_mps)) * np.asarray(cmd.dir_rtn))
            else:
                truth.burn(cmd.duration_s, np.asarray(cmd.dir_rtn))
            # Fixes inside the burn are not delivered.
            t_after_ns = math.ceil(truth.t_s * _NS)
            i = max(i, int(np.searchsorted(fix_ns, t_after_ns, side="left")))
            slot.propagate_to(truth.t_s)

    # Serve the remaining fixes up to the window end, then the end itself.
    sweep(fix_ns.size)
    if reentry is None:
        truth.coast_to(window_s)
        slot.propagate_to(window_s)
        if fsw.ekf.time_ns < window_end_ns:
            fsw.tick(window_end_ns)
        s_end, q_end = truth.state(), slot.state()
        r, v = np.asarray(s_end.r_eci), np.asarray(s_end.v_eci)
        rs, vs = np.asarray(q_end.r_eci), np.asarray(q_end.v_eci)
        status, end_t = "ok", window_s
    else:
        end_t, x_end, x_slot = reentry
        r, v, rs, vs = x_end[:3], x_end[3:], x_slot[:3], x_slot[3:]
        status = "reentry"
    miss_vec = r - rs
    d_final = float(distance_to_orbit(r[None, :], np.concatenate([rs, vs])[None, :])[0])
    if d_final < min_orbit[0]:
        min_orbit = (d_final, end_t)
    isp_g0 = sc.thruster.isp_s * constants.G0
    dv_used = float(sum(isp_g0 * math.log(b.mass_start_kg / b.mass_end_kg)
                        for b in truth.burns if b.mass_end_kg > 0.0))
    counters = fsw.counters
    budget.unflown = budget.remaining_of(fsw)
    if on_progress is not None:
        on_progress(1.0)
    return SimulationResult(
        controller=controller,
        seed=seed,
        alpha_deg=math.degrees(sc.errors.pointing_sigma_rad),
        miss_distance_m=float(np.linalg.norm(miss_vec)),
        miss_rtn_m=[float(x) for x in rtn_matrix(rs, vs).T @ miss_vec],
        min_distance_to_orbit_m=min_orbit[0],
        min_distance_to_orbit_t_s=min_orbit[1],
        final_distance_to_orbit_m=d_final,
        final_mean_element_errors=final_element_errors(r, v, rs, vs),
        dv_used_mps=dv_used,
        dv_commanded_mps=float(counters.dv_commanded_mps),
        dv_planned_mps=dv_planned,
        propellant_kg=float(mass0 - truth.mass_kg),
        final_r_eci_m=[float(x) for x in r],
        final_v_eci_mps=[float(x) for x in v],
        arcs_flown=arcs,
        replans=int(counters.replans),
        fsw_counters=dict(counters.as_dict()),
        wall_s=time.perf_counter() - wall0,
        series=series,
        status=status,
        end_t_s=end_t,
        propellant_exhausted=truth.propellant_exhausted,
        decisions=list(getattr(corrector, "decisions", [])),
        dv_breakdown=budget.as_dict(),
    )
