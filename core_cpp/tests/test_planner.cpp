// J2-optimised planner (planner.hpp): closure of its own secular model, structure of the
// four-burn sequence, dv against the window and the direct baseline, infeasible requests,
// bounded iterations and no heap after init.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "alloc_counter.hpp"
#include "cubecorr/constants.hpp"
#include "cubecorr/elements.hpp"
#include "cubecorr/j2_secular.hpp"
#include "cubecorr/planner.hpp"
#include "plan_request_builders.hpp"
#include "planner_fixture.hpp"

using namespace cubecorr;

namespace {

constexpr double kDeg = kPi / 180.0;
constexpr double kDay = 86400.0;  // s

using cubecorr_test::default_request;
using cubecorr_test::mean_elements;

PlannerConfig config(ThrustMode mode) { return cubecorr_test::default_planner_config(mode); }

using cubecorr_test::g_plan;
using cubecorr_test::g_planner;
using cubecorr_test::run;

}  // namespace

TEST_CASE("planner: its own secular model reaches the target RAAN and u within 1e-6 rad") {
  for (const ThrustMode mode : {ThrustMode::kFinite, ThrustMode::kImpulsive}) {
    const PlanRequest req = default_request(30.0);
    REQUIRE(run(req, config(mode)) == Status::kOk);
    MeanElements sc, tgt;
    REQUIRE(propagate_plan(g_plan, req.window_s, &sc) == Status::kOk);
    REQUIRE(j2_secular_propagate(g_plan.target_drift, req.window_s, &tgt) == Status::kOk);
    const double d_raan = wrap_pi(sc.raan - tgt.raan);
    const double d_u = wrap_pi(sc.u - tgt.u);
    MESSAGE("mode " << static_cast<int>(mode) << ": closure dRAAN " << d_raan << " rad, du "
                    << d_u << " rad, da " << sc.a - tgt.a << " m, di " << sc.i - tgt.i);
    CHECK(std::fabs(d_raan) < 1e-6);
    CHECK(std::fabs(d_u) < 1e-6);
    CHECK(std::fabs(sc.i - tgt.i) < 1e-9);
    CHECK(std::fabs(sc.a - tgt.a) < 0.05);  // a from energy; the last pair's prediction error
    // The reported residuals are those of the same model.
    CHECK(std::fabs(g_plan.residuals.raan_rad - d_raan) < 1e-9);
    CHECK(std::fabs(g_plan.residuals.u_rad - d_u) < 1e-9);
    CHECK(std::fabs(g_plan.residuals.u_rad) < kPlanClosureTol);
    // Without the plan the spacecraft would miss by the gaps: the test can fail.
    MeanElements coast;
    REQUIRE(j2_secular_propagate(g_plan.initial_drift, req.window_s, &coast) == Status::kOk);
    CHECK(std::fabs(wrap_pi(coast.raan - tgt.raan)) > 1e-3);
  }
}

TEST_CASE("planner: Newton refines the closed-form guess (eqs. 5-7 corrected)") {
  const PlanRequest req = default_request(30.0);
  REQUIRE(run(req, config(ThrustMode::kFinite)) == Status::kOk);
  const TransferOrbit& t = g_plan.transfer;
  MESSAGE("guess a " << t.guess_a_m << " i " << t.guess_i_rad << "; solved a " << t.a_m
                     << " i " << t.i_rad << "; k " << t.k << "; Newton "
                     << g_plan.residuals.newton_iterations << ", passes "
                     << g_plan.residuals.passes);
  // The guess is first order: within 1 km and 1e-4 rad here, not exact.
  CHECK(std::fabs(t.guess_a_m - t.a_m) < 1.0e3);
  CHECK(std::fabs(t.guess_i_rad - t.i_rad) < 1.0e-4);
  CHECK(std::fabs(t.guess_a_m - t.a_m) > 1.0);
  // The transfer's node rate closes the drift's share of the RAAN gap: raan_dot_t -
  // raan_dot_f ~ (dRAAN - split) / tau (eq. 4), to the burns' share of the window (measured
  // +1.1 % hybrid, +1.4 % nodes: the coast is shorter than tau).
  J2Rates rf{};
  REQUIRE(j2_secular_rates(g_plan.target_drift.a, 0.001, g_plan.target_drift.i, &rf) ==
          Status::kOk);
  REQUIRE(t.hybrid);
  const double needed = (0.5 * kDeg - t.split_raan_rad) / req.window_s;
  CHECK(t.raan_rate_radps - rf.raan_dot == doctest::Approx(needed).epsilon(0.02));
  CHECK(t.raan_rate_radps - rf.raan_dot > needed);
  // k: whole revolutions of mean u in the window (~14.5 per day at 750 km, plus the chosen
  // phase gain).
  CHECK(t.k >= static_cast<int>(std::floor(rf.u_dot * req.window_s / kTwoPi)));
  CHECK(t.k > 400);
  CHECK(t.k < 470);
}

