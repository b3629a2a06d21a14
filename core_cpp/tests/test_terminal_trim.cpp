// Tests of the terminal trim (terminal_trim.hpp). The trim's model (near-circular relative
// elements, D'Amico's impulse matrix, Kozai partials) is checked against an independent one:
// the full quasi-nonsingular Gauss equations applied to the osculating elements
// (gve_control_matrix, mean <-> osculating through mean_osc.hpp) and Kozai propagation of both
// orbits. The closed-loop figures in the truth model are in tests/test_simulation.py.
#include <doctest/doctest.h>

#include <cmath>

#include "cubecorr/constants.hpp"
#include "cubecorr/gve.hpp"
#include "cubecorr/j2_secular.hpp"
#include "cubecorr/mean_osc.hpp"
#include "cubecorr/terminal_trim.hpp"

using namespace cubecorr;

namespace {

constexpr double kDeg = kPi / 180.0;

MeanElements target_slot() {  // ground/data/default_scenario.toml's target
  MeanElements m;
  m.a = kREarth + 750e3;
  m.ex = 0.0;
  m.ey = 0.001;
  m.i = 98.40 * kDeg;
  m.raan = 30.5 * kDeg;
  m.u = 60.0 * kDeg;
  return m;
}

// An impulse applied through the full GVE on the osculating elements.
MeanElements apply_impulse(const MeanElements& mean, const Vec3& dv) {
  QnsElements osc;
  REQUIRE(mean_to_osculating(mean, &osc) == Status::kOk);
  Mat63 b;
  REQUIRE(gve_control_matrix(osc, &b) == Status::kOk);
  const Vec6 dx = b * dv;
  osc.a += dx(0);
  osc.ex += dx(1);
  osc.ey += dx(2);
  osc.i += dx(3);
  osc.raan += dx(4);
  osc.u += dx(5);
  MeanElements out;
  REQUIRE(osculating_to_mean(osc, &out) == Status::kOk);
  return out;
}

Vec3 rotate_about(const Vec3& v, const Vec3& axis, const double angle) {
  const Vec3 k = axis.normalized();
  return v * std::cos(angle) + k.cross(v) * std::sin(angle) +
         k * k.dot(v) * (1.0 - std::cos(angle));
}

struct TrimRun {
  double x0_norm_m{0.0};
  double x_end_norm_m{0.0};
  double dv_total_mps{0.0};
  int fired{0};
};

// One day of trims every 1500 s (the last 600 s before the end), optionally each executed
// with a pointing error of `err_rad` about alternating perpendicular axes.
TrimRun run_reserve(MeanElements chaser, const double err_rad, const double horizon_s) {
  constexpr double kReserve = 86400.0, kStep = 1500.0, kMargin = 600.0;
  MeanElements tgt = target_slot();
  TrimRun r;
  Vec6 x;
  REQUIRE(trim_relative_state(chaser, tgt, &x) == Status::kOk);
  r.x0_norm_m = x.norm();
  double t = 0.0;
  for (int k = 0; t <= kReserve - kMargin; ++k, t += kStep) {
    Vec3 dv;
    REQUIRE(trim_first_dv(chaser, tgt, kReserve - t, kStep, kReserve - kMargin - t, horizon_s,
                          1e-6, &dv) == Status::kOk);
    if (dv.norm() >= 5e-4) {
      r.dv_total_mps += dv.norm();
      ++r.fired;
      const Vec3 axis = dv.cross(k % 2 == 0 ? Vec3::UnitZ() : Vec3::UnitX());
      const Vec3 flown = axis.norm() > 0.0 ? rotate_about(dv, axis, (k % 3 == 1 ? -1 : 1) *
                                                                        err_rad)
                                           : dv;
      chaser = apply_impulse(chaser, flown);
    }
    MeanElements c1, t1;
    REQUIRE(j2_secular_propagate(chaser, kStep, &c1) == Status::kOk);
    REQUIRE(j2_secular_propagate(tgt, kStep, &t1) == Status::kOk);
    chaser = c1;
    tgt = t1;
  }
  MeanElements c1, t1;
  REQUIRE(j2_secular_propagate(chaser, kReserve - t, &c1) == Status::kOk);
  REQUIRE(j2_secular_propagate(tgt, kReserve - t, &t1) == Status::kOk);
  REQUIRE(trim_relative_state(c1, t1, &x) == Status::kOk);
  r.x_end_norm_m = x.norm();
  return r;
}

MeanElements offset_chaser() {
  MeanElements c = target_slot();
  c.a += 100.0;                    // 100 m high
  c.u += 5000.0 / c.a;             // 5 km ahead
  c.ex += 1e-4;                    // 713 m of e-vector
  c.i += 5e-5;                     // 356 m cross-track
  c.raan -= 1e-4;
  return c;
}

}  // namespace

