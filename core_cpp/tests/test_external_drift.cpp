// Tests of the external-drift model (external_drift.hpp) and its use by the flight-software
// tick (FswConfig::have_external_drift). The fit against the truth and the closed-loop effect
// are in tests/test_external_drift.py.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>

#include "alloc_counter.hpp"
#include "cubecorr/constants.hpp"
#include "cubecorr/corrector.hpp"
#include "cubecorr/external_drift.hpp"
#include "cubecorr/fsw_tick.hpp"
#include "cubecorr/j2_secular.hpp"
#include "cubecorr/planner.hpp"
#include "fsw_test_support.hpp"
#include "plan_request_builders.hpp"

using namespace cubecorr;

namespace {

constexpr double kDay = 86400.0;

// The default scenario's fitted rates (ground/external_drift.py on
// ground/data/default_scenario.toml: the Sun, the Moon and SRP).
ExternalRates default_rates() {
  ExternalRates r;
  r.i_dot_rad_s = 3.29e-11;
  r.raan_dot_rad_s = -1.05e-11;
  r.u_dot_rad_s = 1.07e-10;
  return r;
}

// d/dt of the deviation (a, i, RAAN, u) under the model's ODE: a and i drift at their direct
// rates, RAAN and u at theirs plus the Kozai coupling of the a and i deviations.
void ode(const ExternalRates& r, const J2RatePartials& c, const double* x, double* dx) {
  dx[0] = r.a_dot_mps;
  dx[1] = r.i_dot_rad_s;
  dx[2] = r.raan_dot_rad_s + c.draan_da * x[0] + c.draan_di * x[1];
  dx[3] = r.u_dot_rad_s + c.du_da * x[0] + c.du_di * x[1];
}

FswConfig config_with(const bool external, const ExternalRates& rates) {
  FswConfig c;
  c.planner.mass_kg = 12.0;
  c.planner.thrust_n = 0.05;
  c.planner.isp_s = 220.0;
  c.have_external_drift = external;
  c.external_rates = rates;
  return c;
}

bool external_deviation_matches(const FlightSoftware& f, const std::int64_t t_ns,
                                const ElementOffset& d) {
  const ElementOffset x = f.external_deviation_at(t_ns);
  return x.a == d.a && x.i == d.i && x.raan == d.raan && x.u == d.u;
}

}  // namespace

