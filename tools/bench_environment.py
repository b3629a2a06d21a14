"""Benchmark: the full truth force model over the default scenario's 30-day window, no burns.

J2-J6, Harris-Priester drag, SRP with conical shadow, Sun and Moon. Prints steps, force
evaluations and wall time (best of several runs), and the same propagation with gravity alone in
the same run, so the cost of the environment reads as a ratio. Target: under 1 s on one core.

    .venv/bin/python tools/bench_environment.py
"""

from __future__ import annotations

import time

import numpy as np

from flight import _core
from ground.frames import state_from_mean
from ground.scenario import load_scenario
from ground.truth import force_model_for

REPEATS = 5


def best_time(force: _core.ForceModel, s0, duration_s: float):
    best, stats = float("inf"), None
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        _, _, stats = _core.propagate(np.asarray(s0.r_eci), np.asarray(s0.v_eci), duration_s,
                                      force, _core.PropagatorOptions())
        best = min(best, time.perf_counter() - t0)
    return best, stats


def main() -> None:
    scenario = load_scenario()
    s0 = state_from_mean(scenario.initial.elements)
    duration = scenario.window_s
    full = force_model_for(scenario)
    gravity_only = _core.ForceModel(full.gravity)
    t_full, st_full = best_time(full, s0, duration)
    t_grav, st_grav = best_time(gravity_only, s0, duration)
    days = duration / 86400.0
    print(f"default scenario, {days:.0f} days, no burns, best of {REPEATS}")
    print(f"  full model (J2-J6, Harris-Priester, SRP+shadow, Sun+Moon): {t_full:.3f} s, "
          f"{st_full.steps_accepted} steps ({st_full.steps_rejected} rejected), "
          f"{st_full.rhs_evals} force evaluations, "
          f"{1e9 * t_full / st_full.rhs_evals:.0f} ns per evaluation")
    print(f"  gravity only (J2-J6):                                        {t_grav:.3f} s, "
          f"{st_grav.steps_accepted} steps, {st_grav.rhs_evals} force evaluations")
    print(f"  environment cost ratio full / gravity-only: {t_full / t_grav:.1f}x")
    print(f"  target < 1 s: {'met' if t_full < 1.0 else 'NOT met'}")


if __name__ == "__main__":
    main()