TEST_CASE("trim: the relative state is a times the near-circular relative elements") {
  const MeanElements t = target_slot();
  MeanElements c = t;
  c.a += 10.0;
  c.u += 1e-4;
  c.raan += 2e-4;
  c.ey += 3e-5;
  c.i -= 4e-5;
  Vec6 x;
  REQUIRE(trim_relative_state(c, t, &x) == Status::kOk);
  CHECK(x(0) == doctest::Approx(10.0).epsilon(1e-9));
  CHECK(x(1) == doctest::Approx(t.a * (1e-4 + std::cos(t.i) * 2e-4)).epsilon(1e-9));
  CHECK(x(2) == doctest::Approx(0.0));
  CHECK(x(3) == doctest::Approx(t.a * 3e-5).epsilon(1e-9));
  CHECK(x(4) == doctest::Approx(-t.a * 4e-5).epsilon(1e-9));
  CHECK(x(5) == doctest::Approx(t.a * std::sin(t.i) * 2e-4).epsilon(1e-9));
  c.a = std::nan("");
  CHECK(trim_relative_state(c, t, &x) == Status::kNonFinite);
  Vec3 dv;
  CHECK(trim_first_dv(t, t, 1000.0, 0.0, 500.0, 1e4, 0.0, &dv) == Status::kFswBadArgument);
  CHECK(trim_first_dv(t, t, 1000.0, 10.0, 500.0, 0.0, 0.0, &dv) == Status::kFswBadArgument);
  // No opportunity left: no trim.
  REQUIRE(trim_first_dv(offset_chaser(), t, 1000.0, 100.0, -1.0, 1e4, 0.0, &dv) == Status::kOk);
  CHECK(dv.norm() == 0.0);
}

TEST_CASE("trim: the receding horizon closes 5 km to metres under the full GVE") {
  const TrimRun r = run_reserve(offset_chaser(), 0.0, 1e9);
  MESSAGE("exact execution: |x| " << r.x0_norm_m << " m -> " << r.x_end_norm_m << " m, dv "
                                  << r.dv_total_mps << " m/s in " << r.fired << " trims");
  CHECK(r.x0_norm_m > 5000.0);
  CHECK(r.x_end_norm_m < 5.0);
  // The ideal cost of these errors (Gauss, near-circular): the plane v |(di, sin i dRAAN)|
  // = 0.83 m/s, the e-vector v |de| / 2 = 0.37 m/s, a and the phase by a tangential pair
  // ~0.05 m/s: ~1.25 m/s. The least-squares horizon must stay within 1.5x of that.
  CHECK(r.dv_total_mps < 1.9);
}

TEST_CASE("trim: with 20 deg pointing errors the trims still converge geometrically") {
  const TrimRun r = run_reserve(offset_chaser(), 20.0 * kDeg, 1e9);
  MESSAGE("20 deg: |x| " << r.x0_norm_m << " m -> " << r.x_end_norm_m << " m, dv "
                         << r.dv_total_mps << " m/s in " << r.fired << " trims");
  CHECK(r.x_end_norm_m < 50.0);
}

TEST_CASE("trim: a short horizon front-loads the trims and ends closer under 20 deg errors") {
  const TrimRun full = run_reserve(offset_chaser(), 20.0 * kDeg, 1e9);
  const TrimRun short_h = run_reserve(offset_chaser(), 20.0 * kDeg, 21600.0);
  MESSAGE("20 deg, 6 h horizon: |x| -> " << short_h.x_end_norm_m << " m, dv "
                                         << short_h.dv_total_mps << " m/s (full horizon "
                                         << full.x_end_norm_m << " m, " << full.dv_total_mps
                                         << " m/s)");
  CHECK(short_h.x_end_norm_m < full.x_end_norm_m);
}
