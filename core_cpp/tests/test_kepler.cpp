#include <doctest/doctest.h>

#include <cmath>
#include <initializer_list>

#include "cubecorr/kepler.hpp"
#include "cubecorr/constants.hpp"

using namespace cubecorr;

TEST_CASE("kepler: residual of M = E - e sin E is at machine precision up to e = 0.99") {
  for (int ie = 0; ie <= 99; ++ie) {
    const double e = 0.01 * ie;
    for (int k = -50; k <= 50; ++k) {
      const double M = 0.13 * k;  // covers several revolutions in both directions
      double E = 0.0;
      REQUIRE(solve_kepler(M, e, &E) == Status::kOk);
      CHECK(std::fabs(E - e * std::sin(E) - M) <= 1e-14 * (1.0 + std::fabs(M)));
    }
  }
}

TEST_CASE("kepler: hard case near M = 0 with e = 0.99 converges") {
  for (double M : {1e-12, 1e-6, 1e-3, -1e-3, kPi - 1e-9, kPi}) {
    double E = 0.0;
    REQUIRE(solve_kepler(M, 0.99, &E) == Status::kOk);
    // Rounding of the residual itself is a few ulp of pi.
    CHECK(std::fabs(E - 0.99 * std::sin(E) - M) <= 4.0 * 2.220446049250313e-16 * (1.0 + std::fabs(M)));
  }
}

TEST_CASE("kepler: anomaly conversions round-trip and keep the revolution count") {
  for (double e : {0.0, 1e-6, 0.1, 0.5, 0.9, 0.99}) {
    for (double nu : {-7.0, -1.0, 0.0, 0.5, 3.0, 3.1415, 10.0}) {
      const double M = mean_from_true(nu, e);
      double nu2 = 0.0;
      REQUIRE(true_from_mean(M, e, &nu2) == Status::kOk);
      CHECK(nu2 == doctest::Approx(nu).epsilon(1e-12));
    }
  }
  // For e = 0 all anomalies coincide.
  CHECK(mean_from_true(1.234, 0.0) == doctest::Approx(1.234).epsilon(1e-15));
}

TEST_CASE("kepler: bad input gives a status, not NaN") {
  double E = 0.0;
  CHECK(solve_kepler(std::nan(""), 0.1, &E) == Status::kNonFinite);
  CHECK(solve_kepler(1.0, 1.0, &E) == Status::kBadEccentricity);
  CHECK(solve_kepler(1.0, -0.1, &E) == Status::kBadEccentricity);
  CHECK(solve_kepler(INFINITY, 0.1, &E) == Status::kNonFinite);
}