TEST_CASE("external drift: D(t) is the solution of the coupled secular ODE") {
  const PlanRequest req = cubecorr_test::default_request();
  J2RatePartials c;
  REQUIRE(j2_rate_partials(req.target, &c) == Status::kOk);
  ExternalRates r = default_rates();
  r.a_dot_mps = -2.5e-5;  // a drag-like decay, so that the a coupling is exercised too
  // An independent RK4 integration of the ODE over 30 days (exact for a quadratic, up to
  // rounding).
  double x[4] = {0.0, 0.0, 0.0, 0.0};
  const int n = 3000;
  const double h = 30.0 * kDay / n;
  for (int k = 0; k < n; ++k) {
    double k1[4], k2[4], k3[4], k4[4], y[4];
    ode(r, c, x, k1);
    for (int j = 0; j < 4; ++j) y[j] = x[j] + 0.5 * h * k1[j];
    ode(r, c, y, k2);
    for (int j = 0; j < 4; ++j) y[j] = x[j] + 0.5 * h * k2[j];
    ode(r, c, y, k3);
    for (int j = 0; j < 4; ++j) y[j] = x[j] + h * k3[j];
    ode(r, c, y, k4);
    for (int j = 0; j < 4; ++j) x[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
  }
  const ElementOffset d = external_deviation(r, c, 30.0 * kDay);
  CHECK(d.a == doctest::Approx(x[0]).epsilon(1e-12));
  CHECK(d.i == doctest::Approx(x[1]).epsilon(1e-12));
  CHECK(d.raan == doctest::Approx(x[2]).epsilon(1e-10));
  CHECK(d.u == doctest::Approx(x[3]).epsilon(1e-10));
  // The coupling is most of u: the a decay alone moves u by du_da r_a t^2 / 2.
  CHECK(std::abs(d.u - r.u_dot_rad_s * 30.0 * kDay) > 0.5 * std::abs(d.u));
}

TEST_CASE("external drift: carried_back is undone by the zonal model's carrying") {
  const PlanRequest req = cubecorr_test::default_request();
  J2RatePartials c;
  REQUIRE(j2_rate_partials(req.target, &c) == Status::kOk);
  ExternalRates r = default_rates();
  r.a_dot_mps = -2.5e-5;  // the a partials too
  const ElementOffset d = external_deviation(r, c, 29.0 * kDay);
  const double tau = 12.5 * kDay;
  const ElementOffset b = carried_back(d, c, tau);
  // Carrying an element offset x over tau: a, i unchanged, RAAN and u gain C x tau.
  CHECK(b.a == d.a);
  CHECK(b.i == d.i);
  CHECK(b.raan + (c.draan_da * b.a + c.draan_di * b.i) * tau == doctest::Approx(d.raan));
  CHECK(b.u + (c.du_da * b.a + c.du_di * b.i) * tau == doctest::Approx(d.u));
  CHECK(std::abs(b.raan - d.raan) > 0.1 * std::abs(d.raan));  // the carrying matters here
}

TEST_CASE("j2_rate_partials: the analytic Kozai derivatives") {
  const PlanRequest req = cubecorr_test::default_request();
  const MeanElements& m = req.target;
  J2RatePartials p;
  REQUIRE(j2_rate_partials(m, &p) == Status::kOk);
  // Vallado 4th ed. eq. 9-41 with nbar = n [1 + 3/4 J2 (R/p)^2 eta (2 - 3 sin^2 i)]:
  // RAAN_dot = -3/2 nbar J2 (R/p)^2 cos i, so dRAAN_dot/di = 3/2 J2 (R/p)^2 (nbar sin i -
  // cos i dnbar/di) with dnbar/di = -9/2 n J2 (R/p)^2 eta sin i cos i; and
  // dRAAN_dot/da = -7/2 RAAN_dot / a to first order in J2.
  const double e = std::hypot(m.ex, m.ey), eta = std::sqrt(1.0 - e * e);
  const double n = std::sqrt(kMuEarth / (m.a * m.a * m.a));
  const double q = kJ2 * std::pow(kREarth / (m.a * (1.0 - e * e)), 2);
  const double nbar = n * (1.0 + 0.75 * q * eta * (2.0 - 3.0 * std::sin(m.i) * std::sin(m.i)));
  const double dnbar_di = -4.5 * n * q * eta * std::sin(m.i) * std::cos(m.i);
  const double draan_di = 1.5 * q * (nbar * std::sin(m.i) - std::cos(m.i) * dnbar_di);
  CHECK(p.draan_di == doctest::Approx(draan_di).epsilon(1e-6));
  const double raan_dot = -1.5 * nbar * q * std::cos(m.i);
  CHECK(p.draan_da == doctest::Approx(-3.5 * raan_dot / m.a).epsilon(2e-3));
  // u_dot = nbar + argp_dot: the Keplerian -3/2 n / a dominates du_dot/da.
  CHECK(p.du_da == doctest::Approx(-1.5 * n / m.a).epsilon(5e-3));
  // argp_dot = 3/4 nbar J2 (R/p)^2 (4 - 5 sin^2 i), so du_dot/di = dnbar/di + 3/4 J2 (R/p)^2
  // (dnbar/di (4 - 5 sin^2 i) - 10 nbar sin i cos i).
  const double s2 = std::sin(m.i) * std::sin(m.i);
  const double du_di =
      dnbar_di + 0.75 * q * (dnbar_di * (4.0 - 5.0 * s2) - 10.0 * nbar * std::sin(m.i) *
                                                                std::cos(m.i));
  CHECK(p.du_di == doctest::Approx(du_di).epsilon(1e-6));
}

TEST_CASE("fsw: with external drift the first plan aims at the target minus D(T)") {
  const PlanRequest req = cubecorr_test::default_request();
  OpenLoopCorrector open;
  FlightSoftware f;
  REQUIRE(f.init(config_with(true, default_rates()), &open) == Status::kOk);
  REQUIRE(cubecorr_test::start_at(&f, req) == Status::kOk);
  MeanElements t_end, p_end;
  REQUIRE(f.target_drift_at(f.window_end_ns(), &t_end) == Status::kOk);
  REQUIRE(propagate_plan(f.plan(), f.plan().window_s, &p_end) == Status::kOk);
  J2RatePartials c;
  REQUIRE(j2_rate_partials(f.initial_plan().target_drift, &c) == Status::kOk);
  const ElementOffset d = external_deviation(default_rates(), c, req.window_s);
  // In the planner's own model the plan ends at the slot less the deviation still to come, so
  // that the drift the model lacks brings the spacecraft onto the slot. The deviation is
  // 1e-4 to 5e-4 rad; the residual is the planner's and second order in the shift.
  CHECK(std::abs(wrap_pi(p_end.u - (t_end.u - d.u))) < 1e-7);
  CHECK(std::abs(wrap_pi(p_end.raan - (t_end.raan - d.raan))) < 1e-7);
  CHECK(std::abs(p_end.i - (t_end.i - d.i)) < 1e-7);
  CHECK(std::abs(d.u) > 1e-4);
  // The reference the tick carries on is the slot's own.
  FlightSoftware plain;
  REQUIRE(plain.init(config_with(false, ExternalRates{}), &open) == Status::kOk);
  REQUIRE(cubecorr_test::start_at(&plain, req) == Status::kOk);
  CHECK(std::memcmp(&plain.initial_plan().target_drift, &f.initial_plan().target_drift,
                    sizeof(MeanElements)) == 0);
}

TEST_CASE("fsw: the decisions see the estimate less D(t) and aim at the apparent target") {
  const PlanRequest req = cubecorr_test::default_request();
  OpenLoopCorrector open_a, open_b;
  FlightSoftware off, on;
  FswConfig c_off = config_with(false, ExternalRates{});
  FswConfig c_on = config_with(true, default_rates());
  c_off.second_order_reference = c_on.second_order_reference = true;
  REQUIRE(off.init(c_off, &open_a) == Status::kOk);
  REQUIRE(on.init(c_on, &open_b) == Status::kOk);
  REQUIRE(cubecorr_test::start_at(&off, req) == Status::kOk);
  REQUIRE(cubecorr_test::start_at(&on, req) == Status::kOk);
  // The same filter (the model does not touch the EKF): predict both to 600 s, before the
  // first decision, and compare what the decisions would see.
  const std::int64_t t = 600LL * 1000000000LL;
  ThrustCommand cmd;
  REQUIRE(tick_complete(off, t, nullptr, &cmd) == Status::kOk);
  REQUIRE(tick_complete(on, t, nullptr, &cmd) == Status::kOk);
  REQUIRE(!cmd.fire);
  MeanElements e_off, e_on;
  REQUIRE(off.estimate_drift(&e_off) == Status::kOk);
  REQUIRE(on.estimate_drift(&e_on) == Status::kOk);
  J2RatePartials c;
  REQUIRE(j2_rate_partials(on.initial_plan().target_drift, &c) == Status::kOk);
  const ElementOffset d = external_deviation(default_rates(), c, 600.0);
  CHECK(e_on.i == doctest::Approx(e_off.i - d.i).epsilon(1e-15));
  CHECK(wrap_pi(e_on.u - (e_off.u - d.u)) == doctest::Approx(0.0).epsilon(1e-15));
  CHECK(std::abs(d.u) > 1e-8);
  // The apparent target: the slot less the whole deviation D(T), carried back to t. At the
  // window end it is the slot less D(T), the same shift as the estimate's there, so that the
  // trims close the true relative state.
  const ElementOffset d_end = external_deviation(default_rates(), c, req.window_s);
  MeanElements slot, app;
  REQUIRE(on.target_second_order_at(on.window_end_ns(), &slot) == Status::kOk);
  REQUIRE(on.apparent_target_at(on.window_end_ns(), true, &app) == Status::kOk);
  CHECK(app.i == doctest::Approx(slot.i - d_end.i).epsilon(1e-15));
  CHECK(wrap_pi(app.u - (slot.u - d_end.u)) == doctest::Approx(0.0).epsilon(1e-15));
  CHECK(external_deviation_matches(on, on.window_end_ns(), d_end));
  REQUIRE(on.target_second_order_at(t, &slot) == Status::kOk);
  REQUIRE(on.apparent_target_at(t, true, &app) == Status::kOk);
  const double tau = static_cast<double>(on.window_end_ns() - t) * 1e-9;
  const ElementOffset back = carried_back(d_end, c, tau);
  CHECK(app.i == doctest::Approx(slot.i - back.i).epsilon(1e-15));
  CHECK(wrap_pi(app.u - (slot.u - back.u)) == doctest::Approx(0.0).epsilon(1e-15));
  CHECK(wrap_pi(app.raan - (slot.raan - back.raan)) == doctest::Approx(0.0).epsilon(1e-15));
  MeanElements plain;
  REQUIRE(off.apparent_target_at(t, true, &plain) == Status::kOk);
  CHECK(std::memcmp(&plain, &slot, sizeof(MeanElements)) == 0);
}

TEST_CASE("fsw: zero external rates fly bit-identically to none; the model allocates nothing") {
  const PlanRequest req = cubecorr_test::default_request();
  FeedbackCorrector fb_a, fb_b;
  REQUIRE(fb_a.init(FeedbackConfig{}) == Status::kOk);
  REQUIRE(fb_b.init(FeedbackConfig{}) == Status::kOk);
  FlightSoftware off, zero;
  FswConfig c_off = config_with(false, ExternalRates{});
  FswConfig c_zero = config_with(true, ExternalRates{});
  c_off.second_order_reference = c_zero.second_order_reference = true;
  REQUIRE(off.init(c_off, &fb_a) == Status::kOk);
  REQUIRE(zero.init(c_zero, &fb_b) == Status::kOk);
  REQUIRE(cubecorr_test::start_at(&off, req) == Status::kOk);
  REQUIRE(cubecorr_test::start_at(&zero, req) == Status::kOk);
  const int n_off = cubecorr_test::run_events(&off);
  const int n_zero = cubecorr_test::run_events(&zero);
  REQUIRE(n_off > 8);
  CHECK(n_zero == n_off);
  const EkfVec x_off = off.ekf().state(), x_zero = zero.ekf().state();
  CHECK(std::memcmp(x_off.data(), x_zero.data(), sizeof(double) * kEkfStateDim) == 0);

  // With the default rates: a different flight, and no heap from start() on.
  FeedbackCorrector fb_c;
  REQUIRE(fb_c.init(FeedbackConfig{}) == Status::kOk);
  FlightSoftware on;
  FswConfig c_on = config_with(true, default_rates());
  c_on.second_order_reference = true;
  REQUIRE(on.init(c_on, &fb_c) == Status::kOk);
  int n_on = 0;
  const long allocs = cubecorr_test::count_allocations([&] {
    REQUIRE(cubecorr_test::start_at(&on, req) == Status::kOk);
    n_on = cubecorr_test::run_events(&on);
  });
  CHECK(allocs == 0);
  CHECK(n_on > 8);
  CHECK(on.ekf().state() != x_off);
}

TEST_CASE("fsw: non-finite external rates are refused at init") {
  OpenLoopCorrector open;
  FlightSoftware f;
  for (const double bad : {std::numeric_limits<double>::quiet_NaN(),
                           std::numeric_limits<double>::infinity()}) {
    for (int field = 0; field < 4; ++field) {
      ExternalRates r = default_rates();
      double* const fields[4] = {&r.a_dot_mps, &r.i_dot_rad_s, &r.raan_dot_rad_s, &r.u_dot_rad_s};
      *fields[field] = bad;
      CHECK(f.init(config_with(true, r), &open) == Status::kFswBadConfig);
      CHECK(check_external_rates(r) == Status::kNonFinite);
    }
  }
  CHECK(f.init(config_with(true, default_rates()), &open) == Status::kOk);
}
