"""Feedback's dv budget (ground.simulation.DvBreakdown) and what phase keeping saves.

One 30-day full-force mission of the default scenario at alpha = 0, seed 1, with and without
feedback's coast phase keeping (corrector.hpp FeedbackConfig::coast_phase_keeping; about 5 s
each). docs/closed-loop.md "dv budget".
"""

from __future__ import annotations

import pytest

from ground.scenario import load_scenario
from ground.simulation import SimulationSettings, simulate


@pytest.fixture(scope="module")
def runs():
    sc = load_scenario(None)
    return {keep: simulate(sc, "feedback", seed=1, alpha_deg=0.0,
                           settings=SimulationSettings(coast_phase_keeping=keep))
            for keep in (False, True)}


def test_the_breakdown_adds_up(runs):
    for r in runs.values():
        b = r.dv_breakdown
        assert b["planned"] == pytest.approx(r.dv_planned_mps, abs=1e-12)
        # Each re-plan swaps the old plan's remainder for the new plan's total.
        assert b["planned"] + b["replan_delta"] - b["unflown"] == pytest.approx(
            b["arcs_nominal"], abs=1e-9)
        assert b["arcs_nominal"] + b["corrections_net"] == pytest.approx(b["arcs_commanded"],
                                                                         abs=1e-12)
        assert b["arcs_commanded"] + b["coast_burns"] + b["trims"] == pytest.approx(
            r.dv_commanded_mps, abs=1e-9)
        assert b["replans"] == r.replans
        assert b["corrections_abs"] >= abs(b["corrections_net"])
    assert runs[False].dv_breakdown["n_coast_burns"] == 0


def test_replans_continue_the_old_plans_plane_change(runs):
    """With the old plan's M4 phase handed to the planner (PlanRequest::hybrid_phase_hint_rad)
    a re-plan no longer opens with a new ~0.07 m/s normal arc: the 16 re-plans cost 1.24 m/s
    before and 0.34 m/s after (seed 1, alpha = 0; docs/closed-loop.md "dv budget")."""
    for r in runs.values():
        b = r.dv_breakdown
        print(f"re-plans {b['replans']}, replan_delta {b['replan_delta']:.3f} m/s")
        assert b["replans"] >= 8
        assert b["replan_delta"] < 0.03 * b["replans"]


def test_phase_keeping_takes_the_coast_drift_off_the_trims(runs):
    """Without it the along-track drift after the last re-plan (drag, the a estimate) reaches
    the trim reserve, where one day is left to close it. Measured before re-plans kept the old
    plan's M4 phase: trims 1.22 -> 0.39 m/s, dv 38.86 -> 38.39 m/s; since then the re-plans add
    less drift and keeping saves less: trims 1.04 -> 0.54 m/s, dv 37.70 -> 37.59 m/s, misses
    65-66 m (docs/closed-loop.md "Session 4"). The bounds hold today's gain with margin: trims
    at most 60 %, dv at least 0.05 m/s lower."""
    off, on = runs[False], runs[True]
    print(f"trims {off.dv_breakdown['trims']:.2f} -> {on.dv_breakdown['trims']:.2f} m/s, "
          f"coast burns {on.dv_breakdown['coast_burns']:.2f} m/s, dv {off.dv_used_mps:.2f} -> "
          f"{on.dv_used_mps:.2f} m/s, miss {off.miss_distance_m:.0f} -> "
          f"{on.miss_distance_m:.0f} m")
    assert on.dv_breakdown["n_coast_burns"] > 0
    assert on.dv_breakdown["trims"] < 0.6 * off.dv_breakdown["trims"]
    assert on.dv_used_mps < off.dv_used_mps - 0.05
    assert on.miss_distance_m < 200.0 and off.miss_distance_m < 200.0
