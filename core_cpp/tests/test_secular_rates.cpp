// Second-order secular rates (secular_rates.hpp). The truth validation against a fitted 30-day
// J2-J6 propagation is tests/test_secular_rates.py.
#include <doctest/doctest.h>

#include <cmath>

#include "cubecorr/j2_secular.hpp"
#include "cubecorr/secular_rates.hpp"

using namespace cubecorr;

TEST_CASE("secular_rates: first-order terms alone are Kozai's to O(J2^2)") {
  const double a = 7.128e6, e = 1e-3, i = 98.4 * kPi / 180.0;
  J2Rates k{};
  REQUIRE(j2_secular_rates(a, e, i, &k) == Status::kOk);
  SecularTerms t{};
  t.j2_squared = t.j4 = t.j6 = t.a_is_drift = false;
  SecularRates s{};
  REQUIRE(secular_rates_second_order(a, e, i, &s, t) == Status::kOk);
  CHECK(s.mean_motion == doctest::Approx(k.mean_motion).epsilon(1e-14));
  CHECK(s.raan_dot == doctest::Approx(k.raan_dot).epsilon(2e-3));
  CHECK(s.argp_dot == doctest::Approx(k.argp_dot).epsilon(2e-3));
}

TEST_CASE("secular_rates: the second-order RAAN rate of the default slot") {
  // 750 km, 98.4 deg: the fitted J2-J6 truth rate is 1.98829e-7 rad/s (tests/test_secular_rates.py)
  const double a = 7128115.18, e = 1.045e-3, i = 1.7174041;
  SecularRates s{};
  REQUIRE(secular_rates_second_order(a, e, i, &s) == Status::kOk);
  CHECK(std::abs(s.raan_dot - 1.988289e-7) < 2e-11);
  J2Rates k{};
  REQUIRE(j2_secular_rates(a, e, i, &k) == Status::kOk);
  CHECK(std::abs(k.raan_dot - 1.988289e-7) > 2e-10);
}

TEST_CASE("secular_rates: bad input is a Status") {
  SecularRates s{};
  CHECK(secular_rates_second_order(-1.0, 0.0, 1.0, &s) != Status::kOk);
  CHECK(secular_rates_second_order(7e6, 1.5, 1.0, &s) != Status::kOk);
  CHECK(secular_rates_second_order(7e6, 0.0, 1.0, nullptr) != Status::kOk);
  MeanElements m{};
  m.a = 7e6;
  m.i = 1.0;
  MeanElements out{};
  CHECK(secular_propagate_second_order(m, std::nan(""), &out) == Status::kNonFinite);
  CHECK(secular_propagate_second_order(m, 86400.0, &out) == Status::kOk);
}

TEST_CASE("j2_secular_rates_da: matches the analytic a-derivative of the Kozai rates") {
  // Differentiating the formulas of j2_secular.hpp with dn/da = -3/2 n / a, dk/da = -2 k / a
  // (k = J2 (R/p)^2, p = a (1 - e^2)): nbar = n (1 + A k), raan_dot = C nbar k,
  // argp_dot = B nbar k with A, B, C functions of e and i only.
  for (const double i_deg : {28.5, 51.6, 98.4}) {
    const double a = 7.128e6, e = 1e-3, i = i_deg * kPi / 180.0;
    J2Rates d{};
    REQUIRE(j2_secular_rates_da(a, e, i, &d) == Status::kOk);
    const double n = std::sqrt(kMuEarth / (a * a * a));
    const double p = a * (1.0 - e * e);
    const double k = kJ2 * (kREarth / p) * (kREarth / p);
    const double s2 = std::sin(i) * std::sin(i);
    const double A = 0.75 * std::sqrt(1.0 - e * e) * (2.0 - 3.0 * s2);
    const double B = 0.75 * (4.0 - 5.0 * s2), C = -1.5 * std::cos(i);
    const double nbar = n * (1.0 + A * k);
    const double dnbar = (-1.5 * nbar - 2.0 * n * A * k) / a;
    const double dargp = B * (k * dnbar - 2.0 * nbar * k / a);
    const double draan = C * (k * dnbar - 2.0 * nbar * k / a);
    CHECK(d.mean_motion == doctest::Approx(dnbar).epsilon(1e-8));
    CHECK(d.argp_dot == doctest::Approx(dargp).epsilon(1e-8));
    CHECK(d.raan_dot == doctest::Approx(draan).epsilon(1e-8));
    CHECK(d.u_dot == doctest::Approx(dnbar + dargp).epsilon(1e-8));
  }
  J2Rates d{};
  CHECK(j2_secular_rates_da(5.0, 0.0, 1.0, &d) != Status::kOk);  // a - 10 m < 0
}

TEST_CASE("advance_secular: rotates the e-vector rigidly and wraps the angles") {
  MeanElements m{};
  m.a = 7.1e6;
  m.ex = 1e-3;
  m.ey = -2e-3;
  m.i = 1.7;
  m.raan = 6.28;
  m.u = 0.1;
  const MeanElements out = advance_secular(m, 1e-6, 5e-6, 1.1e-3, 1000.0);
  CHECK(out.a == m.a);
  CHECK(out.i == m.i);
  CHECK(std::hypot(out.ex, out.ey) == doctest::Approx(std::hypot(m.ex, m.ey)).epsilon(1e-15));
  const double dw = std::atan2(out.ey, out.ex) - std::atan2(m.ey, m.ex);
  CHECK(dw == doctest::Approx(1e-3).epsilon(1e-9));
  CHECK(out.raan == doctest::Approx(6.28 + 5e-3 - kTwoPi).epsilon(1e-12));  // wrapped
  CHECK(out.u == doctest::Approx(std::fmod(0.1 + 1.1, kTwoPi)).epsilon(1e-12));
}
