// Onboard navigation filter: an extended Kalman filter on GNSS position/velocity that also
// estimates the thrust-pointing bias and a drag scale factor. Equations in docs/ekf.md.
//
// State x (9), SI units:
//   x[0:3] r_eci [m], x[3:6] v_eci [m/s],
//   x[6:8] b = (b1, b2) thrust-pointing bias [rad] in the thruster frame (below),
//   x[8]   k_drag [-], scale on the nominal exponential-atmosphere drag.
//
// Thruster frame (defined per command, in RTN of the current state): z_t = u / |u| is the
// commanded direction, x_t = unit(R - (R . z_t) z_t) (N instead of R when z_t is within 1e-3
// rad of +-R), y_t = z_t x x_t. Continuous over the T-N plane, where every planned arc lies. For
// an along-track command z_t = T: x_t = R, y_t = -N, so b1 is the in-plane and b2 the
// out-of-plane pointing error; for a normal command z_t = N: x_t = R, y_t = T. The achieved thrust acceleration in RTN is
//   w(u, b) = |u| (cos b1 cos b2 z_t + sin b1 cos b2 x_t + sin b2 y_t)
// (azimuth/elevation of the achieved direction about the commanded one; exact unit vector, so a
// pointing bias never changes the magnitude). a_thrust_eci = [R T N] w.
//
// Process model (continuous): r' = v, v' = a_grav(r) + a_drag + a_thrust, b' = 0, k' = 0, with
//   a_grav  point mass + J2, the n = 2 zonal term of the geopotential (Montenbruck & Gill,
//           Satellite Orbits, §3.2; Vallado, Fundamentals of Astrodynamics, 4th ed., §8.6.1),
//   a_drag  = -1/2 k B rho(h) |v_rel| v_rel, v_rel = v - omega_E x r, B = Cd A / m
//             (Vallado §8.6.2, co-rotating atmosphere; rho from atmosphere_exponential.hpp),
//   a_thrust as above (zero-order hold of the command over the predict interval).
// State and the 9x9 state-transition matrix are integrated together with the classic RK4 on
// the variational equations Phi' = A(x) Phi, Phi(t0) = I (Montenbruck & Gill, Satellite Orbits,
// §7.2 "variational equations"; classic RK4: §4.1.1). Because RK4 is applied to the augmented system, Phi is
// the exact Jacobian of the discrete RK4 map f(x, dt, u) ("internal differentiation"), which the
// finite-difference test checks.
//
// Process noise (added after Phi P Phi^T): continuous white-noise acceleration with PSD q_a per
// axis (Bar-Shalom, Li & Kirubarajan, Estimation with Applications to Tracking and Navigation,
// 2001, §6.2.2 "continuous white noise acceleration model"):  Q_rr = q_a dt^3/3 I, Q_rv = q_a dt^2/2 I, Q_vv = q_a dt I,
// plus random walks Q_bb = q_b dt I2 and Q_kk = q_k dt.
//
// Measurement: GNSS z = [r_eci; v_eci], H = [I6 0], R = diag(sigma_r^2 I3, sigma_v^2 I3).
// Innovation y = z - H x, S = H P H^T + R, NIS = y^T S^-1 y (Cholesky). The measurement is
// rejected (counted as gated, state untouched) when NIS > gate_nis. Otherwise K = P H^T S^-1 and
// the Joseph form P+ = (I - K H) P (I - K H)^T + K R K^T (Bucy & Joseph 1968; Bar-Shalom et al.
// §5.2.3), which stays symmetric positive semi-definite for any gain.
//
// Flight discipline: fixed-size Eigen only, no heap, no exceptions, no recursion, fixed loop
// bounds (kEkfMaxSubsteps). Sensor input is validated and counted in EkfCounters, never asserted.
// Every method leaves the filter unchanged when it returns a non-ok Status.
#pragma once

#include <cstdint>
#include <limits>

