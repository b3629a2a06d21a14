// Truth propagator: two-body against Kepler, reversibility and conservation with J2..J6, RTN
// thrust frame, dense-output sampling, no heap after reset, bad input.
#include <doctest/doctest.h>

#include <array>
#include <cmath>
#include <limits>

#include "alloc_counter.hpp"
#include "cubecorr/constants.hpp"
#include "cubecorr/elements.hpp"
#include "cubecorr/gravity_zonal.hpp"
#include "cubecorr/kepler.hpp"
#include "propagator.hpp"

using namespace cubecorr;
using cubecorr::sim::ForceModel;
using cubecorr::sim::propagate;
using cubecorr::sim::Propagator;
using cubecorr::sim::PropagatorOptions;
using cubecorr::sim::PropagatorStats;

namespace {

constexpr double kDay = 86400.0;       // s
constexpr double kAlt750 = 750.0e3;    // m
constexpr double kDegToRad = kPi / 180.0;

ClassicalElements leo_elements(double e) {
  ClassicalElements el;
  el.a = kREarth + kAlt750;
  el.e = e;
  el.i = 98.4 * kDegToRad;
  el.raan = 30.0 * kDegToRad;
  el.argp = 90.0 * kDegToRad;
  el.nu = 20.0 * kDegToRad;
  return el;
}

CartesianState to_state(const ClassicalElements& el) {
  CartesianState s;
  REQUIRE(classical_to_cartesian(el, kMuEarth, &s) == Status::kOk);
  return s;
}

// Analytic Kepler solution: the mean anomaly advances at n = sqrt(mu/a^3) (Vallado eq. 2-4).
CartesianState kepler_state(const ClassicalElements& el0, double dt) {
  const double n = std::sqrt(kMuEarth / (el0.a * el0.a * el0.a));
  ClassicalElements el = el0;
  REQUIRE(true_from_mean(mean_from_true(el0.nu, el0.e) + n * dt, el0.e, &el.nu) == Status::kOk);
  return to_state(el);
}

double energy(const CartesianState& s, int degree) {
  return 0.5 * s.v_eci.squaredNorm() - zonal_potential(s.r_eci, degree);
}

ForceModel force(GravityModel g) {
  ForceModel f;
  f.gravity = g;
  return f;
}

}  // namespace

TEST_CASE("propagator: two-body matches Kepler to < 1 mm after one day") {
  // Measured errors after one day (|dr|), default atol 1e-6:
  //   e = 0.001: 0.074 mm at rtol 1e-12 (the default), 0.017 mm at 1e-13;
  //   e = 0.1 (perigee altitude 37 km): 1.8 mm at rtol 1e-12, 0.29 mm at rtol 1e-13.
  // So the e = 0.1 case meets 1 mm at rtol 1e-13; at the default it is held to 2.5 mm.
  struct Case {
    double e, rtol, max_dr_m;
  };
  for (const Case c :
       {Case{0.001, 1e-12, 1e-3}, Case{0.1, 1e-13, 1e-3}, Case{0.1, 1e-12, 2.5e-3}}) {
    const ClassicalElements el = leo_elements(c.e);
    PropagatorOptions opt;
    opt.rtol = c.rtol;
    CartesianState out;
    PropagatorStats st;
    REQUIRE(propagate(to_state(el), kDay, force(GravityModel::kPoint), opt, &out, &st) ==
            Status::kOk);
    const CartesianState ref = kepler_state(el, kDay);
    const double dr = (out.r_eci - ref.r_eci).norm();
    const double dv = (out.v_eci - ref.v_eci).norm();
    MESSAGE("e = " << c.e << ", rtol " << c.rtol << ": |dr| = " << dr * 1e3 << " mm, |dv| = "
            << dv * 1e6 << " um/s, steps " << st.steps_accepted << " + " << st.steps_rejected
            << " rejected, " << st.rhs_evals << " rhs");
    CHECK(dr < c.max_dr_m);
    CHECK(dv < c.max_dr_m * 1e-3);  // |dv| ~ n |dr|, n ~ 1e-3 rad/s
  }
}

