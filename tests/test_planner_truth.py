"""The J2 plan flown in the truth model: J2-J6 gravity only, exact burns.

The default scenario's plan is flown with the C++ truth propagator (point mass + J2..J6,
DOP853). Finite burns are constant RTN accelerations dv / duration over each arc (the plan's
T/m at the arc's mass); impulsive burns add dv in the instantaneous RTN frame. The target slot is
a reference spacecraft started from the target's mean elements converted to osculating at the
epoch, in the same gravity. Miss = |r_sc - r_slot| at the window end.

Measured (x86-64). The planner's default (cheapest) plan is the hybrid sequence, transfer at
737 km: impulsive 149 m (RTN -24, 116, -90 m), finite 104 m (RTN 3, 65, -81 m; with 15 deg arcs
instead of the default 7.5: 144 m, RTN -20, 117, -81 m). The paper's node sequence
(plane_change="nodes", transfer at 726 km): impulsive 200 m (RTN -15, 176, -94 m), finite 244 m
(RTN -13, 222, -101 m; 15 deg arcs: 341 m, RTN -55, 320, -102 m). The remainder is what the
first-order J2 secular model cannot see: J4 and J2^2 secular rates differ between the transfer
orbit and the 750 km slot (RAAN -1.4e-5 rad over 30 days at 726 km; less at 737 km), and J3
keeps the eccentricity frozen where Kozai turns it.
"""

import math

import numpy as np
import pytest

from flight import _core, planner
from ground.frames import osculating_state, rtn_matrix
from ground.scenario import load_scenario

OPTS = _core.PropagatorOptions(rtol=1e-12, atol=1e-6)
GRAVITY = _core.GravityModel.j2_j6


def propagate(r, v, t0, t1, accel_rtn=(0.0, 0.0, 0.0)):
    if t1 == t0:
        return r, v
    prop = _core.Propagator(_core.ForceModel(GRAVITY, np.asarray(accel_rtn)), OPTS)
    prop.reset(r, v, t0)
    prop.propagate_to(t1)
    s = prop.state()
    return np.asarray(s.r_eci), np.asarray(s.v_eci)


def fly(plan, initial_mean):
    """Fly the plan's arcs in the truth model; returns the state at the window end."""
    r, v = osculating_state(initial_mean)
    t = 0.0
    for arc in plan.arcs:
        r, v = propagate(r, v, t, arc.t_start_s)
        t = arc.t_start_s
        dv = np.asarray(arc.dv_rtn_mps)
        if plan.mode == "impulsive":
            v = v + rtn_matrix(r, v) @ dv
        else:
            assert arc.duration_s > 0.0
            # Constant RTN acceleration: the thrust over the arc's mass (dv / duration).
            assert np.linalg.norm(dv) / arc.duration_s == pytest.approx(arc.accel_mps2,
                                                                          rel=1e-9)
            r, v = propagate(r, v, t, t + arc.duration_s, dv / arc.duration_s)
            t += arc.duration_s
    return propagate(r, v, t, plan.window_s)


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(None)


def slot_at_end(sc):
    r, v = osculating_state(sc.target.elements)
    return propagate(r, v, 0.0, sc.window_s)


# The bound (1 km) and the measured miss, pinned to +-20 m so that a regression that
# stays under 1 km still fails.
@pytest.mark.parametrize(("plane_change", "mode", "bound_m", "measured_m"),
                         [("cheapest", "impulsive", 1000.0, 149.0),
                          ("cheapest", "finite", 1000.0, 104.0),
                          ("nodes", "impulsive", 1000.0, 200.0),
                          ("nodes", "finite", 1000.0, 244.0)])