TEST_CASE("planner: four burns, anchored arcs, no overlap, eq. 8 total") {
  const PlanRequest req = default_request(30.0);
  const PlannerConfig cfg = config(ThrustMode::kFinite);
  REQUIRE(run(req, cfg) == Status::kOk);
  REQUIRE(g_plan.n_arcs > 4);
  double total = 0.0;
  double prev_end = -1.0;
  for (int m = 0; m < kPlanManeuvers; ++m) {
    const ManeuverSummary& man = g_plan.maneuvers[static_cast<std::size_t>(m)];
    REQUIRE(man.n_arcs >= 1);
    double dv = 0.0;
    for (int k = man.first_arc; k < man.first_arc + man.n_arcs; ++k) {
      const BurnArc& arc = g_plan.arcs[static_cast<std::size_t>(k)];
      CHECK(arc.maneuver == m);
      CHECK(arc.t_start_s >= prev_end + cfg.min_arc_gap_s - 1e-6);
      prev_end = arc.t_start_s + arc.duration_s;
      // Finite arc: duration = |dv| / (F/m) at the arc's mass.
      CHECK(arc.duration_s * arc.accel_mps2 == doctest::Approx(arc.dv_rtn_mps.norm()));
      CHECK(arc.accel_mps2 == doctest::Approx(cfg.thrust_n / arc.mass_kg));
      // At most 2 x 7.5 deg of argument of latitude per arc (arc_half_angle_rad: no
      // manoeuvre here needs the widening to max_arc_half_angle_rad).
      CHECK(arc.duration_s * 1.06e-3 < 2.0 * cfg.arc_half_angle_rad * 1.05);
      // Anchor modulo pi.
      const double anchor = std::fmod(arc.u_anchor_rad, kPi);
      if (arc.axis == ArcAxis::kNormal) {
        CHECK((m == 1 || m == 3));
        // Centred on the manoeuvre's phase (hybrid: +-psi off the nodes).
        const double off = std::remainder(arc.u_anchor_rad - man.phase_rad, kPi);
        CHECK(std::fabs(off) < 1e-9);
        CHECK(arc.dv_rtn_mps(1) == 0.0);
        CHECK(arc.dv_rtn_mps(0) == 0.0);
      } else {
        CHECK((m == 0 || m == 2));
        CHECK(anchor == doctest::Approx(0.5 * kPi));
        CHECK(arc.dv_rtn_mps(2) == 0.0);
      }
      dv += arc.dv_rtn_mps.norm();
    }
    if (m % 2 == 0) {
      // Tangential pairs: both arcs of a pair carry the same dv (e-vector unchanged).
      for (int k = man.first_arc; k + 1 < man.first_arc + man.n_arcs; k += 2) {
        const double a = g_plan.arcs[static_cast<std::size_t>(k)].dv_rtn_mps(1);
        const double b = g_plan.arcs[static_cast<std::size_t>(k + 1)].dv_rtn_mps(1);
        CHECK(b == doctest::Approx(a).epsilon(1e-4));
      }
    }
    CHECK(man.dv_mps == doctest::Approx(dv));
    total += dv;
  }
  cubecorr_test::check_plan_end(req, cfg, prev_end, total);
}

namespace {

// RAAN change across a manoeuvre beyond the Kozai drift, in the plan's own model.
double raan_beyond_drift(const ManeuverSummary& man, double* di) {
  MeanElements before, after;
  REQUIRE(propagate_plan(g_plan, man.t_start_s, &before) == Status::kOk);
  REQUIRE(propagate_plan(g_plan, man.t_end_s, &after) == Status::kOk);
  J2Rates r{};
  REQUIRE(j2_secular_rates(after.a, 0.001, 0.5 * (before.i + after.i), &r) == Status::kOk);
  *di = after.i - before.i;
  return wrap_pi(after.raan - before.raan) - r.raan_dot * (man.t_end_s - man.t_start_s);
}

}  // namespace

namespace {

// Every arc of g_plan within 2 x max_arc_half_angle_rad and every manoeuvre within the arc
// limit; true when some arc is wider than arc_half_angle_rad allows (it was widened).
bool widened_within_limits(const PlannerConfig& cfg) {
  constexpr double kRate = 1.06e-3;  // mean-u rate at ~740 km [rad/s]
  bool widened = false;
  for (int k = 0; k < g_plan.n_arcs; ++k) {
    const BurnArc& arc = g_plan.arcs[static_cast<std::size_t>(k)];
    CHECK(arc.duration_s * kRate < 2.0 * cfg.max_arc_half_angle_rad * 1.05);
    if (arc.duration_s * kRate > 2.0 * cfg.arc_half_angle_rad * 1.2) widened = true;
  }
  for (const ManeuverSummary& man : g_plan.maneuvers) {
    CHECK(man.n_arcs <= kPlanMaxArcsPerManeuver);
  }
  return widened;
}

}  // namespace

