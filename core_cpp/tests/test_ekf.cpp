// Tests of the exponential atmosphere (atmosphere_exponential.hpp) and the onboard EKF (ekf.hpp).
// The statistical consistency tests (NEES/NIS over 50 runs in the full truth environment) and
// the filterpy cross-check are in tests/test_ekf_consistency.py and tests/test_ekf_filterpy.py.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <random>

#include "alloc_counter.hpp"
#include "cubecorr/atmosphere_exponential.hpp"
#include "cubecorr/constants.hpp"
#include "cubecorr/ekf.hpp"
#include "cubecorr/elements.hpp"
#include "cubecorr/mean_osc.hpp"
#include "propagator.hpp"

using namespace cubecorr;

namespace {

constexpr double kDeg = kPi / 180.0;        // [rad/deg]
constexpr std::int64_t kSec = 1000000000;   // [ns/s]

// 750 km, e = 0.001, i = 98.4 deg (the scenario orbit of shared/DESIGN.md).
CartesianState leo(double alt_m = 750e3) {
  ClassicalElements el;
  el.a = kREarth + alt_m;
  el.e = 0.001;
  el.i = 98.4 * kDeg;
  el.raan = 30.0 * kDeg;
  el.argp = 90.0 * kDeg;
  el.nu = 0.3;
  CartesianState s;
  REQUIRE(classical_to_cartesian(el, kMuEarth, &s) == Status::kOk);
  return s;
}

EkfVec state_of(const CartesianState& s, double b1 = 0.0, double b2 = 0.0, double k = 1.0) {
  EkfVec x;
  x << s.r_eci, s.v_eci, b1, b2, k;
  return x;
}

EkfMat default_p0() {
  EkfVec d;
  d << 100.0, 100.0, 100.0, 0.01, 0.01, 0.01, std::pow(3.0 * kDeg, 2), std::pow(3.0 * kDeg, 2),
      0.25;
  return d.asDiagonal();
}

// Deterministic GNSS samples of a reference trajectory propagated with the EKF's own model.
struct Scenario {
  EkfConfig cfg{};
  EkfVec truth{};
  std::mt19937_64 rng{12345};
  std::normal_distribution<double> n01{0.0, 1.0};
  std::int64_t t_ns{0};

  explicit Scenario(const EkfConfig& c) : cfg(c), truth(state_of(leo(), 0.02, -0.01, 1.0)) {}

