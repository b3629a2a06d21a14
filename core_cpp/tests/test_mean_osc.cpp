// Tests of the first-order J2 mean <-> osculating mapping (mean_osc.hpp).
// The numerical-propagation validation (mean a constant over a day of J2 motion) is the Python
// test tests/test_mean_osc_history.py.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

#include "alloc_counter.hpp"
#include "cubecorr/constants.hpp"
#include "cubecorr/elements.hpp"
#include "cubecorr/mean_osc.hpp"

using namespace cubecorr;

namespace {

constexpr double kDeg = kPi / 180.0;  // [rad/deg]

MeanElements make_mean(double a, double e, double i, double raan, double argp, double u) {
  MeanElements m;
  m.a = a;
  m.ex = e * std::cos(argp);
  m.ey = e * std::sin(argp);
  m.i = i;
  m.raan = raan;
  m.u = u;
  return m;
}

bool all_finite(const QnsElements& q) {
  return std::isfinite(q.a) && std::isfinite(q.ex) && std::isfinite(q.ey) &&
         std::isfinite(q.i) && std::isfinite(q.raan) && std::isfinite(q.u);
}
bool all_finite(const MeanElements& q) {
  return std::isfinite(q.a) && std::isfinite(q.ex) && std::isfinite(q.ey) &&
         std::isfinite(q.i) && std::isfinite(q.raan) && std::isfinite(q.u);
}

// max(|da|/a, |dex|, |dey|, |di|, |draan|, |du|) with angles wrapped to (-pi, pi].
template <typename T>
double element_error(const T& x, const T& ref) {
  return std::max({std::fabs(x.a - ref.a) / ref.a, std::fabs(x.ex - ref.ex),
                   std::fabs(x.ey - ref.ey), std::fabs(x.i - ref.i),
                   std::fabs(wrap_pi(x.raan - ref.raan)), std::fabs(wrap_pi(x.u - ref.u))});
}

}  // namespace

TEST_CASE("mean_osc: mean -> osc -> mean round trips to 1e-12 over a grid of orbits") {
  // e = 0 exactly, tiny e, near-circular LEO, moderate e; equatorial, tiny i, ISS, critical
  // inclination (acos(1/sqrt 5) = 63.4349 deg), polar, SSO (98 deg), retrograde, near and at pi.
  const double alts[] = {300e3, 750e3, 2000e3, 20000e3};                       // [m]
  const double es[] = {0.0, 1e-9, 1e-4, 1e-3, 0.01, 0.1, 0.3};                 // [-]
  const double is[] = {0.0,          1e-6,        0.3,        51.6 * kDeg,
                       std::acos(1.0 / std::sqrt(5.0)), 90.0 * kDeg, 98.0 * kDeg,
                       140.0 * kDeg, kPi - 1e-6,  kPi};                        // [rad]
  const double angles[] = {0.0, 1.0, 2.5, 4.0, 5.9};                           // [rad]
  double worst = 0.0;
  double worst_residual = 0.0;
  int max_iter = 0;
  int n = 0;
  for (const double alt : alts) {
    for (const double e : es) {
      const double a = kREarth + alt;
      if (a * (1.0 - e) < kREarth + 150e3) continue;  // perigee must stay well above the surface
      for (const double i : is) {
        for (int k = 0; k < 5; ++k) {
          const MeanElements m =
              make_mean(a, e, i, angles[k], angles[(k + 2) % 5], angles[(k + 4) % 5]);
          QnsElements osc;
          REQUIRE(mean_to_osculating(m, &osc) == Status::kOk);
          MeanElements back;
          MeanOscInfo info;
          REQUIRE(osculating_to_mean(osc, &back, kJ2, kREarth, &info) == Status::kOk);
          worst = std::max(worst, element_error(back, m));
          worst_residual = std::max(worst_residual, info.residual);
          max_iter = std::max(max_iter, info.iterations);
          ++n;
        }
      }
    }
  }
  MESSAGE("orbits: " << n << ", worst round-trip error: " << worst
                     << ", worst reported residual: " << worst_residual
                     << ", most iterations: " << max_iter);
  CHECK(n > 800);
  CHECK(worst < 1e-12);
  CHECK(worst_residual <= kMeanOscTol);
  CHECK(max_iter <= 8);
}

