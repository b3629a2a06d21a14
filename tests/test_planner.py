"""Planner API (flight.planner over cubecorr/planner.hpp): closure of its own model, the dv
table against the window and the direct baseline, structure, infeasible requests."""

import itertools
import math

import pytest

from flight import _core, planner
from flight.elements import MeanElements
from flight.errors import InputError

R_E = _core.R_EARTH
DAY = 86400.0


def mean(alt_km, i_deg, raan_deg, u_deg):
    return MeanElements(R_E + alt_km * 1e3, 0.0, 0.001, math.radians(i_deg),
                        math.radians(raan_deg), math.radians(u_deg))


INITIAL = mean(747.0, 98.38, 30.0, 0.0)  # ground/data/default_scenario.toml
TARGET = mean(750.0, 98.40, 30.5, 60.0)
CONFIG = planner.PlannerConfig(mass_kg=12.0, thrust_n=0.05, isp_s=220.0)


@pytest.mark.parametrize("mode", ["finite", "impulsive"])
def test_the_plans_own_secular_model_reaches_the_target_raan_and_u(mode):
    cfg = planner.PlannerConfig(12.0, 0.05, 220.0, mode=mode)
    p = planner.plan(INITIAL, TARGET, 30 * DAY, cfg)
    sc = planner.propagate_plan(p, p.window_s)
    tgt = _core.j2_secular_propagate(p.target_drift, p.window_s)
    d_raan = _core.wrap_pi(sc.raan - tgt.raan)
    d_u = _core.wrap_pi(sc.u - tgt.u)
    print(f"{mode}: closure dRAAN {d_raan:.2e} rad, du {d_u:.2e} rad")
    assert abs(d_raan) < 1e-6
    assert abs(d_u) < 1e-6
    assert abs(p.residuals.u_rad) < planner.PLAN_CLOSURE_TOL
    assert p.residuals.newton_iterations <= planner.PLAN_MAX_NEWTON_ITER
    # Halfway through the coast the gaps are still open: the closure is the burns' doing.
    mid = planner.propagate_plan(p, 15 * DAY)
    tgt_mid = _core.j2_secular_propagate(p.target_drift, 15 * DAY)
    assert abs(_core.wrap_pi(mid.raan - tgt_mid.raan)) > 1e-3


def dv_table(plane_change):
    cfg = planner.PlannerConfig(12.0, 0.05, 220.0, plane_change=plane_change)
    rows = {}
    for days in (7, 15, 30, 60):
        p = planner.plan(INITIAL, TARGET, days * DAY, cfg)
        rows[days] = (p.total_dv_mps, p.baseline.total_dv_mps, p.transfer.hybrid)
        print(f"{plane_change}: {days:3d} d: J2 {p.total_dv_mps:8.3f} m/s, baseline "
              f"{p.baseline.total_dv_mps:8.3f} m/s, hybrid {p.transfer.hybrid}")
    return rows


def test_dv_table_falls_with_the_window_and_is_below_the_baseline():
    """The issue's table (default scenario, finite burns). Measured 67.39 / 51.91 / 35.02 /
    19.02 m/s against the baseline's 71.89 / 67.50 / 66.78 / 66.78 m/s, all hybrid (with
    15 deg arcs instead of the default 7.5: 66.25 / 51.46 / 34.87 / 19.06 m/s)."""
    rows = dv_table("cheapest")
    j2 = [rows[d][0] for d in (7, 15, 30, 60)]
    assert all(b < a for a, b in itertools.pairwise(j2))
    for days in (7, 15, 30, 60):  # RAAN must change by 0.5 deg in every row
        assert rows[days][0] < rows[days][1]
    assert rows[30][0] == pytest.approx(35.02, abs=0.1)
    assert rows[7][0] == pytest.approx(67.39, abs=0.1)


def test_the_papers_node_sequence_alone_loses_to_the_baseline_below_17_days():
    """Why the hybrid exists: with RAAN moved by drift alone the four-burn sequence costs more
    than a direct plane change for short windows (measured 210.30 / 80.46 / 38.25 / 19.38 m/s;
    15 deg arcs: 194.99 / 77.02 / 37.88 / 19.37; docs/planner.md), and the hybrid is cheaper
    than it in every row."""
    nodes = dv_table("nodes")
    hybrid = dv_table("cheapest")
    assert not any(row[2] for row in nodes.values())
    assert nodes[7][0] > nodes[7][1]
    assert nodes[15][0] > nodes[15][1]
    assert nodes[30][0] < nodes[30][1]
    assert nodes[30][0] == pytest.approx(38.25, abs=0.1)
    for days in (7, 15, 30, 60):
        assert hybrid[days][0] < nodes[days][0]