TEST_CASE("propagator: forward then backward one day with J2-J6 returns within 1 mm") {
  // Measured: 0.26 mm and 0.28 um/s (the step sequences differ in the two directions, so this
  // is an accuracy check, not a replay of the same steps).
  const CartesianState s0 = to_state(leo_elements(0.001));
  Propagator prop(force(GravityModel::kJ2J6), PropagatorOptions{});
  REQUIRE(prop.reset(s0, 100.0) == Status::kOk);
  REQUIRE(prop.propagate_to(100.0 + kDay) == Status::kOk);
  CHECK(prop.time() == 100.0 + kDay);
  const long fwd_steps = prop.stats().steps_accepted;
  REQUIRE(prop.propagate_to(100.0) == Status::kOk);
  CHECK(prop.time() == 100.0);
  const CartesianState back = prop.state();
  const double dr = (back.r_eci - s0.r_eci).norm();
  const double dv = (back.v_eci - s0.v_eci).norm();
  MESSAGE("fwd/back: |dr| = " << dr * 1e3 << " mm, |dv| = " << dv * 1e6 << " um/s, steps "
          << fwd_steps << " forward, " << prop.stats().steps_accepted - fwd_steps << " back");
  CHECK(dr < 1e-3);
  CHECK(dv < 1e-6);
  CHECK(prop.stats().steps_accepted > fwd_steps);
}

TEST_CASE("propagator: energy and h_z are conserved over one day with zonal gravity") {
  // A zonal field is static and axisymmetric: E = v^2/2 - U and h_z = (r x v)_z are constants of
  // the motion. Checked at 24 hourly landing points of one propagation (integrator states) and
  // on a 1-minute grid of dense-output samples. Bounds are 3-4x the values measured at the
  // default rtol 1e-12 (J2 and J2-J6 alike, noted at each check). Measured J2-J6 hourly energy
  // drift at rtol 1e-10 / 1e-11 / 1e-12: 3.6e-11 / 2.5e-12 / 2.5e-13, so the bounds detect a
  // loosened integration.
  for (const GravityModel g : {GravityModel::kJ2Only, GravityModel::kJ2J6}) {
    const int deg = zonal_degree(g);
    const CartesianState s0 = to_state(leo_elements(0.001));
    const double e0 = energy(s0, deg);
    const double hz0 = s0.r_eci.cross(s0.v_eci).z();
    Propagator prop(force(g), PropagatorOptions{});
    REQUIRE(prop.reset(s0, 0.0) == Status::kOk);
    double max_de = 0.0, max_dhz = 0.0;
    for (int hour = 1; hour <= 24; ++hour) {
      REQUIRE(prop.propagate_to(3600.0 * hour) == Status::kOk);
      const CartesianState s = prop.state();
      max_de = std::fmax(max_de, std::fabs((energy(s, deg) - e0) / e0));
      max_dhz = std::fmax(max_dhz, std::fabs((s.r_eci.cross(s.v_eci).z() - hz0) / hz0));
    }
    MESSAGE("degree " << deg << ", hourly states: max |dE/E| = " << max_de
            << ", max |dh_z/h_z| = " << max_dhz);
    CHECK(max_de < 1e-12);   // measured 2.5e-13
    CHECK(max_dhz < 5e-13);  // measured 1.3e-13
    // The zonal terms matter: the point-mass energy is not conserved under J2.
    const double e0_pm = energy(s0, 0);
    CHECK(std::fabs((energy(prop.state(), 0) - e0_pm) / e0_pm) > 1e-6);

    // Dense output between the steps is accurate to about the local tolerance (~6 um in
    // position, measured in the sampling test below), so there the invariants hold less tightly.
    Propagator dense(force(g), PropagatorOptions{});
    REQUIRE(dense.reset(s0, 0.0) == Status::kOk);
    std::array<double, 1441> t_grid{};
    for (std::size_t k = 0; k < t_grid.size(); ++k) t_grid[k] = 60.0 * static_cast<double>(k);
    std::array<CartesianState, 1441> samples{};
    REQUIRE(dense.propagate_through(t_grid.data(), t_grid.size(), samples.data()) == Status::kOk);
    double max_de_dense = 0.0, max_dhz_dense = 0.0;
    for (const CartesianState& s : samples) {
      max_de_dense = std::fmax(max_de_dense, std::fabs((energy(s, deg) - e0) / e0));
      max_dhz_dense =
          std::fmax(max_dhz_dense, std::fabs((s.r_eci.cross(s.v_eci).z() - hz0) / hz0));
    }
    MESSAGE("degree " << deg << ", 1-min dense samples: max |dE/E| = " << max_de_dense
            << ", max |dh_z/h_z| = " << max_dhz_dense);
    CHECK(max_de_dense < 6e-12);   // measured 2.0e-12
    CHECK(max_dhz_dense < 3e-12);  // measured 1.0e-12
    CHECK(samples.back().r_eci == dense.state().r_eci);
  }
}