TEST_CASE("planner: arcs widen past arc_half_angle_rad only where the arc limit needs it") {
  // 1 deg of RAAN in 5 days: ~140 m/s, whose plane changes need more than
  // kPlanMaxArcsPerManeuver arcs of 2 x 7.5 deg; they are split to at most 2 x 15 deg instead.
  PlanRequest r = default_request(5.0);
  r.target = mean_elements(750.0, 98.40, 31.0, 60.0);
  const PlannerConfig cfg = config(ThrustMode::kFinite);
  REQUIRE(run(r, cfg) == Status::kOk);
  CHECK(widened_within_limits(cfg));
  MESSAGE("5 d, 1 deg of RAAN: " << g_plan.total_dv_mps << " m/s, arcs per manoeuvre "
                                 << g_plan.maneuvers[0].n_arcs << " / " << g_plan.maneuvers[1].n_arcs
                                 << " / " << g_plan.maneuvers[2].n_arcs << " / "
                                 << g_plan.maneuvers[3].n_arcs);
  // Oblique arcs widen the same way and stay in pairs half an orbit apart.
  PlannerConfig obl = cfg;
  obl.oblique_arcs = true;
  REQUIRE(run(r, obl) == Status::kOk);
  CHECK(widened_within_limits(obl));
  for (int m = 1; m < kPlanManeuvers; m += 2) {
    CHECK(g_plan.maneuvers[static_cast<std::size_t>(m)].n_arcs % 2 == 0);
  }
  // With the default window nothing widens, and 15 deg arcs halve the arc count.
  REQUIRE(run(default_request(30.0), cfg) == Status::kOk);
  const int short_arcs = g_plan.maneuvers[1].n_arcs;
  PlannerConfig wide = cfg;
  wide.arc_half_angle_rad = wide.max_arc_half_angle_rad;
  REQUIRE(run(default_request(30.0), wide) == Status::kOk);
  CHECK(short_arcs >= 2 * g_plan.maneuvers[1].n_arcs - 1);
}

TEST_CASE("planner: a window too short for the preferred arcs is planned with wider ones") {
  const PlannerConfig cfg = config(ThrustMode::kFinite);
  const double step1 = 0.5 * (cfg.arc_half_angle_rad + cfg.max_arc_half_angle_rad);  // 11.25 deg
  // The same config without the ladder (max = preferred) is what the plan was before.
  PlannerConfig fixed = cfg;
  fixed.max_arc_half_angle_rad = cfg.arc_half_angle_rad;
  const auto fits_only_wider = [&](const double days) {
    const Status s = run(default_request(days), fixed);
    CHECK((s == Status::kPlanWindowTooShort || s == Status::kPlanTooManyArcs));
    CHECK(g_plan.shortest_window_s > days * kDay);
  };
  // The ladder only chooses the width: the plan is the one asked for at that width.
  const auto same_as_asked_at = [&](const double days, const double half) {
    const double dv = g_plan.total_dv_mps;
    const int n = g_plan.n_arcs;
    MESSAGE(days << " d: " << dv << " m/s in " << n << " arcs of 2 x " << half / kDeg << " deg");
    PlannerConfig at = cfg;
    at.arc_half_angle_rad = half;
    REQUIRE(run(default_request(days), at) == Status::kOk);
    CHECK(g_plan.total_dv_mps == dv);
    CHECK(g_plan.n_arcs == n);
    CHECK(g_plan.arc_half_angle_rad == half);
  };
  SUBCASE("2 days: 7.5 deg arcs do not fit (shortest window 2.96 d), 11.25 deg ones do") {
    fits_only_wider(2.0);
    REQUIRE(run(default_request(2.0), cfg) == Status::kOk);
    CHECK(g_plan.arc_half_angle_rad == step1);
    // The direct baseline is the request's reference: the preferred width's, not the plan's.
    BaselinePlan alone{};
    REQUIRE(plan_direct_baseline(default_request(2.0), cfg, &alone) == Status::kOk);
    CHECK(g_plan.baseline.total_dv_mps == alone.total_dv_mps);
    same_as_asked_at(2.0, step1);
  }
  SUBCASE("1.5 days: only 15 deg arcs fit") {
    fits_only_wider(1.5);
    REQUIRE(run(default_request(1.5), cfg) == Status::kOk);
    CHECK(g_plan.arc_half_angle_rad == cfg.max_arc_half_angle_rad);
    same_as_asked_at(1.5, cfg.max_arc_half_angle_rad);
  }
  SUBCASE("1 day fits no width: the shortest window is the widest arcs' and it plans") {
    const Status s = run(default_request(1.0), cfg);
    CHECK((s == Status::kPlanWindowTooShort || s == Status::kPlanTooManyArcs));
    CHECK(std::isnan(g_plan.arc_half_angle_rad));
    const double shortest = g_plan.shortest_window_s;
    MESSAGE("1 d: shortest window " << shortest / kDay << " d (7.5 deg arcs alone: 2.96 d)");
    CHECK(shortest < 1.5 * kDay);
    PlanRequest r = default_request(1.0);
    r.window_s = shortest;
    CHECK(run(r, cfg) == Status::kOk);
  }
  SUBCASE("0.1 day: the preferred width fails for another cause; the window is still the widest's") {
    CHECK(run(default_request(0.1), cfg) != Status::kOk);
    const double shortest = g_plan.shortest_window_s;
    MESSAGE("0.1 d: shortest window " << shortest / kDay << " d");
    CHECK(shortest < 1.5 * kDay);  // 7.5 deg arcs alone: 2.89 d
    PlanRequest r = default_request(0.1);
    r.window_s = shortest;
    CHECK(run(r, cfg) == Status::kOk);
  }
  SUBCASE("30 days: the preferred arcs; impulsive burns have no width") {
    REQUIRE(run(default_request(30.0), cfg) == Status::kOk);
    CHECK(g_plan.arc_half_angle_rad == cfg.arc_half_angle_rad);
    REQUIRE(run(default_request(30.0), config(ThrustMode::kImpulsive)) == Status::kOk);
    CHECK(std::isnan(g_plan.arc_half_angle_rad));
  }
}

