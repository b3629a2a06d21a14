"""Re-plans continue the plan they replace (PlanRequest::hybrid_phase_hint_rad, planner.hpp).

A state on the plan's own path, re-planned to the same target over the rest of the window, must
give back the plan's remainder. Without the hint the planner re-derived the hybrid's RAAN
split from its linearised closed form (about 1 % off the full model's) and opened every re-plan
with a new M2 normal arc of 0.065 m/s after 1 day, growing as 1 / tau to 0.092 m/s after 8 days:
the recurring arc of feedback's re-plans (docs/planner.md "Re-plans", docs/closed-loop.md
"dv budget").
"""

from __future__ import annotations

import dataclasses
import math

import pytest

from flight import _core
from flight.errors import InputError
from ground.planning import config_from_scenario
from ground.scenario import load_scenario

DAY = 86400.0


def _first_order(d: _core.MeanElements) -> _core.MeanElements:
    """First-order mean elements whose drift-consistent a is d.a (the tick's fixed point)."""
    m = _core.MeanElements(d.a, d.ex, d.ey, d.i, d.raan, d.u)
    for _ in range(6):
        m.a += d.a - _core.plan_drift_elements(m, 6)[0].a
    return m


@pytest.fixture(scope="module")
def first():
    sc = load_scenario(None)
    window = 29 * DAY
    plan = _core.Planner(config_from_scenario(sc).to_core()).plan(
        _core.PlanRequest(sc.initial.elements, sc.target.elements, window))
    assert plan.transfer.hybrid
    return sc, plan, window


def _replan(first, t_s, hint):
    sc, plan, window = first
    est = _first_order(_core.propagate_plan(plan, t_s))
    tgt = _first_order(_core.j2_secular_propagate(plan.target_drift, t_s))
    cfg = config_from_scenario(sc).to_core()
    cfg.mass_kg = next(a for a in plan.arcs if a.t_start_s >= t_s).mass_kg
    req = _core.PlanRequest(est, tgt, window - t_s)
    if hint:
        req.hybrid_phase_hint_rad = plan.maneuvers[3].phase_rad
    remainder = sum(math.hypot(*a.dv_rtn_mps) for a in plan.arcs if a.t_start_s >= t_s)
    return _core.Planner(cfg).plan(req), remainder


@pytest.mark.parametrize("t_days", [1.0, 8.0])
def test_a_replan_on_the_plans_own_path_gives_back_its_remainder(first, t_days):
    new, remainder = _replan(first, t_days * DAY, hint=True)
    old, _ = _replan(first, t_days * DAY, hint=False)
    m2_new, m2_old = new.maneuvers[1].dv_mps, old.maneuvers[1].dv_mps
    print(f"t = {t_days} d: remainder {remainder:.4f} m/s; re-plan with the hint "
          f"{new.total_dv_mps:.4f} (M2 {m2_new:.5f}), without {old.total_dv_mps:.4f} "
          f"(M2 {m2_old:.4f})")
    assert m2_old > 0.05  # the recurring arc the hint removes (0.065 / 0.092 m/s measured)
    assert m2_new < 2e-3
    assert new.total_dv_mps == pytest.approx(remainder, abs=2e-3)
    # M4 is the old plan's: same phase, same dv.
    assert new.maneuvers[3].phase_rad == pytest.approx(first[1].maneuvers[3].phase_rad,
                                                       abs=1e-12)
    assert new.maneuvers[3].dv_mps == pytest.approx(first[1].maneuvers[3].dv_mps, rel=2e-4)


def test_a_bad_phase_hint_is_refused(first):
    sc, _plan, window = first
    req = _core.PlanRequest(sc.initial.elements, sc.target.elements, window)
    req.hybrid_phase_hint_rad = math.radians(85.0)
    with pytest.raises(InputError, match="hybrid_phase_hint_rad"):
        _core.Planner(config_from_scenario(sc).to_core()).plan(req)


@pytest.fixture(scope="module")
def first_oblique():
    sc = dataclasses.replace(load_scenario(None), arcs="oblique")
    window = 29 * DAY
    plan = _core.Planner(config_from_scenario(sc).to_core()).plan(
        _core.PlanRequest(sc.initial.elements, sc.target.elements, window))
    assert plan.transfer.hybrid and plan.maneuvers[0].n_arcs == 0
    return sc, plan, window


@pytest.mark.parametrize("t_days", [1.0, 8.0])
def test_an_oblique_replan_gives_back_its_remainder(first_oblique, t_days):
    """The same for oblique plans (PlannerConfig.oblique_arcs), whose M4 arcs carry M3's
    tangential change: with the hint the re-plan is the remainder to 1e-7 m/s (measured), the
    new M2 arcs carry nothing, and M4 keeps its phase and dv."""
    new, remainder = _replan(first_oblique, t_days * DAY, hint=True)
    old, _ = _replan(first_oblique, t_days * DAY, hint=False)
    print(f"oblique, t = {t_days} d: remainder {remainder:.6f} m/s; re-plan with the hint "
          f"{new.total_dv_mps:.6f}, without {old.total_dv_mps:.6f}")
    assert old.total_dv_mps - remainder > 2e-3  # what the hint saves (3e-3 to 1.8e-2 m/s)
    assert new.total_dv_mps == pytest.approx(remainder, abs=1e-6)
    assert new.maneuvers[1].dv_mps < 1e-6
    assert new.maneuvers[3].phase_rad == pytest.approx(first_oblique[1].maneuvers[3].phase_rad,
                                                       abs=1e-12)
    assert new.maneuvers[3].dv_mps == pytest.approx(first_oblique[1].maneuvers[3].dv_mps,
                                                    rel=2e-4)
    assert all(a.axis == _core.ArcAxis.oblique for a in new.arcs)
