"""Mean elements from the J2 mapping stay constant along a numerically propagated J2 orbit.

Key validation of ``cubecorr/mean_osc.hpp`` (see docs/mean-osculating.md). An osculating orbit at
750 km, e = 0.001, i = 98.4 deg is propagated for one day under point mass + J2 with an
independent NumPy force model and SciPy's DOP853 (the reference; it does not use the C++
propagator). Each sample is converted to mean elements with ``osculating_to_mean_array``.
First-order theory removes the O(J2) short-period motion; what is left is O(J2^2).

Figures measured when the thresholds were set (x86-64, SciPy 1.17, 1441 samples, 60 s apart):
  osculating a peak-to-peak   18 177 m        mean a peak-to-peak   30.2 m    (bound 50 m)
  osculating i peak-to-peak   1.89e-4 rad     mean i peak-to-peak   1.52e-7 rad (bound 3e-7)
  osculating |e| peak-to-peak 2.4e-3;  mean |e| 1.097e-3, peak-to-peak 2.6e-6 (bound 5e-6);
  the mean e-vector turns at the Kozai argp rate: after removing that rotation it stays within
  1.4e-6 of constant (bound 3e-6); fitted argp rate = Kozai's to 3e-5 relative (bound 1e-3);
  fitted mean RAAN rate = Kozai's to 1.7e-4 (bound 1e-3), mean u rate to 1.6e-6 (bound 1e-5);
  mean RAAN / mean u depart from a straight line by 2.9e-7 / 1.4e-6 rad (bounds 1e-6 / 5e-6).
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flight import _core

MU = _core.MU_EARTH
R_E = _core.R_EARTH
J2 = _core.J2
DAY = 86400.0


def j2_rhs(_t, y, j2=J2):
    """Point mass + J2 in ECI (Vallado, Fundamentals of Astrodynamics, eq. 8-30)."""
    r = y[:3]
    rn = math.sqrt(r @ r)
    z2 = (r[2] / rn) ** 2
    k = 1.5 * j2 * MU * R_E**2 / rn**5
    acc = -MU * r / rn**3 + k * r * np.array([5.0 * z2 - 1.0, 5.0 * z2 - 1.0, 5.0 * z2 - 3.0])
    return np.concatenate([y[3:], acc])


def initial_qns():
    """The scenario's initial orbit, read as OSCULATING elements (argp 90 deg, u 0)."""
    e, argp = 0.001, math.radians(90.0)
    return _core.QnsElements(a=R_E + 750e3, ex=e * math.cos(argp), ey=e * math.sin(argp),
                             i=math.radians(98.4), raan=math.radians(30.0), u=0.0)


def history(states):
    osc = np.array([_core.cartesian_to_qns(_core.CartesianState(s[:3], s[3:])).to_array()
                    for s in states])
    return osc, _core.osculating_to_mean_array(osc)


@pytest.fixture(scope="module")
def reference_history():
    s0 = _core.qns_to_cartesian(initial_qns())
    t = np.arange(0.0, DAY + 1.0, 60.0)
    sol = solve_ivp(j2_rhs, (0.0, t[-1]), np.concatenate([s0.r_eci, s0.v_eci]),
                    method="DOP853", rtol=1e-12, atol=1e-6, t_eval=t)
    assert sol.success
    osc, mean = history(sol.y.T)
    return t, osc, mean


def test_mean_semi_major_axis_is_constant_while_the_osculating_one_is_not(reference_history):
    _t, osc, mean = reference_history
    osc_pp = np.ptp(osc[:, 0])
    mean_pp = np.ptp(mean[:, 0])
    # Short-period amplitude 3/2 J2 R^2/a sin^2 i ~ 9.1 km: about 18 km peak-to-peak.
    assert 15e3 < osc_pp < 21e3, osc_pp  # measured 18 177 m
    assert mean_pp < 50.0, mean_pp       # measured 30.2 m, the O(J2^2) remainder


def test_mean_inclination_is_constant(reference_history):
    _t, osc, mean = reference_history
    assert np.ptp(osc[:, 3]) > 1e-4           # measured 1.89e-4 rad
    assert np.ptp(mean[:, 3]) < 3e-7          # measured 1.52e-7 rad (0.03 arcsec)


def test_mean_eccentricity_vector_is_near_constant_and_turns_at_the_kozai_rate(
        reference_history):
    t, osc, mean = reference_history
    ev = mean[:, 1] + 1j * mean[:, 2]
    e_mean = np.abs(ev)
    assert np.ptp(np.abs(osc[:, 1] + 1j * osc[:, 2])) > 1e-3   # measured 2.4e-3
    assert 1.0e-3 < e_mean.mean() < 1.2e-3                      # measured 1.097e-3
    assert np.ptp(e_mean) < 5e-6                                # measured 2.6e-6
    rates = _core.j2_secular_rates(mean[:, 0].mean(), e_mean.mean(), mean[:, 3].mean())
    # Remove the secular rotation of the e-vector at the first-order Kozai argp rate: what is
    # left must be tiny compared with |e|.
    turned = ev * np.exp(-1j * rates.argp_dot * t)
    assert np.max(np.abs(turned - turned.mean())) < 3e-6        # measured 1.4e-6
    # The total rotation over the day (~3 deg) is seen in the mean elements.
    w = np.unwrap(np.angle(ev))
    fitted = np.polyfit(t, w, 1)[0]
    assert fitted == pytest.approx(rates.argp_dot, rel=1e-3)     # measured 3e-5