TEST_CASE("propagator: J2 makes the node regress at the Kozai rate") {
  // Independent physics check of the J2 model through the integrator: the node rate from a
  // least-squares line through one day of 1-minute osculating RAAN samples (the short-period
  // terms, ~2e-4 rad at twice the orbital frequency, average out) matches
  // -3/2 n J2 (R/p)^2 cos i (ERRATA.md) to 1%. The residual difference is the osculating-vs-mean
  // a, e, i fed to the secular formula (O(J2) ~ 0.3%).
  const ClassicalElements el = leo_elements(0.001);
  Propagator prop(force(GravityModel::kJ2Only), PropagatorOptions{});
  REQUIRE(prop.reset(to_state(el), 0.0) == Status::kOk);
  std::array<double, 1441> t_grid{};
  for (std::size_t k = 0; k < t_grid.size(); ++k) t_grid[k] = 60.0 * static_cast<double>(k);
  std::array<CartesianState, 1441> samples{};
  REQUIRE(prop.propagate_through(t_grid.data(), t_grid.size(), samples.data()) == Status::kOk);
  double st = 0.0, sy = 0.0, stt = 0.0, sty = 0.0;
  for (std::size_t k = 0; k < t_grid.size(); ++k) {
    ClassicalElements elk;
    REQUIRE(cartesian_to_classical(samples[k], kMuEarth, &elk) == Status::kOk);
    const double y = wrap_pi(elk.raan - el.raan);
    st += t_grid[k];
    sy += y;
    stt += t_grid[k] * t_grid[k];
    sty += t_grid[k] * y;
  }
  const double m = static_cast<double>(t_grid.size());
  const double measured = (m * sty - st * sy) / (m * stt - st * st);
  const double n = std::sqrt(kMuEarth / std::pow(el.a, 3));
  const double p = el.a * (1.0 - el.e * el.e);
  const double raan_rate = -1.5 * n * kJ2 * std::pow(kREarth / p, 2) * std::cos(el.i);
  MESSAGE("node rate: fitted " << measured << " rad/s, Kozai " << raan_rate << ", ratio "
          << measured / raan_rate);
  CHECK(raan_rate > 0.0);  // retrograde orbit (i = 98.4 deg): the node advances
  CHECK(std::fabs(measured / raan_rate - 1.0) < 0.01);
}

