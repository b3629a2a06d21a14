#include <doctest/doctest.h>

#include <cmath>

#include "alloc_counter.hpp"
#include "cubecorr/constants.hpp"
#include "cubecorr/elements.hpp"
#include "cubecorr/rtn_frame.hpp"

using namespace cubecorr;

namespace {

constexpr double kDegToRad = kPi / 180.0;

// Independent reference: the RTN axes from the 3-1-3 rotation (raan, i, u = argp + nu) of the
// orbit (Vallado 4th ed. eq. 3-30, columns of ROT3(-raan) ROT1(-i) ROT3(-u)), not from r and v.
struct Axes {
  Vec3 r, t, n;
};

Axes axes_from_angles(const double raan, const double i, const double u) {
  const double cO = std::cos(raan), sO = std::sin(raan);
  const double ci = std::cos(i), si = std::sin(i);
  const double cu = std::cos(u), su = std::sin(u);
  Axes x;
  x.r << cO * cu - sO * su * ci, sO * cu + cO * su * ci, su * si;
  x.t << -cO * su - sO * cu * ci, -sO * su + cO * cu * ci, cu * si;
  x.n << sO * si, -cO * si, ci;
  return x;
}

}  // namespace

TEST_CASE("rtn_frame: matches the axes of the element rotation, eccentric and inclined orbits") {
  // Eccentric orbits give a radial velocity, so t_hat is not v_hat: the check sees the cross
  // products, not just a normalised velocity.
  const ClassicalElements cases[] = {
      {7128.137e3, 0.001, 98.4 * kDegToRad, 0.3, 1.1, 2.0},
      {7000.0e3, 0.3, 28.5 * kDegToRad, 4.0, 0.2, 5.5},
      {26560.0e3, 0.7, 63.4 * kDegToRad, 1.7, 4.7, 0.9},
      {7500.0e3, 0.05, 170.0 * kDegToRad, 5.9, 3.0, 3.3},  // retrograde: n_hat points south
  };
  for (const ClassicalElements& el : cases) {
    CartesianState s;
    REQUIRE(classical_to_cartesian(el, kMuEarth, &s) == Status::kOk);
    const RtnFrame f = rtn_frame(s.r_eci, s.v_eci);
    const Axes ref = axes_from_angles(el.raan, el.i, el.argp + el.nu);
    CHECK((f.r_hat - ref.r).norm() < 1e-13);
    CHECK((f.t_hat - ref.t).norm() < 1e-13);
    CHECK((f.n_hat - ref.n).norm() < 1e-13);
    CHECK(f.r_norm_m == doctest::Approx(s.r_eci.norm()).epsilon(1e-15));
    // |h| = sqrt(mu p), p = a (1 - e^2) (Vallado eq. 2-14).
    const double h_ref = std::sqrt(kMuEarth * el.a * (1.0 - el.e * el.e));
    CHECK(f.h_norm_m2ps == doctest::Approx(h_ref).epsilon(1e-12));
    // The velocity has no normal component and a positive transverse one.
    CHECK(std::fabs(s.v_eci.dot(f.n_hat)) < 1e-9 * s.v_eci.norm());
    CHECK(s.v_eci.dot(f.t_hat) > 0.0);
  }
}

TEST_CASE("rtn_frame: to_eci and eci_from_rtn are the same orthonormal rotation") {
  const ClassicalElements el{6878.137e3, 0.02, 51.6 * kDegToRad, 2.2, 0.4, 1.3};
  CartesianState s;
  REQUIRE(classical_to_cartesian(el, kMuEarth, &s) == Status::kOk);
  const RtnFrame f = rtn_frame(s.r_eci, s.v_eci);
  const Mat3 c = f.eci_from_rtn();
  CHECK((c.transpose() * c - Mat3::Identity()).norm() < 1e-15);
  CHECK(c.determinant() == doctest::Approx(1.0).epsilon(1e-15));  // right-handed
  const Vec3 x_rtn(0.3, -1.2, 0.7);
  CHECK((f.to_eci(x_rtn) - c * x_rtn).norm() < 1e-15);
  CHECK((c.transpose() * f.to_eci(x_rtn) - x_rtn).norm() < 1e-15);
  // The position is purely radial in its own frame.
  const Vec3 r_rtn = c.transpose() * s.r_eci;
  CHECK(r_rtn.x() == doctest::Approx(s.r_eci.norm()).epsilon(1e-15));
  CHECK(std::fabs(r_rtn.y()) < 1e-8);
  CHECK(std::fabs(r_rtn.z()) < 1e-8);
}

TEST_CASE("rtn_frame: no heap allocation") {
  const Vec3 r(7000e3, 100e3, -50e3), v(-10.0, 7500.0, 300.0);
  Vec3 out = Vec3::Zero();
  const long n = cubecorr_test::count_allocations([&] {
    const RtnFrame f = rtn_frame(r, v);
    out = f.to_eci(Vec3(1.0, 2.0, 3.0)) + f.eci_from_rtn() * Vec3(0.5, 0.0, 0.0);
  });
  CHECK(n == 0);
  CHECK(out.allFinite());
}