#include "cubecorr/constants.hpp"
#include "cubecorr/elements.hpp"
#include "cubecorr/status.hpp"
#include "cubecorr/types.hpp"

namespace cubecorr {

inline constexpr int kEkfStateDim = 9;
inline constexpr int kEkfMeasDim = 6;

// State indices.
inline constexpr int kEkfIdxR = 0;
inline constexpr int kEkfIdxV = 3;
inline constexpr int kEkfIdxBias = 6;
inline constexpr int kEkfIdxDrag = 8;

// Upper bound on RK4 substeps per predict(): dt is split into n = ceil(dt / h_max) equal steps,
// and predict() rejects dt > kEkfMaxSubsteps * h_max (kBadDuration) instead of looping longer.
// 256 steps of the default h_max = 10 s allow 42 min between predicts.
inline constexpr int kEkfMaxSubsteps = 256;

// Largest h_max_s accepted by the configuration [s]: RK4's local error grows as (n h)^5 and
// 60 s (n h = 0.063 rad in LEO) keeps it below 1 mm per step at 750 km.
inline constexpr double kEkfMaxStep = 60.0;

// Chi-square 99.9% quantile for 6 degrees of freedom (scipy.stats.chi2.ppf(0.999, 6) =
// 22.4577): a consistent filter gates one good measurement in a thousand.
inline constexpr double kChi2Gate6Dof999 = 22.457744484825323;

using EkfVec = Eigen::Matrix<double, kEkfStateDim, 1>;
using EkfMat = Eigen::Matrix<double, kEkfStateDim, kEkfStateDim>;
using EkfMatTop = Eigen::Matrix<double, 6, kEkfStateDim>;  // rows of [r; v]
using Vec2 = Eigen::Matrix<double, 2, 1>;
using Mat2 = Eigen::Matrix<double, 2, 2>;

struct EkfConfig {
  // Gravity (EGM2008, constants.hpp).
  double mu{kMuEarth};          // [m^3/s^2]
  double j2{kJ2};               // [-]
  double r_ref{kREarth};        // [m], also the sphere of the atmosphere's altitude
  double omega_earth{kOmegaEarth};  // [rad/s], co-rotation of the atmosphere
  // Drag: ballistic coefficient Cd A / m [m^2/kg]. Default: the scenario spacecraft
  // (cd = 2.2, area 0.06 m^2, mass 12 kg, shared/DESIGN.md) -> 0.011 m^2/kg.
  double ballistic_m2kg{2.2 * 0.06 / 12.0};
  // RK4 maximum step [s], in (0, kEkfMaxStep].
  double h_max_s{10.0};
  // Process noise, tuned for consistency in the full truth environment at 747 km (J2..J6,
  // Harris-Priester, SRP with shadow, Sun and Moon; docs/ekf.md "Tuning"). q_accel: PSD of the
  // white acceleration noise per axis [m^2/s^3]; it covers the unmodelled J3..J6, third body,
  // SRP and drag mismatch. q_bias [rad^2/s]: random walk of the bias angles, sized so the bias
  // covariance also covers the unmodelled gravity that a burn aliases into the bias (~0.3 deg).
  // q_drag [1/s]: random walk of k_drag.
  double q_accel_m2s3{1.8e-7};
  double q_bias_rad2s{3e-9};
  double q_drag_1s{1e-8};
  // GNSS white noise, 1 sigma per axis (shared/DESIGN.md defaults 5 m, 0.05 m/s).
  double sigma_pos_m{5.0};
  double sigma_vel_mps{0.05};
  // NIS gate: reject when NIS > gate_nis (> 0; +inf disables gating).
  double gate_nis{kChi2Gate6Dof999};
};

struct GnssMeasurement {
  std::int64_t t_ns{0};       // time tag [ns since the scenario epoch]; must equal the filter's
  Vec3 r_eci{Vec3::Zero()};   // [m]
  Vec3 v_eci{Vec3::Zero()};   // [m/s]
};

// Telemetry counters (since init()). Sensor problems only count; they never assert.
struct EkfCounters {
  std::uint32_t predicts{0};            // successful predict() calls
  std::uint32_t predicts_rejected{0};   // predict() calls refused (bad time, thrust or state)
  std::uint32_t meas_accepted{0};       // GNSS updates applied
  std::uint32_t meas_gated{0};          // rejected by the NIS gate (outliers)
  std::uint32_t meas_non_finite{0};     // rejected: NaN/Inf in the measurement
  std::uint32_t meas_bad_time{0};       // rejected: time tag != filter time
  std::uint32_t meas_numerical{0};      // rejected: S not positive definite (Cholesky failed)
};

// Outcome of the last update_gnss() call.
enum class EkfUpdateResult : std::uint8_t {
  kNone = 0,       // no update since reset()
  kAccepted,
  kGated,          // NIS above gate_nis
  kNonFinite,      // measurement had NaN/Inf
  kBadTime,        // time tag mismatch
  kNumerical,      // innovation covariance not positive definite
  kNotReady,       // no reset() yet
};

// Validate a configuration. Returns kOk, or kNonFinite (a NaN/Inf field) / kBadDuration
// (h_max_s outside (0, kEkfMaxStep]) / kBadTolerance (any other field out of range). When
// `message` is not null it receives a static string naming the field and its allowed range
// (nullptr on kOk).
Status check_ekf_config(const EkfConfig& c, const char** message = nullptr) noexcept;

// Continuous dynamics at x with commanded RTN thrust acceleration u [m/s^2]: xdot (9) and the
// top six rows of A = d xdot / d x (the bottom three rows of A are zero). No validation: the
// caller guarantees finite x with |r| > 0 and |r x v| > 0. Either output may be null.
void ekf_dynamics(const EkfConfig& c, const EkfVec& x, const Vec3& thrust_rtn, EkfVec* xdot,
                  EkfMatTop* a_top) noexcept;

// The discrete process map f(x, dt, u) and its Jacobian F = d f / d x (the STM), by RK4 on the
// augmented system with n = ceil(dt / h_max) equal substeps. dt = 0 gives x and I.
// kNonFinite (non-finite x, u or dt), kBadDuration (dt < 0 or more than kEkfMaxSubsteps
// substeps), kBadRadius (|r| < R_E / 2 or |r x v| = 0, at the start or at the end).
// phi may be null. Outputs are written only on kOk.
Status ekf_propagate(const EkfConfig& c, const EkfVec& x, double dt_s, const Vec3& thrust_rtn,
                     EkfVec* x_out, EkfMat* phi) noexcept;

// Substeps ekf_propagate / Ekf::predict take over dt_ns (ceil(dt / h_max)); -1 beyond
// kEkfMaxSubsteps.
int ekf_substeps(const EkfConfig& c, std::int64_t dt_ns) noexcept;

// Process noise Q(dt) (Bar-Shalom §6.2.2 white-noise acceleration plus random walks, above).
EkfMat ekf_process_noise(const EkfConfig& c, double dt_s) noexcept;

// Measurement noise R.
Eigen::Matrix<double, kEkfMeasDim, kEkfMeasDim> ekf_measurement_noise(const EkfConfig& c) noexcept;

// Achieved thrust acceleration in RTN, w(u, b) above [m/s^2].
Vec3 ekf_thrust_rtn(const Vec3& thrust_cmd_rtn, const Vec2& bias) noexcept;

class Ekf {
 public:
  // Validates and stores the configuration, zeroes the counters; the filter has no state until
  // reset(). No heap here or later.
  Status init(const EkfConfig& c) noexcept;
  // Start from x0, P0 at t0_ns. kNonFinite, kBadRadius (|r0| < R_E/2 or no angular momentum),
  // kBadTolerance (P0 not symmetric positive definite, by Cholesky); before init(): kBadTolerance.
  Status reset(const EkfVec& x0, const EkfMat& P0, std::int64_t t0_ns) noexcept;

