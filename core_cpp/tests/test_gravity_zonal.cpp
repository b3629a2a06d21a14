// Zonal gravity: the acceleration must be the gradient of the potential, each zonal term must
// match an independent closed form, and J2 must match Vallado's textbook expression.
#include <doctest/doctest.h>

#include <array>
#include <cmath>

#include "alloc_counter.hpp"
#include "cubecorr/constants.hpp"
#include "cubecorr/gravity_zonal.hpp"

using cubecorr::Vec3;

namespace {

// Test points: LEO at several latitudes (equator, mid, high, near-pole, south), a GEO-like
// radius, and a point just above the surface, where the zonal terms are largest.
const std::array<Vec3, 7> kPoints = {
    Vec3(7128136.3, 0.0, 0.0),
    Vec3(4.1e6, -3.3e6, 4.6e6),
    Vec3(-1.2e6, 2.0e6, 6.7e6),
    Vec3(3.0e4, -2.0e4, 7.1e6),
    Vec3(5.0e6, 2.5e6, -4.4e6),
    Vec3(-3.0e7, 2.8e7, 5.0e6),
    Vec3(3.7e6, 3.7e6, -3.4e6),
};
constexpr std::size_t kGeoIndex = 5;

// Independent form of the degree-n term of the potential, U_n = -mu J_n (R/r)^n P_n(s) / r,
// with P_n written out explicitly (Abramowitz & Stegun Table 22.9), not by recursion, and
// evaluated in long double so that central differences of it are free of rounding noise.
long double zonal_term_potential(const Vec3& r_eci, int n) {
  const long double x = r_eci.x(), y = r_eci.y(), z = r_eci.z();
  const long double r = std::sqrt(x * x + y * y + z * z);
  const long double s = z / r;
  const long double s2 = s * s;
  long double p = 0.0L;
  switch (n) {
    case 2: p = (3.0L * s2 - 1.0L) / 2.0L; break;
    case 3: p = s * (5.0L * s2 - 3.0L) / 2.0L; break;
    case 4: p = (35.0L * s2 * s2 - 30.0L * s2 + 3.0L) / 8.0L; break;
    case 5: p = s * (63.0L * s2 * s2 - 70.0L * s2 + 15.0L) / 8.0L; break;
    case 6: p = (231.0L * s2 * s2 * s2 - 315.0L * s2 * s2 + 105.0L * s2 - 5.0L) / 16.0L; break;
    default: return 0.0L;
  }
  const long double rr = static_cast<long double>(cubecorr::kREarth) / r;
  const long double jn = cubecorr::zonal_coefficient(n);
  return -static_cast<long double>(cubecorr::kMuEarth) * jn * std::pow(rr, n) * p / r;
}

// Central-difference gradient of f with step h [m].
template <typename F>
Vec3 central_gradient(F&& f, const Vec3& r, double h) {
  Vec3 g;
  for (int i = 0; i < 3; ++i) {
    Vec3 rp = r, rm = r;
    rp(i) += h;
    rm(i) -= h;
    g(i) = static_cast<double>((f(rp) - f(rm)) / (2.0L * h));
  }
  return g;
}

}  // namespace

TEST_CASE("gravity: acceleration is the gradient of the potential for every degree") {
  // h = 10 m: truncation h^2 U'''/6 ~ 1e-10 relative, rounding eps U / h ~ 1e-9 relative.
  for (const int degree : {0, 2, 3, 4, 5, 6}) {
    for (const Vec3& r : kPoints) {
      const Vec3 a = cubecorr::zonal_acceleration(r, degree);
      const Vec3 g = central_gradient(
          [degree](const Vec3& p) {
            return static_cast<long double>(cubecorr::zonal_potential(p, degree));
          },
          r, 10.0);
      CAPTURE(degree);
      CHECK((a - g).norm() <= 1e-7 * a.norm());
    }
  }
}

