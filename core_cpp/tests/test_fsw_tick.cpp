// Tests of the flight-software tick (fsw_tick.hpp) and the correctors (corrector.hpp).
// The closed-loop figures (open-loop vs feedback in the truth model) are in
// tests/test_simulation.py.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <limits>
#include <memory>

#include "alloc_counter.hpp"
#include "cubecorr/constants.hpp"
#include "cubecorr/corrector.hpp"
#include "cubecorr/ekf.hpp"
#include "cubecorr/fsw_tick.hpp"
#include "cubecorr/gve.hpp"
#include "cubecorr/j2_secular.hpp"
#include "cubecorr/mean_osc.hpp"
#include "cubecorr/planner.hpp"

using namespace cubecorr;

namespace {

constexpr double kDeg = kPi / 180.0;
constexpr double kDay = 86400.0;
constexpr std::int64_t kSec = 1000000000;

MeanElements mean(double alt_km, double i_deg, double raan_deg, double u_deg) {
  MeanElements m;
  m.a = kREarth + alt_km * 1e3;
  m.ex = 0.0;
  m.ey = 0.001;
  m.i = i_deg * kDeg;
  m.raan = raan_deg * kDeg;
  m.u = u_deg * kDeg;
  return m;
}

// ground/data/default_scenario.toml.
PlanRequest default_request() {
  PlanRequest r;
  r.initial = mean(747.0, 98.38, 30.0, 0.0);
  r.target = mean(750.0, 98.40, 30.5, 60.0);
  r.window_s = 30.0 * kDay;
  return r;
}

FswConfig default_config() {
  FswConfig c;
  c.planner.mass_kg = 12.0;
  c.planner.thrust_n = 0.05;
  c.planner.isp_s = 220.0;
  return c;
}

EkfVec initial_state(const PlanRequest& req) {
  QnsElements osc;
  REQUIRE(mean_to_osculating(req.initial, &osc) == Status::kOk);
  CartesianState s;
  REQUIRE(qns_to_cartesian(osc, kMuEarth, &s) == Status::kOk);
  EkfVec x = EkfVec::Zero();
  x.segment<3>(0) = s.r_eci;
  x.segment<3>(3) = s.v_eci;
  x(8) = 1.0;
  return x;
}

EkfMat initial_cov() {
  EkfVec d;
  d << 25, 25, 25, 2.5e-3, 2.5e-3, 2.5e-3, 3e-4, 3e-4, 0.25;
  return d.asDiagonal();
}

// Ticks at every event only (no fixes) until the window end; returns the number of commands.
int run_events(FlightSoftware* f, int max_ticks) {
  int commands = 0;
  for (int k = 0; k < max_ticks; ++k) {
    const std::int64_t t = f->next_event_ns();
    if (t == std::numeric_limits<std::int64_t>::max()) break;
    ThrustCommand cmd;
    REQUIRE(f->tick(t, nullptr, &cmd) == Status::kOk);
    if (cmd.fire) ++commands;
    if (t >= f->window_end_ns()) break;
  }
  return commands;
}

}  // namespace

TEST_CASE("fsw: configuration and call errors are statuses, never crashes") {
  auto f = std::make_unique<FlightSoftware>();
  OpenLoopCorrector open;
  CHECK(f->init(default_config(), nullptr) == Status::kFswBadArgument);
  FswConfig bad = default_config();
  bad.coast_decision_interval_s = 0.0;
  CHECK(f->init(bad, &open) == Status::kFswBadConfig);
  bad = default_config();
  bad.decision_lead_s = std::nan("");
  CHECK(f->init(bad, &open) == Status::kFswBadConfig);
  bad = default_config();
  bad.planner.thrust_n = -1.0;
  CHECK(f->init(bad, &open) == Status::kPlanBadConfig);

  REQUIRE(f->init(default_config(), &open) == Status::kOk);
  ThrustCommand cmd;
  CHECK(f->tick(0, nullptr, &cmd) == Status::kFswNotStarted);
  CHECK(f->tick(0, nullptr, nullptr) == Status::kFswBadArgument);
  const PlanRequest req = default_request();
  REQUIRE(f->start(req, initial_state(req), initial_cov(), 0) == Status::kOk);
  REQUIRE(f->tick(100 * kSec, nullptr, &cmd) == Status::kOk);
  CHECK(f->tick(50 * kSec, nullptr, &cmd) == Status::kFswBadTime);
  // A gap longer than 64 EKF chunks (64 x 2557 s) is refused, and the filter is unchanged.
  CHECK(f->tick(100 * kSec + 3 * 86400 * kSec, nullptr, &cmd) == Status::kFswGapTooLong);
  CHECK(f->ekf().time_ns() == 100 * kSec);
  CHECK(f->counters().ticks_rejected == 2);

  FeedbackCorrector fb;
  FeedbackConfig fc;
  fc.replan_threshold_m = 0.0;
  CHECK(fb.init(fc) == Status::kFswBadConfig);
}

