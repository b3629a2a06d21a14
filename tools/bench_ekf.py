"""Benchmark: one EKF predict + GNSS update cycle, C++ flight core vs filterpy, same model.

Three figures, measured in the same run on the same data (2000 cycles, 10 s steps, 750 km):

- ``filterpy (NumPy model)``: filterpy's ExtendedKalmanFilter with the same process model
  (J2, drag, biased thrust, RK4 + STM) written in NumPy, as a ground-side Python filter would
  run it; before timing, its f and F are checked against the C++ ones (max relative
  difference printed, must be < 1e-10). This is the like-for-like figure for the >= 50x target.
- ``filterpy (C++ model)``: the same filterpy filter fed f and F from the bindings (one
  ekf_propagate call per cycle), as in tests/test_ekf_filterpy.py: it times filterpy's numpy
  filter arithmetic alone, with the model already in C++.
  Both: per-cycle wall time with time.perf_counter_ns, median.
- ``C++ via Python``: Ekf.predict + Ekf.update_gnss called from Python, per-cycle median.
  Includes the pybind11 call and numpy conversion overhead.
- ``C++ native``: Ekf.time_cycles runs all N cycles in one native loop and times it with
  std::chrono::steady_clock inside the call, so no Python runs between cycles; the figure is
  the loop time / N, median over repeats (each repeat restarts from the same reset state).

Ratios filterpy / C++ are printed for every pair.

Usage: python tools/bench_ekf.py [--cycles N] [--repeats R] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from flight import _core
from flight.ekf import (
    EkfSettings,
    ekf_measurement_noise,
    ekf_process,
    ekf_process_noise,
    make_ekf,
)
from ground.bench import NumpyEkfModel, numpy_model_difference

NS = 1_000_000_000
DT = 10.0
H = np.hstack([np.eye(6), np.zeros((6, 3))])


def scenario(n: int, cfg):
    rng = np.random.default_rng(7)
    el = _core.ClassicalElements(_core.R_EARTH + 750e3, 0.001, math.radians(98.4), 0.5, 1.5, 0.0)
    s = _core.classical_to_cartesian(el, _core.MU_EARTH)
    x = np.concatenate([s.r_eci, s.v_eci, [0.05, -0.03, 1.0]])
    u = np.zeros((n, 3))
    u[: n // 10, 1] = 4.2e-3  # 10 % of the cycles thrusting
    meas = np.zeros((n, 6))
    for k in range(n):
        x = ekf_process(x, DT, u[k], cfg)
        meas[k] = x[:6] + np.array([5.0] * 3 + [0.05] * 3) * rng.standard_normal(6)
    x0 = np.concatenate([s.r_eci, s.v_eci, [0.0, 0.0, 1.0]])
    p0 = np.diag([100.0] * 3 + [0.01] * 3 + [math.radians(3.0) ** 2] * 2 + [0.25])
    t = np.arange(1, n + 1, dtype=np.int64) * 10 * NS
    return x0, p0, t, u, meas


def bench_filterpy(cfg, x0, p0, u, meas, model: NumpyEkfModel | None = None) -> list[int]:
    """filterpy with the model from the C++ bindings (model None) or from NumPy."""
    prop = ((lambda x, uk: _core.ekf_propagate(x, DT, uk, cfg)) if model is None
            else (lambda x, uk: model.propagate(x, DT, uk)))

    class ModelEkf(ExtendedKalmanFilter):
        def predict_x(self, uk=0):
            self.x = self.x_next[:, None]

    f = ModelEkf(dim_x=9, dim_z=6)
    f.x = x0[:, None].copy()
    f.P = p0.copy()
    f.R = ekf_measurement_noise(cfg)
    hj = lambda _x: H  # noqa: E731
    hx = lambda x: H @ x  # noqa: E731
    times = []
    for k in range(len(u)):
        z = meas[k][:, None]
        t0 = time.perf_counter_ns()
        f.x_next, f.F = prop(f.x[:, 0], u[k])  # f(x) and F = df/dx at the prior, one RK4 pass
        f.Q = ekf_process_noise(DT, cfg)
        f.predict(u[k])
        f.update(z, HJacobian=hj, Hx=hx)
        times.append(time.perf_counter_ns() - t0)
    return times


def bench_cpp_python(settings, x0, p0, t, u, meas) -> list[int]:
    ekf = make_ekf(settings)
    ekf.reset(x0, p0, 0)
    r = np.ascontiguousarray(meas[:, :3])
    v = np.ascontiguousarray(meas[:, 3:])
    times = []
    for k in range(len(t)):
        tk, uk, rk, vk = int(t[k]), u[k], r[k], v[k]
        t0 = time.perf_counter_ns()
        ekf.predict(tk, uk)
        ekf.update_gnss(tk, rk, vk)
        times.append(time.perf_counter_ns() - t0)
    return times


def bench_cpp_native(settings, x0, p0, t, u, meas, repeats: int) -> list[float]:
    ekf = make_ekf(settings)
    per_cycle = []
    for _ in range(repeats):
        ekf.reset(x0, p0, 0)
        per_cycle.append(ekf.time_cycles(t, u, meas) / len(t))
    return per_cycle


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=21)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    settings = EkfSettings(gate_nis=math.inf)  # filterpy has no gate: same work on both sides
    cfg = settings.to_core()
    x0, p0, t, u, meas = scenario(args.cycles, cfg)

    native_s = statistics.median(bench_cpp_native(settings, x0, p0, t, u, meas, args.repeats))
    cpp_py_us = statistics.median(bench_cpp_python(settings, x0, p0, t, u, meas)) / 1e3
    fp_us = statistics.median(bench_filterpy(cfg, x0, p0, u, meas)) / 1e3
    model = NumpyEkfModel(cfg)
    model_diff = numpy_model_difference(model, cfg, x0, dt_s=DT, u_thrust=u[0])
    if not model_diff < 1e-10:
        raise SystemExit(f"NumPy model disagrees with the C++ model: {model_diff:.2e}")
    fpn_us = statistics.median(bench_filterpy(cfg, x0, p0, u, meas, model)) / 1e3
    native_us = native_s * 1e6
    out = {
        "cycles": args.cycles,
        "filterpy_us": fp_us,
        "filterpy_numpy_model_us": fpn_us,
        "numpy_vs_cpp_model_max_rel_diff": model_diff,
        "ratio_filterpy_numpy_model_over_cpp_native": fpn_us / native_us,
        "cpp_via_python_us": cpp_py_us,
        "cpp_native_us": native_us,
        "ratio_filterpy_over_cpp_via_python": fp_us / cpp_py_us,
        "ratio_filterpy_over_cpp_native": fp_us / native_us,
        "native_target_us": 5.0,
        "ratio_target": 50.0,
    }
    if args.json:
        print(json.dumps(out))
        return
    print(f"EKF predict+update, median per cycle over {args.cycles} cycles (750 km, dt 10 s):")
    print(f"  filterpy EKF, model f/F in NumPy (rel. diff to C++ {model_diff:.1e}): "
          f"{fpn_us:9.2f} us")
    print(f"  filterpy EKF, model f/F from the C++ bindings:           {fp_us:9.2f} us")
    print(f"  C++ core called from Python (predict + update_gnss):     {cpp_py_us:9.2f} us")
    print(f"  C++ core native loop (Ekf.time_cycles, steady_clock):    {native_us:9.2f} us")
    print(f"  ratio filterpy (NumPy model) / C++ native:     {fpn_us / native_us:7.1f}x"
          "   (target >= 50x)")
    print(f"  ratio filterpy (NumPy model) / C++ via Python: {fpn_us / cpp_py_us:7.1f}x")
    print(f"  ratio filterpy (C++ model) / C++ native:       {fp_us / native_us:7.1f}x"
          "   (filter arithmetic only)")
    print(f"  ratio filterpy (C++ model) / C++ via Python:   {fp_us / cpp_py_us:7.1f}x")
    print(f"  native under 5 us: {'yes' if native_us < 5.0 else 'NO'}")


if __name__ == "__main__":
    main()
