"""Feedback's e-vector re-targeting on the closing manoeuvres (corrector.cpp ``end_e_rows``;
FeedbackConfig::retarget_e, on by default since session 9; docs/closed-loop.md "Session 9").

Six 30-day full-force missions of the default scenario at alpha = 10 deg, seeds 1-6, with and
without it (about 5 s each). The rows move M3's and M4's arcs to take out the plan-end e-vector
error that the trims in the reserve would otherwise close at v |de| / 2: the trims must fall
over the six, and every mission must still meet the miss requirement. (With the 7.5 deg arcs
of session 14 one mission is too few: seeds 1 and 2 trim a little more with the rows, seeds 3-6
much less.) The closing-manoeuvres-only rule itself
is the doctest "feedback: only the closing manoeuvres re-target the plan-end e-vector".
"""

from __future__ import annotations

import math

import pytest

from ground.scenario import load_scenario
from ground.simulation import SimulationSettings, simulate

SEEDS = range(1, 7)


@pytest.fixture(scope="module")
def runs():
    sc = load_scenario(None)
    return {flag: [simulate(sc, "feedback", seed=seed, alpha_deg=10.0,
                            settings=SimulationSettings(retarget_e=flag)) for seed in SEEDS]
            for flag in (False, True)}


def _total(rs, key):
    return sum(r.dv_breakdown[key] for r in rs)


def test_retarget_e_is_the_default():
    assert SimulationSettings().retarget_e is True


def test_retarget_e_flies_consistent_missions(runs):
    for r in runs[True]:
        b = r.dv_breakdown
        assert all(math.isfinite(v) for v in r.final_r_eci_m)
        assert b["arcs_commanded"] + b["coast_burns"] + b["trims"] == pytest.approx(
            r.dv_commanded_mps, abs=1e-9)
        # The issue-6 miss requirement (1 km) with room.
        assert r.miss_distance_m < 300.0


def test_retarget_e_moves_the_e_vector_out_of_the_trims(runs):
    off, on = runs[False], runs[True]
    dv_off, dv_on = (sum(r.dv_used_mps for r in rs) for rs in (off, on))
    print(f"six missions: trims {_total(off, 'trims'):.3f} -> {_total(on, 'trims'):.3f} m/s, "
          f"corrections {_total(off, 'corrections_net'):.3f} -> "
          f"{_total(on, 'corrections_net'):.3f} m/s, dv {dv_off:.3f} -> {dv_on:.3f} m/s")
    # The closing arcs answer the e error (sum |c| grows in every mission), and the reserve
    # inherits less of it (measured: trims 9.57 -> 4.65 m/s, dv 237.34 -> 234.84 m/s over the
    # six; 30 missions at 10 deg: trims 1.75 -> 0.73 m/s each, docs/closed-loop.md
    # "Session 14").
    for r_off, r_on in zip(off, on, strict=True):
        assert r_on.dv_breakdown["corrections_abs"] > r_off.dv_breakdown["corrections_abs"]
    assert _total(on, "trims") < 0.9 * _total(off, "trims")
    assert dv_on < dv_off
