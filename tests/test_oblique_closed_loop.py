"""Feedback flies oblique-arc plans (scenario planner.arcs = "oblique", PlannerConfig
oblique_arcs; docs/planner.md "Oblique arcs", docs/closed-loop.md "Session 12: oblique
arcs").

One 30-day full-force mission of the default scenario at alpha = 0, seed 1, with each plan
(about 5 s each). Measured: separate plan 35.79 m/s, 37.37 m/s used, 65.2 m miss; oblique plan
26.52 m/s, 28.12 m/s used, 64.1 m miss. The closed loop keeps the plan's quarter less dv and
the miss stays far inside the 1 km of the issue.
"""

from __future__ import annotations

import dataclasses

import pytest

from ground.scenario import load_scenario
from ground.simulation import simulate


@pytest.fixture(scope="module")
def runs():
    sc = load_scenario(None)
    return {arcs: simulate(dataclasses.replace(sc, arcs=arcs), "feedback", seed=1, alpha_deg=0.0)
            for arcs in ("separate", "oblique")}


def test_feedback_keeps_the_oblique_plans_saving(runs):
    sep, obl = runs["separate"], runs["oblique"]
    for arcs, r in runs.items():
        print(f"{arcs}: plan {r.dv_planned_mps:.3f} m/s, used {r.dv_used_mps:.3f} m/s, "
              f"miss {r.miss_distance_m:.1f} m, re-plans {r.replans}")
    assert obl.dv_planned_mps < 0.76 * sep.dv_planned_mps
    assert obl.dv_used_mps < 0.8 * sep.dv_used_mps
    assert obl.miss_distance_m < 1000.0 and sep.miss_distance_m < 1000.0
    assert obl.replans > 0


def test_the_oblique_breakdown_adds_up(runs):
    r = runs["oblique"]
    b = r.dv_breakdown
    assert b["planned"] + b["replan_delta"] - b["unflown"] == pytest.approx(b["arcs_nominal"],
                                                                           abs=1e-9)
    assert b["arcs_nominal"] + b["corrections_net"] == pytest.approx(b["arcs_commanded"],
                                                                     abs=1e-12)
    assert b["arcs_commanded"] + b["coast_burns"] + b["trims"] == pytest.approx(
        r.dv_commanded_mps, abs=1e-9)
    # Re-plans continue the oblique plan (the phase hint): they add little to the plan.
    assert b["replan_delta"] < 0.02 * b["planned"]