TEST_CASE("gravity: each zonal term J_n is the gradient of its closed-form potential") {
  // The term of degree n alone is a(n) - a(n-1). Its size ranges from ~1e-2 m/s^2 (J2) down to
  // ~1e-6 m/s^2 (J6 in LEO), so it is checked against the long-double closed form at 1e-7 of
  // its own size: this catches a wrong J_n, a wrong sign or a wrong Legendre recursion.
  // The GEO-like point is left out: there the J6 term is ~1e-12 m/s^2, below the rounding of a
  // difference of two 0.2 m/s^2 accelerations.
  for (int n = 2; n <= 6; ++n) {
    for (std::size_t ip = 0; ip < kPoints.size(); ++ip) {
      if (ip == kGeoIndex) continue;
      const Vec3& r = kPoints[ip];
      const Vec3 a_n =
          cubecorr::zonal_acceleration(r, n) - cubecorr::zonal_acceleration(r, n == 2 ? 0 : n - 1);
      const Vec3 g = central_gradient([n](const Vec3& p) { return zonal_term_potential(p, n); },
                                      r, 10.0);
      CAPTURE(n);
      CAPTURE(r.transpose());
      CHECK(a_n.norm() > 0.0);
      CHECK((a_n - g).norm() <= 1e-7 * a_n.norm());
      const double du = cubecorr::zonal_potential(r, n) -
                        cubecorr::zonal_potential(r, n == 2 ? 0 : n - 1);
      // Absolute check on the term's scale mu/r |J_n| (R/r)^n: P_n(s) itself may be near a root.
      const double scale = cubecorr::kMuEarth / r.norm() *
                           std::fabs(cubecorr::zonal_coefficient(n)) *
                           std::pow(cubecorr::kREarth / r.norm(), n);
      CHECK(std::fabs(du - static_cast<double>(zonal_term_potential(r, n))) <= 1e-7 * scale);
    }
  }
}

TEST_CASE("gravity: degree 2 equals the J2 closed form (Vallado eq. 8-30)") {
  constexpr double mu = cubecorr::kMuEarth;
  constexpr double re = cubecorr::kREarth;
  constexpr double j2 = cubecorr::kJ2;
  for (const Vec3& r_eci : kPoints) {
    const double r = r_eci.norm();
    const double z2r2 = r_eci.z() * r_eci.z() / (r * r);
    const double k = -1.5 * j2 * mu * re * re / std::pow(r, 5);
    const Vec3 a_j2(k * r_eci.x() * (1.0 - 5.0 * z2r2), k * r_eci.y() * (1.0 - 5.0 * z2r2),
                    k * r_eci.z() * (3.0 - 5.0 * z2r2));
    const Vec3 a_ref = -mu / (r * r * r) * r_eci + a_j2;
    const Vec3 a = cubecorr::zonal_acceleration(r_eci, 2);
    CHECK((a - a_ref).norm() <= 1e-14 * a_ref.norm());
    // And the J2 part alone, to well below its own size.
    const Vec3 a_pm = cubecorr::zonal_acceleration(r_eci, 0);
    CHECK((a - a_pm - a_j2).norm() <= 1e-10 * a_j2.norm());
  }
}

TEST_CASE("gravity: point mass, potential values and degree clamping") {
  const Vec3 r(7.0e6, -1.0e6, 2.0e6);
  const double rn = r.norm();
  const Vec3 a0 = cubecorr::zonal_acceleration(r, 0);
  CHECK((a0 + cubecorr::kMuEarth / (rn * rn * rn) * r).norm() <= 1e-15 * a0.norm());
  CHECK(cubecorr::zonal_potential(r, 0) == doctest::Approx(cubecorr::kMuEarth / rn).epsilon(1e-15));
  // Degree 1 has no term (centre-of-mass origin); degrees outside [0, 6] clamp.
  CHECK(cubecorr::zonal_acceleration(r, 1) == a0);
  CHECK(cubecorr::zonal_acceleration(r, -3) == a0);
  CHECK(cubecorr::zonal_acceleration(r, 9) == cubecorr::zonal_acceleration(r, 6));
  CHECK(cubecorr::zonal_degree(cubecorr::GravityModel::kPoint) == 0);
  CHECK(cubecorr::zonal_degree(cubecorr::GravityModel::kJ2Only) == 2);
  CHECK(cubecorr::zonal_degree(cubecorr::GravityModel::kJ2J6) == 6);
  // Oblateness: at the equator J2 adds attraction (J2 > 0, P2(0) = -1/2 makes U larger).
  const Vec3 r_eq(7.0e6, 0.0, 0.0);
  CHECK(cubecorr::zonal_acceleration(r_eq, 2).norm() >
        cubecorr::zonal_acceleration(r_eq, 0).norm());
  // The field is axisymmetric: rotating the point about z rotates the acceleration.
  const Vec3 r_rot(-r.y(), r.x(), r.z());
  const Vec3 a6 = cubecorr::zonal_acceleration(r, 6);
  const Vec3 a6_rot = cubecorr::zonal_acceleration(r_rot, 6);
  CHECK((a6_rot - Vec3(-a6.y(), a6.x(), a6.z())).norm() <= 1e-15 * a6.norm());
}

TEST_CASE("gravity: evaluation allocates nothing") {
  Vec3 sink = Vec3::Zero();
  const long n = cubecorr_test::count_allocations([&] {
    for (int d = 0; d <= 6; ++d) sink += cubecorr::zonal_acceleration(kPoints[1], d);
  });
  CHECK(n == 0);
  CHECK(sink.allFinite());
}
