"""J2-optimised manoeuvre planner and direct baseline (C++: ``cubecorr/planner.hpp``).

The paper's high-level control layer (section 3.2, eqs. 4-8 corrected as in
``shared/paper/ERRATA.md``): a transfer orbit ``(a_t, i_t)`` whose differential J2 drift closes
the RAAN and argument-of-latitude gaps to the target slot within the window, flown as four
manoeuvres (M1 ``a0 -> a_t``, M2 ``i0 -> i_t`` at the nodes, coast, M3 ``a_t -> a_f``,
M4 ``i_t -> i_f``), each as finite thrust arcs (or impulses). Where it is cheaper (short windows,
and by a few % longer ones), the hybrid sequence centres M2 and M4 off the nodes so that they
also close part of the RAAN gap (``PlannerConfig.plane_change``). Method and figures:
``docs/planner.md``.

Waypoint and transfer semi-major axes are the planner's *drift-consistent* mean ``a``: the mean
``a`` whose orbit-averaged J2 energy equals the exact zonal energy of the osculating state
(:func:`drift_elements`). SI units throughout. Bad or infeasible input raises
:class:`flight.errors.InputError` naming the cause (and the shortest feasible window where one
exists).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from flight import _core
from flight.elements import MeanElements
from flight.errors import InputError

PLAN_MANEUVERS: int = _core.PLAN_MANEUVERS
PLAN_MAX_ARCS_PER_MANEUVER: int = _core.PLAN_MAX_ARCS_PER_MANEUVER
PLAN_MAX_ARCS: int = _core.PLAN_MAX_ARCS
PLAN_MAX_NEWTON_ITER: int = _core.PLAN_MAX_NEWTON_ITER
PLAN_CLOSURE_TOL: float = _core.PLAN_CLOSURE_TOL

#: Manoeuvre labels in plan order (M1..M4).
MANEUVER_NAMES: tuple[str, ...] = ("a0->a_t", "i0->i_t", "a_t->a_f", "i_t->i_f")

_MODES = {"finite": _core.ThrustMode.finite, "impulsive": _core.ThrustMode.impulsive}
#: ``cheapest``: the paper's node sequence or the hybrid (M2/M4 off the nodes, taking a share
#: of the RAAN gap), whichever the closed form finds cheaper; ``nodes``: the paper's only.
_PLANE_CHANGES = {"cheapest": _core.PlaneChange.cheapest, "nodes": _core.PlaneChange.nodes}
_AXES = {_core.ArcAxis.transverse: "transverse", _core.ArcAxis.normal: "normal",
         _core.ArcAxis.oblique: "oblique"}


#: The widest arc half-width the planner allows [deg] (PlannerConfig.max_arc_half_angle_rad,
#: 15 deg), rounded so that the literal 15 compares equal: the scenario's and export.json's
#: arc_half_angle_deg are bounded by it.
MAX_ARC_HALF_ANGLE_DEG = round(math.degrees(_core.PlannerConfig().max_arc_half_angle_rad), 9)


@dataclass(frozen=True)
class PlannerConfig:
    """Spacecraft, thruster and planning limits (SI). Mirrors ``cubecorr::PlannerConfig``."""

    mass_kg: float
    thrust_n: float
    isp_s: float
    mode: str = "finite"
    min_perigee_altitude_m: float = 300.0e3
    max_arc_half_angle_rad: float = _core.PlannerConfig().max_arc_half_angle_rad
    #: Half-width the arcs are split to, widened up to max_arc_half_angle_rad only where a
    #: manoeuvre would otherwise need more than the flight core's arc limit per manoeuvre.
    arc_half_angle_rad: float = _core.PlannerConfig().arc_half_angle_rad
    start_delay_s: float = 0.0
    end_margin_s: float = 60.0
    min_arc_gap_s: float = 30.0
    energy_degree: int = 6
    plane_change: str = "cheapest"
    #: Fly M1 inside M2's arcs and M3 inside M4's (oblique arcs; finite mode only).
    oblique_arcs: bool = False

    def __post_init__(self) -> None:
        if self.mode not in _MODES:
            raise InputError(f"thruster mode must be one of {', '.join(_MODES)} "
                             f"(got {self.mode!r})")
        if self.plane_change not in _PLANE_CHANGES:
            raise InputError(f"plane_change must be one of {', '.join(_PLANE_CHANGES)} "
                             f"(got {self.plane_change!r})")
        if not isinstance(self.oblique_arcs, bool):
            raise InputError(f"oblique_arcs must be true or false (got {self.oblique_arcs!r})")
        if self.oblique_arcs and self.mode != "finite":
            raise InputError(f"oblique_arcs needs thruster mode 'finite' (got {self.mode!r})")

    def to_core(self) -> _core.PlannerConfig:
        cfg = _core.PlannerConfig()
        cfg.mass_kg = self.mass_kg
        cfg.thrust_n = self.thrust_n
        cfg.isp_s = self.isp_s
        cfg.mode = _MODES[self.mode]
        cfg.min_perigee_altitude_m = self.min_perigee_altitude_m
        cfg.max_arc_half_angle_rad = self.max_arc_half_angle_rad
        cfg.arc_half_angle_rad = self.arc_half_angle_rad
        cfg.start_delay_s = self.start_delay_s
        cfg.end_margin_s = self.end_margin_s
        cfg.min_arc_gap_s = self.min_arc_gap_s
        cfg.energy_degree = self.energy_degree
        cfg.plane_change = _PLANE_CHANGES[self.plane_change]
        cfg.oblique_arcs = self.oblique_arcs
        return cfg


@dataclass(frozen=True)
class BurnArc:
    """One thrust arc: constant ``accel_mps2`` along +-T, +-N or (``axis`` "oblique") a fixed
    T-N direction, that of ``dv_rtn_mps``, over
    ``[t_start_s, t_start_s + duration_s]`` (finite), or ``dv_rtn_mps`` at ``t_start_s``
    (impulsive, ``duration_s == 0``). ``waypoint``: mean elements after the arc, at its end."""

    maneuver: int
    axis: str
    t_start_s: float
    duration_s: float
    t_center_s: float
    dv_rtn_mps: tuple[float, float, float]
    accel_mps2: float
    mass_kg: float
    waypoint: MeanElements


@dataclass(frozen=True)
class ManeuverSummary:
    """One manoeuvre. ``phase_rad``: mean u of its arc centres modulo pi (pi/2 for tangential
    pairs; 0, the nodes, or +-psi in the hybrid sequence for M2/M4). ``raan_jump_rad``: the RAAN
    its arcs change directly in the plan's model."""

    name: str
    first_arc: int
    n_arcs: int
    t_start_s: float
    t_end_s: float
    burn_time_s: float
    dv_mps: float
    waypoint: MeanElements
    phase_rad: float
    raan_jump_rad: float


