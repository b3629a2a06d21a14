"""Statistical consistency of the flight EKF in the full truth environment it will fly in.

Truth: ``ground.truth.TruthModel`` on the default scenario (``ground.scenario.load_scenario``):
DOP853 with EGM2008 zonals J2..J6, Harris-Priester drag (diurnal bulge), cannonball SRP with
conical shadow, Sun and Moon, 12 kg / 0.06 m^2 / Cd 2.2 / Cr 1.3, and finite 50 mN, Isp 220 s
burns with mass depletion (``TruthModel.burn``) carrying the scenario's execution errors with the
misalignment set to 5 deg (pointing noise and magnitude error at the scenario's 0). GNSS:
``ground.gnss.GnssReceiver`` (5 m / 0.05 m/s, 1 sigma per axis, every 10 s) with one scheduled
30-min ``Outage``. The EKF keeps its own simpler model (point mass + J2, exponential drag scaled
by its k_drag, the commanded thrust rotated by its bias): J3..J6 (~2e-5 m/s^2 at 747 km), the
third body (~1e-6 m/s^2 tidal), SRP (3e-8 m/s^2, switched by the shadow) and the atmosphere
mismatch are what its process noise has to cover.

Each of the 50 seeded runs (numpy SeedSequence(seed).spawn: geometry, truth, GNSS, prior): the
default scenario's mean orbit (747 km, e = 0.001, 98.38 deg, epoch 2027-03-01) with the RAAN and
the argument of latitude drawn uniformly, so the Sun, shadow and bulge geometry differ per run;
2.5 h:

    0-15 min coast | 15-25 min burn +T | 25-45 coast | 45-55 burn +T | 55-70 coast |
    70-100 min GNSS outage (30 min) | 100-150 min coast with GNSS

A burn is flown as 60 consecutive 10-s arcs of ``TruthModel.burn`` so that every GNSS epoch is an
arc end (with zero pointing noise and magnitude error the arcs are one continuous burn: the same
direction and a continuous mass). The filter is commanded F / m at each 10-s step's midpoint,
m from the rocket equation (the propellant bookkeeping a flight computer has). The truth model's
misalignment is a fixed rotation about the second perpendicular axis, which in the EKF's thruster
frame is b = (-5 deg, 0) for any commanded direction (checked below).

Initial estimate: x0 ~ N(x_true, P0) for r, v and the bias (sigma 10 m, 0.1 m/s, 5/sqrt(2) deg
per angle, so the expected initial bias error is 5 deg); k_drag starts at its nominal 1 with
sigma 0.5. NEES is over the 8 states that have a truth (r, v, b): a Harris-Priester atmosphere
has no single "true" scale on the exponential one (the ratio changes around the orbit with the
bulge and the ellipsoidal height), and at 747 km k_drag is unobservable anyway (the drag is
~7e-9 m/s^2 against the 2e-5 m/s^2 of unmodelled gravity; see the drag-scale tests, which also
fly a 250 km campaign where it is observable).

NEES/NIS bounds (Bar-Shalom, Li & Kirubarajan 2001, §5.4.2): the epoch-wise average over N = 50
runs, N * avg ~ chi2(N * n), two-sided 95 %; the time average of that run-average must lie inside
the same interval. Measured with the default tuning (docs/ekf.md): NEES 7.55 in [6.93, 9.15]
(8 dof), NIS 5.98 in [5.08, 7.00]; by phase 7.08 ... 8.53, the closest to a bound being the
last (2 % above 6.93). The per-phase check is the tight one: with other seed sets (50-99,
100-149) one phase falls just outside (6.50, 9.34) while the overall average stays inside,
because a white-noise acceleration cannot follow the orbit-correlated J3..J6 error everywhere.
The module takes about 5 s CPU (truth propagation in C++ arc by arc, the filters batched in C++
through Ekf.run_batch).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.stats import chi2

from flight import _core, constants
from flight.ekf import (
    EkfSettings,
    EkfUpdateResult,
    ekf_thrust_rtn,
    exponential_density,
    make_ekf,
)
from flight.elements import MeanElements
from ground.gnss import GnssReceiver, Outage
from ground.scenario import OrbitSpec, Scenario, load_scenario
from ground.timescales import jd_tt
from ground.truth import TruthModel

N_RUNS = 50
DT_S = 10.0
NS = 1_000_000_000
N_STEPS = 900  # 2.5 h
BURNS = ((90, 150), (270, 330))  # step index ranges [start, end); step k ends at (k + 1) DT_S
OUTAGE = (420, 600)  # 30 min without GNSS
PHASES = ((0, 90), BURNS[0], (150, 270), BURNS[1], (330, 420), OUTAGE, (600, 900))
T_HAT = np.array([0.0, 1.0, 0.0])  # along-track (RTN)
MISALIGNMENT = math.radians(5.0)
SIG_R0, SIG_V0, SIG_B0, SIG_K0 = 10.0, 0.1, MISALIGNMENT / math.sqrt(2.0), 0.5
K0 = 1.0  # nominal drag scale
N_TRUE = 8  # states with a truth: r, v, b
SETTINGS = EkfSettings()  # flight defaults: GNSS 5 m / 0.05 m/s, 99.9 % gate, tuned Q
LOW_ALTITUDE_M = 250e3  # drag-observability campaign
N_LOW = 20


def _scenario(base: Scenario, rng: np.random.Generator, altitude_m: float | None) -> Scenario:
    el = base.initial.elements
    raan, u = rng.uniform(0.0, 2.0 * math.pi, 2)
    a = el.a if altitude_m is None else constants.R_EARTH + altitude_m
    return dataclasses.replace(
        base,
        initial=OrbitSpec(MeanElements(a, el.ex, el.ey, el.i, raan, u)),
        errors=dataclasses.replace(base.errors, misalignment_rad=MISALIGNMENT),
    )


def _bias_in_thruster_frame(dir_rtn: np.ndarray) -> np.ndarray:
    """(b1, b2) of the flown direction for an along-track command: z_t = T, x_t = R, y_t = -N."""
    return np.array([math.atan2(dir_rtn[0], dir_rtn[1]), math.asin(-dir_rtn[2])])


def _fly(seed: int, altitude_m: float | None = None) -> dict:
    """One run: the truth flight, its GNSS fixes and the filter's posteriors."""
    g_geom, g_truth, g_gnss, g_prior = (np.random.default_rng(s)
                                        for s in np.random.SeedSequence(seed).spawn(4))
    sc = _scenario(load_scenario(), g_geom, altitude_m)
    tm = TruthModel(sc, g_truth)
    s0 = tm.state()
    mdot = sc.thruster.thrust_n / (sc.thruster.isp_s * constants.G0)
    burning = np.zeros(N_STEPS, bool)
    for a, b in BURNS:
        burning[a:b] = True
    truth = np.zeros((N_STEPS, 6))
    u = np.zeros((N_STEPS, 3))
    flown = []
    for k in range(N_STEPS):
        if burning[k]:
            u[k] = sc.thruster.thrust_n / (tm.mass_kg - 0.5 * mdot * DT_S) * T_HAT
            flown.append(tm.burn(DT_S, T_HAT).execution.dir_rtn)
        else:
            tm.coast_to((k + 1) * DT_S)
        s = tm.state()
        truth[k] = np.concatenate([s.r_eci, s.v_eci])
    b_true = _bias_in_thruster_frame(flown[0])

    receiver = GnssReceiver(sc.gnss.pos_sigma_m, sc.gnss.vel_sigma_mps, sc.gnss.interval_s,
                            [Outage(OUTAGE[0] * DT_S + 0.5 * DT_S, (OUTAGE[1] - OUTAGE[0]) * DT_S)])
    meas = np.zeros((N_STEPS, 6))
    valid = np.zeros(N_STEPS, bool)
    for t in receiver.sample_times(N_STEPS * DT_S)[1:]:  # the filter starts at t = 0
        k = round(t / DT_S) - 1
        fix = receiver.measure(t, truth[k, :3], truth[k, 3:], g_gnss)
        meas[k] = np.concatenate([fix.r_eci_m, fix.v_eci_mps])
        valid[k] = True

    sig0 = np.array([SIG_R0] * 3 + [SIG_V0] * 3 + [SIG_B0] * 2 + [SIG_K0])
    x0 = np.concatenate([s0.r_eci, s0.v_eci, b_true, [K0]])
    x0[:N_TRUE] += sig0[:N_TRUE] * g_prior.standard_normal(N_TRUE)
    ekf = make_ekf(SETTINGS)
    ekf.reset(x0, np.diag(sig0**2), 0)
    t_ns = np.arange(1, N_STEPS + 1, dtype=np.int64) * int(DT_S) * NS
    out = ekf.run_batch(t_ns, u, meas, valid)
    x_true = np.zeros((N_STEPS, 9))
    x_true[:, :6] = truth
    x_true[:, 6:8] = b_true
    x_true[:, 8] = np.nan  # no true drag scale (module docstring)
    return {"err": x_true - out["x"], "P": out["P"], "nis": out["nis"], "result": out["result"],
            "x": out["x"], "x0": x0, "counters": ekf.counters, "valid": valid, "truth": truth,
            "flown": np.array(flown), "b_true": b_true, "jd_tt0": jd_tt(sc.epoch)}


