"""The closed loop (ground/simulation.py, C++ fsw_tick.hpp): truth model <-> flight software.

Measured when the tests were written (x86-64, 2-core machine; docs/closed-loop.md):
- zero-error, J2-J6 gravity only, open-loop: 142.9 m miss (RTN -20, 117, -80 m), the planner
  test's 144 m (tests/test_planner_truth.py flies constant accelerations, this loop constant
  thrust with mass depletion and Tsiolkovsky durations); dv used = planned = 34.867 m/s (the
  planner's hybrid sequence; with the paper's node sequence it was 340.2 m and 37.883 m/s).
- alpha = 10 deg, J2-J6 only, seeds 1-3: open-loop misses by thousands of km, feedback by km.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from flight import _core
from flight.errors import InputError
from ground.frames import rtn_matrix
from ground.run_kinds import RUN_KINDS
from ground.scenario import load_scenario
from ground.simulation import SimulationSettings, simulate, with_alpha
from ground.slot import distance_to_orbit


@pytest.fixture(scope="module")
def j2j6_only():
    sc = load_scenario(None)
    return replace(sc, environment=replace(sc.environment, drag="none", srp=False,
                                           third_body=False))


@pytest.fixture(scope="module")
def zero_error_open_loop(j2j6_only):
    return simulate(j2j6_only, "open-loop", seed=1, alpha_deg=0.0)


def test_zero_error_open_loop_reproduces_the_planner_truth_result(zero_error_open_loop):
    r = zero_error_open_loop
    print(f"open-loop zero error: miss {r.miss_distance_m:.1f} m, RTN "
          f"{np.round(r.miss_rtn_m, 1)}, dv {r.dv_used_mps:.4f}/{r.dv_planned_mps:.4f} m/s, "
          f"{r.wall_s:.2f} s")
    assert r.miss_distance_m < 1000.0  # measured 103.4 m (planner test: 104 m)
    # Same figure as the planner's own truth test to within 20 m: the same physics.
    assert abs(r.miss_distance_m - 104.0) < 20.0
    # The tick commanded exactly the plan, and the truth achieved it (rocket equation).
    assert r.dv_commanded_mps == pytest.approx(r.dv_planned_mps, rel=1e-12)
    assert r.dv_used_mps == pytest.approx(r.dv_planned_mps, rel=1e-9)
    assert r.propellant_kg == pytest.approx(
        12.0 * (1.0 - math.exp(-r.dv_planned_mps / (220.0 * 9.80665))), rel=1e-9)
    assert r.replans == 0 and r.fsw_counters["dv_corrections_mps"] == 0.0
    assert r.arcs_flown == r.fsw_counters["commands"] > 8
    # The filter tracked: almost every fix accepted (the 99.9 % gate rejects ~0.1 %).
    c = r.fsw_counters
    assert c["fixes_accepted"] > 0.99 * c["fixes_offered"]
    # Final mean-element errors are small and consistent with the miss.
    e = r.final_mean_element_errors
    assert abs(e["a_m"]) < 5.0 and abs(e["u_rad"]) < 1e-4 and abs(e["raan_rad"]) < 5e-5


def test_the_figures_of_merit_are_consistent(zero_error_open_loop):
    r = zero_error_open_loop
    # The miss vector in RTN has the same length; the distance to the orbit is at most the
    # distance to the slot (the slot is a point of its orbit).
    assert np.linalg.norm(r.miss_rtn_m) == pytest.approx(r.miss_distance_m, rel=1e-12)
    assert r.final_distance_to_orbit_m <= r.miss_distance_m + 1e-6
    assert r.min_distance_to_orbit_m <= r.final_distance_to_orbit_m
    # The time series is thinned to one sample an hour.
    assert len(r.series["t_s"]) == pytest.approx(30 * 24, abs=2)
    # Without the plan the spacecraft ends thousands of km from the slot (the miss can fail).
    assert max(r.series["dist_to_slot_m"]) > 1e6


def test_distance_to_orbit_is_the_out_of_plane_and_radial_offset():
    # Circular slot orbit of radius 7e6 m in the x-y plane.
    r0 = 7.0e6
    v0 = math.sqrt(_core.MU_EARTH / r0)
    slot = np.array([[r0, 0.0, 0.0, 0.0, v0, 0.0]])
    # A point 100 m above the plane and 50 m outside the circle, anywhere along it: 111.8 m.
    p = np.array([[(r0 + 50.0) * math.cos(1.0), (r0 + 50.0) * math.sin(1.0), 100.0]])
    assert distance_to_orbit(p, slot)[0] == pytest.approx(math.hypot(100.0, 50.0), rel=1e-6)
    assert rtn_matrix(slot[0, :3], slot[0, 3:]) == pytest.approx(np.eye(3))


def test_feedback_beats_open_loop_at_alpha_10_deg(j2j6_only):
    rows = []
    for seed in (1, 2, 3):
        ol = simulate(j2j6_only, "open-loop", seed=seed, alpha_deg=10.0)
        fb = simulate(j2j6_only, "feedback", seed=seed, alpha_deg=10.0)
        rows.append((seed, ol.miss_distance_m, fb.miss_distance_m, ol.dv_used_mps,
                     fb.dv_used_mps, fb.dv_planned_mps, fb.replans))
        print(f"seed {seed}: open-loop {ol.miss_distance_m / 1e3:.1f} km, feedback "
              f"{fb.miss_distance_m / 1e3:.2f} km, dv {fb.dv_used_mps:.2f} (open-loop "
              f"{ol.dv_used_mps:.2f}, planned {fb.dv_planned_mps:.2f}) m/s, "
              f"{fb.replans} re-plans")
    for seed, ol_miss, fb_miss, *_ in rows:
        assert fb_miss < ol_miss, f"seed {seed}"
    # On average by more than a factor of 10.
    assert np.mean([r[2] for r in rows]) < 0.1 * np.mean([r[1] for r in rows])


def test_same_seed_same_result_and_a_mission_run_kind(j2j6_only):
    params = {"scenario": {"environment": {"drag": "none", "srp": False,
                                           "third_body": False}},
              "controller": "feedback", "seed": 5, "alpha_deg": 5.0,
              "alt_min_km": 700.0, "alt_max_km": 800.0}
    a = RUN_KINDS["mission"](params)
    b = RUN_KINDS["mission"](dict(params))
    assert a == b  # bit-identical (campaign resume relies on it)
    assert 700.0 <= a["alt_km"] <= 800.0
    assert a["seed"] == 5 and a["controller"] == "feedback"
    assert "dispersion" in RUN_KINDS


@pytest.mark.parametrize("alpha", [-1.0, math.nan, math.inf, 91.0])
def test_bad_alpha_is_refused(j2j6_only, alpha):
    with pytest.raises(InputError, match="alpha"):
        with_alpha(j2j6_only, alpha)


def test_unknown_controllers_are_refused(j2j6_only):
    with pytest.raises(InputError, match="must be one of"):
        simulate(j2j6_only, "pid")


def test_a_run_below_the_altitude_floor_ends_with_status_reentry(j2j6_only):
    # A floor of 740 km: the plan's first arcs lower the orbit to the 726 km transfer orbit.
    r = simulate(j2j6_only, "open-loop", seed=1, alpha_deg=0.0,
                 settings=SimulationSettings(altitude_floor_m=740e3))
    assert r.status == "reentry"
    assert 0.0 < r.end_t_s < 2.0 * 86400.0
    assert np.linalg.norm(r.final_r_eci_m) - _core.R_EARTH < 740e3
    assert r.as_dict()["status"] == "reentry"
    ok = simulate(j2j6_only, "open-loop", seed=1, alpha_deg=0.0,
                  settings=SimulationSettings(altitude_floor_m=700e3))
    assert ok.status == "ok" and ok.end_t_s == j2j6_only.window_s


def test_the_terminal_trim_closes_the_alpha_20_deg_miss_full_force_model():
    # The accuracy target (mean miss <= 1 km at alpha = 20 deg, full force model) is
    # measured over 100 runs in docs/closed-loop.md; this pins it on two fixed seeds. Without
    # the trim reserve feedback ends ~100 km off (the late M3/M4 arcs' execution errors).
    sc = load_scenario(None)
    rows = []
    for seed in (1, 2):
        trim = simulate(sc, "feedback", seed=seed, alpha_deg=20.0)
        plain = simulate(sc, "feedback", seed=seed, alpha_deg=20.0,
                         settings=SimulationSettings(trim_reserve_s=0.0))
        rows.append((trim.miss_distance_m, plain.miss_distance_m))
        print(f"seed {seed}: trim {trim.miss_distance_m:.0f} m ({trim.fsw_counters['trims']} "
              f"trims, {trim.fsw_counters['dv_trims_mps']:.2f} m/s), no trim "
              f"{plain.miss_distance_m / 1e3:.1f} km; dv {trim.dv_used_mps:.2f} / "
              f"{plain.dv_used_mps:.2f} m/s")
        assert trim.fsw_counters["trims"] > 0
        assert plain.fsw_counters["trims"] == 0
    assert np.mean([t for t, _ in rows]) < 1000.0
    assert all(t < 0.05 * p for t, p in rows)