TEST_CASE("planner: the paper's sequence burns at the nodes and leaves RAAN to the drift") {
  PlannerConfig cfg = config(ThrustMode::kFinite);
  cfg.plane_change = PlaneChange::kNodes;
  REQUIRE(run(default_request(30.0), cfg) == Status::kOk);
  CHECK_FALSE(g_plan.transfer.hybrid);
  CHECK(g_plan.transfer.split_raan_rad == 0.0);
  CHECK(std::isnan(g_plan.transfer.hybrid_estimate_mps));
  for (int m = 1; m < kPlanManeuvers; m += 2) {
    const ManeuverSummary& man = g_plan.maneuvers[static_cast<std::size_t>(m)];
    CHECK(man.phase_rad == 0.0);
    for (int k = man.first_arc; k < man.first_arc + man.n_arcs; ++k) {
      const double anchor = g_plan.arcs[static_cast<std::size_t>(k)].u_anchor_rad;
      CHECK(std::fabs(std::remainder(anchor, kPi)) < 1e-9);  // centred on a node
    }
    // Across the burn RAAN moves only at the Kozai rate.
    double di = 0.0;
    const double beyond = raan_beyond_drift(man, &di);
    MESSAGE("M" << m + 1 << " (nodes): di " << di << " rad, dRAAN - drift " << beyond);
    CHECK(std::fabs(di) > 1e-4);
    CHECK(std::fabs(beyond) < 2e-6);
    CHECK(std::fabs(man.raan_jump_rad) < 2e-6);
  }
  // Measured 38.254 with the default 7.5 deg arcs; 37.883 with 15 deg ones, which start
  // later and end earlier (twice the duty cycle), so the RAAN drift has ~5 h more coast.
  CHECK(g_plan.total_dv_mps == doctest::Approx(38.25).epsilon(0.003));
  cfg.arc_half_angle_rad = cfg.max_arc_half_angle_rad;
  REQUIRE(run(default_request(30.0), cfg) == Status::kOk);
  CHECK(g_plan.total_dv_mps == doctest::Approx(37.88).epsilon(0.003));
}