TEST_CASE("propagator: constant RTN thrust is applied in the instantaneous RTN frame") {
  const CartesianState s = to_state(leo_elements(0.001));
  const Vec3 r_hat = s.r_eci.normalized();
  const Vec3 n_hat = s.r_eci.cross(s.v_eci).normalized();
  const Vec3 t_hat = n_hat.cross(r_hat);
  ForceModel f = force(GravityModel::kJ2J6);
  const Vec3 a_grav = sim::force_acceleration(f, 0.0, s.r_eci, s.v_eci);
  f.accel_rtn_mps2 = Vec3(1e-4, 2e-4, -3e-4);
  const Vec3 a_thrust = sim::force_acceleration(f, 0.0, s.r_eci, s.v_eci) - a_grav;
  // (Rounding: the thrust is recovered from a difference with the ~8 m/s^2 gravity.)
  CHECK((a_thrust - (1e-4 * r_hat + 2e-4 * t_hat - 3e-4 * n_hat)).norm() < 1e-14);
  // T is along the velocity up to the flight-path angle (e = 0.001: below 1e-3 rad).
  CHECK(t_hat.dot(s.v_eci.normalized()) > 1.0 - 1e-6);

  // Along-track thrust raises a at da/dt = 2 a^2 v f_T / mu (Gauss's variational equations in
  // RSW components, Vallado Ch. 9, with f_R = 0, circular limit v_T = v). One orbit at
  // 1e-5 m/s^2 raises a by ~114 m; the integrated change must match the rate times the period
  // to 0.5% (eccentricity terms are O(e)).
  const ClassicalElements el = leo_elements(0.001);
  const double period = kTwoPi * std::sqrt(std::pow(el.a, 3) / kMuEarth);
  ForceModel ft = force(GravityModel::kPoint);
  ft.accel_rtn_mps2 = Vec3(0.0, 1e-5, 0.0);
  CartesianState out;
  REQUIRE(propagate(to_state(el), period, ft, PropagatorOptions{}, &out, nullptr) == Status::kOk);
  ClassicalElements el1;
  REQUIRE(cartesian_to_classical(out, kMuEarth, &el1) == Status::kOk);
  const double v = std::sqrt(kMuEarth / el.a);
  const double da_expected = 2.0 * el.a * el.a * v * 1e-5 / kMuEarth * period;
  MESSAGE("along-track thrust, one orbit: da = " << el1.a - el.a << " m, expected " << da_expected);
  CHECK(std::fabs((el1.a - el.a) / da_expected - 1.0) < 0.005);  // measured 1e-5
  // Normal thrust does no work, and over the half orbit from u = -90 deg to u = +90 deg it turns
  // the plane by di = 2 a^2 f_N / mu (integral of di/du = r^3 cos u f_N / h^2, Gauss's
  // equations, circular limit).
  ClassicalElements el_s = el;
  el_s.nu = kPi;  // u = argp + nu = 270 deg
  ForceModel fn = force(GravityModel::kPoint);
  fn.accel_rtn_mps2 = Vec3(0.0, 0.0, 1e-5);
  REQUIRE(propagate(to_state(el_s), 0.5 * period, fn, PropagatorOptions{}, &out, nullptr) ==
          Status::kOk);
  REQUIRE(cartesian_to_classical(out, kMuEarth, &el1) == Status::kOk);
  const double di_expected = 2.0 * el.a * el.a * 1e-5 / kMuEarth;
  MESSAGE("normal thrust, half orbit: di = " << el1.i - el.i << " rad, expected " << di_expected);
  CHECK(std::fabs((el1.i - el.i) / di_expected - 1.0) < 0.01);
  CHECK(std::fabs(el1.a - el.a) < 1e-3);
}