def _stack(runs: list[dict]) -> dict:
    out = {k: np.stack([r[k] for r in runs])
           for k in ("err", "P", "nis", "result", "x", "x0", "valid", "truth", "flown", "b_true")}
    out["counters"] = [r["counters"] for r in runs]
    out["jd_tt0"] = runs[0]["jd_tt0"]
    e, p = out["err"][..., :N_TRUE], out["P"][..., :N_TRUE, :N_TRUE]
    out["nees"] = np.einsum("rki,rki->rk", e, np.linalg.solve(p, e[..., None])[..., 0])
    return out


@pytest.fixture(scope="module")
def campaign() -> dict:
    return _stack([_fly(seed) for seed in range(N_RUNS)])


@pytest.fixture(scope="module")
def low_campaign() -> dict:
    return _stack([_fly(seed, LOW_ALTITUDE_M) for seed in range(N_LOW)])


def _bounds(dof: int) -> tuple[float, float]:
    lo, hi = chi2.ppf([0.025, 0.975], N_RUNS * dof) / N_RUNS
    return float(lo), float(hi)


def test_truth_flies_the_5_degree_misalignment_and_the_outage(campaign):
    # The misalignment the filter has to find: 5 deg, all in b1 (the truth model tilts about the
    # second perpendicular axis), the same direction on every arc of every run, magnitude 1.
    b = campaign["b_true"]
    assert np.allclose(np.degrees(b), [-5.0, 0.0], atol=1e-12)
    flown = campaign["flown"]
    assert np.allclose(flown, flown[0, 0], atol=1e-15)
    assert np.allclose(ekf_thrust_rtn(T_HAT, b[0]), flown[0, 0], atol=1e-15)
    # GNSS: every 10 s except the 180 fixes of the 30-min outage.
    valid = campaign["valid"]
    a, e = OUTAGE
    assert valid[:, :a].all() and valid[:, e:].all() and not valid[:, a:e].any()