def test_without_a_raan_gap_the_j2_plan_still_phases_and_costs_little():
    target = mean(750.0, 98.40, 30.0, 60.0)
    p = planner.plan(INITIAL, target, 30 * DAY, CONFIG)
    assert p.total_dv_mps < 5.0
    assert p.baseline.plane_change_dv_mps < 3.0


def test_structure_mirrors_the_core_and_waypoints_are_at_arc_ends():
    p = planner.plan(INITIAL, TARGET, 30 * DAY, CONFIG)
    assert [m.name for m in p.maneuvers] == list(planner.MANEUVER_NAMES)
    assert sum(m.n_arcs for m in p.maneuvers) == len(p.arcs)
    assert p.total_dv_mps == pytest.approx(sum(m.dv_mps for m in p.maneuvers))
    starts = [a.t_start_s for a in p.arcs]
    assert starts == sorted(starts)
    for arc in p.arcs:
        wp = planner.propagate_plan(p, arc.t_start_s + arc.duration_s)
        assert wp.a == pytest.approx(arc.waypoint.a, abs=1e-6)
        assert wp.i == pytest.approx(arc.waypoint.i, abs=1e-12)
        assert arc.axis == ("transverse" if arc.maneuver % 2 == 0 else "normal")
    assert p.transfer.k > 400
    assert p.final_mass_kg < 12.0


def test_thruster_mode_and_plane_change_are_validated():
    with pytest.raises(InputError, match="mode"):
        planner.PlannerConfig(12.0, 0.05, 220.0, mode="warp")
    with pytest.raises(InputError, match="plane_change must be one of cheapest, nodes"):
        planner.PlannerConfig(12.0, 0.05, 220.0, plane_change="apsides")
    with pytest.raises(InputError, match="oblique_arcs needs thruster mode 'finite'"):
        planner.PlannerConfig(12.0, 0.05, 220.0, mode="impulsive", oblique_arcs=True)
    with pytest.raises(InputError, match="oblique_arcs must be true or false"):
        planner.PlannerConfig(12.0, 0.05, 220.0, oblique_arcs="false")


@pytest.mark.parametrize(
    ("target", "days", "fragment", "window"),
    [
        (mean(750.0, 98.40, 50.0, 60.0), 2.0, "cos i_t", True),
        (mean(750.0, 98.40, 32.0, 60.0), 5.0, "arcs", True),
        (None, 1.0, "perigee", True),
        (TARGET, 0.0, "window must be finite and > 0 s (and at most kPlanMaxWindowS", False),
        (mean(750.0, 98.40, 30.5, math.nan), 30.0, "finite", False),
    ],
)
def test_infeasible_requests_name_the_cause(target, days, fragment, window):
    initial = INITIAL
    if target is None:  # a 170 deg phase gap in one day from 320 km: only a lower orbit works
        initial, target = mean(320.0, 98.0, 30.0, 0.0), mean(320.0, 98.0, 30.0, 170.0)
    with pytest.raises(InputError) as err:
        planner.plan(initial, target, days * DAY, CONFIG)
    msg = str(err.value)
    print(msg)
    assert fragment in msg
    assert ("shortest feasible window" in msg) == window
    assert "\n" not in msg


def test_bad_config_raises():
    with pytest.raises(InputError, match="planner configuration"):
        planner.plan(INITIAL, TARGET, 30 * DAY, planner.PlannerConfig(12.0, 0.0, 220.0))


def test_baseline_alone_matches_the_one_in_the_plan():
    p = planner.plan(INITIAL, TARGET, 30 * DAY, CONFIG)
    b = planner.plan_direct_baseline(INITIAL, TARGET, 30 * DAY, CONFIG)
    assert b.total_dv_mps == pytest.approx(p.baseline.total_dv_mps, rel=1e-12)
    assert b.plane_angle_rad == pytest.approx(math.radians(0.4948), abs=1e-4)