  // Propagate to t_ns >= time_ns() with the commanded thrust acceleration thrust_cmd_rtn
  // [m/s^2, RTN] held over the interval. Rejected (and counted) on a non-finite command,
  // t_ns < time_ns() or more than kEkfMaxSubsteps substeps (kBadDuration), or a propagated state
  // below R_E / 2 (kBadRadius). kBadRadius before reset() (no state, not counted).
  Status predict(std::int64_t t_ns, const Vec3& thrust_cmd_rtn) noexcept;

  // The same predict spread over calls (bounded work per call; FlightSoftware's catch-up,
  // fsw_tick.hpp). predict_begin() makes predict()'s checks (the same statuses and counters)
  // and starts the run; predict_steps() takes at most max_steps RK4 substeps (*taken) and after
  // the last one commits x, P and the time exactly as predict() does: predict() is
  // predict_begin() + predict_steps(all), so a split run gives the same bits. Until then x, P
  // and time_ns() are unchanged. reset() and a new predict_begin() abandon a run.
  Status predict_begin(std::int64_t t_ns, const Vec3& thrust_cmd_rtn) noexcept;
  Status predict_steps(int max_steps, int* taken) noexcept;
  bool predicting() const noexcept { return run_active_; }
  std::int64_t predict_target_ns() const noexcept { return run_t_ns_; }