TEST_CASE("mean_osc: osc -> mean -> osc reproduces random osculating orbits to 1e-12") {
  std::mt19937_64 rng(20270301);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  double worst = 0.0;
  int min_iter = 1000;
  for (int k = 0; k < 5000; ++k) {
    QnsElements osc;
    const double e = (k % 5 == 0) ? 0.0 : 0.05 * U(rng) * U(rng);
    const double argp = kTwoPi * U(rng);
    osc.a = kREarth + 300e3 + 1500e3 * U(rng);
    osc.ex = e * std::cos(argp);
    osc.ey = e * std::sin(argp);
    osc.i = kPi * U(rng);
    osc.raan = kTwoPi * U(rng);
    osc.u = kTwoPi * U(rng);
    MeanElements mean;
    MeanOscInfo info;
    REQUIRE(osculating_to_mean(osc, &mean, kJ2, kREarth, &info) == Status::kOk);
    QnsElements again;
    REQUIRE(mean_to_osculating(mean, &again) == Status::kOk);
    worst = std::max(worst, element_error(again, osc));
    min_iter = std::min(min_iter, info.iterations);
  }
  MESSAGE("worst osc -> mean -> osc error: " << worst << ", fewest iterations: " << min_iter);
  CHECK(worst < 1e-12);
  // The -J2 first-order inverse alone is not exact: corrections are always needed.
  CHECK(min_iter >= 2);
}

TEST_CASE("mean_osc: circular-orbit short-period amplitudes are the textbook values") {
  // Mean circular orbit (e = 0): f = M, so 2 omega + 2 f = 2 u with u the mean argument of
  // latitude, a/r = eta = 1, and S&J (F.7) reduces to
  //   a_osc - a_mean = 3/2 J2 R^2 / a sin^2 i cos 2u            (exact in this implementation)
  const double a = kREarth + 750e3;
  const double i = 98.0 * kDeg;
  const double amp = 1.5 * kJ2 * kREarth * kREarth / a * std::sin(i) * std::sin(i);  // [m]
  double worst = 0.0;
  for (int k = 0; k < 72; ++k) {
    const double u = kTwoPi * k / 72.0;
    QnsElements osc;
    REQUIRE(mean_to_osculating(make_mean(a, 0.0, i, 0.3, 0.0, u), &osc) == Status::kOk);
    worst = std::max(worst, std::fabs((osc.a - a) - amp * std::cos(2.0 * u)));
  }
  MESSAGE("amplitude " << amp << " m, worst deviation " << worst << " m");
  CHECK(amp == doctest::Approx(9.07e3).epsilon(0.01));  // ~9 km at 750 km, SSO
  CHECK(worst < 1e-6 * amp);

  // The other first-order amplitudes at e = 0 (the e = 0 limit of (F.9), (F.10), (F.12),
  // (F.13), (F.14)-(F.15), worked out in docs/mean-osculating.md), with k = J2 (R/a)^2:
  //   d ex  = 3/2 k [(1 - 5/4 s^2) cos u + 7/12 s^2 cos 3u]
  //   d ey  = 3/2 k [(1 - 7/4 s^2) sin u + 7/12 s^2 sin 3u]
  //   d i   = 3/4 k sin i cos i cos 2u
  //   d raan = 3/4 k cos i sin 2u
  // They hold to first order, so a tiny j2 = 1e-7 makes the O(J2^2) remainder negligible
  // (relative 1e-6) and the check sharp.
  const double j2 = 1e-7;
  const double kk = j2 * (kREarth / a) * (kREarth / a);
  for (const double inc : {0.2, 51.6 * kDeg, 98.0 * kDeg, 150.0 * kDeg}) {
    const double s2 = std::sin(inc) * std::sin(inc);
    double worst_e = 0.0, worst_i = 0.0, worst_o = 0.0;
    for (int k = 0; k < 36; ++k) {
      const double u = kTwoPi * k / 36.0 + 0.01;
      QnsElements osc;
      REQUIRE(mean_to_osculating(make_mean(a, 0.0, inc, 1.0, 0.0, u), &osc, j2) == Status::kOk);
      const double dex =
          1.5 * kk * ((1.0 - 1.25 * s2) * std::cos(u) + 7.0 / 12.0 * s2 * std::cos(3.0 * u));
      const double dey =
          1.5 * kk * ((1.0 - 1.75 * s2) * std::sin(u) + 7.0 / 12.0 * s2 * std::sin(3.0 * u));
      const double di = 0.75 * kk * std::sin(inc) * std::cos(inc) * std::cos(2.0 * u);
      const double draan = 0.75 * kk * std::cos(inc) * std::sin(2.0 * u);
      worst_e = std::max({worst_e, std::fabs(osc.ex - dex), std::fabs(osc.ey - dey)});
      worst_i = std::max(worst_i, std::fabs((osc.i - inc) - di));
      worst_o = std::max(worst_o, std::fabs(wrap_pi(osc.raan - 1.0) - draan));
    }
    CHECK(worst_e < 1e-5 * 1.5 * kk);
    CHECK(worst_i < 1e-5 * 0.75 * kk);
    CHECK(worst_o < 1e-5 * 0.75 * kk);
  }
}