@dataclass(frozen=True)
class TransferOrbit:
    """The coast orbit. ``hybrid``: M2/M4 fly off the nodes and take ``split_raan_rad`` of the
    RAAN gap directly (closed-form value); ``pure_estimate_mps`` / ``hybrid_estimate_mps``: the
    closed-form eq. 8 dv of the best candidate of each sequence (NaN where none is feasible)."""

    a_m: float
    i_rad: float
    k: int
    raan_rate_radps: float
    u_rate_radps: float
    guess_a_m: float
    guess_i_rad: float
    hybrid: bool
    split_raan_rad: float
    pure_estimate_mps: float
    hybrid_estimate_mps: float


@dataclass(frozen=True)
class PlanResiduals:
    """Spacecraft minus target at the window end in the plan's own secular model."""

    raan_rad: float
    u_rad: float
    a_m: float
    i_rad: float
    ex: float
    ey: float
    newton_iterations: int
    passes: int


@dataclass(frozen=True)
class BaselinePlan:
    plane_angle_rad: float
    u_burn_rad: float
    plane_change_dv_mps: float
    phasing_a_m: float
    k: int
    phasing_dv_mps: float
    total_dv_mps: float


@dataclass(frozen=True)
class Plan:
    mode: str
    window_s: float
    transfer: TransferOrbit
    arcs: tuple[BurnArc, ...]
    maneuvers: tuple[ManeuverSummary, ...]
    total_dv_mps: float
    final_mass_kg: float
    residuals: PlanResiduals
    baseline: BaselinePlan
    initial_drift: MeanElements
    target_drift: MeanElements
    initial_energy_jpkg: float
    target_energy_jpkg: float
    #: Half-width [rad] the arcs were split to: PlannerConfig.arc_half_angle_rad, or a wider
    #: step where the burns did not fit the window (docs/planner.md "Arc width").
    arc_half_angle_rad: float
    core: _core.Plan = field(repr=False, compare=False)


