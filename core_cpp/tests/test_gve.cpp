#include <doctest/doctest.h>

#include <cmath>
#include <initializer_list>

#include "alloc_counter.hpp"
#include "cubecorr/gve.hpp"
#include "cubecorr/j2_secular.hpp"
#include "cubecorr/rtn_frame.hpp"

using namespace cubecorr;

namespace {

Vec6 qns_vec(const QnsElements& q) {
  Vec6 x;
  x << q.a, q.ex, q.ey, q.i, q.raan, q.u;
  return x;
}

// Independent reference: d(elements)/dt = (d elements / d state) * (v, -mu r/r^3 + f) with the
// Jacobian of cartesian_to_qns from central differences. No GVE formula is involved.
Vec6 chain_rule_rate(const QnsElements& q, const Vec3& f_rtn) {
  CartesianState s;
  REQUIRE(qns_to_cartesian(q, kMuEarth, &s) == Status::kOk);
  const double r = s.r_eci.norm();
  const Vec3 acc =
      -kMuEarth / (r * r * r) * s.r_eci + rtn_frame(s.r_eci, s.v_eci).eci_from_rtn() * f_rtn;
  // Differentiate along the flow direction (v, acc): central differences with one Richardson
  // extrapolation, truncation O(h^4) (about 1e-7 relative here).
  auto at = [&](double t) {
    CartesianState p;
    p.r_eci = s.r_eci + t * s.v_eci;
    p.v_eci = s.v_eci + t * acc;
    QnsElements out;
    REQUIRE(cartesian_to_qns(p, kMuEarth, &out) == Status::kOk);
    return qns_vec(out);
  };
  auto central = [&](double h) {
    const Vec6 hi = at(h), lo = at(-h);
    Vec6 d = (hi - lo) / (2.0 * h);
    d(4) = wrap_pi(hi(4) - lo(4)) / (2.0 * h);
    d(5) = wrap_pi(hi(5) - lo(5)) / (2.0 * h);
    return d;
  };
  const double h = 0.5;  // s, against a ~6000 s orbital period
  return (4.0 * central(0.5 * h) - central(h)) / 3.0;
}

}  // namespace

TEST_CASE("gve: element rates equal the chain rule of the Cartesian dynamics") {
  const double a = kREarth + 750e3;
  const Vec3 f_rtn(2e-4, -3e-4, 5e-4);  // m/s^2, a few mN on a 10 kg CubeSat
  for (double e : {0.0, 0.001, 0.05}) {
    for (double i : {0.3, 1.717, 2.9}) {
      for (double u : {0.1, 1.9, 4.0}) {
        const QnsElements q{a, e * std::cos(0.7), e * std::sin(0.7), i, 0.4, u};
        Vec6 gve;
        REQUIRE(gve_derivative(q, f_rtn, &gve) == Status::kOk);
        const Vec6 ref = chain_rule_rate(q, f_rtn);
        // The thrust part alone must agree too (subtract the Keplerian reference).
        const Vec6 ref0 = chain_rule_rate(q, Vec3::Zero());
        Mat63 B;
        REQUIRE(gve_control_matrix(q, &B) == Status::kOk);
        const Vec6 thrust_part = B * f_rtn;
        for (int k = 0; k < 6; ++k) {
          CHECK(std::fabs(gve(k) - ref(k)) < 1e-6 * std::fabs(ref(k)) + 1e-12);
          CHECK(std::fabs(thrust_part(k) - (ref(k) - ref0(k))) <
                1e-5 * std::fabs(thrust_part(k)) + 1e-12);
        }
      }
    }
  }
}

TEST_CASE("gve: equatorial orbits fail with a clear status, circular ones work") {
  Mat63 B;
  const double a = kREarth + 750e3;
  CHECK(gve_control_matrix({a, 0.0, 0.0, 0.0, 0.0, 1.0}, &B) == Status::kEquatorial);
  CHECK(gve_control_matrix({a, 0.0, 0.0, kPi, 0.0, 1.0}, &B) == Status::kEquatorial);
  CHECK(gve_control_matrix({a, 0.0, 0.0, 1.0, 0.0, 1.0}, &B) == Status::kOk);
  CHECK(B.allFinite());
  CHECK(gve_control_matrix({a, 0.0, 0.0, 1.0, 0.0, std::nan("")}, &B) == Status::kNonFinite);
}

TEST_CASE("j2: a sun-synchronous orbit at 750 km needs i close to 98.4 deg") {
  // Sun-synchronous condition: raan_dot = 2 pi / (365.2421897 d) (Vallado §11.4).
  const double target = kTwoPi / (365.2421897 * 86400.0);
  const double a = kREarth + 750e3;
  double lo = 1.6, hi = 2.0;
  for (int k = 0; k < 100; ++k) {
    const double mid = 0.5 * (lo + hi);
    J2Rates r;
    REQUIRE(j2_secular_rates(a, 0.0, mid, &r) == Status::kOk);
    (r.raan_dot < target ? lo : hi) = mid;
  }
  const double i_deg = 0.5 * (lo + hi) * 180.0 / kPi;
  MESSAGE("SSO inclination at 750 km: " << i_deg << " deg");
  CHECK(i_deg == doctest::Approx(98.39).epsilon(0.0005));
}

