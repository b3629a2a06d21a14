"""The spacecraft's secular drift beyond the zonal model: a ground product for the flight software.

The flight planner and the target slot (shared/DESIGN.md "Target slot") know only the zonal
field. The spacecraft also feels the Sun, the Moon, drag and SRP. In the default scenario the
Sun and the Moon turn its plane by 4.5 mdeg of inclination in 30 days (560 m cross-track),
which the J2 nodal rate makes 920 m of RAAN more (docs/closed-loop.md "External drift"). Drag
is left out: the EKF estimates its scale and feedback's phase keeping takes its decay out.

The flight software models the deviation of the mean (a, i, RAAN, u) as
``D(t) = r t + C r t^2 / 2`` (core_cpp external_drift.hpp): ``r`` the direct rates fitted
here, ``C`` the Kozai coupling of a and i into u and RAAN (``j2_rate_partials``).

The fit: the spacecraft's initial orbit is flown without thrust over the window twice, with the
scenario's force model and with the same less the third bodies and SRP, and the mean-element
difference is sampled every ``step_s``. ``r_a`` and ``r_i`` are the least-squares slopes
through the origin of the a and i differences; ``r_raan`` and ``r_u`` those of the RAAN and u
differences less the coupled ``C r t^2 / 2`` part. The model is first order and does not
depend on the burns: it is fitted on the initial orbit, a few km and a few hundredths of a
degree from the transfer orbit.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from flight import _core
from flight.errors import InputError
from ground.frames import state_from_mean
from ground.planning import config_from_scenario
from ground.scenario import Scenario
from ground.truth import force_model_for


@dataclass(frozen=True)
class ExternalRates:
    """Direct secular rates of the spacecraft's mean elements beyond the zonal model (SI)."""

    a_dot_mps: float  #: da/dt [m/s]
    i_dot_rad_s: float  #: di/dt [rad/s]
    raan_dot_rad_s: float  #: dRAAN/dt beyond the J2 coupling of a and i [rad/s]
    u_dot_rad_s: float  #: du/dt beyond the J2 coupling of a and i [rad/s]

    def to_core(self) -> _core.ExternalRates:
        r = _core.ExternalRates()
        r.a_dot_mps, r.i_dot_rad_s = self.a_dot_mps, self.i_dot_rad_s
        r.raan_dot_rad_s, r.u_dot_rad_s = self.raan_dot_rad_s, self.u_dot_rad_s
        return r

    def deviation(self, c: _core.J2RatePartials, t_s: np.ndarray) -> np.ndarray:
        """D(t) (N, 4): a [m], i, RAAN, u [rad] (external_drift.hpp external_deviation)."""
        t = np.asarray(t_s, dtype=float)
        half_t2 = 0.5 * t * t
        return np.column_stack([
            self.a_dot_mps * t,
            self.i_dot_rad_s * t,
            self.raan_dot_rad_s * t
            + (c.draan_da * self.a_dot_mps + c.draan_di * self.i_dot_rad_s) * half_t2,
            self.u_dot_rad_s * t
            + (c.du_da * self.a_dot_mps + c.du_di * self.i_dot_rad_s) * half_t2,
        ])


def _mean_aiou(states: np.ndarray) -> np.ndarray:
    """Mean (a, i, RAAN, u) of osculating states (N, 6)."""
    out = np.empty((states.shape[0], 4))
    for k, row in enumerate(states):
        m = _core.osculating_to_mean(_core.cartesian_to_qns(_core.CartesianState(row[:3], row[3:])))
        out[k] = (m.a, m.i, m.raan, m.u)
    return out


def flown_deviation(scenario: Scenario, step_s: float = 600.0) -> tuple[np.ndarray, np.ndarray]:
    """Times (N,) [s] and the mean (a, i, RAAN, u) of the scenario's force model minus the same
    without the Sun, the Moon and SRP (N, 4), from the initial orbit without thrust over the
    window. step_s: the sampling interval [s], finite and > 0."""
    if not (isinstance(step_s, int | float) and math.isfinite(step_s) and step_s > 0.0):
        raise InputError(f"external_drift: step_s must be finite and > 0 s (got {step_s!r})")
    t = np.arange(0.0, scenario.window_s + 0.5 * step_s, step_s)
    x0 = state_from_mean(scenario.initial.elements)
    # The reference keeps drag: its decay is left to the EKF's drag state and feedback's phase
    # keeping (with drag in the model the trims rose, docs/closed-loop.md "External drift").
    env = scenario.environment
    reference = force_model_for(dataclasses.replace(
        scenario, environment=dataclasses.replace(env, third_body=False, srp=False)))
    flown = []
    for force in (force_model_for(scenario), reference):
        prop = _core.Propagator(force, _core.PropagatorOptions())
        prop.reset(x0, 0.0)
        flown.append(_mean_aiou(np.asarray(prop.propagate_through(t))))
    d = flown[0] - flown[1]
    d[:, 2:] = (d[:, 2:] + math.pi) % (2.0 * math.pi) - math.pi
    return t, d


def _slope(t: np.ndarray, y: np.ndarray) -> float:
    """Least-squares slope of y = r t through the origin."""
    return float(np.dot(t, y) / np.dot(t, t))


def coupling_partials(scenario: Scenario) -> _core.J2RatePartials:
    """C of the model, at the target's drift-consistent mean elements (as the flight software
    evaluates it at start(): fsw_tick.cpp)."""
    degree = config_from_scenario(scenario).energy_degree
    target_drift, _ = _core.plan_drift_elements(scenario.target.elements, degree)
    return _core.j2_rate_partials(target_drift)


def fit_rates(t: np.ndarray, d: np.ndarray, c: _core.J2RatePartials) -> ExternalRates:
    """The direct rates r of D(t) = r t + C r t^2 / 2 fitted to a deviation d (N, 4) at t (N,)
    (module doc): a and i first, then RAAN and u less the coupling of those two."""
    r_a, r_i = _slope(t, d[:, 0]), _slope(t, d[:, 1])
    coupled = ExternalRates(r_a, r_i, 0.0, 0.0).deviation(c, t)
    return ExternalRates(r_a, r_i, _slope(t, d[:, 2] - coupled[:, 2]),
                         _slope(t, d[:, 3] - coupled[:, 3]))


def external_drift_rates(scenario: Scenario, step_s: float = 600.0) -> ExternalRates:
    """The ground product: fit_rates on flown_deviation."""
    t, d = flown_deviation(scenario, step_s)
    return fit_rates(t, d, coupling_partials(scenario))
