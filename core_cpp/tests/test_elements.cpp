#include <doctest/doctest.h>

#include <cmath>
#include <initializer_list>
#include <random>

#include "alloc_counter.hpp"
#include "cubecorr/elements.hpp"

using namespace cubecorr;

namespace {

double rel_state_error(const CartesianState& a, const CartesianState& b) {
  return std::max((a.r_eci - b.r_eci).norm() / b.r_eci.norm(),
                  (a.v_eci - b.v_eci).norm() / b.v_eci.norm());
}

ClassicalElements random_orbit(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> U(0.0, 1.0);
  ClassicalElements el;
  el.e = 0.9 * U(rng);
  el.a = kREarth * (1.0 + 0.01 + 3.0 * U(rng)) / (1.0 - el.e);  // perigee above the surface
  el.i = kPi * U(rng);
  el.raan = kTwoPi * U(rng);
  el.argp = kTwoPi * U(rng);
  el.nu = kTwoPi * U(rng);
  return el;
}

}  // namespace

TEST_CASE("elements: circular equatorial orbit has the textbook state") {
  const double a = kREarth + 750e3;
  CartesianState s;
  REQUIRE(classical_to_cartesian({a, 0.0, 0.0, 0.0, 0.0, 0.0}, kMuEarth, &s) == Status::kOk);
  CHECK(s.r_eci.x() == doctest::Approx(a).epsilon(1e-15));
  CHECK(s.v_eci.y() == doctest::Approx(std::sqrt(kMuEarth / a)).epsilon(1e-15));
  CHECK(std::fabs(s.r_eci.z()) == 0.0);
}

TEST_CASE("elements: Cartesian -> elements -> Cartesian round trips to 1e-9 over random orbits") {
  std::mt19937_64 rng(20270301);
  double worst = 0.0;
  for (int k = 0; k < 20000; ++k) {
    ClassicalElements el = random_orbit(rng);
    if (k % 5 == 0) el.e = 0.0;                        // exactly circular
    if (k % 7 == 0) el.i = (k % 2 ? 1e-9 : kPi - 1e-9);  // near-equatorial, both senses
    if (k % 11 == 0) el.i = (k % 2 ? 0.0 : kPi);         // exactly equatorial
    CartesianState s;
    REQUIRE(classical_to_cartesian(el, kMuEarth, &s) == Status::kOk);
    ClassicalElements back;
    REQUIRE(cartesian_to_classical(s, kMuEarth, &back) == Status::kOk);
    CartesianState s2;
    REQUIRE(classical_to_cartesian(back, kMuEarth, &s2) == Status::kOk);
    worst = std::max(worst, rel_state_error(s2, s));
  }
  MESSAGE("worst relative round-trip error: " << worst);
  CHECK(worst < 1e-9);
}

TEST_CASE("elements: elements -> Cartesian -> elements recovers well-defined elements") {
  std::mt19937_64 rng(7);
  for (int k = 0; k < 5000; ++k) {
    ClassicalElements el = random_orbit(rng);
    el.e = 0.001 + 0.899 * (k % 100) / 100.0;  // e well away from 0
    el.i = 0.01 + (kPi - 0.02) * (k % 37) / 37.0;
    CartesianState s;
    REQUIRE(classical_to_cartesian(el, kMuEarth, &s) == Status::kOk);
    ClassicalElements b;
    REQUIRE(cartesian_to_classical(s, kMuEarth, &b) == Status::kOk);
    CHECK(b.a == doctest::Approx(el.a).epsilon(1e-9));
    CHECK(b.e == doctest::Approx(el.e).epsilon(1e-9));
    CHECK(std::fabs(b.i - el.i) < 1e-9);
    CHECK(std::fabs(wrap_pi(b.raan - el.raan)) < 1e-9);
    // argp is conditioned like 1/e: allow the corresponding absolute error.
    CHECK(std::fabs(wrap_pi(b.argp - el.argp)) < 1e-11 / el.e);
    CHECK(std::fabs(wrap_pi(b.argp + b.nu - el.argp - el.nu)) < 1e-9);
  }
}

