"""Cross-check of the flight EKF (C++) against filterpy's ExtendedKalmanFilter (test-only
reference) on the identical model.

filterpy is fed, from Python through the bindings, the same process map f(x, dt, u)
(``ekf_process``), the same Jacobian F (``ekf_jacobian``, the RK4 STM), the same Q(dt) and R.
What differs is only the filter arithmetic: filterpy's update computes S^-1 with
``linalg.inv`` and the gain K = P H^T S^-1 explicitly, the C++ core uses a Cholesky solve and
symmetrises P after each step.

Update form: filterpy's ``ExtendedKalmanFilter.update`` (filterpy 1.4.5, EKF.py) already uses
the Joseph form ``P = (I-KH) P (I-KH)^T + K R K^T`` (unlike many textbook listings), so both
filters run the same equations and the comparison needs no reformulation.

Gating: filterpy has none, so the comparison runs the C++ filter with ``gate_nis = inf`` and
asserts that every one of the 1000 measurements was accepted; the gate itself is tested in
core_cpp/tests/test_ekf.cpp and tests/test_ekf_consistency.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter

from flight import _core
from flight.ekf import (
    EkfSettings,
    EkfUpdateResult,
    ekf_jacobian,
    ekf_measurement_noise,
    ekf_process,
    ekf_process_noise,
    make_ekf,
)

NS = 1_000_000_000
DT = 10.0
N_CYCLES = 1000
RTOL = 1e-9  # the requirement; measured agreement is ~1e-13 (printed with -s)

H = np.hstack([np.eye(6), np.zeros((6, 3))])


class ModelEkf(ExtendedKalmanFilter):
    """filterpy EKF whose prediction is the C++ model's nonlinear map f(x, dt, u)."""

    def __init__(self, cfg: _core.EkfConfig) -> None:
        super().__init__(dim_x=9, dim_z=6)
        self.cfg = cfg
        self.dt = DT

    def predict_x(self, u=0) -> None:
        self.x = ekf_process(self.x[:, 0], self.dt, u, self.cfg)[:, None]

    def step(self, u: np.ndarray, z: np.ndarray) -> None:
        self.F = ekf_jacobian(self.x[:, 0], self.dt, u, self.cfg)  # F at the prior state
        self.Q = ekf_process_noise(self.dt, self.cfg)
        self.predict(u)  # predict_x(u), then P = F P F^T + Q
        self.update(z[:, None], HJacobian=lambda _x: H, Hx=lambda x: H @ x)