def _baseline(b: _core.BaselinePlan) -> BaselinePlan:
    return BaselinePlan(b.plane_angle_rad, b.u_burn_rad, b.plane_change_dv_mps, b.phasing_a_m,
                        b.k, b.phasing_dv_mps, b.total_dv_mps)


def _from_core(p: _core.Plan) -> Plan:
    arcs = tuple(
        BurnArc(a.maneuver, _AXES[a.axis], a.t_start_s, a.duration_s, a.t_center_s,
                tuple(float(x) for x in a.dv_rtn_mps), a.accel_mps2, a.mass_kg, a.waypoint)
        for a in p.arcs
    )
    maneuvers = tuple(
        ManeuverSummary(MANEUVER_NAMES[k], m.first_arc, m.n_arcs, m.t_start_s, m.t_end_s,
                        m.burn_time_s, m.dv_mps, m.waypoint, m.phase_rad, m.raan_jump_rad)
        for k, m in enumerate(p.maneuvers)
    )
    t, r = p.transfer, p.residuals
    return Plan(
        mode="impulsive" if p.mode == _core.ThrustMode.impulsive else "finite",
        window_s=p.window_s,
        transfer=TransferOrbit(t.a_m, t.i_rad, t.k, t.raan_rate_radps, t.u_rate_radps,
                               t.guess_a_m, t.guess_i_rad, t.hybrid, t.split_raan_rad,
                               t.pure_estimate_mps, t.hybrid_estimate_mps),
        arcs=arcs,
        maneuvers=maneuvers,
        total_dv_mps=p.total_dv_mps,
        final_mass_kg=p.final_mass_kg,
        residuals=PlanResiduals(r.raan_rad, r.u_rad, r.a_m, r.i_rad, r.ex, r.ey,
                                r.newton_iterations, r.passes),
        baseline=_baseline(p.baseline),
        initial_drift=p.initial_drift,
        target_drift=p.target_drift,
        initial_energy_jpkg=p.initial_energy_jpkg,
        target_energy_jpkg=p.target_energy_jpkg,
        arc_half_angle_rad=p.arc_half_angle_rad,
        core=p,
    )


def plan(initial: MeanElements, target: MeanElements, window_s: float,
         config: PlannerConfig) -> Plan:
    """The J2-optimised four-burn plan (and the direct baseline) from the spacecraft's and the
    target slot's first-order mean elements at the epoch over ``window_s`` seconds."""
    planner = _core.Planner(config.to_core())
    return _from_core(planner.plan(_core.PlanRequest(initial, target, window_s)))


def plan_direct_baseline(initial: MeanElements, target: MeanElements, window_s: float,
                         config: PlannerConfig) -> BaselinePlan:
    """The direct (no-J2) baseline alone: one plane change plus two-burn phasing."""
    req = _core.PlanRequest(initial, target, window_s)
    return _baseline(_core.plan_direct_baseline(req, config.to_core()))


def propagate_plan(p: Plan, t_s: float) -> MeanElements:
    """The plan's own secular model at ``t_s`` (drift-consistent mean elements)."""
    return _core.propagate_plan(p.core, t_s)


def drift_elements(mean: MeanElements, degree: int = 6) -> tuple[MeanElements, float]:
    """Drift-consistent mean elements of first-order ``mean`` and their exact zonal energy
    [J/kg] (zonals up to ``degree``)."""
    drift, energy = _core.plan_drift_elements(mean, degree)
    return drift, energy


__all__ = [
    "MANEUVER_NAMES",
    "PLAN_CLOSURE_TOL",
    "PLAN_MANEUVERS",
    "PLAN_MAX_ARCS",
    "PLAN_MAX_ARCS_PER_MANEUVER",
    "PLAN_MAX_NEWTON_ITER",
    "BaselinePlan",
    "BurnArc",
    "ManeuverSummary",
    "Plan",
    "PlanResiduals",
    "PlannerConfig",
    "TransferOrbit",
    "drift_elements",
    "plan",
    "plan_direct_baseline",
    "propagate_plan",
]
