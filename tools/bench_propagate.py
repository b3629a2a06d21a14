#!/usr/bin/env python3
"""Benchmark the C++ truth propagator against SciPy's DOP853 (a benchmark, not a test).

One day at 750 km altitude (a = R_E + 750 km, e = 0.001, i = 98.4 deg) with J2-J6 gravity:
flight._core.propagate (C++ DOP853) against scipy.integrate.solve_ivp(method="DOP853") on the
same force model written in NumPy (tools/reference_gravity.py), at the same rtol/atol.
Prints wall times (best of several repeats each), the speed ratio, both step counts and the
final position difference. Targets: >= 200x faster than SciPy, agreement < 1 m.

The target ratio is against the NumPy-array force model. SciPy is also timed with the same field
hand-written in scalar Python floats (about 5x cheaper per call than NumPy on 3-vectors), the
fastest pure-Python reference we have; that ratio is printed too, so that the speed-up is not
read as larger than it is.

    python tools/bench_propagate.py [--days 1] [--repeats 20] [--rtol 1e-12] [--atol 1e-6] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

sys.path.insert(0, str(Path(__file__).resolve().parent))
import reference_gravity as rg

from flight import _core


def initial_state() -> tuple[np.ndarray, np.ndarray]:
    el = _core.ClassicalElements(
        _core.R_EARTH + 750e3,
        0.001,
        math.radians(98.4),
        math.radians(30.0),
        math.radians(90.0),
        0.0,
    )
    s = _core.classical_to_cartesian(el)
    return np.asarray(s.r_eci), np.asarray(s.v_eci)


def best_of(fn, repeats: int) -> tuple[float, object]:
    best = math.inf
    result = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - t0)
    return best, result


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--days", type=float, default=1.0)
    ap.add_argument("--repeats", type=int, default=20, help="C++ repeats (best of)")
    ap.add_argument("--scipy-repeats", type=int, default=3, help="SciPy repeats (best of)")
    ap.add_argument("--rtol", type=float, default=1e-12)
    ap.add_argument("--atol", type=float, default=1e-6)
    ap.add_argument("--json", action="store_true", help="print one JSON object only")
    args = ap.parse_args(argv)

    r0, v0 = initial_state()
    y0 = np.concatenate((r0, v0))
    duration = args.days * 86400.0
    force = _core.ForceModel(_core.GravityModel.j2_j6)
    opts = _core.PropagatorOptions(rtol=args.rtol, atol=args.atol)

    t_cpp, (r_cpp, v_cpp, st) = best_of(
        lambda: _core.propagate(r0, v0, duration, force, opts), args.repeats
    )

    def run_scipy(scalar: bool):
        rhs = rg.make_rhs(degree=6, scalar=scalar)
        return solve_ivp(rhs, (0.0, duration), y0, method="DOP853", rtol=args.rtol, atol=args.atol)

    t_np, sol = best_of(lambda: run_scipy(False), args.scipy_repeats)
    t_sc, sol_sc = best_of(lambda: run_scipy(True), args.scipy_repeats)
    if not (sol.success and sol_sc.success):
        print(f"SciPy failed: {sol.message} / {sol_sc.message}", file=sys.stderr)
        return 1
    sp_acc, sp_rej = rg.scipy_step_counts(sol)
    dr = float(np.linalg.norm(np.asarray(r_cpp) - sol.y[:3, -1]))
    dv = float(np.linalg.norm(np.asarray(v_cpp) - sol.y[3:, -1]))
    dr_sc = float(np.linalg.norm(np.asarray(r_cpp) - sol_sc.y[:3, -1]))
    ratio = t_np / t_cpp
    ratio_sc = t_sc / t_cpp
    result = {
        "duration_s": duration,
        "rtol": args.rtol,
        "atol": args.atol,
        "cpp_wall_s": t_cpp,
        "scipy_numpy_wall_s": t_np,
        "scipy_scalar_wall_s": t_sc,
        "speed_ratio": ratio,
        "speed_ratio_vs_scalar_python": ratio_sc,
        "cpp_steps_accepted": st.steps_accepted,
        "cpp_steps_rejected": st.steps_rejected,
        "cpp_rhs_evals": st.rhs_evals,
        "scipy_steps_accepted": sp_acc,
        "scipy_steps_rejected": sp_rej,
        "scipy_rhs_evals": int(sol.nfev),
        "final_position_diff_m": dr,
        "final_velocity_diff_mps": dv,
        "final_position_diff_scalar_m": dr_sc,
        "target_ratio_met": ratio >= 200.0,
        "target_agreement_met": max(dr, dr_sc) < 1.0,
    }
    if args.json:
        print(json.dumps(result))
        return 0
    print(
        f"one {args.days:g}-day propagation, 750 km, e = 0.001, i = 98.4 deg, J2-J6, "
        f"rtol {args.rtol:g}, atol {args.atol:g}"
    )
    print(
        f"  C++ DOP853   : {t_cpp * 1e3:9.3f} ms (best of {args.repeats})  steps "
        f"{st.steps_accepted} + {st.steps_rejected} rejected, {st.rhs_evals} rhs"
    )
    print(
        f"  SciPy, NumPy : {t_np * 1e3:9.3f} ms (best of {args.scipy_repeats})  steps "
        f"{sp_acc} + {sp_rej} rejected, {sol.nfev} rhs"
    )
    print(f"  SciPy, scalar: {t_sc * 1e3:9.3f} ms (best of {args.scipy_repeats})")
    verdict = "met" if ratio >= 200.0 else "MISSED"
    print(f"  speed ratio  : {ratio:9.1f}x vs the NumPy field (target >= 200x: {verdict})")
    print(f"  speed ratio  : {ratio_sc:9.1f}x vs the scalar-Python field")
    agree = "met" if max(dr, dr_sc) < 1.0 else "MISSED"
    print(
        f"  final |dr|   : {dr:.3e} m, |dv| {dv:.3e} m/s (scalar field: {dr_sc:.3e} m; "
        f"target < 1 m: {agree})"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