TEST_CASE("fsw: open-loop flies every planned arc at its start with the planned dv") {
  auto f = std::make_unique<FlightSoftware>();
  OpenLoopCorrector open;
  FswConfig cfg = default_config();
  cfg.compensate_bias = false;
  REQUIRE(f->init(cfg, &open) == Status::kOk);
  const PlanRequest req = default_request();
  REQUIRE(f->start(req, initial_state(req), initial_cov(), 0) == Status::kOk);
  const Plan& plan = f->plan();
  REQUIRE(plan.n_arcs > 8);
  double m = cfg.planner.mass_kg;
  const double ve = cfg.planner.isp_s * kG0;
  int fired = 0;
  for (int k = 0; k < 100000 && fired < plan.n_arcs; ++k) {
    const std::int64_t t = f->next_event_ns();
    ThrustCommand cmd;
    REQUIRE(f->tick(t, nullptr, &cmd) == Status::kOk);
    if (!cmd.fire) continue;
    const BurnArc& arc = plan.arcs[static_cast<std::size_t>(fired)];
    CHECK(cmd.arc_index == fired);
    // Starts at the planned time (to the ns rounding), with the planned dv and direction.
    CHECK(std::llabs(cmd.t_start_ns - static_cast<std::int64_t>(std::llround(
                                          arc.t_start_s * 1e9))) <= 1);
    CHECK((cmd.dv_rtn_mps - arc.dv_rtn_mps).norm() == 0.0);
    CHECK((cmd.dir_rtn - arc.dv_rtn_mps.normalized()).norm() < 1e-15);
    // The duration gives the planned dv under mass depletion (Tsiolkovsky).
    const double m1 = m * std::exp(-arc.dv_rtn_mps.norm() / ve);
    CHECK(cmd.duration_s == doctest::Approx((m - m1) / (cfg.planner.thrust_n / ve)).epsilon(1e-12));
    // ... which is within 0.1 % of the plan's constant-acceleration duration.
    CHECK(cmd.duration_s == doctest::Approx(arc.duration_s).epsilon(1e-3));
    m = m1;
    ++fired;
  }
  CHECK(fired == plan.n_arcs);
  CHECK(f->mass_kg() == doctest::Approx(m).epsilon(1e-14));
  CHECK(f->counters().dv_commanded_mps == doctest::Approx(plan.total_dv_mps).epsilon(1e-12));
  CHECK(f->counters().replans == 0);
}

TEST_CASE("feedback: an a error is cancelled by a tangential correction of -da / (2a/v)") {
  auto f = std::make_unique<FlightSoftware>();
  OpenLoopCorrector open;
  REQUIRE(f->init(default_config(), &open) == Status::kOk);
  const PlanRequest req = default_request();
  REQUIRE(f->start(req, initial_state(req), initial_cov(), 0) == Status::kOk);
  const Plan& plan = f->plan();
  REQUIRE(plan.arcs[0].axis == ArcAxis::kTransverse);
  FeedbackCorrector fb;
  REQUIRE(fb.init(FeedbackConfig{}) == Status::kOk);
  DecisionInput in;
  in.before_arc = true;
  in.arc_index = 0;
  in.plan = &plan;
  in.t_plan_s = plan.arcs[0].t_start_s;
  in.time_to_window_end_s = plan.window_s - in.t_plan_s;
  REQUIRE(propagate_plan(plan, in.t_plan_s, &in.planned) == Status::kOk);
  in.estimate = in.planned;
  in.estimate.a += 50.0;  // 50 m high
  Adjustment adj;
  REQUIRE(fb.decide(in, &adj) == Status::kOk);
  const double v = std::sqrt(kMuEarth / in.planned.a);
  const double expected = -50.0 / (2.0 * in.planned.a / v);  // Gauss: da = 2a/v dv_T
  CHECK(adj.dv_correction_rtn_mps(1) == doctest::Approx(expected).epsilon(0.01));
  CHECK(std::abs(adj.dv_correction_rtn_mps(0)) < 0.01 * std::abs(expected));
  CHECK_FALSE(adj.request_replan);
  // The proxy: 1 m of a over the rest of the window moves u by 3/2 n/a per metre and second.
  const double t_rem = in.time_to_window_end_s;
  const double n = std::sqrt(kMuEarth / std::pow(in.planned.a, 3));
  CHECK(adj.predicted_miss_m ==
        doctest::Approx(in.planned.a * 1.5 * n / in.planned.a * 50.0 * t_rem).epsilon(0.02));
  // An i error on a normal arc at a node: a normal correction of -di / (r cos u / h).
  int k_n = 0;
  while (plan.arcs[static_cast<std::size_t>(k_n)].axis != ArcAxis::kNormal) ++k_n;
  in.arc_index = k_n;
  in.t_plan_s = plan.arcs[static_cast<std::size_t>(k_n)].t_start_s;
  REQUIRE(propagate_plan(plan, in.t_plan_s, &in.planned) == Status::kOk);
  in.estimate = in.planned;
  in.estimate.i += 1e-5;
  REQUIRE(fb.decide(in, &adj) == Status::kOk);
  Eigen::Matrix<double, 2, 3> g;
  REQUIRE(retarget_gain(plan, plan.arcs[static_cast<std::size_t>(k_n)].t_center_s, &g) ==
          Status::kOk);
  const double di_achieved = (g.row(1) * adj.dv_correction_rtn_mps)(0) / in.planned.a;
  CHECK(di_achieved == doctest::Approx(-1e-5).epsilon(0.01));
  // A huge error is capped at cap_fraction |dv_arc| + cap_abs_mps.
  in.estimate.i += 1.0;
  REQUIRE(fb.decide(in, &adj) == Status::kOk);
  CHECK(adj.dv_correction_rtn_mps.norm() ==
        doctest::Approx(plan.arcs[static_cast<std::size_t>(k_n)].dv_rtn_mps.norm() + 0.1));
}

