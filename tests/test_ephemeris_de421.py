"""Low-precision Sun and Moon series (Montenbruck & Gill §3.3.2) against JPL DE421.

DE421 positions are ICRF (equivalent to EME2000 to ~0.02 arcsec, far below these tolerances).
Montenbruck & Gill quote about 0.1 deg for the Sun series and a few tenths of a degree for the
Moon; the tolerances below are those figures.
"""

import math
import warnings

import numpy as np
import pytest

from flight import _core

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    import de421
    from jplephem import Ephemeris

EPH = Ephemeris(de421)
KM = 1000.0
#: One year from the default scenario's epoch, every 2 days (TT Julian dates).
JD = 2461100.5 + np.arange(0.0, 366.0, 2.0)


def de421_geocentric(jd):
    moon = EPH.position("moon", jd).ravel() * KM  # geocentric in the old DE format
    earth = (EPH.position("earthmoon", jd).ravel() - moon / KM * EPH.earth_share) * KM
    sun = EPH.position("sun", jd).ravel() * KM - earth
    return sun, moon


def angle_deg(a, b):
    c = np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b))
    return math.degrees(math.acos(min(1.0, max(-1.0, c))))


@pytest.fixture(scope="module")
def errors():
    sun_ang, moon_ang, sun_dist, moon_dist = [], [], [], []
    for jd in JD:
        sun_ref, moon_ref = de421_geocentric(jd)
        sun = np.asarray(_core.sun_position_eci(jd))
        moon = np.asarray(_core.moon_position_eci(jd))
        sun_ang.append(angle_deg(sun, sun_ref))
        moon_ang.append(angle_deg(moon, moon_ref))
        sun_dist.append(abs(np.linalg.norm(sun) / np.linalg.norm(sun_ref) - 1.0))
        moon_dist.append(abs(np.linalg.norm(moon) / np.linalg.norm(moon_ref) - 1.0))
    return {k: np.array(v) for k, v in
            {"sun": sun_ang, "moon": moon_ang, "sun_d": sun_dist, "moon_d": moon_dist}.items()}


def test_sun_direction_within_0p1_deg_over_a_year(errors):
    assert errors["sun"].max() < 0.1
    assert errors["sun_d"].max() < 1e-3


def test_moon_direction_within_a_few_tenths_over_a_year(errors):
    assert errors["moon"].max() < 0.3
    assert errors["moon_d"].max() < 5e-3


def test_the_series_are_not_trivially_close(errors):
    # Guard against a test that cannot fail: the Sun moves 1 deg/day, so a one-day time offset
    # in the model would show up as ~1 deg here.
    sun_ref, _ = de421_geocentric(JD[0] + 1.0)
    assert angle_deg(np.asarray(_core.sun_position_eci(JD[0])), sun_ref) > 0.9