TEST_CASE("j2: critical inclination freezes argp, polar orbit freezes raan") {
  J2Rates r;
  const double a = kREarth + 750e3;
  REQUIRE(j2_secular_rates(a, 0.01, std::asin(std::sqrt(0.8)), &r) == Status::kOk);
  CHECK(std::fabs(r.argp_dot) < 1e-20);
  REQUIRE(j2_secular_rates(a, 0.01, 0.5 * kPi, &r) == Status::kOk);
  CHECK(std::fabs(r.raan_dot) < 1e-20);
  // J2 = 0 gives the Keplerian mean motion.
  REQUIRE(j2_secular_rates(a, 0.01, 1.0, &r, kMuEarth, 0.0) == Status::kOk);
  CHECK(r.mean_motion == doctest::Approx(std::sqrt(kMuEarth / (a * a * a))).epsilon(1e-15));
}

TEST_CASE("j2: secular propagation matches integrating the drift, and u rate is argp + M") {
  const double a = kREarth + 700e3;
  MeanElements m0{a, 0.001, -0.0005, 1.7, 0.3, 0.2};
  // Integrate the drift with small Euler steps: the e-vector rotation must match the closed form.
  MeanElements m = m0;
  const double dt = 1.0;
  for (int k = 0; k < 86400; ++k) {
    Vec6 d;
    REQUIRE(j2_secular_drift(m, &d) == Status::kOk);
    m.ex += d(1) * dt;
    m.ey += d(2) * dt;
    m.raan += d(4) * dt;
    m.u += d(5) * dt;
  }
  MeanElements closed;
  REQUIRE(j2_secular_propagate(m0, 86400.0, &closed) == Status::kOk);
  CHECK(std::fabs(closed.ex - m.ex) < 1e-9);
  CHECK(std::fabs(closed.ey - m.ey) < 1e-9);
  CHECK(std::fabs(wrap_pi(closed.raan - m.raan)) < 1e-9);
  CHECK(std::fabs(wrap_pi(closed.u - m.u)) < 1e-9);
}

TEST_CASE("gve: paper state space A(x) carries the corrected J2 u-row") {
  const double a = kREarth + 750e3;
  const QnsElements q{a, 0.0, 0.0, 1.717, 0.5, 0.3};
  StateSpace ss;
  REQUIRE(paper_state_space(q, &ss) == Status::kOk);
  J2Rates r;
  REQUIRE(j2_secular_rates(a, 0.0, 1.717, &r) == Status::kOk);
  const double n = std::sqrt(kMuEarth / (a * a * a));
  // For a circular orbit h/r^2 = n, so A_u = nbar + argp_dot exactly.
  CHECK(ss.A(5) == doctest::Approx(r.mean_motion + r.argp_dot).epsilon(1e-14));
  CHECK(ss.A(4) == doctest::Approx(r.raan_dot).epsilon(1e-15));
  // The paper's printed u-row (ERRATA): its eta terms have the opposite sign. For e = 0 the
  // difference is 3/4 n J2 (R/p)^2 * 2 (eta (2 - 3 s^2) ... ) and must be visible.
  const double k = kJ2 * (kREarth / a) * (kREarth / a);
  const double s2 = std::sin(1.717) * std::sin(1.717);
  // Independent of j2_secular_rates: the J2 part of the u row written out from docs/gve.md,
  // 3/4 n J2 (R/p)^2 (4 - 5 s^2 + eta (2 - 3 s^2)) with eta = 1 for e = 0. The rates use nbar
  // where this uses n, an O(J2^2) difference: 1e-5 of the J2 part covers it.
  const double j2_part = 0.75 * n * k * (4.0 - 5.0 * s2 + (2.0 - 3.0 * s2));
  CHECK(ss.A(5) - n == doctest::Approx(j2_part).epsilon(1e-5));
  const double paper = n - 0.75 * k * n * (s2 * (5.0 - 3.0) + (2.0 - 4.0));
  CHECK(std::fabs(ss.A(5) - paper) > 1e-3 * std::fabs(ss.A(5) - n));
}

TEST_CASE("gve: no heap allocation") {
  const QnsElements q{kREarth + 750e3, 0.001, 0.0, 1.7, 0.5, 0.3};
  Vec6 d;
  StateSpace ss;
  const long n = cubecorr_test::count_allocations([&] {
    for (int k = 0; k < 100; ++k) {
      gve_derivative(q, Vec3(1e-4, 1e-4, 1e-4), &d);
      paper_state_space(q, &ss);
    }
  });
  CHECK(n == 0);
}