TEST_CASE("planner: the hybrid sequence shares the RAAN gap between M2, M4 and the drift") {
  // 15 days: the node sequence costs 77.0 m/s, more than the direct baseline's 67.5.
  REQUIRE(run(default_request(15.0), config(ThrustMode::kFinite)) == Status::kOk);
  const TransferOrbit& t = g_plan.transfer;
  REQUIRE(t.hybrid);
  MESSAGE("15 d hybrid: split " << t.split_raan_rad << " rad of " << 0.5 * kDeg << ", estimates "
                                << t.pure_estimate_mps << " (nodes) / " << t.hybrid_estimate_mps
                                << " (hybrid) m/s, dv " << g_plan.total_dv_mps);
  CHECK(t.hybrid_estimate_mps < t.pure_estimate_mps);
  CHECK(t.split_raan_rad > 0.2 * 0.5 * kDeg);
  CHECK(t.split_raan_rad < 0.5 * kDeg);
  const ManeuverSummary& m2 = g_plan.maneuvers[1];
  const ManeuverSummary& m4 = g_plan.maneuvers[3];
  // Parallel plane rotations: the same |psi| (opposite signs: di2 > 0 > di4 here).
  CHECK(m2.phase_rad > 0.1);
  CHECK(m2.phase_rad < kPlanMaxSplitPhase);
  CHECK(m4.phase_rad == doctest::Approx(-m2.phase_rad).epsilon(1e-12));
  double di2 = 0.0, di4 = 0.0;
  const double beyond2 = raan_beyond_drift(m2, &di2);
  const double beyond4 = raan_beyond_drift(m4, &di4);
  MESSAGE("M2: di " << di2 << " dRAAN - drift " << beyond2 << "; M4: di " << di4
                    << " dRAAN - drift " << beyond4);
  // What each burn turns the node by beyond the drift is its reported jump...
  CHECK(beyond2 == doctest::Approx(m2.raan_jump_rad).epsilon(0.01));
  CHECK(beyond4 == doctest::Approx(m4.raan_jump_rad).epsilon(0.01));
  // ... in proportion to its inclination change (the rotations are parallel), the two
  // together close about the planned split (Newton moves i_t a little).
  CHECK(m2.raan_jump_rad / m4.raan_jump_rad == doctest::Approx(std::fabs(di2 / di4)).epsilon(0.01));
  CHECK(m2.raan_jump_rad + m4.raan_jump_rad == doctest::Approx(t.split_raan_rad).epsilon(0.05));
  // tan psi = sin i dRAAN / di for each burn (a plane change at u = psi, Vallado §6.5).
  CHECK(std::tan(m2.phase_rad) ==
        doctest::Approx(std::sin(g_plan.target_drift.i) * m2.raan_jump_rad / di2).epsilon(0.02));
  // Waypoints keep their meaning: M2 ends at the transfer i, M4 at the target's.
  CHECK(m2.waypoint.i == doctest::Approx(t.i_rad).epsilon(1e-12));
  CHECK(m4.waypoint.i == doctest::Approx(g_plan.target_drift.i).epsilon(1e-12));
  // And the plan closes in its own model.
  MeanElements sc, tgt;
  REQUIRE(propagate_plan(g_plan, g_plan.window_s, &sc) == Status::kOk);
  REQUIRE(j2_secular_propagate(g_plan.target_drift, g_plan.window_s, &tgt) == Status::kOk);
  CHECK(std::fabs(wrap_pi(sc.raan - tgt.raan)) < 1e-6);
  CHECK(std::fabs(wrap_pi(sc.u - tgt.u)) < 1e-6);
}

TEST_CASE("planner: dv falls with the window and is below the direct baseline") {
  // The table: the default scenario (0.5 deg of RAAN to close) over 7..60 days.
  const double days[4] = {7.0, 15.0, 30.0, 60.0};
  double j2[4], base[4], nodes[4];
  PlannerConfig pure = config(ThrustMode::kFinite);
  pure.plane_change = PlaneChange::kNodes;
  for (int k = 0; k < 4; ++k) {
    REQUIRE(run(default_request(days[k]), config(ThrustMode::kFinite)) == Status::kOk);
    j2[k] = g_plan.total_dv_mps;
    base[k] = g_plan.baseline.total_dv_mps;
    const bool hybrid = g_plan.transfer.hybrid;
    REQUIRE(run(default_request(days[k]), pure) == Status::kOk);
    nodes[k] = g_plan.total_dv_mps;
    MESSAGE(days[k] << " d: J2 " << j2[k] << " m/s (hybrid " << hybrid << "), baseline "
                    << base[k] << " m/s, nodes only " << nodes[k] << " m/s");
  }
  for (int k = 1; k < 4; ++k) CHECK(j2[k] < j2[k - 1]);
  for (int k = 0; k < 4; ++k) {
    CHECK(j2[k] < base[k]);
    CHECK(j2[k] < nodes[k]);
  }
  CHECK(j2[3] < 0.5 * base[3]);
  // The paper's node sequence alone loses to a direct plane change below ~17 days
  // (docs/planner.md): the reason for the hybrid.
  CHECK(nodes[0] > base[0]);
  CHECK(nodes[1] > base[1]);
  CHECK(nodes[2] < base[2]);
}