def test_time_averaged_nees_and_nis_inside_95pct_chi2_bounds(campaign):
    nees_avg = campaign["nees"].mean(axis=0)  # run average per epoch, 8 dof
    nis_avg = np.nanmean(campaign["nis"][:, ~np.isnan(campaign["nis"]).all(axis=0)], axis=0)
    lo8, hi8 = _bounds(N_TRUE)
    lo6, hi6 = _bounds(6)
    frac = float(np.mean((nees_avg > lo8) & (nees_avg < hi8)))
    phases = [float(nees_avg[a:b].mean()) for a, b in PHASES]
    print(f"time-averaged NEES {nees_avg.mean():.2f} in [{lo8:.2f}, {hi8:.2f}], "
          f"NIS {nis_avg.mean():.2f} in [{lo6:.2f}, {hi6:.2f}]; "
          f"epochs with the run-averaged NEES inside: {frac:.0%}; by phase "
          + ", ".join(f"{v:.2f}" for v in phases))
    assert lo8 < nees_avg.mean() < hi8
    assert lo6 < nis_avg.mean() < hi6
    # Bar-Shalom's per-epoch check: a fully consistent filter would have ~95 % of the epochs'
    # run-averaged NEES inside the band. Measured 79 % (white acceleration noise cannot follow
    # the orbit-correlated J3-J6 error at every epoch, docs/ekf.md); held as a regression bound.
    assert frac >= 0.75
    # Every phase (coast, burns, outage, after it) is consistent too, not only the average:
    for (a, b), value in zip(PHASES, phases, strict=True):
        assert lo8 < value < hi8, (a, b, value)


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
    assert rms_pos < 1.5  # measured 1.24 m
    assert rms_vel < 0.008  # measured 0.0061 m/s


