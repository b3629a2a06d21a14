"""GNSS receiver model: rate, noise statistics, outages, bad settings."""

import numpy as np
import pytest

from flight.errors import InputError
from ground.gnss import GnssReceiver, Outage


def test_rate_and_scheduled_outage():
    rx = GnssReceiver(interval_s=10.0, outages=[Outage(100.0, 1800.0)])
    t = rx.sample_times(3600.0)
    assert t[0] == 0.0 and t[-1] == 3600.0
    assert not np.any((t >= 100.0) & (t < 1900.0))
    assert np.all(np.diff(t[t < 100.0]) == 10.0)
    assert len(t) == 361 - 180


def test_noise_has_the_configured_sigma_per_axis():
    rx = GnssReceiver(pos_sigma_m=5.0, vel_sigma_mps=0.05)
    rng = np.random.default_rng(11)
    r, v = np.array([7e6, 0.0, 0.0]), np.array([0.0, 7.5e3, 0.0])
    fixes = [rx.measure(0.0, r, v, rng) for _ in range(20000)]
    dr = np.array([f.r_eci_m - r for f in fixes])
    dv = np.array([f.v_eci_mps - v for f in fixes])
    assert dr.std(axis=0) == pytest.approx([5.0] * 3, rel=0.03)
    assert dv.std(axis=0) == pytest.approx([0.05] * 3, rel=0.03)
    assert np.abs(dr.mean(axis=0)).max() < 0.15
    assert abs(np.corrcoef(dr[:, 0], dr[:, 1])[0, 1]) < 0.03


def test_random_outages_are_seeded():
    rx = GnssReceiver()
    a = rx.with_random_outages(86400.0, 3, 1800.0, np.random.default_rng(1))
    b = rx.with_random_outages(86400.0, 3, 1800.0, np.random.default_rng(1))
    c = rx.with_random_outages(86400.0, 3, 1800.0, np.random.default_rng(2))
    assert a.outages == b.outages != c.outages
    assert len(a.sample_times(86400.0)) < len(rx.sample_times(86400.0))


@pytest.mark.parametrize("kwargs", [{"interval_s": 0.0}, {"pos_sigma_m": float("nan")},
                                    {"vel_sigma_mps": -1.0}])
def test_bad_settings_name_the_field(kwargs):
    with pytest.raises(InputError, match=next(iter(kwargs))):
        GnssReceiver(**kwargs)
