"""Feedback's e-vector re-targeting (corrector.cpp ``end_e_rows``; FeedbackConfig::retarget_e,
off by default), the variant C of docs/closed-loop.md "Session 4": not flown by default, so
nothing else in the suite reaches it.

One 30-day full-force mission of the default scenario at alpha = 10 deg, seed 1, with and
without it (about 5 s each). Measured (session 6): miss 61.5 -> 92.8 m, corrections
(sum |c|) 3.19 -> 6.07 m/s, dv 39.52 -> 41.23 m/s, 16 re-plans each: the e rows on every
remaining arc of the manoeuvre add corrections, which is why it is off (10-run means in the doc:
corrections +1.8 m/s at 10 deg, trims 1.97 -> 1.28 m/s).
"""

from __future__ import annotations

import math

import pytest

from ground.scenario import load_scenario
from ground.simulation import SimulationSettings, simulate


@pytest.fixture(scope="module")
def runs():
    sc = load_scenario(None)
    return {flag: simulate(sc, "feedback", seed=1, alpha_deg=10.0,
                           settings=SimulationSettings(retarget_e=flag))
            for flag in (False, True)}


def test_retarget_e_flies_a_consistent_mission(runs):
    r = runs[True]
    b = r.dv_breakdown
    assert all(math.isfinite(v) for v in r.final_r_eci_m)
    assert b["arcs_commanded"] + b["coast_burns"] + b["trims"] == pytest.approx(
        r.dv_commanded_mps, abs=1e-9)
    # The issue-6 miss requirement (1 km) with room: measured 92.8 m.
    assert r.miss_distance_m < 300.0


def test_retarget_e_reaches_the_corrector(runs):
    """The flag changes what is flown: the e rows add corrections (measured 3.19 -> 6.07 m/s)
    and the final a error moves (6.0 -> 2.5 m)."""
    off, on = runs[False], runs[True]
    print(f"corrections {off.dv_breakdown['corrections_abs']:.2f} -> "
          f"{on.dv_breakdown['corrections_abs']:.2f} m/s, miss {off.miss_distance_m:.1f} -> "
          f"{on.miss_distance_m:.1f} m")
    assert on.dv_breakdown["corrections_abs"] > 1.5 * off.dv_breakdown["corrections_abs"]
    assert on.final_mean_element_errors["a_m"] != off.final_mean_element_errors["a_m"]