TEST_CASE("propagator: sampling through a grid equals stepping to its end") {
  const CartesianState s0 = to_state(leo_elements(0.001));
  const ForceModel f = force(GravityModel::kJ2J6);
  Propagator a(f, PropagatorOptions{});
  Propagator b(f, PropagatorOptions{});
  REQUIRE(a.reset(s0, 0.0) == Status::kOk);
  REQUIRE(b.reset(s0, 0.0) == Status::kOk);
  std::array<double, 50> t_grid{};
  for (std::size_t k = 0; k < t_grid.size(); ++k) t_grid[k] = 37.0 * static_cast<double>(k);
  std::array<CartesianState, 50> samples{};
  REQUIRE(a.propagate_through(t_grid.data(), t_grid.size(), samples.data()) == Status::kOk);
  REQUIRE(b.propagate_to(t_grid.back()) == Status::kOk);
  // Same steps, bit for bit.
  CHECK(a.state().r_eci == b.state().r_eci);
  CHECK(a.stats().steps_accepted == b.stats().steps_accepted);
  // Each dense sample agrees with a propagation that lands on that time (order-7 dense output
  // at rtol 1e-12: measured below 1e-6 m).
  double worst = 0.0;
  for (std::size_t k = 0; k < t_grid.size(); k += 7) {
    CartesianState direct;
    REQUIRE(propagate(s0, t_grid[k], f, PropagatorOptions{}, &direct, nullptr) == Status::kOk);
    worst = std::fmax(worst, (direct.r_eci - samples[k].r_eci).norm());
  }
  MESSAGE("dense samples vs direct propagation: worst " << worst << " m");
  CHECK(worst < 1e-5);
  // interpolate() inside the last step, refused outside it.
  CartesianState mid;
  const double t_end = a.time();
  CHECK(a.interpolate(t_end - 1.0, &mid) == Status::kOk);
  CHECK(std::fabs((mid.r_eci - a.state().r_eci).norm() - a.state().v_eci.norm()) < 1.0);
  CHECK(a.interpolate(t_end + 1.0, &mid) == Status::kBadDuration);
  CHECK(a.interpolate(-1.0, &mid) == Status::kBadDuration);
  // Unsorted grid is refused before any step.
  Propagator c(f, PropagatorOptions{});
  REQUIRE(c.reset(s0, 0.0) == Status::kOk);
  const std::array<double, 3> bad_grid = {10.0, 5.0, 20.0};
  std::array<CartesianState, 3> out{};
  CHECK(c.propagate_through(bad_grid.data(), 3, out.data()) == Status::kBadDuration);
  CHECK(c.time() == 0.0);
}

TEST_CASE("propagator: no heap allocation in propagate_to after reset") {
  const CartesianState s0 = to_state(leo_elements(0.001));
  Propagator prop(force(GravityModel::kJ2J6), PropagatorOptions{});
  REQUIRE(prop.reset(s0, 0.0) == Status::kOk);
  std::array<double, 30> t_grid{};
  for (std::size_t k = 0; k < t_grid.size(); ++k) t_grid[k] = 7000.0 + 60.0 * k;
  std::array<CartesianState, 30> out{};
  CartesianState mid;
  std::array<Status, 5> st{};
  // (No doctest assertion inside the counted region: only the propagator's own work counts.)
  const long n = cubecorr_test::count_allocations([&] {
    st[0] = prop.propagate_to(6000.0);
    st[1] = prop.propagate_to(-3000.0);
    st[2] = prop.propagate_to(5000.0);
    st[3] = prop.interpolate(4990.0, &mid);
    st[4] = prop.propagate_through(t_grid.data(), t_grid.size(), out.data());
  });
  for (const Status s : st) CHECK(s == Status::kOk);
  CHECK(n == 0);
}