def test_default_scenario_ends_within_1_km_of_the_target_slot(scenario, plane_change, mode,
                                                               bound_m, measured_m):
    sc = scenario
    cfg = planner.PlannerConfig(sc.spacecraft.mass_kg, sc.thruster.thrust_n, sc.thruster.isp_s,
                                mode=mode, plane_change=plane_change)
    plan = planner.plan(sc.initial.elements, sc.target.elements, sc.window_s, cfg)
    assert plan.transfer.hybrid == (plane_change == "cheapest")
    r, _v = fly(plan, sc.initial.elements)
    rs, vs = slot_at_end(sc)
    miss = float(np.linalg.norm(r - rs))
    rtn = rtn_matrix(rs, vs).T @ (r - rs)
    print(f"{plane_change} {mode}: miss {miss:.1f} m, RTN {rtn.round(1)}, "
          f"dv {plan.total_dv_mps:.3f} m/s")
    assert miss < bound_m
    assert abs(miss - measured_m) < 20.0
    # Without the plan the spacecraft is thousands of km away: the test can fail.
    r0, _ = propagate(*osculating_state(sc.initial.elements), 0.0, sc.window_s)
    assert np.linalg.norm(r0 - rs) > 1.0e6


def test_the_oblique_plan_ends_within_1_km_of_the_target_slot(scenario):
    """The oblique-arc plan (PlannerConfig.oblique_arcs: M1 inside M2, M3 inside M4) flown the
    same way. Measured: 101.2 m for 25.93 m/s (15 deg arcs: 100.6 m, RTN 7, 66, -76 m, for
    25.87 m/s), against the separate arcs' 104 m for 35.02 m/s: the transfer is the same
    (737 km), and the a change now comes in the first and last hours instead of an hour before
    and after the plane changes."""
    sc = scenario
    cfg = planner.PlannerConfig(sc.spacecraft.mass_kg, sc.thruster.thrust_n, sc.thruster.isp_s,
                                oblique_arcs=True)
    plan = planner.plan(sc.initial.elements, sc.target.elements, sc.window_s, cfg)
    assert {a.axis for a in plan.arcs} == {"oblique"}
    r, _v = fly(plan, sc.initial.elements)
    rs, _vs = slot_at_end(sc)
    miss = float(np.linalg.norm(r - rs))
    print(f"oblique finite: miss {miss:.1f} m, dv {plan.total_dv_mps:.3f} m/s")
    assert miss < 1000.0
    assert abs(miss - 100.6) < 20.0
    assert plan.total_dv_mps < 0.75 * planner.plan(
        sc.initial.elements, sc.target.elements, sc.window_s,
        planner.PlannerConfig(sc.spacecraft.mass_kg, sc.thruster.thrust_n,
                              sc.thruster.isp_s)).total_dv_mps


def test_the_drift_consistent_a_predicts_the_differential_drift(scenario):
    """Two orbits with the same first-order mean elements but 60 deg apart in u drift apart in
    the J2-J6 truth (1.02e-2 rad = 0.59 deg in 30 days here); the energy-based mean a of the
    planner predicts that drift, the first-order mean a does not (docs/planner.md)."""
    sc = scenario
    tau = sc.window_s
    m_a = sc.target.elements
    m_b = _core.MeanElements(m_a.a, m_a.ex, m_a.ey, m_a.i, m_a.raan, 0.0)
    finals, predicted = [], []
    for m in (m_a, m_b):
        r, v = propagate(*osculating_state(m), 0.0, tau)
        finals.append(_core.osculating_to_mean(_core.cartesian_to_qns(_core.CartesianState(r, v))))
        drift, _ = planner.drift_elements(m)
        predicted.append(_core.j2_secular_propagate(drift, tau))
    truth = _core.wrap_pi((finals[0].u - finals[1].u) - (m_a.u - m_b.u))
    model = _core.wrap_pi((predicted[0].u - predicted[1].u) - (m_a.u - m_b.u))
    first_order = 0.0  # the same first-order mean a: no differential drift predicted
    print(f"differential u drift: truth {truth:.3e} rad, drift-a model {model:.3e} rad")
    assert abs(truth - first_order) > 5e-3  # 0.59 deg: the first-order a is not enough
    assert abs(truth - model) < 2e-5        # measured 6e-6 rad (40 m)
    assert math.isfinite(model)
