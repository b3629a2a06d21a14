"""The spacecraft's external secular drift (ground/external_drift.py, core_cpp external_drift.hpp).

The reference is the truth itself: the initial orbit flown with the scenario's force model
(DE421 Sun and Moon, SRP) against the same without the third bodies and SRP. The closed-loop
figures are in docs/closed-loop.md "External drift".
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from flight import _core
from flight.errors import InputError
from ground.external_drift import coupling_partials, fit_rates, flown_deviation
from ground.scenario import load_scenario
from ground.simulation import SimulationSettings, fsw_config, simulate


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(None)


@pytest.fixture(scope="module")
def fitted(scenario):
    t, d = flown_deviation(scenario)
    return t, d, fit_rates(t, d, coupling_partials(scenario))


def test_the_fit_follows_the_flown_deviation(scenario, fitted):
    """The model D(t) = r t + C r t^2 / 2 reproduces the truth's deviation: over the window the
    plane turns by hundreds of metres and the phase by km, the model within tens of metres."""
    t, d, rates = fitted
    model = rates.deviation(coupling_partials(scenario), t)
    el = scenario.target.elements
    # a [m]; i, RAAN (cross-track, a sin i), u (along-track) in metres.
    w = np.array([1.0, el.a, el.a * math.sin(el.i), el.a])
    # The third bodies raise i (a sun-synchronous orbit's solar drift) and, through the J2
    # nodal rate, RAAN: about 560 m and 920 m cross-track after 30 days, 3.9 km along-track.
    end = d[-1] * w
    assert 400.0 < end[1] < 800.0 and 700.0 < end[2] < 1200.0 and abs(end[3]) > 2000.0, end
    resid = (d - model) * w
    rms = np.sqrt(np.mean(resid**2, axis=0))
    scale = np.sqrt(np.mean((d * w) ** 2, axis=0))
    # a: no secular drift without drag (SRP and the third bodies are conservative on average).
    assert abs(rates.a_dot_mps) * scenario.window_s < 1.0
    # i, RAAN, u: the residual is the Moon's fortnightly terms, well below the deviation
    # (measured: 15 %, 13 %, 9 % rms; 9 %, 6 %, 11 % at the window end).
    assert np.all(rms[1:] < 0.2 * scale[1:]), (rms, scale)
    assert np.all(np.abs(resid[-1, 1:]) < 0.15 * np.abs(end[1:])), (resid[-1], end)


def test_the_ground_fit_reaches_the_flight_config(scenario, fitted):
    """feedback carries the fitted rates (the ground product, like the frozen e-vector point);
    open-loop flies the zonal plan as it always did."""
    _, _, rates = fitted
    cfg = fsw_config(scenario, SimulationSettings(), "feedback")
    assert cfg.have_external_drift
    assert cfg.external_rates.i_dot_rad_s == rates.i_dot_rad_s
    assert cfg.external_rates.u_dot_rad_s == rates.u_dot_rad_s
    off = fsw_config(scenario, SimulationSettings(external_drift=False), "feedback")
    assert not off.have_external_drift
    assert not fsw_config(scenario, SimulationSettings(), "open-loop").have_external_drift


def test_modelled_drift_saves_the_corrections_it_made(scenario):
    """alpha = 0, the full force model: without the model the arcs correct the Sun's and the
    Moon's plane drift after the fact; with it the plan absorbs it and the mission uses less."""
    runs = {}
    for on in (False, True):
        st = SimulationSettings(external_drift=on)
        runs[on] = simulate(scenario, "feedback", seed=3, alpha_deg=0.0, settings=st)
    off, on = runs[False], runs[True]
    b_off, b_on = off.as_dict()["dv_breakdown"], on.as_dict()["dv_breakdown"]
    assert b_on["corrections_net"] < 0.5 * b_off["corrections_net"], (b_on, b_off)
    assert on.dv_used_mps < off.dv_used_mps - 0.1, (on.dv_used_mps, off.dv_used_mps)
    assert on.miss_distance_m < 1000.0


def test_non_finite_rates_are_refused(scenario):
    """A NaN or infinite rate never reaches the flight path: FlightSoftware.init refuses the
    configuration with kFswBadConfig, whose message names the field."""
    cfg = fsw_config(scenario, SimulationSettings(), "feedback")
    for name in ("a_dot_mps", "i_dot_rad_s", "raan_dot_rad_s", "u_dot_rad_s"):
        good = getattr(cfg.external_rates, name)
        for bad in (math.nan, math.inf, -math.inf):
            setattr(cfg.external_rates, name, bad)
            with pytest.raises(InputError, match="external_rates"):
                _core.FlightSoftware(cfg, _core.OpenLoopCorrector())
        setattr(cfg.external_rates, name, good)
    _core.FlightSoftware(cfg, _core.OpenLoopCorrector())


@pytest.mark.parametrize("step", [0.0, -600.0, math.nan, math.inf])
def test_a_bad_sampling_step_is_refused(scenario, step):
    with pytest.raises(InputError, match="step_s must be finite and > 0"):
        flown_deviation(scenario, step)
