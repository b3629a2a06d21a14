"""Harris-Priester (Montenbruck & Gill Table 3.8, mean solar activity) against NRLMSIS 2.0.

NRLMSIS 2.0 (pymsis, test-only) is run for moderate solar activity, F10.7 = F10.7a = 150 sfu and
Ap = 15, which is what the Harris-Priester table's "mean solar activity" represents. The two models
are compared by their orbit-averaged density over a sun-synchronous orbit (both include the
diurnal bulge). Measured ratios HP/MSIS on 2027-03-01: 0.863 at 400 km, 1.313 at 750 km and
0.175 at 1000 km. The documented bands below hold each within about +-35 %; docs/environment.md
explains the 1000 km deficit: Harris-Priester's table follows the oxygen-dominated scale heights
and has no helium/hydrogen tail, which NRLMSIS shows dominating above ~900 km.
"""

import math
from datetime import datetime

import numpy as np
import pymsis
import pytest

from flight import _core, constants
from flight.elements import ClassicalElements, classical_to_cartesian

EPOCH = datetime(2027, 3, 1)
JD_EPOCH = 2461100.5  # 2027-03-01 00:00 TT (UTC-TT offset is irrelevant here)

#: Documented bands of the HP / MSIS orbit-averaged density ratio (measured 0.863, 1.313, 0.175).
DOCUMENTED_BAND = {400: (0.6, 1.2), 750: (0.9, 1.8), 1000: (0.12, 0.25)}


def orbit_points(alt_km, n=72):
    pts = []
    for k in range(n):
        el = ClassicalElements(a=constants.R_EARTH + alt_km * 1e3, e=0.0, i=math.radians(98.4),
                               raan=math.radians(30.0), argp=0.0, nu=2 * math.pi * k / n)
        pts.append(np.asarray(classical_to_cartesian(el).r_eci))
    return pts


def gmst_rad(jd_ut1):
    # IAU 1982 GMST (Vallado eq. 3-47), enough to place MSIS points in longitude.
    t = (jd_ut1 - 2451545.0) / 36525.0
    sec = 67310.54841 + (876600 * 3600 + 8640184.812866) * t + 0.093104 * t * t
    return math.radians((sec % 86400.0) / 240.0)


def msis_density(r_eci):
    lon = math.degrees(math.atan2(r_eci[1], r_eci[0]) - gmst_rad(JD_EPOCH)) % 360.0
    lat = math.degrees(math.asin(r_eci[2] / np.linalg.norm(r_eci)))
    alt = _core.ellipsoid_height(r_eci) / 1e3
    out = pymsis.calculate(np.datetime64(EPOCH), lon, lat, alt, f107s=150.0, f107as=150.0,
                           aps=[[15.0] * 7], version=2.0)
    return float(np.squeeze(out)[pymsis.Variable.MASS_DENSITY])


@pytest.mark.parametrize("alt_km", [400, 750, 1000])
def test_harris_priester_within_documented_factor_of_msis(alt_km):
    sun = np.asarray(_core.sun_position_eci(JD_EPOCH))
    pts = orbit_points(alt_km - 0.5 if alt_km == 1000 else alt_km)  # HP's table ends at 1000
    hp = np.mean([_core.harris_priester_density(p, sun) for p in pts])
    msis = np.mean([msis_density(p) for p in pts])
    ratio = hp / msis
    print(f"{alt_km} km: HP {hp:.3e} MSIS {msis:.3e} kg/m^3 ratio {ratio:.3f}")
    lo, hi = DOCUMENTED_BAND[alt_km]
    assert lo < ratio < hi


def test_diurnal_bulge_is_denser_on_the_day_side():
    sun = np.asarray(_core.sun_position_eci(JD_EPOCH))
    r = constants.R_EARTH + 750e3
    # Towards the bulge apex (30 deg east of the Sun in right ascension) and opposite it.
    ra = math.atan2(sun[1], sun[0]) + math.radians(30.0)
    dec = math.atan2(sun[2], math.hypot(sun[0], sun[1]))
    apex = r * np.array([math.cos(dec) * math.cos(ra), math.cos(dec) * math.sin(ra), math.sin(dec)])
    lo, hi = _core.harris_priester_min_max(_core.ellipsoid_height(apex))
    assert _core.harris_priester_density(apex, sun) == pytest.approx(hi, rel=1e-12)
    assert _core.harris_priester_density(-apex, sun) == pytest.approx(lo, rel=1e-12)
    assert hi > 5 * lo  # at 750 km the day/night ratio of the table is ~10


def test_table_interpolation_hits_the_nodes_and_is_zero_above_1000_km():
    assert _core.harris_priester_min_max(400e3) == pytest.approx((2.249e-12, 7.492e-12))
    assert _core.harris_priester_min_max(750e3)[0] == pytest.approx(
        math.sqrt(0.01281e-12 * 0.01036e-12), rel=1e-12)  # geometric midpoint of 740/760 km
    assert _core.harris_priester_min_max(1001e3) == (0.0, 0.0)