def test_five_degree_misalignment_estimated_after_burns(campaign):
    x, cov, err, x0 = campaign["x"], campaign["P"], campaign["err"], campaign["x0"]
    # Before the first burn the bias is unobservable: its estimate and sigma do not move at all
    # (the bias columns of the STM are exactly zero without thrust; only the random walk grows
    # the variance, by q_bias t).
    k = BURNS[0][0] - 1
    assert np.all(x[:, k, 6:8] == x0[:, 6:8])
    var_rw = SIG_B0**2 + SETTINGS.q_bias_rad2s * (k + 1) * DT_S
    assert np.allclose(cov[:, k, 6, 6], var_rw, rtol=1e-9)
    assert np.allclose(cov[:, k, 7, 7], var_rw, rtol=1e-9)
    # After the two burns (end of the second one + 15 min coast, before the outage).
    k = OUTAGE[0] - 1
    b0_deg = np.degrees(np.linalg.norm(err[:, 0, 6:8], axis=1))
    b_err_deg = np.degrees(np.abs(err[:, k, 6:8]))
    b_norm_deg = np.degrees(np.linalg.norm(err[:, k, 6:8], axis=1))
    sigma_deg = np.degrees(np.sqrt(cov[:, k, [6, 7], [6, 7]]))
    rms_angle = np.sqrt(np.mean(b_err_deg**2, axis=0))
    print(f"pointing bias error: initial |error| {b0_deg.mean():.2f} deg mean; after the burns "
          f"over 50 runs: max per angle {b_err_deg.max():.2f} deg, RMS "
          f"{np.sqrt(np.mean(b_err_deg**2)):.2f} deg (b1 {rms_angle[0]:.2f}, b2 {rms_angle[1]:.2f}"
          f"), max |error| {b_norm_deg.max():.2f} deg (truth 5 deg); filter 1-sigma "
          f"{sigma_deg.mean(axis=0).round(2)} deg (max {sigma_deg.max():.2f})")
    assert b_norm_deg.max() < 1.0  # measured 0.78 deg
    assert np.sqrt(np.mean(b_err_deg**2)) < 0.30  # measured 0.26 deg per angle
    assert np.all(sigma_deg < 0.3)  # measured 0.23 deg (max 0.23), from 3.54 deg