TEST_CASE("planner: infeasible requests name the cause and the shortest window") {
  const PlannerConfig cfg = config(ThrustMode::kFinite);
  SUBCASE("|cos i_t| > 1: 20 deg of RAAN in 2 days") {
    PlanRequest r = default_request(2.0);
    r.target.raan = 50.0 * kDeg;
    CHECK(run(r, cfg) == Status::kPlanNoTransferInclination);
    CHECK(g_plan.n_arcs == 0);
    REQUIRE(std::isfinite(g_plan.shortest_window_s));
    CHECK(g_plan.shortest_window_s > r.window_s);
    // The shortest window is feasible (the search's bisection bracket ends on it; feasibility
    // is not strictly monotonic in tau near the boundary because the arc counts are integers,
    // so only the reported end of the bracket is asserted).
    const double shortest = g_plan.shortest_window_s;
    MESSAGE("shortest window " << shortest / kDay << " days");
    PlanRequest r2 = r;
    r2.window_s = shortest;
    CHECK(run(r2, cfg) == Status::kOk);
    r2.window_s = 0.5 * shortest;
    CHECK(run(r2, cfg) != Status::kOk);
  }
  SUBCASE("window shorter than the burns") {
    PlanRequest r = default_request(20.0);
    r.target.raan = 32.0 * kDeg;  // 2 deg of RAAN: > 48 arcs per inclination burn in 5 days
    r.window_s = 5.0 * kDay;
    const Status s = run(r, cfg);
    CHECK((s == Status::kPlanWindowTooShort || s == Status::kPlanTooManyArcs));
    REQUIRE(std::isfinite(g_plan.shortest_window_s));
    CHECK(g_plan.shortest_window_s > r.window_s);
    MESSAGE("shortest window " << g_plan.shortest_window_s / kDay << " d");
    CHECK(g_plan.shortest_window_s < 20.0 * kDay);  // measured 8.15 days (15 deg arcs: 8.16)
  }
  SUBCASE("transfer perigee below the minimum altitude") {
    PlanRequest r;
    r.initial = mean_elements(320.0, 98.0, 30.0, 0.0);
    r.target = mean_elements(320.0, 98.0, 30.0, 170.0);
    r.window_s = 1.0 * kDay;
    CHECK(run(r, cfg) == Status::kPlanPerigeeTooLow);
    REQUIRE(std::isfinite(g_plan.shortest_window_s));
    CHECK(g_plan.shortest_window_s > r.window_s);
  }
  SUBCASE("minimum perigee above every candidate: no window helps") {
    PlannerConfig high = cfg;
    high.min_perigee_altitude_m = 800.0e3;
    CHECK(run(default_request(30.0), high) == Status::kPlanPerigeeTooLow);
    CHECK(std::isnan(g_plan.shortest_window_s));
  }
  SUBCASE("bad input") {
    PlanRequest r = default_request(30.0);
    r.window_s = 0.0;
    CHECK(run(r, cfg) == Status::kPlanBadWindow);
    r.window_s = std::numeric_limits<double>::quiet_NaN();
    CHECK(run(r, cfg) == Status::kPlanBadWindow);
    r = default_request(30.0);
    r.target.u = std::numeric_limits<double>::infinity();
    CHECK(run(r, cfg) == Status::kNonFinite);
    r = default_request(30.0);
    r.initial.a = kREarth - 1.0e3;
    CHECK(run(r, cfg) == Status::kPerigeeBelowSurface);
    r = default_request(30.0);
    r.initial.i = 0.0;
    CHECK(run(r, cfg) == Status::kEquatorial);
    PlannerConfig bad = cfg;
    bad.thrust_n = 0.0;
    Planner p;
    CHECK(p.init(bad) == Status::kPlanBadConfig);
    CHECK(p.plan(default_request(30.0), &g_plan) == Status::kPlanBadConfig);
    bad = cfg;
    bad.max_arc_half_angle_rad = 2.0;
    CHECK(p.init(bad) == Status::kPlanBadConfig);
    bad = cfg;
    bad.arc_half_angle_rad = cfg.max_arc_half_angle_rad * 1.01;
    CHECK(p.init(bad) == Status::kPlanBadConfig);
    bad.arc_half_angle_rad = 0.0;
    CHECK(p.init(bad) == Status::kPlanBadConfig);
    bad.arc_half_angle_rad = std::numeric_limits<double>::quiet_NaN();
    CHECK(p.init(bad) == Status::kPlanBadConfig);
    bad = cfg;
    bad.energy_degree = 7;
    CHECK(p.init(bad) == Status::kPlanBadConfig);
    bad = cfg;
    bad.plane_change = static_cast<PlaneChange>(2);
    CHECK(p.init(bad) == Status::kPlanBadConfig);
  }
}