  // Advance the truth by 10 s and return a noisy GNSS measurement of it.
  GnssMeasurement step(const Vec3& u = Vec3::Zero()) {
    EkfVec next;
    REQUIRE(ekf_propagate(cfg, truth, 10.0, u, &next, nullptr) == Status::kOk);
    truth = next;
    t_ns += 10 * kSec;
    GnssMeasurement m;
    m.t_ns = t_ns;
    for (int j = 0; j < 3; ++j) {
      m.r_eci(j) = truth(j) + cfg.sigma_pos_m * n01(rng);
      m.v_eci(j) = truth(3 + j) + cfg.sigma_vel_mps * n01(rng);
    }
    return m;
  }
};

double rel_err(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  return (a - b).norm() / b.norm();
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Exponential atmosphere
// ---------------------------------------------------------------------------------------------

TEST_CASE("atmosphere: Vallado Table 8-4 spot values and band formula") {
  // At each base altitude the density is the table's nominal density (Vallado 2013, Table 8-4).
  CHECK(exponential_density(0.0) == doctest::Approx(1.225).epsilon(1e-15));
  CHECK(exponential_density(100e3) == doctest::Approx(5.297e-7).epsilon(1e-15));
  CHECK(exponential_density(400e3) == doctest::Approx(3.725e-12).epsilon(1e-15));
  CHECK(exponential_density(700e3) == doctest::Approx(3.614e-14).epsilon(1e-15));
  CHECK(exponential_density(1000e3) == doctest::Approx(3.019e-15).epsilon(1e-15));
  // Inside a band: rho0 exp(-(h - h0)/H). 750 km: 700 km band, H = 88.667 km.
  CHECK(exponential_density(750e3) ==
        doctest::Approx(3.614e-14 * std::exp(-50.0 / 88.667)).epsilon(1e-14));
  // 420 km: 400 km band, H = 58.515 km -> 2.647e-12 kg/m^3 (Vallado's own 4th-ed. example
  // altitude range gives the same order; value computed from the table).
  CHECK(exponential_density(420e3) ==
        doctest::Approx(3.725e-12 * std::exp(-20.0 / 58.515)).epsilon(1e-14));
  // 175 km uses the 150 km band (bands are [h0, next h0)).
  CHECK(exponential_band(175e3) == 14);
  CHECK(exponential_band(180e3) == 15);
  CHECK(exponential_band(999.999e3) == 26);
  // Monotonic decrease through the LEO range the EKF uses.
  double prev = exponential_density(150e3);
  for (double h = 160e3; h <= 1500e3; h += 10e3) {
    const double rho = exponential_density(h);
    CHECK(rho < prev);
    prev = rho;
  }
}

TEST_CASE("atmosphere: out-of-table altitudes use the first / top band, NaN stays NaN") {
  CHECK(exponential_band(-5e3) == 0);
  CHECK(exponential_density(-5e3) == doctest::Approx(1.225 * std::exp(5.0 / 7.249)));
  CHECK(exponential_band(2000e3) == kExponentialBandCount - 1);
  CHECK(exponential_density(2000e3) ==
        doctest::Approx(3.019e-15 * std::exp(-1000.0 / 268.0)).epsilon(1e-14));
  CHECK(std::isnan(exponential_density(std::numeric_limits<double>::quiet_NaN())));
  double d = 0.0;
  const double rho = exponential_density(550e3, &d);
  CHECK(d == doctest::Approx(-rho / 63.822e3).epsilon(1e-14));
}

// ---------------------------------------------------------------------------------------------
// Model: Jacobians, STM, thrust frame, accuracy against the truth propagator
// ---------------------------------------------------------------------------------------------

TEST_CASE("ekf model: analytic A(x) matches central finite differences") {
  // Low orbit and a large ballistic coefficient so that the drag partials are visible, a
  // command with all three components and a non-zero bias so that every block is exercised.
  EkfConfig cfg;
  cfg.ballistic_m2kg = 0.05;
  const EkfVec x = state_of(leo(250e3), 0.03, -0.05, 1.3);
  const Vec3 u(1e-3, 4e-3, -2e-3);
  EkfMatTop A;
  ekf_dynamics(cfg, x, u, nullptr, &A);
  EkfMatTop A_fd;
  for (int j = 0; j < kEkfStateDim; ++j) {
    // Steps 1 m, 0.1 m/s, 1e-4 rad, 1e-2: truncation (h / scale)^2 and rounding
    // eps |f| / h both stay below 1e-7 of each block.
    const double h = j < 3 ? 1.0 : (j < 6 ? 0.1 : (j < 8 ? 1e-4 : 1e-2));
    EkfVec xp = x;
    EkfVec xm = x;
    xp(j) += h;
    xm(j) -= h;
    EkfVec fp;
    EkfVec fm;
    ekf_dynamics(cfg, xp, u, &fp, nullptr);
    ekf_dynamics(cfg, xm, u, &fm, nullptr);
    A_fd.col(j) = (fp - fm).head<6>() / (2.0 * h);
  }
  // Block-wise relative agreement (blocks differ by orders of magnitude).
  CHECK(rel_err(A.block<3, 3>(3, 0), A_fd.block<3, 3>(3, 0)) < 1e-6);  // gravity gradient +
  CHECK(rel_err(A.block<3, 3>(3, 3), A_fd.block<3, 3>(3, 3)) < 1e-6);  // drag/thrust d/dv
  CHECK(rel_err(A.block<3, 2>(3, 6), A_fd.block<3, 2>(3, 6)) < 1e-6);  // d a / d bias
  CHECK(rel_err(A.block<3, 1>(3, 8), A_fd.block<3, 1>(3, 8)) < 1e-6);  // d a / d k_drag
  CHECK(rel_err(A.topRows<3>(), A_fd.topRows<3>()) < 1e-10);            // r' = v

  // The thrust part of d a / dr alone (the RTN frame's rotation with the state): no gravity
  // or drag, so it is not hidden under the gravity gradient.
  EkfConfig thrust_only = cfg;
  thrust_only.mu = 1e-30;  // gravity negligible, kept positive
  thrust_only.j2 = 0.0;
  thrust_only.ballistic_m2kg = 0.0;
  ekf_dynamics(thrust_only, x, u, nullptr, &A);
  for (int j = 0; j < 6; ++j) {
    const double h = j < 3 ? 10.0 : 1e-2;
    EkfVec xp = x;
    EkfVec xm = x;
    xp(j) += h;
    xm(j) -= h;
    EkfVec fp;
    EkfVec fm;
    ekf_dynamics(thrust_only, xp, u, &fp, nullptr);
    ekf_dynamics(thrust_only, xm, u, &fm, nullptr);
    A_fd.col(j) = (fp - fm).head<6>() / (2.0 * h);
  }
  CHECK(rel_err(A.block<3, 6>(3, 0), A_fd.block<3, 6>(3, 0)) < 1e-6);
  CHECK(A.block<3, 6>(3, 0).norm() > 1e-12);  // the frame partials are not trivially zero
}

TEST_CASE("ekf model: RK4 state-transition matrix is the Jacobian of f(x, dt, u)") {
  EkfConfig cfg;
  cfg.ballistic_m2kg = 0.05;
  const EkfVec x = state_of(leo(300e3), 0.04, 0.02, 0.8);
  const Vec3 u(0.0, 4.2e-3, 0.0);
  const double dt = 60.0;  // 6 RK4 substeps of 10 s
  EkfVec f0;
  EkfMat phi;
  REQUIRE(ekf_propagate(cfg, x, dt, u, &f0, &phi) == Status::kOk);
  EkfMat phi_fd;
  for (int j = 0; j < kEkfStateDim; ++j) {
    // |f| ~ 7e6 m: steps large enough that rounding eps |f| / h stays small (see above).
    const double h = j < 3 ? 1.0 : (j < 6 ? 1e-2 : (j < 8 ? 1e-3 : 1.0));
    EkfVec xp = x;
    EkfVec xm = x;
    xp(j) += h;
    xm(j) -= h;
    EkfVec fp;
    EkfVec fm;
    REQUIRE(ekf_propagate(cfg, xp, dt, u, &fp, nullptr) == Status::kOk);
    REQUIRE(ekf_propagate(cfg, xm, dt, u, &fm, nullptr) == Status::kOk);
    phi_fd.col(j) = (fp - fm) / (2.0 * h);
  }
  // Column blocks: r, v, bias, drag.
  CHECK(rel_err(phi.leftCols<3>(), phi_fd.leftCols<3>()) < 1e-7);
  CHECK(rel_err(phi.middleCols<3>(3), phi_fd.middleCols<3>(3)) < 1e-7);
  CHECK(rel_err(phi.middleCols<2>(6), phi_fd.middleCols<2>(6)) < 1e-6);
  CHECK(rel_err(phi.col(8), phi_fd.col(8)) < 1e-6);
  CHECK((phi.bottomRows<3>() - phi_fd.bottomRows<3>()).cwiseAbs().maxCoeff() < 1e-12);
  CHECK(phi.block<3, 3>(6, 6) == Mat3::Identity());  // constants map to themselves
  // dt = 0: identity map.
  EkfVec same;
  REQUIRE(ekf_propagate(cfg, x, 0.0, u, &same, &phi) == Status::kOk);
  CHECK(same == x);
  CHECK(phi == EkfMat::Identity());
}

TEST_CASE("ekf model: thrust frame and bias rotation") {
  const Vec3 u_t(0.0, 4e-3, 0.0);
  CHECK((ekf_thrust_rtn(u_t, Vec2::Zero()) - u_t).norm() < 1e-18);
  // Along-track command: b1 tilts towards +R (in plane), b2 towards -N (out of plane).
  const Vec3 w1 = ekf_thrust_rtn(u_t, Vec2(0.1, 0.0));
  CHECK(w1(0) == doctest::Approx(4e-3 * std::sin(0.1)));
  CHECK(w1(1) == doctest::Approx(4e-3 * std::cos(0.1)));
  CHECK(std::fabs(w1(2)) < 1e-18);
  const Vec3 w2 = ekf_thrust_rtn(u_t, Vec2(0.0, 0.1));
  CHECK(w2(2) == doctest::Approx(-4e-3 * std::sin(0.1)));
  // A pointing bias never changes the magnitude, also for a normal command (other branch).
  const Vec3 u_n(0.0, 0.0, -3e-3);
  const Vec3 w3 = ekf_thrust_rtn(u_n, Vec2(0.05, -0.07));
  CHECK(w3.norm() == doctest::Approx(3e-3).epsilon(1e-14));
  CHECK(std::acos(w3.dot(u_n) / 9e-6) ==
        doctest::Approx(std::acos(std::cos(0.05) * std::cos(0.07))).epsilon(1e-9));
  CHECK(ekf_thrust_rtn(Vec3::Zero(), Vec2(0.1, 0.1)).norm() == 0.0);
}

TEST_CASE("ekf model: RK4 at h_max = 10 s follows the DOP853 truth (J2, thrust) over an orbit") {
  EkfConfig cfg;
  cfg.ballistic_m2kg = 0.0;  // the truth propagator has no drag
  const CartesianState s0 = leo();
  const Vec3 u(0.0, 4.2e-3, 0.0);  // 50 mN on 12 kg along track
  sim::ForceModel force;
  force.gravity = GravityModel::kJ2Only;
  for (const bool thrust : {false, true}) {
    force.accel_rtn_mps2 = thrust ? u : Vec3::Zero();
    EkfVec x = state_of(s0, 0.0, 0.0, 0.0);
    const double period = kTwoPi * std::sqrt(std::pow(kREarth + 750e3, 3) / kMuEarth);
    const int n = static_cast<int>(period / 10.0);
    for (int k = 0; k < n; ++k) {
      EkfVec next;
      REQUIRE(ekf_propagate(cfg, x, 10.0, thrust ? u : Vec3::Zero(), &next, nullptr) ==
              Status::kOk);
      x = next;
    }
    CartesianState truth;
    REQUIRE(sim::propagate(s0, 10.0 * n, force, sim::PropagatorOptions{}, &truth, nullptr) ==
            Status::kOk);
    const double dr = (x.head<3>() - truth.r_eci).norm();
    MESSAGE("RK4 h = 10 s vs DOP853 over one orbit (thrust " << thrust << "): " << dr << " m");
    CHECK(dr < 0.02);  // measured 0.0129 m (coast) and 0.0129 m (thrust): RK4 truncation
  }
}

// ---------------------------------------------------------------------------------------------
// Filter
// ---------------------------------------------------------------------------------------------

TEST_CASE("ekf: configuration and call-order validation") {
  Ekf ekf;
  EkfConfig cfg;
  const char* msg = nullptr;
  CHECK(check_ekf_config(cfg, &msg) == Status::kOk);
  CHECK(msg == nullptr);
  cfg.h_max_s = 0.0;
  CHECK(check_ekf_config(cfg, &msg) == Status::kBadDuration);
  CHECK(std::string(msg).find("h_max_s") != std::string::npos);
  cfg = EkfConfig{};
  cfg.sigma_pos_m = std::numeric_limits<double>::quiet_NaN();
  CHECK(ekf.init(cfg) == Status::kNonFinite);
  cfg = EkfConfig{};
  cfg.q_accel_m2s3 = -1.0;
  CHECK(check_ekf_config(cfg, &msg) == Status::kBadTolerance);
  CHECK(std::string(msg).find("q_accel_m2s3") != std::string::npos);
  cfg = EkfConfig{};
  cfg.gate_nis = std::numeric_limits<double>::infinity();  // gating off is allowed
  CHECK(check_ekf_config(cfg) == Status::kOk);

  // reset before init, predict/update before reset.
  CHECK(ekf.reset(state_of(leo()), default_p0(), 0) == Status::kBadTolerance);
  REQUIRE(ekf.init(EkfConfig{}) == Status::kOk);
  CHECK(ekf.predict(10 * kSec, Vec3::Zero()) == Status::kBadRadius);
  CHECK(ekf.update_gnss(GnssMeasurement{}) == Status::kBadRadius);
  // Bad reset input.
  EkfMat p_bad = default_p0();
  p_bad(0, 0) = -1.0;
  CHECK(ekf.reset(state_of(leo()), p_bad, 0) == Status::kBadTolerance);
  EkfVec x_bad = state_of(leo());
  x_bad(0) = std::numeric_limits<double>::infinity();
  CHECK(ekf.reset(x_bad, default_p0(), 0) == Status::kNonFinite);
  CHECK(ekf.reset(EkfVec::Zero(), default_p0(), 0) == Status::kBadRadius);
  CHECK_FALSE(ekf.ready());

  REQUIRE(ekf.reset(state_of(leo()), default_p0(), 100 * kSec) == Status::kOk);
  const EkfVec x0 = ekf.state();
  // Backwards in time, non-finite thrust, too long an interval: refused, counted, no change.
  CHECK(ekf.predict(90 * kSec, Vec3::Zero()) == Status::kBadDuration);
  CHECK(ekf.predict(110 * kSec, Vec3(std::nan(""), 0.0, 0.0)) == Status::kNonFinite);
  const std::int64_t too_long = 100 * kSec + static_cast<std::int64_t>(kEkfMaxSubsteps) * 10 *
                                                 kSec + 1;
  CHECK(ekf.predict(too_long, Vec3::Zero()) == Status::kBadDuration);
  CHECK(ekf.counters().predicts_rejected == 3);
  CHECK(ekf.state() == x0);
  CHECK(ekf.time_ns() == 100 * kSec);
  // The longest allowed interval works (256 substeps).
  CHECK(ekf.predict(too_long - 1, Vec3::Zero()) == Status::kOk);
  // A measurement with the wrong time tag is refused and counted.
  GnssMeasurement m;
  m.t_ns = ekf.time_ns() + 1;
  m.r_eci = ekf.state().head<3>();
  m.v_eci = ekf.state().segment<3>(3);
  CHECK(ekf.update_gnss(m) == Status::kBadDuration);
  CHECK(ekf.counters().meas_bad_time == 1);
  CHECK(ekf.last_update() == EkfUpdateResult::kBadTime);
}

TEST_CASE("ekf: converges on GNSS, Joseph covariance stays symmetric positive definite") {
  EkfConfig cfg;
  Scenario sc(cfg);
  Ekf ekf;
  REQUIRE(ekf.init(cfg) == Status::kOk);
  EkfVec x0 = sc.truth;
  x0(0) += 8.0;
  x0(4) -= 0.07;
  x0(6) = 0.0;
  x0(7) = 0.0;
  REQUIRE(ekf.reset(x0, default_p0(), 0) == Status::kOk);
  double sq = 0.0;
  int n_sq = 0;
  for (int k = 0; k < 360; ++k) {
    // Two 10-min along-track burns make the bias observable.
    const bool burn = (k >= 30 && k < 90) || (k >= 200 && k < 260);
    const Vec3 u = burn ? Vec3(0.0, 4.2e-3, 0.0) : Vec3::Zero();
    const GnssMeasurement m = sc.step(u);
    REQUIRE(ekf.predict(m.t_ns, u) == Status::kOk);
    const double trace_prior = ekf.covariance().trace();
    REQUIRE(ekf.update_gnss(m) == Status::kOk);
    // Good measurements only: the 99.9 % gate may reject about 1 in 1000 of them (this seed: one,
    // at k = 181 with NIS 23.36 > 22.46); every accepted update shrinks the covariance.
    if (ekf.last_update() == EkfUpdateResult::kAccepted) {
      CHECK(ekf.covariance().trace() < trace_prior);
    } else {
      CHECK(ekf.last_update() == EkfUpdateResult::kGated);
      CHECK(ekf.last_nis() < 30.0);
    }
    if (k >= 120) {
      sq += (ekf.state().head<3>() - sc.truth.head<3>()).squaredNorm();
      ++n_sq;
    }
  }
  const EkfMat& P = ekf.covariance();
  CHECK((P - P.transpose()).cwiseAbs().maxCoeff() == 0.0);  // symmetrised each step
  CHECK(Eigen::LLT<EkfMat>(P).info() == Eigen::Success);
  const double rms = std::sqrt(sq / n_sq);
  MESSAGE("3-D position RMS after convergence (own-model truth): " << rms << " m");
  CHECK(rms < 3.0);  // GNSS noise is 5 m per axis (8.7 m 3-D)
  // Bias (0.02, -0.01) rad estimated from the two burns, within 3 sigma.
  const Vec2 be = ekf.pointing_bias() - sc.truth.segment<2>(6);
  const Vec2 bs = ekf.pointing_bias_sigma();
  CHECK(std::fabs(be(0)) < 3.0 * bs(0));
  CHECK(std::fabs(be(1)) < 3.0 * bs(1));
  CHECK(bs.maxCoeff() < 0.5 * kDeg);
  CHECK(ekf.counters().meas_accepted + ekf.counters().meas_gated == 360);
  CHECK(ekf.counters().meas_gated <= 2);
  // Mean elements of the estimate equal those of the truth to the estimate's accuracy.
  MeanElements me;
  REQUIRE(ekf.mean_elements(&me) == Status::kOk);
  QnsElements q;
  CartesianState st;
  st.r_eci = sc.truth.head<3>();
  st.v_eci = sc.truth.segment<3>(3);
  REQUIRE(cartesian_to_qns(st, kMuEarth, &q) == Status::kOk);
  MeanElements mt;
  REQUIRE(osculating_to_mean(q, &mt) == Status::kOk);
  CHECK(std::fabs(me.a - mt.a) < 10.0);
  CHECK(std::fabs(me.i - mt.i) < 1e-5);
}

TEST_CASE("ekf: a NaN measurement changes nothing but a counter; a 1 km outlier is gated") {
  EkfConfig cfg;
  Scenario sc(cfg);
  Ekf ekf;
  REQUIRE(ekf.init(cfg) == Status::kOk);
  REQUIRE(ekf.reset(sc.truth, default_p0(), 0) == Status::kOk);
  for (int k = 0; k < 60; ++k) {
    const GnssMeasurement m = sc.step();
    REQUIRE(ekf.predict(m.t_ns, Vec3::Zero()) == Status::kOk);
    REQUIRE(ekf.update_gnss(m) == Status::kOk);
  }
  const double nis_before = ekf.last_nis();
  GnssMeasurement m = sc.step();
  REQUIRE(ekf.predict(m.t_ns, Vec3::Zero()) == Status::kOk);
  const EkfVec x = ekf.state();
  const EkfMat P = ekf.covariance();
  const EkfCounters c0 = ekf.counters();

  for (int j = 0; j < 6; ++j) {
    GnssMeasurement bad = m;
    const double v = j % 2 == 0 ? std::numeric_limits<double>::quiet_NaN()
                                : std::numeric_limits<double>::infinity();
    if (j < 3) bad.r_eci(j) = v; else bad.v_eci(j - 3) = v;
    CHECK(ekf.update_gnss(bad) == Status::kNonFinite);
    CHECK(ekf.last_update() == EkfUpdateResult::kNonFinite);
  }
  CHECK(ekf.state() == x);  // bit-identical
  CHECK(ekf.covariance() == P);
  CHECK(ekf.last_nis() == nis_before);
  CHECK(ekf.counters().meas_non_finite == c0.meas_non_finite + 6);
  CHECK(ekf.counters().meas_accepted == c0.meas_accepted);

  // 1 km position outlier along a random-ish direction: NIS far above the gate.
  GnssMeasurement out = m;
  out.r_eci += 1000.0 * Vec3(0.6, -0.48, 0.64);
  CHECK(ekf.update_gnss(out) == Status::kOk);
  CHECK(ekf.last_update() == EkfUpdateResult::kGated);
  CHECK(ekf.last_nis() > 1000.0);
  CHECK(ekf.counters().meas_gated == c0.meas_gated + 1);
  CHECK(ekf.state() == x);
  CHECK(ekf.covariance() == P);
  // The good measurement of the same epoch is then accepted.
  CHECK(ekf.update_gnss(m) == Status::kOk);
  CHECK(ekf.last_update() == EkfUpdateResult::kAccepted);
  CHECK(ekf.last_nis() < kChi2Gate6Dof999);
  CHECK(ekf.counters().meas_accepted == c0.meas_accepted + 1);
}

TEST_CASE("ekf: no heap allocation in init, reset, predict, update or the outputs") {
  EkfConfig cfg;
  Scenario sc(cfg);
  const EkfVec sc0 = sc.truth;
  GnssMeasurement ms[100];
  for (int k = 0; k < 100; ++k) {  // truth generation outside the counted region
    ms[k] = sc.step(k < 30 ? Vec3(0.0, 4.2e-3, 0.0) : Vec3::Zero());
  }
  Ekf ekf;
  double sink = 0.0;
  const long n = cubecorr_test::count_allocations([&] {
    REQUIRE(ekf.init(cfg) == Status::kOk);
    REQUIRE(ekf.reset(sc0, default_p0(), 0) == Status::kOk);
    for (int k = 0; k < 100; ++k) {
      const Vec3 u = k < 30 ? Vec3(0.0, 4.2e-3, 0.0) : Vec3::Zero();
      (void)ekf.predict(ms[k].t_ns, u);
      (void)ekf.update_gnss(ms[k]);
    }
    GnssMeasurement bad = ms[99];
    bad.r_eci(0) = std::nan("");
    (void)ekf.update_gnss(bad);
    MeanElements me;
    (void)ekf.mean_elements(&me);
    sink += me.a + ekf.pointing_bias_sigma()(0) + ekf.last_nis() + ekf.covariance()(0, 0);
  });
  CHECK(n == 0);
  CHECK(std::isfinite(sink));
  CHECK(ekf.counters().meas_accepted == 100);
  CHECK(ekf.counters().meas_non_finite == 1);
}

TEST_CASE("ekf: a predict split over predict_steps calls gives predict()'s bits; nothing moves "
          "before its last step") {
  // Reference: predict() in one call, and independently ekf_propagate + Phi P Phi^T + Q(dt)
  // (the EKF's covariance equation, symmetrised). The split run must equal both bit for bit,
  // for a thrust arc of 443 s (45 unequal-to-h_max substeps) and for a full 256-step chunk.
  EkfConfig cfg;
  Scenario sc(cfg);
  const Vec3 u(1e-5, 4.2e-3, -2e-4);
  for (const std::int64_t dt_ns : {std::int64_t{443123456789}, std::int64_t{2557440000000}}) {
    Ekf one, split;
    REQUIRE(one.init(cfg) == Status::kOk);
    REQUIRE(split.init(cfg) == Status::kOk);
    REQUIRE(one.reset(sc.truth, default_p0(), 5) == Status::kOk);
    REQUIRE(split.reset(sc.truth, default_p0(), 5) == Status::kOk);
    REQUIRE(one.predict(5 + dt_ns, u) == Status::kOk);

    const int n = ekf_substeps(cfg, dt_ns);
    CHECK(n == static_cast<int>(std::ceil(static_cast<double>(dt_ns) * 1e-9 / cfg.h_max_s)));
    REQUIRE(split.predict_begin(5 + dt_ns, u) == Status::kOk);
    CHECK(split.predicting());
    int total = 0;
    int calls = 0;
    while (split.predicting() && calls < 1000) {
      int taken = -1;
      REQUIRE(split.predict_steps(7, &taken) == Status::kOk);
      CHECK(taken <= 7);
      total += taken;
      ++calls;
      if (split.predicting()) {  // still running: the filter has not moved
        CHECK(taken == 7);
        CHECK(split.time_ns() == 5);
        CHECK(split.state() == sc.truth);
        CHECK(split.counters().predicts == 0);
      }
    }
    CHECK(total == n);
    CHECK(calls == (n + 6) / 7);
    CHECK(split.time_ns() == one.time_ns());
    CHECK(split.counters().predicts == 1);
    CHECK(split.state() == one.state());           // Eigen ==: exact, element by element
    CHECK(split.covariance() == one.covariance());

    EkfVec x_ref;
    EkfMat phi;
    const double dt = static_cast<double>(dt_ns) * 1e-9;
    REQUIRE(ekf_propagate(cfg, sc.truth, dt, u, &x_ref, &phi) == Status::kOk);
    EkfMat p0 = default_p0();
    p0 = (0.5 * (p0 + p0.transpose())).eval();
    EkfMat p_ref = phi * p0 * phi.transpose() + ekf_process_noise(cfg, dt);
    p_ref = (0.5 * (p_ref + p_ref.transpose())).eval();
    CHECK(split.state() == x_ref);
    CHECK(split.covariance() == p_ref);
  }
}

TEST_CASE("ekf: a split predict is refused like predict(), and reset() abandons one") {
  EkfConfig cfg;
  Scenario sc(cfg);
  Ekf ekf;
  REQUIRE(ekf.init(cfg) == Status::kOk);
  REQUIRE(ekf.reset(sc.truth, default_p0(), 1000) == Status::kOk);
  CHECK(ekf.predict_begin(999, Vec3::Zero()) == Status::kBadDuration);  // in the past
  const std::int64_t too_long = static_cast<std::int64_t>(
      (kEkfMaxSubsteps + 1) * cfg.h_max_s * 1e9);
  CHECK(ekf.predict_begin(1000 + too_long, Vec3::Zero()) == Status::kBadDuration);
  CHECK(ekf_substeps(cfg, too_long) == -1);
  CHECK(ekf.counters().predicts_rejected == 2);
  CHECK_FALSE(ekf.predicting());
  REQUIRE(ekf.predict_begin(1000 + 100 * 1000000000LL, Vec3::Zero()) == Status::kOk);
  int taken = 0;
  REQUIRE(ekf.predict_steps(3, &taken) == Status::kOk);
  CHECK(taken == 3);
  REQUIRE(ekf.reset(sc.truth, default_p0(), 2000) == Status::kOk);
  CHECK_FALSE(ekf.predicting());
  REQUIRE(ekf.predict_steps(3, &taken) == Status::kOk);  // nothing to do
  CHECK(taken == 0);
  CHECK(ekf.time_ns() == 2000);
}