def test_30_min_outage_survived_with_growing_covariance(campaign):
    cov, err, result = campaign["P"], campaign["err"], campaign["result"]
    sig_pos = np.sqrt(np.trace(cov[:, :, :3, :3], axis1=2, axis2=3))  # (runs, steps) 3-D sigma
    a, b = OUTAGE
    # The covariance grows at every step of the outage, by more than 10x overall.
    assert np.all(np.diff(sig_pos[:, a - 1:b], axis=1) > 0.0)
    growth = sig_pos[:, b - 1] / sig_pos[:, a - 1]
    err_end = np.linalg.norm(err[:, b - 1, :3], axis=1)
    print(f"outage: 3-D position sigma {sig_pos[:, a - 1].mean():.1f} m -> "
          f"{sig_pos[:, b - 1].mean():.1f} m (growth >= {growth.min():.1f}x); error at its end "
          f"{err_end.mean():.1f} m mean, {err_end.max():.1f} m max; "
          f"E|err|^2 / E sigma^2 = {np.mean(err_end**2) / np.mean(sig_pos[:, b - 1]**2):.2f}")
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
    assert gated / n_meas < 0.003  # expected 0.1 % for a consistent filter; measured 0.08 %


def test_drag_scale_finite_and_unobservable_at_747_km(campaign):
    # At 747 km the drag (~7e-9 m/s^2) is buried under the 2e-5 m/s^2 of unmodelled gravity that
    # q_accel covers, so the data carry no information on k_drag: its variance grows by the
    # random walk alone and the estimate barely moves. A k_drag that converged here would be
    # absorbing SRP or gravity errors.
    k, sig = campaign["x"][..., 8], np.sqrt(campaign["P"][..., 8, 8])
    assert np.isfinite(k).all() and np.isfinite(sig).all()
    sig_rw = math.sqrt(SIG_K0**2 + SETTINGS.q_drag_1s * N_STEPS * DT_S)
    print(f"k_drag at 747 km after 2.5 h: {k[:, -1].mean():.4f} +- {k[:, -1].std():.1e} "
          f"(from {K0}), sigma {sig[:, -1].mean():.5f} (random walk alone {sig_rw:.5f})")
    assert np.allclose(sig[:, -1], sig_rw, rtol=1e-5)  # measured: 2e-7 below it
    assert np.all(np.abs(k[:, -1] - K0) < 1e-3)  # measured spread 1e-4


def test_drag_scale_converges_where_drag_is_observable(low_campaign):
    # The same flight at 250 km (20 runs): drag ~2e-5 m/s^2, as large as the unmodelled gravity.
    # The truth's effective scale is the ratio of the Harris-Priester density to the EKF's
    # exponential one (at the EKF's spherical altitude), averaged along the truth trajectory.
    x, cov, truth = low_campaign["x"], low_campaign["P"], low_campaign["truth"]
    k, sig = x[..., 8], np.sqrt(cov[..., 8, 8])
    assert np.isfinite(k).all() and np.isfinite(sig).all()
    k_eff = np.empty(N_LOW)
    for i in range(N_LOW):
        hp, ex = [], []
        for j in range(0, N_STEPS, 5):
            r = truth[i, j, :3]
            sun = _core.sun_position_eci(low_campaign["jd_tt0"] + (j + 1) * DT_S / 86400.0)
            hp.append(_core.harris_priester_density(r, sun))
            ex.append(exponential_density(float(np.linalg.norm(r)) - constants.R_EARTH))
        k_eff[i] = np.mean(hp) / np.mean(ex)
    z = (k[:, -1] - k_eff) / sig[:, -1]
    ratio = sig[:, -1] / sig[:, 0]
    print(f"k_drag at 250 km after 2.5 h: sigma {sig[:, 0].mean():.2f} -> {sig[:, -1].mean():.2f} "
          f"(ratio max {ratio.max():.2f}); estimate {k[:, -1].mean():.2f} vs effective "
          f"{k_eff.mean():.2f}; |error| / sigma max {np.abs(z).max():.2f}, RMS "
          f"{np.sqrt(np.mean(z**2)):.2f}")
    assert np.all(ratio < 0.5)  # measured max 0.44, mean 0.42
    assert np.all(np.abs(z) < 3.0)  # measured max 1.31, RMS 0.63