TEST_CASE("planner: no heap allocation after init") {
  // Finite, impulsive, and finite with oblique arcs (PlannerConfig::oblique_arcs).
  const PlannerConfig configs[3] = {config(ThrustMode::kFinite), config(ThrustMode::kImpulsive),
                                    cubecorr_test::default_planner_config(ThrustMode::kFinite,
                                                                          true)};
  for (const PlannerConfig& cfg : configs) {
    REQUIRE(g_planner.init(cfg) == Status::kOk);
    const PlanRequest req = default_request(30.0);
    Status s = Status::kCount;
    const long n = cubecorr_test::count_allocations([&] { s = g_planner.plan(req, &g_plan); });
    CHECK(s == Status::kOk);
    CHECK(n == 0);
    // The failure path (shortest-window search) does not allocate either.
    PlanRequest bad = req;
    bad.window_s = 2.0 * kDay;
    bad.target.raan = 50.0 * kDeg;
    const long m = cubecorr_test::count_allocations([&] { s = g_planner.plan(bad, &g_plan); });
    CHECK(s == Status::kPlanNoTransferInclination);
    CHECK(m == 0);
  }
}

TEST_CASE("planner: iterations stay within their compile-time bounds over a sweep") {
  // Windows 5..90 days, RAAN gaps -1..1 deg, phase gaps -170..170 deg: every request ends with
  // ok or a planner status, and the counters respect the bounds.
  int n_ok = 0, n_total = 0, max_newton = 0;
  const PlannerConfig cfg = config(ThrustMode::kFinite);
  REQUIRE(g_planner.init(cfg) == Status::kOk);
  for (const double days : {5.0, 12.0, 30.0, 90.0}) {
    for (const double draan : {-1.0, 0.0, 0.4, 1.0}) {
      for (const double du : {-170.0, -20.0, 60.0, 170.0}) {
        PlanRequest r = default_request(days);
        r.target.raan = (30.0 + draan) * kDeg;
        r.target.u = std::fmod(du + 360.0, 360.0) * kDeg;
        const Status s = g_planner.plan(r, &g_plan);
        ++n_total;
        const bool planner_status = s == Status::kOk || s == Status::kPlanWindowTooShort ||
                                    s == Status::kPlanTooManyArcs ||
                                    s == Status::kPlanNoTransferInclination ||
                                    s == Status::kPlanPerigeeTooLow;
        CHECK(planner_status);
        if (s == Status::kOk) {
          ++n_ok;
          CHECK(std::fabs(g_plan.residuals.raan_rad) < kPlanClosureTol);
          CHECK(std::fabs(g_plan.residuals.u_rad) < kPlanClosureTol);
          CHECK(g_plan.n_arcs <= kPlanMaxArcs);
          CHECK(g_plan.residuals.passes <= kPlanMaxPasses * kPlanMaxScheduleTries);
          CHECK(g_plan.residuals.newton_iterations <=
                kPlanMaxNewtonIter * kPlanMaxPasses * kPlanMaxScheduleTries);
          max_newton = std::max(max_newton, g_plan.residuals.newton_iterations);
        }
      }
    }
  }
  MESSAGE(n_ok << " of " << n_total << " planned, at most " << max_newton << " Newton steps");
  CHECK(n_ok >= n_total / 2);
  CHECK(max_newton <= 12);
}

TEST_CASE("planner: other inclinations plan and close (hybrid, exactly polar included)") {
  // 600 -> 603 km, 0.3 deg of RAAN, 45 deg of phase in 20 days. At i = 90 deg the cot i rows
  // of the normal arcs vanish (the inner model's inclination scaling is skipped there).
  REQUIRE(g_planner.init(config(ThrustMode::kFinite)) == Status::kOk);
  for (const double i_deg : {28.5, 51.6, 90.0, 120.0}) {
    PlanRequest r;
    r.initial = mean_elements(600.0, i_deg, 10.0, 0.0);
    r.target = mean_elements(603.0, i_deg + 0.01, 10.3, 45.0);
    r.window_s = 20.0 * kDay;
    REQUIRE(g_planner.plan(r, &g_plan) == Status::kOk);
    MeanElements sc, tgt;
    REQUIRE(propagate_plan(g_plan, r.window_s, &sc) == Status::kOk);
    REQUIRE(j2_secular_propagate(g_plan.target_drift, r.window_s, &tgt) == Status::kOk);
    MESSAGE("i " << i_deg << " deg: dv " << g_plan.total_dv_mps << " m/s (baseline "
                 << g_plan.baseline.total_dv_mps << "), hybrid " << g_plan.transfer.hybrid
                 << ", passes " << g_plan.residuals.passes);
    CHECK(g_plan.transfer.hybrid);
    CHECK(std::isfinite(g_plan.total_dv_mps));
    CHECK(std::fabs(wrap_pi(sc.raan - tgt.raan)) < 1e-6);
    CHECK(std::fabs(wrap_pi(sc.u - tgt.u)) < 1e-6);
    CHECK(std::fabs(sc.i - tgt.i) < 1e-9);
  }
}

