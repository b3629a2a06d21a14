"""Planning a scenario: the flight planner's configuration from a scenario's spacecraft and
thruster, and the plan of its initial and target mean elements over its window."""

from __future__ import annotations

from flight import planner
from ground.scenario import Scenario


def config_from_scenario(sc: Scenario, plane_change: str = "cheapest") -> planner.PlannerConfig:
    """Planner settings from the scenario (raises ScenarioError when the thrust is 0).
    ``plane_change``: ``cheapest`` (pure or hybrid sequence) or ``nodes`` (the paper's)."""
    sc.require_thrust()
    return planner.PlannerConfig(
        mass_kg=sc.spacecraft.mass_kg,
        thrust_n=sc.thruster.thrust_n,
        isp_s=sc.thruster.isp_s,
        mode=sc.thruster.mode,
        plane_change=plane_change,
        oblique_arcs=sc.arcs == "oblique",
        arc_half_angle_rad=sc.arc_half_angle_rad,
    )


def plan_scenario(sc: Scenario, plane_change: str = "cheapest") -> planner.Plan:
    """The J2-optimised plan of the scenario."""
    return planner.plan(sc.initial.elements, sc.target.elements, sc.window_s,
                        config_from_scenario(sc, plane_change))