TEST_CASE("fsw: the command is pre-rotated so that the EKF's achieved direction is the plan's") {
  auto f = std::make_unique<FlightSoftware>();
  OpenLoopCorrector open;
  REQUIRE(f->init(default_config(), &open) == Status::kOk);
  const PlanRequest req = default_request();
  EkfVec x0 = initial_state(req);
  x0(6) = 2.0 * kDeg;   // in-plane bias
  x0(7) = -1.0 * kDeg;  // out-of-plane bias
  REQUIRE(f->start(req, x0, initial_cov(), 0) == Status::kOk);
  ThrustCommand cmd;
  for (int k = 0; k < 10 && !cmd.fire; ++k) {
    REQUIRE(f->tick(f->next_event_ns(), nullptr, &cmd) == Status::kOk);
  }
  REQUIRE(cmd.fire);
  const Vec3 w = ekf_thrust_rtn(cmd.dir_rtn, f->ekf().pointing_bias());
  const Vec3 want = f->plan().arcs[0].dv_rtn_mps.normalized();
  CHECK((w.normalized() - want).norm() < 1e-9);
  CHECK((cmd.dir_rtn - want).norm() > 0.03);  // it did rotate (2.2 deg)
}

TEST_CASE("fsw: no heap after init, through fixes, decisions, commands and re-plans") {
  auto f = std::make_unique<FlightSoftware>();
  FeedbackCorrector fb;
  FeedbackConfig fc;
  fc.replan_threshold_m = 1.0;  // re-plan at every coast decision
  REQUIRE(fb.init(fc) == Status::kOk);
  FswConfig cfg = default_config();
  cfg.min_replan_window_s = 1.0 * kDay;
  cfg.coast_decision_interval_s = 2.0 * kDay;
  REQUIRE(f->init(cfg, &fb) == Status::kOk);
  const PlanRequest req = default_request();
  const EkfVec x0 = initial_state(req);
  const EkfMat p0 = initial_cov();
  int commands = 0;
  const long allocs = cubecorr_test::count_allocations([&] {
    REQUIRE(f->start(req, x0, p0, 0) == Status::kOk);
    // A fix at the EKF's own estimate every 600 s for the first 2 hours (update path), then
    // events only to the window end.
    for (int k = 1; k <= 12; ++k) {
      const std::int64_t t = k * 600 * kSec;
      if (t >= f->next_event_ns()) break;
      ThrustCommand cmd;
      REQUIRE(f->tick(t, nullptr, &cmd) == Status::kOk);
      const CartesianState s = f->ekf().cartesian();
      const GnssMeasurement fix{t, s.r_eci, s.v_eci};
      REQUIRE(f->tick(t, &fix, &cmd) == Status::kOk);
    }
    commands = run_events(f.get(), 100000);
  });
  CHECK(allocs == 0);
  CHECK(commands > 8);
  CHECK(f->counters().fixes_accepted >= 1);
  CHECK(f->counters().replans >= 1);
  CHECK(f->counters().coast_decisions >= 1);
}

TEST_CASE("fsw: the target reference is the plan's drift-consistent Kozai target") {
  auto f = std::make_unique<FlightSoftware>();
  OpenLoopCorrector open;
  REQUIRE(f->init(default_config(), &open) == Status::kOk);
  const PlanRequest req = default_request();
  REQUIRE(f->start(req, initial_state(req), initial_cov(), 0) == Status::kOk);
  MeanElements t_end;
  REQUIRE(f->target_drift_at(f->window_end_ns(), &t_end) == Status::kOk);
  MeanElements p_end;
  REQUIRE(propagate_plan(f->plan(), f->plan().window_s, &p_end) == Status::kOk);
  // The plan closes RAAN and u on this target to its residuals (docs/planner.md: < 1e-9 rad).
  CHECK(std::abs(wrap_pi(t_end.raan - p_end.raan)) < 1e-8);
  CHECK(std::abs(wrap_pi(t_end.u - p_end.u)) < 1e-8);
}