TEST_CASE("planner: drift-consistent semi-major axis") {
  const MeanElements m = mean_elements(750.0, 98.4, 30.0, 60.0);
  MeanElements d;
  double e = 0.0;
  REQUIRE(plan_drift_elements(m, 6, &d, &e) == Status::kOk);
  // Round trip a -> E -> a.
  double a = 0.0;
  REQUIRE(drift_a_from_energy(energy_from_drift_a(d.a, 0.001, d.i), 0.001, d.i, &a) ==
          Status::kOk);
  CHECK(a == doctest::Approx(d.a).epsilon(1e-13));
  // It differs from the first-order mean a by tens of metres (J3..J6 potential and O(J2^2))
  // and depends on where on the orbit the first-order elements are given.
  MeanElements m2 = m;
  m2.u = 0.0;
  MeanElements d2;
  REQUIRE(plan_drift_elements(m2, 6, &d2, nullptr) == Status::kOk);
  MESSAGE("drift a - mean a: u=60 deg " << d.a - m.a << " m, u=0 " << d2.a - m2.a << " m");
  CHECK(std::fabs(d.a - m.a) < 200.0);
  CHECK(std::fabs(d.a - d2.a) > 1.0);
  // Only a changes.
  CHECK(d.i == m.i);
  CHECK(d.u == m.u);
  CHECK(drift_a_from_energy(1.0, 0.001, 1.7, &a) == Status::kBadSemiMajorAxis);
}

TEST_CASE("planner: direct baseline") {
  PlanRequest r = default_request(30.0);
  BaselinePlan b;
  REQUIRE(plan_direct_baseline(r, config(ThrustMode::kImpulsive), &b) == Status::kOk);
  // Angle between the planes: spherical law of cosines.
  const double i0 = r.initial.i, i1 = r.target.i, dO = r.target.raan - r.initial.raan;
  const double theta =
      std::acos(std::cos(i0) * std::cos(i1) + std::sin(i0) * std::sin(i1) * std::cos(dO));
  CHECK(b.plane_angle_rad == doctest::Approx(theta).epsilon(1e-9));
  const double v = std::sqrt(kMuEarth / (kREarth + 747e3));
  CHECK(b.plane_change_dv_mps == doctest::Approx(2.0 * v * std::sin(0.5 * theta)).epsilon(1e-3));
  CHECK(b.total_dv_mps == doctest::Approx(b.plane_change_dv_mps + b.phasing_dv_mps));
  // Phasing: (u_dot(a_ph, i_f) - u_dot_f) tau closes the 60 deg gap (k revolutions chosen).
  J2Rates rp{}, rf{};
  MeanElements df;
  REQUIRE(plan_drift_elements(r.target, 6, &df, nullptr) == Status::kOk);
  REQUIRE(j2_secular_rates(b.phasing_a_m, 0.001, df.i, &rp) == Status::kOk);
  REQUIRE(j2_secular_rates(df.a, 0.001, df.i, &rf) == Status::kOk);
  const double gained = (rp.u_dot - rf.u_dot) * r.window_s;
  CHECK(std::fabs(wrap_pi(gained - 60.0 * kDeg)) < 1e-6);
  // Finite arcs cost more than the ideal impulse.
  BaselinePlan bf;
  REQUIRE(plan_direct_baseline(r, config(ThrustMode::kFinite), &bf) == Status::kOk);
  CHECK(bf.plane_change_dv_mps > b.plane_change_dv_mps);
  CHECK(bf.plane_change_dv_mps < 1.03 * b.plane_change_dv_mps);
}

TEST_CASE("plan_control_matrix: the plan's osculating state and its GVE matrix") {
  const PlanRequest req = default_request(30.0);
  REQUIRE(run(req, config(ThrustMode::kFinite)) == Status::kOk);
  const double t = 10.0 * kDay;
  QnsElements osc{};
  Mat63 b{};
  REQUIRE(plan_control_matrix(g_plan, t, &osc, &b) == Status::kOk);
  MeanElements m{};
  REQUIRE(propagate_plan(g_plan, t, &m) == Status::kOk);
  CHECK(std::fabs(osc.a - m.a) < 20e3);  // J2 short-period a: ~10 km at 750 km
  CHECK(osc.i == doctest::Approx(m.i).epsilon(1e-3));
  // Near-circular: da per unit transverse acceleration is 2/n (Vallado eq. 9-24, e = 0).
  const double n = std::sqrt(kMuEarth / (osc.a * osc.a * osc.a));
  CHECK(b(0, 1) == doctest::Approx(2.0 / n).epsilon(5e-3));
  CHECK(std::fabs(b(0, 2)) < 1e-9 * b(0, 1));  // no normal-force effect on a
  CHECK(plan_control_matrix(g_plan, req.window_s + 1.0, &osc, &b) == Status::kBadDuration);
}
