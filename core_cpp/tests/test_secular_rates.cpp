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
