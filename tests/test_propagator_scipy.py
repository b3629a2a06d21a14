"""C++ truth propagator (flight._core) against SciPy's DOP853 on an independent NumPy force model.

- The DOP853 tableau in core_cpp/sim/dop853.hpp equals SciPy's transcription value by value.
- The NumPy reference gravity (tools/reference_gravity.py) equals the C++ field.
- Two hours at 750 km with J2-J6 (and with RTN thrust): positions agree to < 1 cm, and the
  accepted/rejected step counts are within 5% of SciPy's at the same rtol/atol.
- propagate_many samples agree with separate propagations and reject bad grids.
"""

from __future__ import annotations

import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.integrate._ivp import dop853_coefficients as sc

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
import reference_gravity as rg  # noqa: E402

from flight import _core  # noqa: E402

TWO_HOURS = 7200.0


def leo_state(e: float = 0.001, nu_deg: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    el = _core.ClassicalElements(
        _core.R_EARTH + 750e3,
        e,
        math.radians(98.4),
        math.radians(30.0),
        math.radians(90.0),
        math.radians(nu_deg),
    )
    s = _core.classical_to_cartesian(el)
    return np.asarray(s.r_eci), np.asarray(s.v_eci)


# ----------------------------------------------------------------------------- tableau


def _cpp_tableau() -> dict[str, float]:
    text = (ROOT / "core_cpp" / "sim" / "dop853.hpp").read_text()
    block = text[
        text.index("namespace dop853_tableau {") : text.index("}  // namespace dop853_tableau")
    ]
    pairs = re.findall(r"inline constexpr double (\w+) = ([-+0-9.eE]+);", block)
    return {name: float(value) for name, value in pairs}


def _split_stage_pair(digits: str) -> tuple[int, int]:
    """'1413' -> (14, 13): the unique split with 2 <= i <= 16 and 1 <= j < i."""
    splits = []
    for k in range(1, len(digits)):
        if digits[k] == "0":
            continue
        i, j = int(digits[:k]), int(digits[k:])
        if 2 <= i <= 16 and 1 <= j < i:
            splits.append((i, j))
    assert len(splits) == 1, digits
    return splits[0]


def test_dop853_tableau_matches_scipy_transcription():
    tab = _cpp_tableau()
    assert len(tab) == 154  # 13 c, 74 a, 8 b, 3 bhh, 8 er, 48 d
    seen_a, seen_d, seen_e5 = set(), set(), set()
    bhh = {}
    for name, value in tab.items():
        m = re.fullmatch(r"(a|bhh|b|c|er|d)(\d+)", name)
        assert m, name
        kind, digits = m.groups()
        if kind == "c":
            ref = sc.C[int(digits) - 1]
        elif kind == "a":
            i, j = _split_stage_pair(digits)
            ref = sc.A[i - 1, j - 1]
            seen_a.add((i - 1, j - 1))
        elif kind == "b":
            ref = sc.B[int(digits) - 1]
        elif kind == "bhh":
            bhh[int(digits)] = value
            continue
        elif kind == "er":
            ref = sc.E5[int(digits) - 1]
            seen_e5.add(int(digits) - 1)
        else:  # dIJ: I in 4..7 is the polynomial term, J the stage
            row, stage = int(digits[0]), int(digits[1:])
            ref = sc.D[row - 4, stage - 1]
            seen_d.add((row - 4, stage - 1))
        assert value == pytest.approx(ref, rel=1e-15, abs=1e-300), name
    # Every non-zero SciPy coefficient has its counterpart (nothing left out).
    for i, j in zip(*np.nonzero(sc.A), strict=True):
        if i != sc.N_STAGES:  # row 12 holds the weights b
            assert (i, j) in seen_a, f"a{i + 1}{j + 1} missing"
    assert {tuple(x) for x in np.argwhere(sc.D)} == seen_d
    assert set(np.nonzero(sc.E5)[0]) == seen_e5
    # The order-3 estimator: E3 = b - bhh at stages 1, 9, 12.
    e3 = sc.B.copy()
    e3[0] -= bhh[1]
    e3[8] -= bhh[2]
    e3[11] -= bhh[3]
    np.testing.assert_allclose(e3, sc.E3[:-1], rtol=1e-15, atol=1e-17)
    assert math.fsum(sc.B) == pytest.approx(1.0, abs=1e-15)


# ----------------------------------------------------------------------------- force model


def test_reference_zonal_coefficients_equal_the_cpp_constants():
    for n, name in zip(range(2, 7), ("J2", "J3", "J4", "J5", "J6"), strict=True):
        assert rg.J[n] == pytest.approx(getattr(_core, name), rel=1e-15)
    assert rg.MU_EARTH == _core.MU_EARTH
    assert rg.R_EARTH == _core.R_EARTH


def test_reference_gravity_equals_cpp_field():
    rng = np.random.default_rng(20270301)
    for _ in range(200):
        d = rng.normal(size=3)
        r = d / np.linalg.norm(d) * rng.uniform(_core.R_EARTH, 4.2e7)
        for degree in (0, 2, 3, 4, 5, 6):
            a_cpp = np.asarray(_core.zonal_acceleration(r, degree))
            for field in (rg.zonal_acceleration, rg.zonal_acceleration_scalar):
                a_ref = field(r, degree)
                assert np.linalg.norm(a_cpp - a_ref) <= 1e-14 * np.linalg.norm(a_ref)
            assert _core.zonal_potential(r, degree) == pytest.approx(
                rg.zonal_potential(r, degree), rel=1e-14
            )


# ----------------------------------------------------------------------------- propagation


def _compare(force: _core.ForceModel, degree: int, accel_rtn, r0, v0, rtol, atol):
    opts = _core.PropagatorOptions(rtol=rtol, atol=atol)
    r, _v, st = _core.propagate(r0, v0, TWO_HOURS, force, opts)
    sol = solve_ivp(
        rg.make_rhs(degree, accel_rtn),
        (0.0, TWO_HOURS),
        np.concatenate((r0, v0)),
        method="DOP853",
        rtol=rtol,
        atol=atol,
    )
    assert sol.success
    acc, rej = rg.scipy_step_counts(sol)
    dr = np.linalg.norm(np.asarray(r) - sol.y[:3, -1])
    return dr, st, acc, rej


@pytest.mark.parametrize("gravity,degree", [("point", 0), ("j2", 2), ("j2-j6", 6)])
@pytest.mark.parametrize("e", [0.001, 0.1])
def test_two_hours_agree_with_scipy(gravity, degree, e):
    r0, v0 = leo_state(e)
    force = _core.ForceModel(_core.gravity_model_from_name(gravity))
    dr, st, acc, rej = _compare(force, degree, None, r0, v0, 1e-12, 1e-6)
    # Measured: |dr| ~ 1e-7 m; accepted steps 65 vs 64 (e = 0.001), no rejections. The bound is
    # 100x the measured agreement, so a mm-level step-control or dense-output bug fails.
    assert dr < 1e-5
    assert abs(st.steps_accepted - acc) <= max(1, 0.05 * acc)
    assert abs((st.steps_accepted + st.steps_rejected) - (acc + rej)) <= max(1, 0.05 * (acc + rej))


@pytest.mark.parametrize("rtol,atol", [(1e-9, 1e-9), (1e-10, 1e-6), (1e-12, 1e-9), (1e-13, 1e-6)])
def test_step_counts_track_scipy_across_tolerances(rtol, atol):
    r0, v0 = leo_state(0.001)
    dr, st, acc, rej = _compare(
        _core.ForceModel(_core.GravityModel.j2_j6), 6, None, r0, v0, rtol, atol
    )
    assert abs(st.steps_accepted - acc) <= max(1, 0.05 * acc)
    assert abs(st.steps_rejected - rej) <= max(2, 0.05 * acc)
    # Both are solutions at this tolerance: the difference is bounded by the global error.
    assert dr < max(0.01, 1e4 * rtol * 7e6 / 1e3)


def test_rtn_thrust_agrees_with_scipy():
    r0, v0 = leo_state(0.001)
    a_rtn = np.array([2e-5, 1e-4, -5e-5])  # m/s^2: a 12 kg CubeSat at ~1 mN
    force = _core.ForceModel(_core.GravityModel.j2_j6, a_rtn)
    dr, st, acc, rej = _compare(force, 6, a_rtn, r0, v0, 1e-12, 1e-6)
    assert dr < 0.01
    assert abs(st.steps_accepted - acc) <= max(1, 0.05 * acc)
    assert abs(st.steps_rejected - rej) <= 2
    # The thrust moved the orbit: far more than the agreement.
    r_free, _, _ = _core.propagate(r0, v0, TWO_HOURS, _core.ForceModel(_core.GravityModel.j2_j6))
    r_thr, _, _ = _core.propagate(r0, v0, TWO_HOURS, force)
    assert np.linalg.norm(np.asarray(r_thr) - np.asarray(r_free)) > 100.0


# ----------------------------------------------------------------------------- sampling


def test_propagate_many_matches_separate_propagations():
    r0, v0 = leo_state(0.001)
    force = _core.ForceModel(_core.GravityModel.j2_j6)
    t_grid = np.arange(0.0, 3 * 3600.0 + 1.0, 60.0)
    states = _core.propagate_many(r0, v0, t_grid, force)
    assert states.shape == (t_grid.size, 6)
    np.testing.assert_array_equal(states[0, :3], r0)
    for k in (1, 17, 90, t_grid.size - 1):
        r, v, _ = _core.propagate(r0, v0, float(t_grid[k]), force)
        # Dense output (order 7) is accurate to about the local tolerance, ~1e-5 m here.
        assert np.linalg.norm(states[k, :3] - np.asarray(r)) < 1e-4
        assert np.linalg.norm(states[k, 3:] - np.asarray(v)) < 1e-7
    r_end, _, _ = _core.propagate(r0, v0, float(t_grid[-1]), force)
    np.testing.assert_array_equal(states[-1, :3], np.asarray(r_end))  # same steps


def test_propagate_many_rejects_bad_grids_and_states():
    r0, v0 = leo_state(0.001)
    for grid in ([0.0, 10.0, 5.0], [-1.0, 0.0], [0.0, float("nan")], np.zeros((2, 2))):
        with pytest.raises(_core.InputError):
            _core.propagate_many(r0, v0, np.asarray(grid, dtype=float))
    with pytest.raises(_core.InputError):
        _core.propagate_many(np.array([1.0, 0.0, 0.0]), v0, np.array([0.0, 1.0]))
    with pytest.raises(_core.InputError):
        _core.propagate(r0, v0, -1.0)
    with pytest.raises(ValueError):  # InputError is a ValueError
        _core.propagate(r0, v0, 10.0, _core.ForceModel(), _core.PropagatorOptions(rtol=0.0))
    with pytest.raises(_core.InputError):
        _core.gravity_model_from_name("j2-j8")


def test_propagator_class_backward_and_interpolate():
    r0, v0 = leo_state(0.001)
    p = _core.Propagator(_core.ForceModel(_core.GravityModel.j2_j6))
    p.reset(r0, v0, 50.0)
    p.propagate_to(50.0 + 86400.0)
    p.propagate_to(50.0)
    assert p.time() == 50.0
    s = p.state()
    assert np.linalg.norm(np.asarray(s.r_eci) - r0) < 1e-3
    mid = p.interpolate(60.0)
    assert np.all(np.isfinite(mid.r_eci))
    with pytest.raises(_core.InputError):
        p.interpolate(1e6)
    st = p.stats()
    assert st.steps_accepted > 1000 and st.rhs_evals > 12 * st.steps_accepted