  // GNSS update at the filter's time. Returns kOk when the measurement was processed, whether
  // accepted or gated (see last_update()); kNonFinite for NaN/Inf values or a numerically
  // failed innovation covariance; kBadDuration for a time tag != time_ns(); kBadRadius before
  // reset(). Only an accepted measurement changes x and P; every outcome is counted.
  Status update_gnss(const GnssMeasurement& m) noexcept;

  const EkfVec& state() const noexcept { return x_; }
  const EkfMat& covariance() const noexcept { return P_; }
  std::int64_t time_ns() const noexcept { return t_ns_; }
  bool ready() const noexcept { return ready_; }
  const EkfConfig& config() const noexcept { return cfg_; }
  const EkfCounters& counters() const noexcept { return counters_; }
  EkfUpdateResult last_update() const noexcept { return last_update_; }
  // NIS of the last update attempt that reached the gate (accepted or gated); NaN before.
  double last_nis() const noexcept { return last_nis_; }

  CartesianState cartesian() const noexcept;
  Vec2 pointing_bias() const noexcept { return x_.segment<2>(kEkfIdxBias); }
  Vec2 pointing_bias_sigma() const noexcept;  // sqrt of the diagonal [rad]
  double drag_scale() const noexcept { return x_(kEkfIdxDrag); }
  // Mean elements of the estimate: cartesian_to_qns, then osculating_to_mean (first-order J2,
  // mean_osc.hpp) with the configured mu, j2, r_ref. Status of those conversions.
  Status mean_elements(MeanElements* out) const noexcept;

 private:
  EkfConfig cfg_{};
  EkfVec x_{EkfVec::Zero()};
  EkfMat P_{EkfMat::Zero()};
  std::int64_t t_ns_{0};
  bool configured_{false};
  bool ready_{false};
  EkfCounters counters_{};
  EkfUpdateResult last_update_{EkfUpdateResult::kNone};
  double last_nis_{std::numeric_limits<double>::quiet_NaN()};
  // The predict in progress (predict_begin / predict_steps).
  bool run_active_{false};
  EkfVec run_x_{EkfVec::Zero()};
  EkfMatTop run_phi_{EkfMatTop::Zero()};
  Vec3 run_u_{Vec3::Zero()};
  double run_dt_s_{0.0};
  double run_h_s_{0.0};
  int run_n_{0};
  int run_k_{0};
  std::int64_t run_t_ns_{0};
};

}  // namespace cubecorr