TEST_CASE("elements: quasi-nonsingular set is regular at e = 0 and round-trips") {
  std::mt19937_64 rng(11);
  for (int k = 0; k < 5000; ++k) {
    ClassicalElements el = random_orbit(rng);
    if (k % 3 == 0) el.e = 0.0;
    el.i = 0.05 + 3.0 * (k % 10) / 10.0;
    const QnsElements q = classical_to_qns(el);
    CartesianState s;
    REQUIRE(qns_to_cartesian(q, kMuEarth, &s) == Status::kOk);
    QnsElements q2;
    REQUIRE(cartesian_to_qns(s, kMuEarth, &q2) == Status::kOk);
    CHECK(q2.a == doctest::Approx(q.a).epsilon(1e-9));
    CHECK(std::fabs(q2.ex - q.ex) < 1e-11);
    CHECK(std::fabs(q2.ey - q.ey) < 1e-11);
    CHECK(std::fabs(q2.i - q.i) < 1e-11);
    CHECK(std::fabs(wrap_pi(q2.raan - q.raan)) < 1e-11);
    CHECK(std::fabs(wrap_pi(q2.u - q.u)) < 1e-11);
  }
}

TEST_CASE("elements: bad input is rejected with the right status") {
  CartesianState s;
  const double a = kREarth + 750e3;
  CHECK(classical_to_cartesian({std::nan(""), 0.0, 1.0, 0, 0, 0}, kMuEarth, &s) ==
        Status::kNonFinite);
  CHECK(classical_to_cartesian({a, 1.0, 1.0, 0, 0, 0}, kMuEarth, &s) == Status::kBadEccentricity);
  CHECK(classical_to_cartesian({a, -0.1, 1.0, 0, 0, 0}, kMuEarth, &s) ==
        Status::kBadEccentricity);
  CHECK(classical_to_cartesian({-a, 0.0, 1.0, 0, 0, 0}, kMuEarth, &s) ==
        Status::kBadSemiMajorAxis);
  CHECK(classical_to_cartesian({a, 0.0, 3.5, 0, 0, 0}, kMuEarth, &s) == Status::kBadInclination);
  CHECK(check_classical({a, 0.2, 1.0, 0, 0, 0}) == Status::kPerigeeBelowSurface);
  CHECK(check_classical({a, 0.001, 1.0, 0, 0, 0}) == Status::kOk);

  ClassicalElements el;
  CartesianState hyperbolic{Vec3(7e6, 0, 0), Vec3(0, 12e3, 0)};
  CHECK(cartesian_to_classical(hyperbolic, kMuEarth, &el) == Status::kBadEccentricity);
  CartesianState radial{Vec3(7e6, 0, 0), Vec3(1e3, 0, 0)};
  CHECK(cartesian_to_classical(radial, kMuEarth, &el) == Status::kBadRadius);
  CartesianState nan_state{Vec3(7e6, 0, std::nan("")), Vec3(0, 7e3, 0)};
  CHECK(cartesian_to_classical(nan_state, kMuEarth, &el) == Status::kNonFinite);
}

TEST_CASE("elements: conversions allocate nothing on the heap") {
  const ClassicalElements el{kREarth + 750e3, 0.001, 1.717, 0.5, 1.5, 0.2};
  CartesianState s;
  ClassicalElements back;
  QnsElements q;
  const long n = cubecorr_test::count_allocations([&] {
    for (int k = 0; k < 100; ++k) {
      classical_to_cartesian(el, kMuEarth, &s);
      cartesian_to_classical(s, kMuEarth, &back);
      cartesian_to_qns(s, kMuEarth, &q);
      qns_to_cartesian(q, kMuEarth, &s);
    }
  });
  CHECK(n == 0);
}
