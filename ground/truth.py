"""The truth model of a scenario: the C++ force model and propagator, flown arc by arc.

A burn's start and end are exact integration stops (the force model switches there), mass
depletes by the rocket equation during each arc, and every arc's execution error is drawn from
the run's generator (:mod:`ground.thrust_errors`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from flight import _core, constants
from flight.elements import CartesianState
from flight.errors import InputError
from ground.force_model import build_force_model
from ground.frames import rtn_matrix, state_from_mean
from ground.scenario import Scenario
from ground.thrust_errors import ArcExecution, draw_arc


def force_model_for(scenario: Scenario) -> _core.ForceModel:
    """The coasting force model of a scenario (no thrust arc active)."""
    env, sc = scenario.environment, scenario.spacecraft
    return build_force_model(gravity=env.gravity, drag=env.drag, srp=env.srp,
                             third_body=env.third_body, mass_kg=sc.mass_kg, area_m2=sc.area_m2,
                             cd=sc.cd, cr=sc.cr, epoch=scenario.epoch)


@dataclass
class BurnRecord:
    t_start_s: float
    duration_s: float
    mass_start_kg: float
    mass_end_kg: float
    execution: ArcExecution


@dataclass
class TruthModel:
    """A spacecraft flying in the scenario's environment."""

    scenario: Scenario
    rng: np.random.Generator
    options: _core.PropagatorOptions = field(default_factory=_core.PropagatorOptions)
    burns: list[BurnRecord] = field(default_factory=list)
    #: True once a burn was cut short because the tank ran dry (spacecraft.dry_mass_kg)
    propellant_exhausted: bool = False

    def __post_init__(self) -> None:
        self.force = force_model_for(self.scenario)
        self.propagator = _core.Propagator(self.force, self.options)
        self.propagator.reset(state_from_mean(self.scenario.initial.elements), 0.0)

    @property
    def t_s(self) -> float:
        return self.propagator.time()

    @property
    def mass_kg(self) -> float:
        return self.force.mass_kg

    def state(self) -> CartesianState:
        return self.propagator.state()

    def coast_to(self, t_s: float) -> CartesianState:
        self.propagator.propagate_to(t_s)
        return self.propagator.state()

    def burn(self, duration_s: float, commanded_dir_rtn: np.ndarray) -> BurnRecord:
        """Fly one finite arc from now, with this arc's execution error."""
        sc, th, er = self.scenario, self.scenario.thruster, self.scenario.errors
        sc.require_thrust()
        execution = draw_arc(commanded_dir_rtn, er.pointing_sigma_rad, er.misalignment_rad,
                             er.magnitude_sigma, self.rng)
        t0, m0 = self.t_s, self.force.mass_kg
        thrust_n = th.thrust_n * execution.magnitude_factor
        # The tank runs dry at the dry mass: the arc stops there (mdot = T / (Isp g0)).
        if thrust_n > 0.0:
            burn_s = (m0 - sc.spacecraft.dry_mass_kg) * th.isp_s * constants.G0 / thrust_n
            if burn_s < duration_s:
                self.propellant_exhausted = True
                if burn_s <= 0.0:
                    thrust_n = 0.0
                else:
                    return self._fly_arc(t0, burn_s, m0, thrust_n, execution)
        if thrust_n <= 0.0:  # a magnitude error of -100 % or worse: the thruster did not fire
            self.coast_to(t0 + duration_s)
            record = BurnRecord(t0, duration_s, m0, m0, execution)
            self.burns.append(record)
            return record
        return self._fly_arc(t0, duration_s, m0, thrust_n, execution)

    def _fly_arc(self, t0: float, duration_s: float, m0: float, thrust_n: float,
                 execution: ArcExecution) -> BurnRecord:
        th = self.scenario.thruster
        arc = _core.ThrustArc()
        arc.active = True
        arc.dir_rtn = execution.dir_rtn
        arc.thrust_n = thrust_n
        arc.isp_s = th.isp_s
        arc.t_start_s = t0
        arc.mass_start_kg = m0
        burning = _core.ForceModel(self.force)
        burning.arc = arc
        self.propagator.change_force_model(burning)
        self.propagator.propagate_to(t0 + duration_s)
        m1 = burning.mass_at(t0 + duration_s)
        self.force.mass_kg = m1
        self.propagator.change_force_model(self.force)
        record = BurnRecord(t0, duration_s, m0, m1, execution)
        self.burns.append(record)
        return record

    def impulse(self, dv_rtn_mps: np.ndarray) -> BurnRecord:
        """Apply an impulsive dV now (the paper's formulation), with this arc's execution error.

        The commanded vector's direction and magnitude are perturbed like a finite arc's; the
        mass drops by the rocket equation m1 = m0 exp(-|dv| / (Isp g0)).
        """
        sc, th, er = self.scenario, self.scenario.thruster, self.scenario.errors
        sc.require_thrust()
        dv_cmd = np.asarray(dv_rtn_mps, dtype=float)
        size = float(np.linalg.norm(dv_cmd))
        t0, m0 = self.t_s, self.force.mass_kg
        if size == 0.0:
            raise InputError("impulse: dv_rtn_mps must be non-zero")
        execution = draw_arc(dv_cmd / size, er.pointing_sigma_rad, er.misalignment_rad,
                             er.magnitude_sigma, self.rng)
        dv_flown = size * execution.magnitude_factor
        dry = sc.spacecraft.dry_mass_kg
        dv_left = (th.isp_s * constants.G0 * math.log(m0 / dry)) if dry > 0.0 else math.inf
        if dv_flown > dv_left:  # the tank runs dry part-way
            dv_flown = dv_left
            self.propellant_exhausted = True
        s = self.propagator.state()
        r, v = np.asarray(s.r_eci), np.asarray(s.v_eci)
        v_new = v + rtn_matrix(r, v) @ (dv_flown * execution.dir_rtn)
        m1 = m0 * math.exp(-dv_flown / (th.isp_s * constants.G0))
        self.force.mass_kg = m1
        self.propagator.reset(CartesianState(r, v_new), t0)
        self.propagator.change_force_model(self.force)
        record = BurnRecord(t0, 0.0, m0, m1, execution)
        self.burns.append(record)
        return record
