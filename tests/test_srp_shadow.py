"""Cannonball SRP and the conical shadow against hand calculation (Montenbruck & Gill §3.4)."""

import math

import numpy as np
import pytest

from flight import _core

AU = _core.AU
R_SUN = 6.957e8
R_E = 6378137.0


def test_srp_magnitude_in_full_sun_matches_hand_calculation():
    # Sun on +x at 1 AU, satellite at 7000 km on +y: fully lit.
    sun = np.array([AU, 0.0, 0.0])
    r = np.array([0.0, 7.0e6, 0.0])
    cr_a_m = 1.3 * 0.06 / 12.0  # default scenario: Cr = 1.3, A = 0.06 m^2, m = 12 kg
    a = np.asarray(_core.srp_acceleration(r, sun, cr_a_m))
    d = r - sun
    expected = 4.56e-6 * cr_a_m * (AU / np.linalg.norm(d)) ** 2  # = 2.964e-8 m/s^2
    assert np.linalg.norm(a) == pytest.approx(expected, rel=1e-12)
    assert np.dot(a, d) / (np.linalg.norm(a) * np.linalg.norm(d)) == pytest.approx(1.0)
    assert expected == pytest.approx(2.964e-8, rel=1e-3)


def test_umbra_and_sunlit_extremes():
    sun = np.array([AU, 0.0, 0.0])
    assert _core.sunlit_fraction(np.array([-7.0e6, 0.0, 0.0]), sun) == 0.0
    assert _core.sunlit_fraction(np.array([7.0e6, 0.0, 0.0]), sun) == 1.0
    assert np.linalg.norm(_core.srp_acceleration(np.array([-7.0e6, 0.0, 0.0]), sun, 1.0)) == 0.0


def test_shadow_entry_and_exit_times_on_a_circular_orbit():
    """Sun along +x, circular orbit in the x-y plane leaving the anti-Sun point.

    Hand calculation: with the apparent radii a = asin(R_sun / |r_sun - r|), b = asin(R_E / r)
    and the angular separation c of the two discs seen from the satellite, the satellite leaves
    the umbra when c = b - a and reaches full sunlight when c = a + b (M&G §3.4.2). Both
    crossing angles are solved by bisection on the exact geometry and compared with where the
    model's sunlit fraction changes along a finely sampled orbit.
    """
    r = 7.128e6
    mu = 3.986004415e14
    n = math.sqrt(mu / r**3)
    sun = np.array([AU, 0.0, 0.0])

    def position(t):  # theta = 0 at the anti-Sun point, moving counter-clockwise
        th = n * t
        return np.array([-r * math.cos(th), -r * math.sin(th), 0.0])

    def separation(th):
        p = np.array([-r * math.cos(th), -r * math.sin(th), 0.0])
        to_sun = sun - p
        return math.acos(-p.dot(to_sun) / (np.linalg.norm(p) * np.linalg.norm(to_sun))), p

    def solve(target_fn, lo, hi):
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            c, p = separation(mid)
            if (c - target_fn(p)) < 0.0:
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)

    a_of = lambda p: math.asin(R_SUN / np.linalg.norm(sun - p))  # noqa: E731
    b = math.asin(R_E / r)
    th_umbra_exit = solve(lambda p: b - a_of(p), 0.0, math.pi / 2)  # c grows with theta
    th_sunlit = solve(lambda p: a_of(p) + b, 0.0, math.pi / 2)
    # Sample the model on a fine time grid and find where it changes state.
    t = np.linspace(0.0, (math.pi / 2) / n, 200001)
    nu = np.array([_core.sunlit_fraction(position(tt), sun) for tt in t])
    t_exit_umbra = t[np.argmax(nu > 0.0)]
    t_full_sun = t[np.argmax(nu >= 1.0)]
    dt = t[1] - t[0]
    assert t_exit_umbra == pytest.approx(th_umbra_exit / n, abs=2 * dt)
    assert t_full_sun == pytest.approx(th_sunlit / n, abs=2 * dt)
    # Penumbra at 750 km lasts about 8-9 s per crossing (2 a / (d theta/dt) with a = 0.267 deg).
    assert 5.0 < t_full_sun - t_exit_umbra < 15.0
    # Half-way through the penumbra the visible fraction is near one half.
    mid = 0.5 * (t_exit_umbra + t_full_sun)
    assert 0.3 < _core.sunlit_fraction(position(mid), sun) < 0.7


def test_third_body_tidal_acceleration_matches_the_tidal_approximation():
    # Moon along +x at 384400 km, satellite 7000 km along +x: tidal term ~ 2 mu r / s^3.
    s = np.array([3.844e8, 0.0, 0.0])
    r = np.array([7.0e6, 0.0, 0.0])
    a = np.asarray(_core.third_body_acceleration(r, s, _core.MU_MOON))
    tidal = 2.0 * _core.MU_MOON * 7.0e6 / 3.844e8**3
    assert a[0] == pytest.approx(tidal, rel=0.03)  # the first-order tidal term, r/s = 1.8%
    assert abs(a[1]) < 1e-20 and abs(a[2]) < 1e-20
