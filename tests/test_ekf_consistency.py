"""Statistical consistency of the flight EKF in a truth environment richer than its model.

Truth: the C++ DOP853 propagator (``flight._core.propagate_many``) with EGM2008 zonals J2..J6
and the burns' constant RTN acceleration, no drag (the truth model has none yet, so the true
drag scale is 0). The EKF models J2 only, plus drag with the scenario's Cd A / m: J3..J6
(about 2e-5 m/s^2 at 750 km) are the unmodelled dynamics its process noise has to cover.

Each of the 50 seeded runs (numpy Generator, seed = run index): a 750 km, e = 0.001, 98.4 deg
orbit with random RAAN, argument of perigee and anomaly; a 5 deg thrust misalignment in a random
direction of the thruster frame; GNSS 5 m / 0.05 m/s (1 sigma per axis) every 10 s; 2.5 h:

    0-15 min coast | 15-25 min burn +T | 25-45 coast | 45-55 burn +T | 55-70 coast |
    70-100 min GNSS outage (30 min) | 100-150 min coast with GNSS

Burns: 50 mN on 12 kg (4.17e-3 m/s^2) along track. Initial estimate drawn from p0 around the
truth (sigma 10 m, 0.1 m/s, k_drag 0.5); the bias starts at 0 with sigma 5/sqrt(2) deg per angle,
so the 5 deg misalignment is exactly consistent with p0 (E|b|^2 / sigma^2 = 2).

NEES/NIS bounds (Bar-Shalom, Li & Kirubarajan 2001, §5.4.2): the epoch-wise average over N = 50
runs, N * avg ~ chi2(N * n), two-sided 95 %; the time average of that run-average must lie inside
the same interval (the time average only narrows its spread, so the test is conservative).
Measured with the default tuning (docs/ekf.md): NEES 9.31 in [7.86, 10.21], NIS 5.99 in
[5.08, 7.00]; the run-averaged NEES is inside the interval at 89 % of the epochs.
The whole module runs in about 2 s (the 50 runs are batched in C++ through Ekf.run_batch).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import chi2

from flight import _core
from flight.ekf import EkfSettings, EkfUpdateResult, ekf_thrust_rtn, make_ekf

N_RUNS = 50
DT_S = 10.0
NS = 1_000_000_000
N_STEPS = 900  # 2.5 h
BURNS = ((90, 150), (270, 330))  # step index ranges [start, end)
OUTAGE = (420, 600)  # 30 min without GNSS
A_THRUST = 0.050 / 12.0  # 50 mN on 12 kg [m/s^2]
MISALIGNMENT = math.radians(5.0)
SIG_R0, SIG_V0, SIG_B0, SIG_K0 = 10.0, 0.1, MISALIGNMENT / math.sqrt(2.0), 0.5
SETTINGS = EkfSettings()  # flight defaults: 5 m / 0.05 m/s, q_accel 2e-7 m^2/s^3, 99.9 % gate


def _truth(r0, v0, u, b_true):
    """Truth states at steps 1..N: DOP853 J2..J6, piecewise-constant RTN thrust."""
    out = np.zeros((N_STEPS, 6))
    r, v = r0, v0
    k = 0
    while k < N_STEPS:
        j = k
        while j < N_STEPS and np.array_equal(u[j], u[k]):
            j += 1
        a_rtn = ekf_thrust_rtn(u[k], b_true)  # same misalignment convention as the EKF
        force = _core.ForceModel(_core.GravityModel.j2_j6, a_rtn)
        seg = _core.propagate_many(r, v, DT_S * np.arange(1, j - k + 1), force)
        out[k:j] = seg
        r, v = seg[-1, :3], seg[-1, 3:]
        k = j
    return out


def _run(seed: int) -> dict:
    rng = np.random.default_rng(seed)
    el = _core.ClassicalElements(_core.R_EARTH + 750e3, 0.001, math.radians(98.4),
                                 *rng.uniform(0.0, 2.0 * math.pi, 3))
    s0 = _core.classical_to_cartesian(el, _core.MU_EARTH)
    phi = rng.uniform(0.0, 2.0 * math.pi)
    b_true = MISALIGNMENT * np.array([math.cos(phi), math.sin(phi)])
    u = np.zeros((N_STEPS, 3))
    for a, b in BURNS:
        u[a:b, 1] = A_THRUST
    valid = np.ones(N_STEPS, bool)
    valid[OUTAGE[0]:OUTAGE[1]] = False

    truth = _truth(np.asarray(s0.r_eci), np.asarray(s0.v_eci), u, b_true)
    x_true = np.zeros((N_STEPS, 9))
    x_true[:, :6] = truth
    x_true[:, 6:8] = b_true  # k_drag true = 0: no drag in the truth

    sig0 = np.array([SIG_R0] * 3 + [SIG_V0] * 3 + [SIG_B0] * 2 + [SIG_K0])
    p0 = np.diag(sig0**2)
    x0 = np.concatenate([s0.r_eci, s0.v_eci, [0.0, 0.0, 0.0]])
    x0[:6] += sig0[:6] * rng.standard_normal(6)
    x0[8] += SIG_K0 * rng.standard_normal()  # k around its true value 0
    noise = np.array([SETTINGS.sigma_pos_m] * 3 + [SETTINGS.sigma_vel_mps] * 3)
    meas = truth + noise * rng.standard_normal((N_STEPS, 6))

    ekf = make_ekf(SETTINGS)
    ekf.reset(x0, p0, 0)
    t_ns = np.arange(1, N_STEPS + 1, dtype=np.int64) * int(DT_S) * NS
    out = ekf.run_batch(t_ns, u, meas, valid)
    err = x_true - out["x"]
    nees = np.einsum("ki,ki->k", err, np.linalg.solve(out["P"], err[..., None])[..., 0])
    return {"err": err, "P": out["P"], "nees": nees, "nis": out["nis"], "result": out["result"],
            "x": out["x"], "counters": ekf.counters}


@pytest.fixture(scope="module")
def campaign() -> dict:
    runs = [_run(seed) for seed in range(N_RUNS)]
    return {
        "err": np.stack([r["err"] for r in runs]),  # (N_RUNS, N_STEPS, 9)
        "P": np.stack([r["P"] for r in runs]),
        "nees": np.stack([r["nees"] for r in runs]),
        "nis": np.stack([r["nis"] for r in runs]),
        "result": np.stack([r["result"] for r in runs]),
        "x": np.stack([r["x"] for r in runs]),
        "counters": [r["counters"] for r in runs],
    }


def _bounds(dof: int) -> tuple[float, float]:
    lo, hi = chi2.ppf([0.025, 0.975], N_RUNS * dof) / N_RUNS
    return float(lo), float(hi)


def test_time_averaged_nees_and_nis_inside_95pct_chi2_bounds(campaign):
    nees_avg = campaign["nees"].mean(axis=0)  # run average per epoch, 9 dof
    nis_avg = np.nanmean(campaign["nis"][:, ~np.isnan(campaign["nis"]).all(axis=0)], axis=0)
    lo9, hi9 = _bounds(9)
    lo6, hi6 = _bounds(6)
    frac = float(np.mean((nees_avg > lo9) & (nees_avg < hi9)))
    print(f"time-averaged NEES {nees_avg.mean():.2f} in [{lo9:.2f}, {hi9:.2f}], "
          f"NIS {nis_avg.mean():.2f} in [{lo6:.2f}, {hi6:.2f}]; "
          f"epochs with the run-averaged NEES inside: {frac:.0%}")
    assert lo9 < nees_avg.mean() < hi9
    assert lo6 < nis_avg.mean() < hi6
    # Every phase (coast, burns, outage, after it) is consistent too, not only the average:
    for a, b in ((0, 90), (90, 150), (150, 270), (270, 330), (330, 420), OUTAGE, (600, 900)):
        assert lo9 < nees_avg[a:b].mean() < hi9, (a, b, nees_avg[a:b].mean())


def test_position_rms_well_under_gnss_noise(campaign):
    # Converged epochs: from 25 min on (after the first burn), excluding the outage and the
    # first 10 min after it. GNSS noise: 5 m per axis.
    keep = np.zeros(N_STEPS, bool)
    keep[150:OUTAGE[0]] = True
    keep[OUTAGE[1] + 60:] = True
    err = campaign["err"][:, keep]
    rms_pos = float(np.sqrt(np.mean(err[..., :3] ** 2)))
    rms_vel = float(np.sqrt(np.mean(err[..., 3:6] ** 2)))
    print(f"converged RMS per axis: position {rms_pos:.2f} m (GNSS 5 m), "
          f"velocity {rms_vel * 1e3:.1f} mm/s (GNSS 50 mm/s)")
    assert rms_pos < 1.5  # measured 1.25 m
    assert rms_vel < 0.008  # measured 0.0063 m/s


def test_five_degree_misalignment_estimated_after_burns(campaign):
    x, cov, err = campaign["x"], campaign["P"], campaign["err"]
    # Before the first burn the bias is unobservable: its estimate and sigma do not move at all
    # (the bias columns of the STM are exactly zero without thrust).
    assert np.all(x[:, 89, 6:8] == 0.0)
    assert np.allclose(np.sqrt(cov[:, 89, 6, 6]), SIG_B0, rtol=1e-6)
    # After the two burns (end of the second one + 15 min coast, before the outage).
    k = 419
    b_err_deg = np.degrees(np.abs(err[:, k, 6:8]))
    b_norm_deg = np.degrees(np.linalg.norm(err[:, k, 6:8], axis=1))
    sigma_deg = np.degrees(np.sqrt(cov[:, k, 6, 6]))
    print(f"pointing bias error after burns over 50 runs: max per angle {b_err_deg.max():.2f} deg, "
          f"RMS {np.sqrt(np.mean(b_err_deg**2)):.2f} deg, max |error| {b_norm_deg.max():.2f} deg "
          f"(truth 5 deg); filter 1-sigma {sigma_deg.mean():.2f} deg")
    assert b_norm_deg.max() < 1.0  # measured 0.86 deg (from 5 deg)
    assert np.sqrt(np.mean(b_err_deg**2)) < 0.35  # measured 0.28 deg per angle
    assert np.all(sigma_deg < 0.3)  # measured 0.21 deg, from 3.54 deg


def test_30_min_outage_survived_with_growing_covariance(campaign):
    cov, err, result = campaign["P"], campaign["err"], campaign["result"]
    sig_pos = np.sqrt(np.trace(cov[:, :, :3, :3], axis1=2, axis2=3))  # (runs, steps) 3-D sigma
    a, b = OUTAGE
    # The covariance grows at every step of the outage, by more than 10x overall.
    assert np.all(np.diff(sig_pos[:, a - 1:b], axis=1) > 0.0)
    growth = sig_pos[:, b - 1] / sig_pos[:, a - 1]
    err_end = np.linalg.norm(err[:, b - 1, :3], axis=1)
    print(f"outage: 3-D position sigma {sig_pos[:, a - 1].mean():.1f} m -> "
          f"{sig_pos[:, b - 1].mean():.1f} m; error at its end {err_end.mean():.1f} m mean, "
          f"{err_end.max():.1f} m max")
    assert np.all(growth > 10.0)
    # The error stays inside the covariance (consistent through the outage) ...
    assert np.mean(err_end**2) < 1.5 * np.mean(sig_pos[:, b - 1] ** 2)
    # ... so the first measurement after it is accepted in every run (no gate lock-out),
    assert np.all(result[:, b] == int(EkfUpdateResult.accepted))
    # and the filter re-converges: 10 min later the error is back at its pre-outage level.
    pre = np.sqrt(np.mean(err[:, a - 90:a, :3] ** 2))
    post = np.sqrt(np.mean(err[:, b + 60:b + 150, :3] ** 2))
    print(f"position RMS per axis: {pre:.2f} m before the outage, {post:.2f} m 10-25 min after")
    assert post < 1.2 * pre
    assert np.all(sig_pos[:, b + 60] < 1.2 * sig_pos[:, a - 1])


def test_gate_rejects_about_one_good_measurement_in_a_thousand(campaign):
    counters = campaign["counters"]
    n_meas = N_RUNS * (N_STEPS - (OUTAGE[1] - OUTAGE[0]))
    gated = sum(c.meas_gated for c in counters)
    accepted = sum(c.meas_accepted for c in counters)
    print(f"gated {gated} of {n_meas} good measurements ({gated / n_meas:.2%}; 99.9 % gate)")
    assert accepted + gated == n_meas
    assert all(c.meas_non_finite == 0 and c.meas_numerical == 0 for c in counters)
    assert gated / n_meas < 0.003  # expected 0.1 % for a consistent filter; measured 0.09 %