TEST_CASE("mean_osc: e = 0 exactly with tiny or zero inclination gives finite results") {
  const double a = kREarth + 500e3;
  for (const double i : {0.0, 1e-6, 1e-12, kPi - 1e-6, kPi}) {
    for (const double u : {0.0, 0.7, 3.0}) {
      const MeanElements m = make_mean(a, 0.0, i, 0.0, 0.0, u);
      QnsElements osc;
      REQUIRE(mean_to_osculating(m, &osc) == Status::kOk);
      CHECK(all_finite(osc));
      CHECK(osc.i >= 0.0);
      CHECK(osc.i <= kPi);
      MeanElements back;
      REQUIRE(osculating_to_mean(osc, &back) == Status::kOk);
      CHECK(all_finite(back));
      CHECK(element_error(back, m) < 1e-12);

      // The osculating orbit itself exactly circular and equatorial-ish, as the lead's
      // Cartesian conversion would return it (argp = 0, raan = 0 conventions).
      QnsElements o0;
      o0.a = a;
      o0.i = i;
      o0.u = u;
      MeanElements m0;
      REQUIRE(osculating_to_mean(o0, &m0) == Status::kOk);
      CHECK(all_finite(m0));
    }
  }
}

TEST_CASE("mean_osc: the critical inclination is regular (short-period terms only)") {
  const double ic = std::acos(1.0 / std::sqrt(5.0));  // 1 - 5 cos^2 i = 0
  for (const double di : {0.0, 1e-12, -1e-12}) {
    const MeanElements m = make_mean(kREarth + 750e3, 0.01, ic + di, 1.0, 2.0, 3.0);
    QnsElements osc;
    REQUIRE(mean_to_osculating(m, &osc) == Status::kOk);
    CHECK(all_finite(osc));
    MeanElements back;
    REQUIRE(osculating_to_mean(osc, &back) == Status::kOk);
    CHECK(element_error(back, m) < 1e-12);
  }
}

TEST_CASE("mean_osc: no heap allocation in either direction") {
  const MeanElements m = make_mean(kREarth + 750e3, 0.001, 98.4 * kDeg, 0.5, 1.5, 2.0);
  QnsElements osc;
  MeanElements back;
  MeanOscInfo info;
  Status s1 = Status::kCount, s2 = Status::kCount;
  const long n = cubecorr_test::count_allocations([&] {
    for (int k = 0; k < 100; ++k) {
      s1 = mean_to_osculating(m, &osc);
      s2 = osculating_to_mean(osc, &back, kJ2, kREarth, &info);
    }
  });
  CHECK(s1 == Status::kOk);
  CHECK(s2 == Status::kOk);
  CHECK(n == 0);
}

TEST_CASE("mean_osc: bad input returns a status and leaves the output untouched") {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  const MeanElements good = make_mean(kREarth + 750e3, 0.001, 1.0, 0.0, 0.0, 0.0);
  struct Case {
    MeanElements m;
    Status expect;
  };
  MeanElements m_nan = good;
  m_nan.ex = nan;
  MeanElements m_inf = good;
  m_inf.u = inf;
  MeanElements m_e1 = good;
  m_e1.ex = 1.0;
  MeanElements m_neg_a = good;
  m_neg_a.a = -7e6;
  MeanElements m_i = good;
  m_i.i = kPi + 1e-9;
  MeanElements m_low = good;
  m_low.a = kREarth - 1.0;
  const Case cases[] = {{m_nan, Status::kNonFinite},        {m_inf, Status::kNonFinite},
                        {m_e1, Status::kBadEccentricity},    {m_neg_a, Status::kBadSemiMajorAxis},
                        {m_i, Status::kBadInclination},      {m_low, Status::kPerigeeBelowSurface}};
  for (const Case& c : cases) {
    QnsElements osc;
    osc.a = 42.0;  // sentinel
    CHECK(mean_to_osculating(c.m, &osc) == c.expect);
    CHECK(osc.a == 42.0);
    QnsElements q;
    q.a = c.m.a;
    q.ex = c.m.ex;
    q.ey = c.m.ey;
    q.i = c.m.i;
    q.raan = c.m.raan;
    q.u = c.m.u;
    MeanElements mean;
    mean.a = 42.0;
    CHECK(osculating_to_mean(q, &mean) == c.expect);
    CHECK(mean.a == 42.0);
  }
  // A non-finite field parameter is bad input too.
  QnsElements osc;
  CHECK(mean_to_osculating(good, &osc, nan) == Status::kNonFinite);
  MeanElements mean;
  QnsElements q;
  q.a = good.a;
  q.i = good.i;
  CHECK(osculating_to_mean(q, &mean, kJ2, inf) == Status::kNonFinite);
}