def test_mean_raan_and_u_drift_at_the_kozai_rates(reference_history):
    t, _osc, mean = reference_history
    rates = _core.j2_secular_rates(mean[:, 0].mean(), np.hypot(mean[:, 1], mean[:, 2]).mean(),
                                   mean[:, 3].mean())
    raan_fit = np.polyfit(t, np.unwrap(mean[:, 4]), 1)
    assert raan_fit[0] == pytest.approx(rates.raan_dot, rel=1e-3)  # measured 1.7e-4
    u_fit = np.polyfit(t, np.unwrap(mean[:, 5]), 1)
    assert u_fit[0] == pytest.approx(rates.u_dot, rel=1e-5)        # measured 1.6e-6
    # No short-period motion left in the mean RAAN or mean argument of latitude.
    assert np.ptp(np.unwrap(mean[:, 4]) - np.polyval(raan_fit, t)) < 1e-6  # measured 2.9e-7
    assert np.ptp(np.unwrap(mean[:, 5]) - np.polyval(u_fit, t)) < 5e-6     # measured 1.4e-6


def test_round_trip_along_the_history(reference_history):
    _t, osc, mean = reference_history
    back = _core.mean_to_osculating_array(mean)
    assert np.max(np.abs(back[:, 0] - osc[:, 0]) / osc[:, 0]) < 1e-12
    assert np.max(np.abs(back[:, 1:3] - osc[:, 1:3])) < 1e-12
    d_ang = (back[:, 3:] - osc[:, 3:] + math.pi) % (2.0 * math.pi) - math.pi
    assert np.max(np.abs(d_ang)) < 1e-12


def test_what_is_left_is_second_order_in_j2_for_an_eccentric_orbit():
    """Halving J2 must divide the leftover short-period motion of the mean elements by 4.

    A first-order error in the mapping would only halve it. This is what exposed the missing
    -e (e dM)/(eta (1 + eta)) term of the l + g + h sum (see docs/mean-osculating.md): in a
    prototype without it, the mean lambda residual at e = 0.1 was ~1.4e-4 rad and only halved.
    Measured (e = 0.1, i = 98.4 deg, a = R + 1250 km, 6 h): mean a p-p 27.7 m -> 6.9 m,
    mean u residual about a quadratic fit 1.48e-6 -> 3.7e-7 rad (ratios 4.0 and 4.0).
    """
    a_pp, u_res = [], []
    for j2 in (J2, 0.5 * J2):
        q0 = _core.QnsElements(a=R_E + 1250e3, ex=0.1, ey=0.0, i=math.radians(98.4),
                               raan=math.radians(30.0), u=0.3)
        s0 = _core.qns_to_cartesian(q0)
        t = np.linspace(0.0, 0.25 * DAY, 400)
        sol = solve_ivp(j2_rhs, (0.0, t[-1]), np.concatenate([s0.r_eci, s0.v_eci]),
                        method="DOP853", rtol=1e-12, atol=1e-6, t_eval=t, args=(j2,))
        assert sol.success
        osc = np.array([_core.cartesian_to_qns(_core.CartesianState(s[:3], s[3:])).to_array()
                        for s in sol.y.T])
        mean = _core.osculating_to_mean_array(osc, j2=j2)
        u = np.unwrap(mean[:, 5])
        a_pp.append(np.ptp(mean[:, 0]))
        u_res.append(np.ptp(u - np.polyval(np.polyfit(t, u, 2), t)))
    assert a_pp[0] < 60.0
    assert u_res[0] < 3e-6
    assert a_pp[0] / a_pp[1] > 3.2
    assert u_res[0] / u_res[1] > 3.2


def test_array_helpers_reject_bad_input():
    with pytest.raises(ValueError, match="shape"):
        _core.osculating_to_mean_array(np.zeros((3, 5)))
    bad = np.array([initial_qns().to_array()])
    bad[0, 1] = math.nan
    with pytest.raises(ValueError, match="row 0"):
        _core.osculating_to_mean_array(bad)


def test_same_bounds_with_the_cpp_propagator():
    s0 = _core.qns_to_cartesian(initial_qns())
    force = _core.ForceModel()
    force.gravity = _core.GravityModel.j2
    t = np.arange(0.0, DAY + 1.0, 60.0)
    states = _core.propagate_many(np.asarray(s0.r_eci), np.asarray(s0.v_eci), t, force,
                                  _core.PropagatorOptions())
    osc, mean = history(np.asarray(states))
    assert np.ptp(osc[:, 0]) > 15e3
    assert np.ptp(mean[:, 0]) < 50.0
    assert np.ptp(mean[:, 3]) < 3e-7