def rel_diff(a: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """|a - ref| / |ref| element-wise; where ref is exactly 0 (the bias before the first burn,
    with a diagonal p0, stays exactly 0 in both filters) the difference itself, which must be 0."""
    diff = np.abs(a - ref)
    scale = np.abs(ref)
    return np.where(scale > 0.0, diff / np.where(scale > 0.0, scale, 1.0),
                    np.where(diff > 0.0, np.inf, 0.0))


@pytest.fixture(scope="module")
def runs():
    settings = EkfSettings(gate_nis=math.inf, ballistic_m2kg=0.05)  # drag partials non-trivial
    cfg = settings.to_core()
    rng = np.random.default_rng(20270301)
    el = _core.ClassicalElements(_core.R_EARTH + 450e3, 0.001, math.radians(51.6), 0.4, 1.0, 2.0)
    s = _core.classical_to_cartesian(el, _core.MU_EARTH)
    truth = np.concatenate([s.r_eci, s.v_eci, [0.03, -0.02, 1.2]])
    u = np.zeros((N_CYCLES, 3))
    u[100:160, 1] = 4.2e-3  # along-track burns (50 mN on 12 kg): the bias becomes observable
    u[500:560, 1] = -4.2e-3
    u[800:830] = [1e-3, 0.0, 3e-3]  # a mixed radial/normal burn: the other thruster-frame branch
    sig = np.array([5.0] * 3 + [0.05] * 3)
    meas = np.zeros((N_CYCLES, 6))
    for k in range(N_CYCLES):
        truth = ekf_process(truth, DT, u[k], cfg)
        meas[k] = truth[:6] + sig * rng.standard_normal(6)

    dx0 = np.array([8.0, -5.0, 3.0, 0.05, 0.0, -0.03])  # initial error [m, m/s]
    x0 = np.concatenate([np.asarray(s.r_eci), np.asarray(s.v_eci), [0.0, 0.0, 1.0]])
    x0[:6] += dx0
    p0 = np.diag([100.0] * 3 + [0.01] * 3 + [math.radians(3.0) ** 2] * 2 + [0.25])

    ekf = make_ekf(settings)
    ekf.reset(x0, p0, 0)
    fp = ModelEkf(cfg)
    fp.x = x0[:, None].copy()
    fp.P = p0.copy()
    fp.R = ekf_measurement_noise(cfg)
    worst_x = 0.0
    worst_p = 0.0
    for k in range(N_CYCLES):
        t_ns = (k + 1) * 10 * NS
        ekf.predict(t_ns, u[k])
        assert ekf.update_gnss(t_ns, meas[k, :3], meas[k, 3:]) == EkfUpdateResult.accepted
        fp.step(u[k], meas[k])
        worst_x = max(worst_x, float(np.max(rel_diff(ekf.state, fp.x[:, 0]))))
        d = np.sqrt(np.diag(fp.P))
        worst_p = max(worst_p, float(np.max(np.abs(ekf.covariance - fp.P) / np.outer(d, d))))
    return {"ekf": ekf, "fp": fp, "worst_x": worst_x, "worst_p": worst_p, "truth": truth}


def test_filterpy_update_is_joseph_form():
    """The premise of the comparison: filterpy's EKF update is the Joseph form."""
    import inspect

    src = inspect.getsource(ExtendedKalmanFilter.update)
    assert "dot(I_KH, self.P).dot(I_KH.T) + dot(self.K, R).dot(self.K.T)" in src


def test_state_agrees_after_1000_cycles(runs):
    ekf, fp = runs["ekf"], runs["fp"]
    assert ekf.counters.meas_accepted == N_CYCLES
    rel = rel_diff(ekf.state, fp.x[:, 0])
    assert np.all(np.abs(fp.x[:, 0]) > 0.0)  # at the end every component is non-zero
    print(f"state: max relative difference after 1000 cycles {rel.max():.2e}, "
          f"worst over all cycles {runs['worst_x']:.2e}")
    # Element-wise relative, every component (r, v, both bias angles, k_drag are all non-zero).
    assert rel.max() < RTOL
    assert runs["worst_x"] < RTOL


def test_covariance_agrees_after_1000_cycles(runs):
    ekf, fp = runs["ekf"], runs["fp"]
    p_cpp, p_fp = ekf.covariance, fp.P
    # Diagonal: element-wise relative. Off-diagonal: relative to sqrt(P_ii P_jj), the scale of
    # the entry (an element-wise relative test on a near-zero correlation would measure rounding
    # noise, not agreement).
    diag_rel = np.abs(np.diag(p_cpp) - np.diag(p_fp)) / np.diag(p_fp)
    d = np.sqrt(np.diag(p_fp))
    corr_rel = np.abs(p_cpp - p_fp) / np.outer(d, d)
    print(f"covariance: max relative diag difference {diag_rel.max():.2e}, "
          f"max scaled off-diagonal {corr_rel.max():.2e}, worst over cycles {runs['worst_p']:.2e}")
    assert diag_rel.max() < RTOL
    assert corr_rel.max() < RTOL
    assert runs["worst_p"] < RTOL
    # Both filters actually converged (the comparison is not between two diverged runs).
    truth = runs["truth"]
    assert np.linalg.norm(ekf.state[:3] - truth[:3]) < 3.0 * math.sqrt(np.trace(p_cpp[:3, :3]))
    assert math.sqrt(p_cpp[6, 6]) < math.radians(0.5)
