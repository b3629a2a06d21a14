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
#include "cubecorr/secular_rates.hpp"
#include "fsw_test_support.hpp"
#include "plan_request_builders.hpp"

using namespace cubecorr;

namespace {

constexpr double kDeg = kPi / 180.0;
constexpr double kDay = 86400.0;
constexpr std::int64_t kSec = 1000000000;

using cubecorr_test::default_request;
using cubecorr_test::initial_cov;
using cubecorr_test::run_events;

FswConfig default_config() {
  FswConfig c;
  c.planner.mass_kg = 12.0;
  c.planner.thrust_n = 0.05;
  c.planner.isp_s = 220.0;
  return c;
}

EkfVec initial_state(const PlanRequest& req) {
  EkfVec x;
  REQUIRE(cubecorr_test::initial_state(req, &x) == Status::kOk);
  return x;
}

// The flight software on the default scenario's plan, started at t = 0 with corrector c
// (which must outlive it).
std::unique_ptr<FlightSoftware> started_default(Corrector* c) {
  auto f = std::make_unique<FlightSoftware>();
  REQUIRE(f->init(default_config(), c) == Status::kOk);
  const PlanRequest req = default_request();
  REQUIRE(f->start(req, initial_state(req), initial_cov(), 0) == Status::kOk);
  return f;
}

// A before-arc decision at arc k of plan, the estimate on the plan's own path.
DecisionInput before_arc_k(const Plan& plan, const int k) {
  DecisionInput in;
  in.before_arc = true;
  in.plan = &plan;
  in.arc_index = k;
  in.t_plan_s = plan.arcs[static_cast<std::size_t>(k)].t_start_s;
  in.time_to_window_end_s = plan.window_s - in.t_plan_s;
  REQUIRE(propagate_plan(plan, in.t_plan_s, &in.planned) == Status::kOk);
  in.estimate = in.planned;
  return in;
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
  CHECK(tick_complete(*f, 0, nullptr, &cmd) == Status::kFswNotStarted);
  CHECK(tick_complete(*f, 0, nullptr, nullptr) == Status::kFswBadArgument);
  const PlanRequest req = default_request();
  REQUIRE(f->start(req, initial_state(req), initial_cov(), 0) == Status::kOk);
  REQUIRE(tick_complete(*f, 100 * kSec, nullptr, &cmd) == Status::kOk);
  CHECK(tick_complete(*f, 50 * kSec, nullptr, &cmd) == Status::kFswBadTime);
  // A gap longer than 64 EKF chunks (64 x 2557 s) is refused, and the filter is unchanged.
  CHECK(tick_complete(*f, 100 * kSec + 3 * 86400 * kSec, nullptr, &cmd) == Status::kFswGapTooLong);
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
    REQUIRE(tick_complete(*f, t, nullptr, &cmd) == Status::kOk);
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
  OpenLoopCorrector open;
  const auto f = started_default(&open);
  const Plan& plan = f->plan();
  REQUIRE(plan.arcs[0].axis == ArcAxis::kTransverse);
  FeedbackCorrector fb;
  FeedbackConfig one_arc;
  one_arc.spread_corrections = false;  // the whole correction on the next arc (below: spread)
  REQUIRE(fb.init(one_arc) == Status::kOk);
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

TEST_CASE("feedback: spread_corrections shares an a error among the manoeuvre's later arcs") {
  OpenLoopCorrector open;
  const auto f = started_default(&open);
  const Plan& plan = f->plan();
  // The first arc of M2 (normal, at the nodes or +-psi) and the M2 arcs after it.
  int k0 = 0;
  while (plan.arcs[static_cast<std::size_t>(k0)].maneuver != 1) ++k0;
  const int first = plan.maneuvers[1].first_arc, n = plan.maneuvers[1].n_arcs;
  REQUIRE(k0 == first);
  REQUIRE(n >= 4);
  double sum_dv = 0.0;
  for (int k = first; k < first + n; ++k) {
    sum_dv += plan.arcs[static_cast<std::size_t>(k)].dv_rtn_mps.norm();
  }
  auto decide_at = [&](const int k, const bool spread) {
    FeedbackConfig c;
    c.spread_corrections = spread;
    FeedbackCorrector fb;
    REQUIRE(fb.init(c) == Status::kOk);
    DecisionInput in = before_arc_k(plan, k);
    in.estimate.a += 50.0;  // 50 m high
    Adjustment adj;
    REQUIRE(fb.decide(in, &adj) == Status::kOk);
    return adj.dv_correction_rtn_mps;
  };
  const double v = std::sqrt(kMuEarth / plan.arcs[static_cast<std::size_t>(k0)].waypoint.a);
  const double a = plan.arcs[static_cast<std::size_t>(k0)].waypoint.a;
  const double whole = -50.0 / (2.0 * a / v);  // Gauss: da = 2a/v dv_T
  const Vec3 c_one = decide_at(k0, false);
  const Vec3 c_spread = decide_at(k0, true);
  CHECK(c_one(1) == doctest::Approx(whole).epsilon(0.02));
  // Equal a gains (2a/v at every arc of a near-circular orbit) and weights |dv_k| / |dv_0|:
  // the minimum-weighted-norm share of the next arc is |dv_0| / sum_k |dv_k|.
  const double share = plan.arcs[static_cast<std::size_t>(k0)].dv_rtn_mps.norm() / sum_dv;
  CHECK(c_spread(1) == doctest::Approx(whole * share).epsilon(0.03));
  // Folded into the normal arc the spread correction costs ~share^2 of the one-arc one.
  const Vec3 dv0 = plan.arcs[static_cast<std::size_t>(k0)].dv_rtn_mps;
  const double cost_one = (dv0 + c_one).norm() - dv0.norm();
  const double cost_spread = (dv0 + c_spread).norm() - dv0.norm();
  CHECK(cost_spread < 1.5 * share * share * cost_one);
  // The manoeuvre's last arc has no later arc of its own manoeuvre: the whole correction.
  const Vec3 c_last = decide_at(first + n - 1, true);
  const Vec3 c_last_one = decide_at(first + n - 1, false);
  CHECK((c_last - c_last_one).norm() < 1e-12);
}

TEST_CASE("feedback: only the closing manoeuvres re-target the plan-end e-vector") {
  OpenLoopCorrector open;
  const auto f = started_default(&open);
  const Plan& plan = f->plan();
  REQUIRE(plan.maneuvers[1].n_arcs > 0);
  REQUIRE(plan.maneuvers[3].n_arcs > 0);
  constexpr double kDex = 2e-5;  // ~140 m of a de
  auto decide_at = [&](const int k, const bool retarget_e, const double dex) {
    FeedbackConfig c;
    c.retarget_e = retarget_e;
    FeedbackCorrector fb;
    REQUIRE(fb.init(c) == Status::kOk);
    DecisionInput in = before_arc_k(plan, k);
    in.have_target = true;
    const std::int64_t t_ns =
        f->plan_offset_ns() + static_cast<std::int64_t>(std::llround(in.t_plan_s * 1e9));
    REQUIRE(f->target_second_order_at(t_ns, &in.target) == Status::kOk);
    in.estimate.ex += dex;
    Adjustment adj;
    REQUIRE(fb.decide(in, &adj) == Status::kOk);
    return adj.dv_correction_rtn_mps;
  };
  // M2 (0-based 1), followed by re-plans: the e rows stay out, bit for bit.
  const int k_m2 = plan.maneuvers[1].first_arc;
  CHECK((decide_at(k_m2, true, kDex) - decide_at(k_m2, false, kDex)).norm() == 0.0);
  // M3, the first closing manoeuvre, answers it (the rows start there, not at M4).
  const int k_m3 = plan.maneuvers[2].first_arc;
  REQUIRE(plan.maneuvers[2].n_arcs > 0);
  CHECK((decide_at(k_m3, true, kDex) - decide_at(k_m3, true, 0.0)).norm() > 0.0);
  // M4's first arc: the e error is answered, and the in-plane part of the answer moves e
  // against it (D'Amico 2010 eq. 2.38 at the arc's centre).
  const int k_m4 = plan.maneuvers[3].first_arc;
  const Vec3 dc = decide_at(k_m4, true, kDex) - decide_at(k_m4, true, 0.0);
  CHECK(dc.norm() > 0.0);
  CHECK((decide_at(k_m4, false, kDex) - decide_at(k_m4, false, 0.0)).norm() <
        1e-3 * dc.norm());  // without the rows, ex is not an error of the re-targeting
  const double u = plan.arcs[static_cast<std::size_t>(k_m4)].u_anchor_rad;
  const double dex_jump = std::sin(u) * dc(0) + 2.0 * std::cos(u) * dc(1);  // x (1/v)
  CHECK(dex_jump < 0.0);
}

TEST_CASE("feedback: phase keeping cancels a plan-end phase error through the drift of a") {
  OpenLoopCorrector open;
  const auto f = started_default(&open);
  const Plan& plan = f->plan();
  int k3 = 0;  // first arc of the closing manoeuvres, after the long coast
  while (plan.arcs[static_cast<std::size_t>(k3)].maneuver < 2) ++k3;
  const BurnArc& next = plan.arcs[static_cast<std::size_t>(k3)];
  FeedbackCorrector fb;
  REQUIRE(fb.init(FeedbackConfig{}) == Status::kOk);
  DecisionInput in;
  in.before_arc = false;  // a coast decision, re-plans not allowed
  in.arc_index = k3;
  in.plan = &plan;
  in.t_plan_s = next.t_start_s - 10.0 * 86400.0;
  in.time_to_window_end_s = plan.window_s - in.t_plan_s;
  in.time_to_next_burn_s = next.t_start_s - in.t_plan_s;
  REQUIRE(propagate_plan(plan, in.t_plan_s, &in.planned) == Status::kOk);
  REQUIRE(secular_propagate_second_order(plan.target_drift, in.t_plan_s, &in.target) ==
          Status::kOk);
  in.have_target = true;
  in.estimate = in.planned;
  Adjustment base, ahead;
  REQUIRE(fb.decide(in, &base) == Status::kOk);
  constexpr double kDu = 1e-4;  // [rad] ahead: ~710 m along-track
  in.estimate.u += kDu;
  REQUIRE(fb.decide(in, &ahead) == Status::kOk);
  REQUIRE(ahead.coast_burn);
  // Raising a by da = (2a/v) dv_T slows the phase by 3/2 (n/a) da per second until the next arc
  // re-targets a: dv_T = du v / (3 n T_next).
  const double v = std::sqrt(kMuEarth / in.planned.a);
  const double n = std::sqrt(kMuEarth / std::pow(in.planned.a, 3));
  const double expected = kDu * v / (3.0 * n * in.time_to_next_burn_s);
  const double got = ahead.dv_correction_rtn_mps(1) - base.dv_correction_rtn_mps(1);
  CHECK(got == doctest::Approx(expected).epsilon(0.01));
  CHECK(ahead.dv_correction_rtn_mps(0) == 0.0);
  CHECK(ahead.dv_correction_rtn_mps(2) == 0.0);
  CHECK_FALSE(ahead.request_replan);
  // Not within coast_keep_min_time_s of the next arc, not before an arc, not when off.
  in.time_to_next_burn_s = 0.5 * FeedbackConfig{}.coast_keep_min_time_s;
  Adjustment late;
  REQUIRE(fb.decide(in, &late) == Status::kOk);
  CHECK_FALSE(late.coast_burn);
  CHECK(late.dv_correction_rtn_mps.isZero(0.0));
  in.time_to_next_burn_s = next.t_start_s - in.t_plan_s;
  FeedbackConfig off{};
  off.coast_phase_keeping = false;
  REQUIRE(fb.init(off) == Status::kOk);
  Adjustment none;
  REQUIRE(fb.decide(in, &none) == Status::kOk);
  CHECK_FALSE(none.coast_burn);
  CHECK(none.dv_correction_rtn_mps.isZero(0.0));
}

TEST_CASE("fsw: the command is pre-rotated so that the EKF's achieved direction is the plan's") {
  auto f = std::make_unique<FlightSoftware>();
  OpenLoopCorrector open;
  FswConfig cfg = default_config();
  cfg.compensate_bias = true;  // off by default (fsw_tick.hpp)
  REQUIRE(f->init(cfg, &open) == Status::kOk);
  const PlanRequest req = default_request();
  EkfVec x0 = initial_state(req);
  x0(6) = 2.0 * kDeg;   // in-plane bias
  x0(7) = -1.0 * kDeg;  // out-of-plane bias
  REQUIRE(f->start(req, x0, initial_cov(), 0) == Status::kOk);
  ThrustCommand cmd;
  for (int k = 0; k < 10 && !cmd.fire; ++k) {
    REQUIRE(tick_complete(*f, f->next_event_ns(), nullptr, &cmd) == Status::kOk);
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
      REQUIRE(tick_complete(*f, t, nullptr, &cmd) == Status::kOk);
      const CartesianState s = f->ekf().cartesian();
      const GnssMeasurement fix{t, s.r_eci, s.v_eci};
      REQUIRE(tick_complete(*f, t, &fix, &cmd) == Status::kOk);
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
  OpenLoopCorrector open;
  const auto f = started_default(&open);
  MeanElements t_end;
  REQUIRE(f->target_drift_at(f->window_end_ns(), &t_end) == Status::kOk);
  MeanElements p_end;
  REQUIRE(propagate_plan(f->plan(), f->plan().window_s, &p_end) == Status::kOk);
  // The plan closes RAAN and u on this target to its residuals (docs/planner.md: < 1e-9 rad).
  CHECK(std::abs(wrap_pi(t_end.raan - p_end.raan)) < 1e-8);
  CHECK(std::abs(wrap_pi(t_end.u - p_end.u)) < 1e-8);
}

namespace {

// Asks for the largest forward shift before every arc.
class ShiftCorrector final : public Corrector {
 public:
  Status decide(const DecisionInput& /*in*/, Adjustment* out) noexcept override {
    *out = Adjustment{};
    out->timing_shift_s = 1e6;  // clamped by the tick to max_timing_shift_s
    return Status::kOk;
  }
  const char* name() const noexcept override { return "shift"; }
};

}  // namespace

TEST_CASE("fsw: a forward timing shift never pushes an arc past the window end") {
  auto f = std::make_unique<FlightSoftware>();
  ShiftCorrector shift;
  FswConfig cfg = default_config();
  cfg.max_timing_shift_s = 300.0;  // the last arc ends 60 s before the window end (planner)
  REQUIRE(f->init(cfg, &shift) == Status::kOk);
  const PlanRequest req = default_request();
  REQUIRE(f->start(req, initial_state(req), initial_cov(), 0) == Status::kOk);
  const int n_arcs = f->plan().n_arcs;
  int fired = 0, shifted_full = 0;
  double latest_end_s = 0.0;
  for (int k = 0; k < 100000; ++k) {
    const std::int64_t t = f->next_event_ns();
    if (t == std::numeric_limits<std::int64_t>::max() || t > f->window_end_ns()) break;
    ThrustCommand cmd;
    REQUIRE(tick_complete(*f, t, nullptr, &cmd) == Status::kOk);
    if (!cmd.fire) continue;
    const double planned_s = f->plan().arcs[static_cast<std::size_t>(cmd.arc_index)].t_start_s;
    if (std::abs(static_cast<double>(cmd.t_start_ns) * 1e-9 - planned_s - 300.0) < 1e-6) {
      ++shifted_full;
    }
    const double end_s = static_cast<double>(cmd.t_start_ns) * 1e-9 + cmd.duration_s;
    if (end_s > latest_end_s) latest_end_s = end_s;
    ++fired;
    if (t >= f->window_end_ns()) break;
  }
  CHECK(fired == n_arcs);
  CHECK(shifted_full >= n_arcs - 2);  // the shift is honoured where it fits
  CHECK(latest_end_s <= static_cast<double>(f->window_end_ns()) * 1e-9);
}

TEST_CASE("fsw: a burn past the propellant is clipped, and with none left refused") {
  auto f = std::make_unique<FlightSoftware>();
  OpenLoopCorrector open;
  FswConfig cfg = default_config();
  cfg.compensate_bias = false;
  const double ve = cfg.planner.isp_s * kG0;
  cfg.dry_mass_kg = 11.9975;  // 2.5 g of propellant: 0.45 m/s, less than the first 0.88 m/s arc
  FswConfig bad = cfg;
  bad.dry_mass_kg = cfg.planner.mass_kg;
  CHECK(f->init(bad, &open) == Status::kFswBadConfig);
  REQUIRE(f->init(cfg, &open) == Status::kOk);
  const PlanRequest req = default_request();
  REQUIRE(f->start(req, initial_state(req), initial_cov(), 0) == Status::kOk);
  const double dv_left = ve * std::log(cfg.planner.mass_kg / cfg.dry_mass_kg);
  REQUIRE(dv_left < f->plan().arcs[0].dv_rtn_mps.norm());
  double first_dv = 0.0;
  const int commands = [&] {
    int n = 0;
    for (int k = 0; k < 100000; ++k) {
      const std::int64_t t = f->next_event_ns();
      if (t == std::numeric_limits<std::int64_t>::max()) break;
      ThrustCommand cmd;
      REQUIRE(tick_complete(*f, t, nullptr, &cmd) == Status::kOk);
      if (cmd.fire && n++ == 0) first_dv = cmd.dv_rtn_mps.norm();
      if (t >= f->window_end_ns()) break;
    }
    return n;
  }();
  CHECK(commands == 1);
  CHECK(first_dv == doctest::Approx(dv_left).epsilon(1e-12));
  CHECK(f->mass_kg() == doctest::Approx(cfg.dry_mass_kg).epsilon(1e-12));
  CHECK(f->counters().burns_clipped == 1);
  CHECK(f->counters().burns_refused == static_cast<std::uint32_t>(f->plan().n_arcs - 1));
  CHECK(f->counters().dv_commanded_mps == doctest::Approx(dv_left).epsilon(1e-12));
}

TEST_CASE("fsw: an impulsive command whose EKF step is refused does not fire") {
  auto f = std::make_unique<FlightSoftware>();
  OpenLoopCorrector open;
  FswConfig cfg = default_config();
  cfg.planner.mode = ThrustMode::kImpulsive;
  cfg.impulse_pointing_var_rad2 = 1e308;  // finite, but |dv|^2 times it overflows P_vv
  REQUIRE(f->init(cfg, &open) == Status::kOk);
  const PlanRequest req = default_request();
  REQUIRE(f->start(req, initial_state(req), initial_cov(), 0) == Status::kOk);
  Status s = Status::kOk;
  ThrustCommand cmd;
  for (int k = 0; k < 1000 && ok(s); ++k) s = tick_complete(*f, f->next_event_ns(), nullptr, &cmd);
  CHECK(s == Status::kNonFinite);
  CHECK_FALSE(cmd.fire);
  CHECK(f->counters().commands == 0);
  CHECK(f->mass_kg() == cfg.planner.mass_kg);
}

TEST_CASE("fsw: terminal trims fly only in the reserve after the plan, and none open-loop") {
  FswConfig cfg = default_config();
  cfg.trim_reserve_s = 1.0 * kDay;
  const PlanRequest req = default_request();
  {
    auto f = std::make_unique<FlightSoftware>();
    FeedbackCorrector fb;
    REQUIRE(fb.init(FeedbackConfig{}) == Status::kOk);
    FswConfig too_long = cfg;
    too_long.trim_reserve_s = req.window_s;
    REQUIRE(f->init(too_long, &fb) == Status::kOk);
    CHECK(f->start(req, initial_state(req), initial_cov(), 0) == Status::kFswBadArgument);
  }
  auto f = std::make_unique<FlightSoftware>();
  FeedbackCorrector fb;
  REQUIRE(fb.init(FeedbackConfig{}) == Status::kOk);
  REQUIRE(f->init(cfg, &fb) == Status::kOk);
  REQUIRE(f->start(req, initial_state(req), initial_cov(), 0) == Status::kOk);
  const double reserve_start_s = req.window_s - cfg.trim_reserve_s;
  CHECK(f->plan().window_s == doctest::Approx(reserve_start_s));
  int trims = 0, plan_arcs = 0;
  long allocs = 0;
  allocs = cubecorr_test::count_allocations([&] {
    for (int k = 0; k < 100000; ++k) {
      const std::int64_t t = f->next_event_ns();
      if (t == std::numeric_limits<std::int64_t>::max()) break;
      ThrustCommand cmd;
      REQUIRE(tick_complete(*f, t, nullptr, &cmd) == Status::kOk);
      if (cmd.fire) {
        const double t0 = static_cast<double>(cmd.t_start_ns) * 1e-9;
        if (cmd.maneuver == kFswTrimManeuver) {
          ++trims;
          CHECK(cmd.arc_index == -1);
          CHECK(t0 >= reserve_start_s);
          CHECK(t0 <= req.window_s - cfg.trim_end_margin_s);
          CHECK(cmd.dv_rtn_mps.norm() >= cfg.trim_min_dv_mps);
        } else {
          ++plan_arcs;
          CHECK(t0 + cmd.duration_s <= reserve_start_s);
        }
      }
      if (t >= f->window_end_ns()) break;
    }
  });
  CHECK(allocs == 0);
  CHECK(plan_arcs >= f->plan().n_arcs);  // re-plans included
  CHECK(trims >= 1);  // the EKF's two-body + J2 coast drifts from the second-order target
  CHECK(f->counters().trims == static_cast<std::uint32_t>(trims));
  CHECK(f->counters().trim_decisions >= f->counters().trims);
  // Open-loop never trims: its corrector answers zero.
  auto g = std::make_unique<FlightSoftware>();
  OpenLoopCorrector open;
  REQUIRE(g->init(cfg, &open) == Status::kOk);
  REQUIRE(g->start(req, initial_state(req), initial_cov(), 0) == Status::kOk);
  REQUIRE(run_events(g.get(), 100000) >= 0);
  CHECK(g->counters().trims == 0);
  CHECK(g->counters().trim_decisions > 0);
}

namespace {

// An EKF that predicts [t_from, t_to] in FlightSoftware's chunks (chunk_ns: 0.999 x
// kEkfMaxSubsteps x h_max), each chunk one unbounded Ekf::predict: what one tick did before
// the catch-up, and the reference of its bit-identity.
std::int64_t chunk_ns(const FswConfig& cfg) {
  return static_cast<std::int64_t>(
      std::llround(0.999 * kEkfMaxSubsteps * cfg.ekf.h_max_s * 1e9));
}

void reference_predict(Ekf* ref, const FswConfig& cfg, std::int64_t t_to) {
  const std::int64_t chunk = chunk_ns(cfg);
  for (int k = 0; k < 100 && ref->time_ns() < t_to; ++k) {
    const std::int64_t t = ref->time_ns();
    REQUIRE(ref->predict(t_to - t > chunk ? t + chunk : t_to, Vec3::Zero()) == Status::kOk);
  }
}

// f initialised (open loop) and started on the default request, and ref an EKF reset to the
// same initial state and covariance.
void start_with_reference(FlightSoftware* f, OpenLoopCorrector* open, const FswConfig& cfg,
                          Ekf* ref) {
  REQUIRE(f->init(cfg, open) == Status::kOk);
  const PlanRequest req = default_request();
  const EkfVec x0 = initial_state(req);
  REQUIRE(f->start(req, x0, initial_cov(), 0) == Status::kOk);
  REQUIRE(ref->init(cfg.ekf) == Status::kOk);
  REQUIRE(ref->reset(x0, initial_cov(), 0) == Status::kOk);
}

// Calls of one tick by the catch-up rule (fsw_tick.hpp): kFswSliceSteps substeps per call; the
// call that reaches the time completes the tick only with <= kFswTickSteps substeps of its own.
int expected_calls(int substeps) {
  int calls = 0;
  for (int rem = substeps; calls < 10000; ) {
    const int taken = rem < kFswSliceSteps ? rem : kFswSliceSteps;
    rem -= taken;
    ++calls;
    if (rem == 0 && taken <= kFswTickSteps) return calls;
    if (rem == 0) return calls + 1;
  }
  return -1;
}

}  // namespace

TEST_CASE("fsw catch-up: a long gap is served in bounded slices, bit-identical to one predict") {
  auto f = std::make_unique<FlightSoftware>();
  OpenLoopCorrector open;
  const FswConfig cfg = default_config();
  Ekf ref;
  start_with_reference(f.get(), &open, cfg, &ref);

  // The first event (the decision before arc 0) without a fix: hundreds of substeps.
  const std::int64_t t1 = f->next_event_ns();
  REQUIRE(t1 > 1000 * kSec);  // 1,331 s here: 134 substeps
  const std::int64_t chunk = chunk_ns(cfg);
  int substeps = 0;
  for (std::int64_t t = 0; t < t1; t += chunk) {
    substeps += ekf_substeps(cfg.ekf, (t1 - t > chunk ? chunk : t1 - t));
  }
  REQUIRE(substeps > 2 * kFswSliceSteps);
  int calls = 0;
  ThrustCommand cmd;
  for (; calls < kFswMaxSlices; ) {
    REQUIRE(f->tick(t1, nullptr, &cmd) == Status::kOk);
    ++calls;
    if (!f->catching_up()) break;
    // A catch-up slice does nothing but predict: no tick counted, no decision, no command.
    CHECK_FALSE(cmd.fire);
    CHECK(f->next_event_ns() == t1);
    CHECK(f->counters().ticks == 0);
    CHECK(f->counters().decisions == 0);
    CHECK(f->ekf().time_ns() < t1 + 1);
  }
  CHECK(calls == expected_calls(substeps));
  CHECK(f->counters().catchup_slices == static_cast<std::uint32_t>(calls - 1));
  CHECK(f->counters().ticks == 1);
  CHECK(f->counters().decisions == 1);  // the completing slice made the tick's decision
  reference_predict(&ref, cfg, t1);
  CHECK(f->ekf().time_ns() == t1);
  CHECK(f->ekf().state() == ref.state());            // bit for bit
  CHECK(f->ekf().covariance() == ref.covariance());
}

TEST_CASE("fsw catch-up: the held fix, the deferred decisions, a replaced tick and bad times") {
  auto f = std::make_unique<FlightSoftware>();
  OpenLoopCorrector open;
  const FswConfig cfg = default_config();
  Ekf ref;
  start_with_reference(f.get(), &open, cfg, &ref);
  ThrustCommand cmd;
  // 150 s = 15 substeps: the first call reaches the time but with more than kFswTickSteps
  // substeps, so it holds the fix; the second (no fix given) completes the tick with it.
  static_assert(15 > kFswTickSteps && 15 <= kFswSliceSteps, "the test's gap");
  const std::int64_t t2 = 150 * kSec;
  REQUIRE(t2 < f->next_event_ns());
  reference_predict(&ref, cfg, t2);
  const CartesianState s = ref.cartesian();
  const GnssMeasurement fix{t2, s.r_eci, s.v_eci};
  REQUIRE(f->tick(t2, &fix, &cmd) == Status::kOk);
  CHECK(f->catching_up());
  CHECK(f->ekf().time_ns() == t2);
  CHECK(f->counters().fixes_offered == 0);
  CHECK(f->counters().ticks == 0);
  // A tick beyond the gap bound without a fix (FlightSoftware::reacquire cannot re-seed) is
  // refused and changes nothing: the held fix stays for the tick being caught up.
  CHECK(f->tick(t2 + 3 * 86400 * kSec, nullptr, &cmd) == Status::kFswGapTooLong);
  CHECK(f->catching_up());
  CHECK(f->counters().fixes_dropped == 0);
  CHECK(f->counters().fixes_offered == 0);
  REQUIRE(f->tick(t2, nullptr, &cmd) == Status::kOk);
  CHECK_FALSE(f->catching_up());
  CHECK(f->counters().ticks == 1);
  CHECK(f->counters().fixes_offered == 1);
  CHECK(f->counters().fixes_accepted == 1);
  CHECK(f->counters().catchup_slices == 1);
  REQUIRE(ref.update_gnss(fix) == Status::kOk);
  CHECK(f->ekf().state() == ref.state());
  CHECK(f->ekf().covariance() == ref.covariance());

  // 600 s (60 substeps) with a fix: the first slice stops half way. A later tick replaces it:
  // the held fix is dropped (offered, rejected, dropped); an earlier one is a bad time.
  const std::int64_t t3 = t2 + 600 * kSec;
  const std::int64_t t4 = t3 + 10 * kSec;
  REQUIRE(t4 < f->next_event_ns());
  const GnssMeasurement fix3{t3, s.r_eci, s.v_eci};
  REQUIRE(f->tick(t3, &fix3, &cmd) == Status::kOk);
  CHECK(f->catching_up());
  CHECK(f->ekf().time_ns() < t3);
  REQUIRE(f->tick(t4, nullptr, &cmd) == Status::kOk);
  CHECK(f->counters().fixes_dropped == 1);
  CHECK(f->counters().fixes_offered == 2);
  CHECK(f->counters().fixes_rejected == 1);
  CHECK(f->catching_up());
  CHECK(f->next_event_ns() == t4);
  CHECK(f->tick(t3, nullptr, &cmd) == Status::kFswBadTime);  // before the tick in progress
  CHECK(f->counters().ticks_rejected == 2);  // and the gap tick above
  int slices = 0;
  REQUIRE(tick_complete(*f, t4, nullptr, &cmd, &slices) == Status::kOk);
  CHECK(slices >= 1);
  CHECK_FALSE(f->catching_up());
  CHECK(f->ekf().time_ns() == t4);
  CHECK(f->counters().ticks == 2);
  CHECK(f->counters().fixes_dropped == 1);
}

TEST_CASE("fsw catch-up: the longest accepted gap completes within kFswMaxSlices, no heap") {
  auto f = std::make_unique<FlightSoftware>();
  OpenLoopCorrector open;
  const FswConfig cfg = default_config();
  Ekf ref;
  start_with_reference(f.get(), &open, cfg, &ref);
  const std::int64_t chunk = chunk_ns(cfg);
  const std::int64_t t = kFswMaxPredictChunks * chunk;  // 64 full chunks: 16,384 substeps
  ThrustCommand cmd;
  int slices = 0;
  Status s = Status::kOk;
  const long allocs = cubecorr_test::count_allocations(
      [&] { s = tick_complete(*f, t, nullptr, &cmd, &slices); });
  CHECK(allocs == 0);
  REQUIRE(s == Status::kOk);
  CHECK_FALSE(f->catching_up());
  CHECK(f->ekf().time_ns() == t);
  CHECK(slices == expected_calls(kFswMaxPredictChunks * kEkfMaxSubsteps));
  CHECK(slices <= kFswMaxSlices);
  reference_predict(&ref, cfg, t);  // 64 unbounded chunk predicts: the same bits
  CHECK(f->ekf().state() == ref.state());
  CHECK(f->ekf().covariance() == ref.covariance());
  // One chunk more is refused, as before the catch-up.
  CHECK(f->tick(t + kFswMaxPredictChunks * chunk + chunk, nullptr, &cmd) ==
        Status::kFswGapTooLong);
}

TEST_CASE("fsw: after a gap too long, a fix re-seeds the filter and the mission goes on") {
  auto f = std::make_unique<FlightSoftware>();
  OpenLoopCorrector open;
  FswConfig cfg = default_config();
  REQUIRE(f->init(cfg, &open) == Status::kOk);
  const PlanRequest req = default_request();
  REQUIRE(f->start(req, initial_state(req), initial_cov(), 0) == Status::kOk);
  ThrustCommand cmd;
  REQUIRE(tick_complete(*f, 100 * kSec, nullptr, &cmd) == Status::kOk);
  const std::int64_t t = 100 * kSec + 3 * 86400 * kSec;  // 3 days: beyond 64 chunks
  // Without a fix, or with a non-finite one, the tick is refused and nothing changes.
  CHECK(tick_complete(*f, t, nullptr, &cmd) == Status::kFswGapTooLong);
  GnssMeasurement bad{t, Vec3(7.1e6, 0.0, 0.0), Vec3(0.0, std::nan(""), 7.5e3)};
  CHECK(tick_complete(*f, t, &bad, &cmd) == Status::kFswGapTooLong);
  // A fix of another time (an old buffered one) would seed the filter days off: refused.
  const GnssMeasurement stale{0, Vec3(-2.1e6, 6.5e6, 1.2e6), Vec3(-1.1e3, -1.6e3, 7.2e3)};
  CHECK(tick_complete(*f, t, &stale, &cmd) == Status::kFswGapTooLong);
  CHECK(f->ekf().time_ns() == 100 * kSec);
  CHECK(f->counters().ticks_rejected == 3);
  CHECK(f->counters().fixes_rejected == 2);  // the NaN and the stale fix, offered and refused
  CHECK(f->counters().ekf_reseeds == 0);
  const EkfVec before = f->ekf().state();
  const EkfMat p_before = f->ekf().covariance();
  // A finite fix: re-seeded at t from it (position and velocity at the GNSS sigmas, the bias
  // and drag states kept), counted, and the tick completes.
  const GnssMeasurement fix{t, Vec3(-2.1e6, 6.5e6, 1.2e6), Vec3(-1.1e3, -1.6e3, 7.2e3)};
  const std::uint32_t ticks = f->counters().ticks;
  REQUIRE(tick_complete(*f, t, &fix, &cmd) == Status::kOk);
  CHECK(f->ekf().time_ns() == t);
  CHECK(f->ekf().state().segment<3>(kEkfIdxR) == fix.r_eci);
  CHECK(f->ekf().state().segment<3>(kEkfIdxV) == fix.v_eci);
  CHECK(f->ekf().state().tail<3>() == before.tail<3>());
  CHECK(f->ekf().covariance().bottomRightCorner<3, 3>() == p_before.bottomRightCorner<3, 3>());
  CHECK(f->ekf().covariance()(kEkfIdxR, kEkfIdxR) == cfg.ekf.sigma_pos_m * cfg.ekf.sigma_pos_m);
  CHECK(f->ekf().covariance()(kEkfIdxR, kEkfIdxV) == 0.0);
  CHECK(f->counters().ekf_reseeds == 1);
  CHECK(f->counters().ticks == ticks + 1);
  CHECK(f->counters().ticks_rejected == 3);
  // The arcs whose start passed in the gap are skipped, with the rest of the manoeuvre the gap
  // cut: the next command is the first arc of the next manoeuvre still ahead, at its own time;
  // the ticks after the gap are accepted again.
  const Plan& plan = f->plan();
  int ahead = 0;
  while (ahead < plan.n_arcs &&
         std::llround(plan.arcs[static_cast<std::size_t>(ahead)].t_start_s * 1e9) <= t) {
    ++ahead;
  }
  REQUIRE(ahead > 0);
  const int cut = plan.arcs[static_cast<std::size_t>(ahead - 1)].maneuver;
  while (ahead < plan.n_arcs && plan.arcs[static_cast<std::size_t>(ahead)].maneuver == cut) {
    ++ahead;
  }
  REQUIRE(ahead < plan.n_arcs);
  CHECK(plan.arcs[static_cast<std::size_t>(ahead)].maneuver != cut);
  bool fired = false;
  for (int k = 0; k < 100000 && !fired; ++k) {
    REQUIRE(tick_complete(*f, f->next_event_ns(), nullptr, &cmd) == Status::kOk);
    fired = cmd.fire;
  }
  REQUIRE(fired);
  CHECK(cmd.arc_index == ahead);
  CHECK(cmd.t_start_ns > t);
  CHECK(f->counters().commands == 1);
}
