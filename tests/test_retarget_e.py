"""Feedback's e-vector re-targeting on the closing manoeuvres (corrector.cpp ``end_e_rows``;
FeedbackConfig::retarget_e, on by default since session 9; docs/closed-loop.md "Session 9").

One 30-day full-force mission of the default scenario at alpha = 10 deg, seed 1, with and
without it (about 5 s each). The rows move M3's and M4's arcs to take out the plan-end e-vector
error that the trims in the reserve would otherwise close at v |de| / 2: the trims must fall,
and the mission must still meet the miss requirement. The closing-manoeuvres-only rule itself
is the doctest "feedback: only the closing manoeuvres re-target the plan-end e-vector".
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


def test_retarget_e_is_the_default():
    assert SimulationSettings().retarget_e is True


def test_retarget_e_flies_a_consistent_mission(runs):
    r = runs[True]
    b = r.dv_breakdown
    assert all(math.isfinite(v) for v in r.final_r_eci_m)
    assert b["arcs_commanded"] + b["coast_burns"] + b["trims"] == pytest.approx(
        r.dv_commanded_mps, abs=1e-9)
    # The issue-6 miss requirement (1 km) with room.
    assert r.miss_distance_m < 300.0


def test_retarget_e_moves_the_e_vector_out_of_the_trims(runs):
    off, on = runs[False], runs[True]
    print(f"trims {off.dv_breakdown['trims']:.3f} -> {on.dv_breakdown['trims']:.3f} m/s, "
          f"corrections {off.dv_breakdown['corrections_net']:.3f} -> "
          f"{on.dv_breakdown['corrections_net']:.3f} m/s, dv {off.dv_used_mps:.3f} -> "
          f"{on.dv_used_mps:.3f} m/s, miss {off.miss_distance_m:.1f} -> "
          f"{on.miss_distance_m:.1f} m")
    # The closing arcs answer the e error (sum |c| grows), and the reserve inherits less of it
    # (measured on this mission: trims 1.460 -> 1.196 m/s, dv 39.521 -> 39.510 m/s; 30
    # missions at 10 deg: trims 2.48 -> 1.43 m/s, docs/closed-loop.md "Session 9").
    assert on.dv_breakdown["corrections_abs"] > off.dv_breakdown["corrections_abs"]
    assert on.dv_breakdown["trims"] < 0.9 * off.dv_breakdown["trims"]
