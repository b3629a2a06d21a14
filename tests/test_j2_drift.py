"""Secular J2 rates against a 30-day J2-only truth propagation, read through mean elements."""

import math

import numpy as np
import pytest

from flight import _core, constants
from flight.elements import ClassicalElements, cartesian_to_qns, classical_to_cartesian
from flight.gve import j2_secular_rates
from flight.mean_osc import osculating_to_mean

DAY = 86400.0


@pytest.fixture(scope="module")
def mean_history():
    el = ClassicalElements(a=constants.R_EARTH + 750e3, e=0.01, i=math.radians(98.4),
                           raan=math.radians(30.0), argp=math.radians(90.0), nu=0.0)
    s0 = classical_to_cartesian(el)
    force = _core.ForceModel()
    force.gravity = _core.GravityModel.j2
    t = np.arange(0.0, 30.0 * DAY + 1.0, 600.0)
    states = _core.propagate_many(np.asarray(s0.r_eci), np.asarray(s0.v_eci), t, force,
                                  _core.PropagatorOptions())
    means = []
    for row in np.asarray(states):
        q = cartesian_to_qns(_core.CartesianState(row[:3], row[3:]))
        means.append(osculating_to_mean(q).to_array())
    return t, np.array(means)


def fitted_rate(t, angle):
    return np.polyfit(t, np.unwrap(angle), 1)[0]


def test_mean_raan_argp_and_u_drift_at_the_secular_rates(mean_history):
    t, m = mean_history
    a, ex, ey, i = m[:, 0].mean(), m[:, 1], m[:, 2], m[:, 3].mean()
    e = float(np.hypot(ex, ey).mean())
    rates = j2_secular_rates(a, e, i)
    raan_dot = fitted_rate(t, m[:, 4])
    argp_dot = fitted_rate(t, np.arctan2(ey, ex))
    u_dot = fitted_rate(t, m[:, 5])
    assert raan_dot == pytest.approx(rates.raan_dot, rel=0.01)
    assert argp_dot == pytest.approx(rates.argp_dot, rel=0.01)
    # The whole u rate is dominated by n; hold the J2 part of it (argp_dot + nbar - n) to 1%.
    n = math.sqrt(constants.MU_EARTH / a**3)
    assert u_dot - n == pytest.approx(rates.u_dot - n, rel=0.01)