TEST_CASE("propagator: bad input gives status codes, not crashes or NaN") {
  const CartesianState good = to_state(leo_elements(0.001));
  const ForceModel f = force(GravityModel::kJ2J6);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  CartesianState out;
  out.r_eci = Vec3(1.0, 2.0, 3.0);
  const Vec3 untouched = out.r_eci;

  CartesianState bad = good;
  bad.r_eci.y() = nan;
  CHECK(propagate(bad, 100.0, f, PropagatorOptions{}, &out, nullptr) == Status::kNonFinite);
  bad = good;
  bad.v_eci.z() = inf;
  CHECK(propagate(bad, 100.0, f, PropagatorOptions{}, &out, nullptr) == Status::kNonFinite);
  bad = good;
  bad.r_eci = Vec3(1000.0, 0.0, 0.0);  // inside the Earth
  CHECK(propagate(bad, 100.0, f, PropagatorOptions{}, &out, nullptr) == Status::kBadRadius);
  bad.r_eci = Vec3::Zero();
  CHECK(propagate(bad, 100.0, f, PropagatorOptions{}, &out, nullptr) == Status::kBadRadius);

  CHECK(propagate(good, -1.0, f, PropagatorOptions{}, &out, nullptr) == Status::kBadDuration);
  CHECK(propagate(good, nan, f, PropagatorOptions{}, &out, nullptr) == Status::kBadDuration);
  CHECK(propagate(good, inf, f, PropagatorOptions{}, &out, nullptr) == Status::kBadDuration);

  PropagatorOptions o;
  o.rtol = 0.0;
  CHECK(propagate(good, 100.0, f, o, &out, nullptr) == Status::kBadTolerance);
  o = PropagatorOptions{};
  o.atol = -1e-9;
  CHECK(propagate(good, 100.0, f, o, &out, nullptr) == Status::kBadTolerance);
  o = PropagatorOptions{};
  o.rtol = nan;
  CHECK(propagate(good, 100.0, f, o, &out, nullptr) == Status::kNonFinite);
  o = PropagatorOptions{};
  o.max_steps = 10;  // one day needs ~720 steps
  PropagatorStats st;
  CHECK(propagate(good, kDay, f, o, &out, &st) == Status::kMaxStepsExceeded);
  CHECK(st.steps_accepted + st.steps_rejected == 10);
  CHECK(out.r_eci == untouched);  // nothing written on failure

  ForceModel fbad = f;
  fbad.accel_rtn_mps2.x() = nan;
  CHECK(propagate(good, 100.0, fbad, PropagatorOptions{}, &out, nullptr) ==
        Status::kBadForceModel);
  ForceModel fmass = f;
  fmass.mass_kg = 0.0;
  CHECK(propagate(good, 100.0, fmass, PropagatorOptions{}, &out, nullptr) ==
        Status::kBadForceModel);
  ForceModel farc = f;
  farc.arc.active = true;  // thrust 0, Isp 0: an arc that cannot fly
  CHECK(propagate(good, 100.0, farc, PropagatorOptions{}, &out, nullptr) ==
        Status::kBadForceModel);

  // Zero duration is valid and returns the start state.
  REQUIRE(propagate(good, 0.0, f, PropagatorOptions{}, &out, nullptr) == Status::kOk);
  CHECK(out.r_eci == good.r_eci);

  Propagator prop(f, PropagatorOptions{});
  CHECK(prop.propagate_to(10.0) == Status::kBadRadius);  // not reset
  REQUIRE(prop.reset(good, 0.0) == Status::kOk);
  CHECK(prop.propagate_to(nan) == Status::kNonFinite);
  CHECK(prop.reset(good, inf) == Status::kNonFinite);

  // A state that falls into the Earth (perigee ~5 m from the centre): the integration stops
  // with kBadRadius at the first step that ends below R_E/2, never with a non-finite state.
  CartesianState falling;
  falling.r_eci = Vec3(kREarth + 100e3, 0.0, 0.0);
  falling.v_eci = Vec3(-100.0, 10.0, 0.0);
  Propagator p2(force(GravityModel::kPoint), PropagatorOptions{});
  REQUIRE(p2.reset(falling, 0.0) == Status::kOk);
  const Status s = p2.propagate_to(3600.0);
  MESSAGE("falling state: status " << static_cast<int>(s) << " at t = " << p2.time());
  CHECK(s == Status::kBadRadius);
  CHECK(p2.state().r_eci.allFinite());
  CHECK(p2.time() < 3600.0);
}
