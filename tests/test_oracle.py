"""The oracle corrector (ground/oracle.py) and the Python corrector trampoline (py_corrector.hpp).

A 3-day J2-J6 mission keeps it to seconds. Measured when written: alpha = 5 deg, seed 3:
open-loop 4.4e4 m, feedback 1.5e5 m, oracle 0.0 m (the clairvoyant shadow cancels the future
execution errors too).
"""

from __future__ import annotations

import gc
import tomllib

import numpy as np
import pytest

from flight import _core
from ground.scenario import scenario_from_dict
from ground.simulation import simulate
from tests.scenarios import SHORT_J2J6_MISSION


@pytest.fixture(scope="module")
def short():
    return scenario_from_dict(tomllib.loads(SHORT_J2J6_MISSION))


@pytest.fixture(scope="module")
def runs(short):
    return {c: simulate(short, c, seed=3, alpha_deg=5.0) for c in ("open-loop", "feedback",
                                                                    "oracle")}


def test_oracle_beats_feedback_and_open_loop(runs):
    miss = {c: r.miss_distance_m for c, r in runs.items()}
    print("alpha 5 deg, seed 3:", {c: f"{m:.1f} m" for c, m in miss.items()})
    assert miss["oracle"] < 0.1 * miss["feedback"]
    assert miss["oracle"] < 0.01 * miss["open-loop"]
    # Every arc decision was labelled: one record per arc, features finite.
    dec = runs["oracle"].decisions
    assert len(dec) == runs["oracle"].arcs_flown
    assert all(np.all(np.isfinite(d.features)) and d.features.shape == (_core.NN_FEATURES,)
               for d in dec)
    # The shooting never makes the shadow miss worse than no correction.
    assert all(d.miss_after_m <= d.miss_before_m + 1e-6 for d in dec)


def test_achieved_dv_feature_tracks_the_flown_arcs(runs):
    # Feature 20-22 (estimated achieved dv) against 17-19 (commanded): they agree to within the
    # execution error (alpha = 5 deg: |error| ~ 0.09 |dv|) plus the estimate's noise.
    f = np.array([d.features for d in runs["oracle"].decisions])
    cmd, ach = f[1:, 17:20], f[1:, 20:23]
    have = np.linalg.norm(ach, axis=1) > 0
    assert have.sum() >= len(f) - 3
    err = np.linalg.norm(ach[have] - cmd[have], axis=1) / np.linalg.norm(cmd[have], axis=1)
    print("achieved vs commanded, relative:", np.round(err, 3))
    assert np.median(err) < 0.5


class _Failing(_core.Corrector):
    def __init__(self) -> None:
        super().__init__("failing")

    def decide(self, inp):
        raise ZeroDivisionError("boom in decide")


class _Recorder(_core.Corrector):
    def __init__(self) -> None:
        super().__init__("recorder")
        self.seen = []

    def decide(self, inp):
        self.seen.append((inp.before_arc, inp.arc_index, _core.nn_features(inp)))
        adj = _core.Adjustment()
        adj.dv_correction_rtn_mps = np.zeros(3)
        return adj


def _fsw_with(short, corrector):
    from ground.simulation import SimulationSettings, fsw_config

    fsw = _core.FlightSoftware(fsw_config(short, SimulationSettings(), "open-loop"), corrector)
    x0 = np.zeros(9)
    from ground.frames import state_from_mean
    s = state_from_mean(short.initial.elements)
    x0[:3], x0[3:6], x0[8] = np.asarray(s.r_eci), np.asarray(s.v_eci), 1.0
    p0 = np.diag([25.0] * 3 + [0.0025] * 3 + [3e-4] * 2 + [0.25])
    fsw.start(_core.PlanRequest(short.initial.elements, short.target.elements, short.window_s),
              x0, p0, 0)
    return fsw


def test_python_corrector_lives_as_long_as_the_tick(short):
    fsw = _fsw_with(short, _Recorder())  # no other reference to the corrector
    gc.collect()
    for _ in range(3):
        fsw.tick(fsw.next_event_ns())
    # keep_alive: the Python object still answers (it would crash or fail if collected).
    assert fsw.counters.decisions >= 1 and fsw.counters.corrector_failures == 0


def test_python_exception_is_kept_and_the_plan_flown(short):
    bad = _Failing()
    fsw = _fsw_with(short, bad)
    while fsw.counters.decisions == 0:
        fsw.tick(fsw.next_event_ns())
    assert fsw.counters.corrector_failures == 1
    assert "ZeroDivisionError" in bad.python_error and "boom in decide" in bad.python_error
    bad.clear_python_error()
    assert bad.python_error == ""
