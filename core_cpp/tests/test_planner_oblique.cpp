// Oblique arcs (PlannerConfig::oblique_arcs, docs/planner.md "Oblique arcs"): M1 flown as the
// tangential component of M2's arcs and M3 of M4's. Structure of the plan, closure of its own
// model, dv against the separate-arc plan and against the cheapest first-order transfer of
// ground/transfer_bound.py (an independent linear programme), bad configuration.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>

#include "cubecorr/constants.hpp"
#include "cubecorr/planner.hpp"
#include "plan_request_builders.hpp"
#include "planner_fixture.hpp"

using namespace cubecorr;

namespace {

constexpr double kDay = 86400.0;  // [s]

using cubecorr_test::default_request;

PlannerConfig config(const bool oblique) {
  return cubecorr_test::default_planner_config(ThrustMode::kFinite, oblique);
}

using cubecorr_test::g_plan;
using cubecorr_test::g_planner;
using cubecorr_test::run;

}  // namespace

TEST_CASE("oblique arcs: M1 flies inside M2 and M3 inside M4, in pairs of equal T") {
  const PlanRequest req = default_request(30.0);
  const PlannerConfig cfg = config(true);
  REQUIRE(run(req, cfg) == Status::kOk);
  CHECK(g_plan.maneuvers[0].n_arcs == 0);
  CHECK(g_plan.maneuvers[2].n_arcs == 0);
  double total = 0.0, prev_end = -1.0;
  for (const int m : {1, 3}) {
    const ManeuverSummary& man = g_plan.maneuvers[static_cast<std::size_t>(m)];
    REQUIRE(man.n_arcs >= 2);
    CHECK(man.n_arcs % 2 == 0);
    double dv = 0.0;
    for (int k = man.first_arc; k < man.first_arc + man.n_arcs; ++k) {
      const BurnArc& arc = g_plan.arcs[static_cast<std::size_t>(k)];
      CHECK(arc.maneuver == m);
      CHECK(arc.axis == ArcAxis::kOblique);
      CHECK(arc.t_start_s >= prev_end + cfg.min_arc_gap_s - 1e-6);
      prev_end = arc.t_start_s + arc.duration_s;
      CHECK(arc.duration_s * arc.accel_mps2 == doctest::Approx(arc.dv_rtn_mps.norm()));
      CHECK(arc.dv_rtn_mps(0) == 0.0);
      // Both components carry a real share of the arc: the phasing change (~0.33 m/s of an
      // 0.87 m/s arc on M2 with the default 7.5 deg arcs) and the plane change (~0.81 m/s).
      CHECK(std::fabs(arc.dv_rtn_mps(1)) > 0.25 * arc.dv_rtn_mps.norm());
      CHECK(std::fabs(arc.dv_rtn_mps(2)) > 0.25 * arc.dv_rtn_mps.norm());
      CHECK(std::fabs(std::remainder(arc.u_anchor_rad - man.phase_rad, kPi)) < 1e-9);
      dv += arc.dv_rtn_mps.norm();
    }
    for (int k = man.first_arc; k + 1 < man.first_arc + man.n_arcs; k += 2) {
      const Vec3& a = g_plan.arcs[static_cast<std::size_t>(k)].dv_rtn_mps;
      const Vec3& b = g_plan.arcs[static_cast<std::size_t>(k + 1)].dv_rtn_mps;
      // Equal T half an orbit apart (their e-vector changes cancel); N changes sign with the
      // node so that both turn i the same way.
      CHECK(b(1) == doctest::Approx(a(1)).epsilon(1e-3));
      CHECK(a(2) * b(2) < 0.0);
    }
    CHECK(man.dv_mps == doctest::Approx(dv));
    // The empty manoeuvre before it reports its host's span and waypoint, and no dv.
    const ManeuverSummary& empty = g_plan.maneuvers[static_cast<std::size_t>(m - 1)];
    CHECK(empty.dv_mps == 0.0);
    CHECK(empty.t_start_s == man.t_start_s);
    CHECK(empty.t_end_s == man.t_end_s);
    CHECK(empty.waypoint.a == man.waypoint.a);
    total += dv;
  }
  // After M2 (M1's waypoint is its host's) the spacecraft is on the transfer orbit.
  cubecorr_test::check_plan_end(req, cfg, prev_end, total);
}

TEST_CASE("oblique arcs: the plan's own model reaches the slot, e-vector as the separate plan") {
  REQUIRE(run(default_request(30.0), config(true)) == Status::kOk);
  const PlanResiduals obl = g_plan.residuals;
  CHECK(std::fabs(obl.raan_rad) < 1e-9);
  CHECK(std::fabs(obl.u_rad) < 1e-9);
  CHECK(std::fabs(obl.a_m) < 1e-3);
  CHECK(std::fabs(obl.i_rad) < 1e-12);
  // propagate_plan replays the arcs with the energy of their tangential components: M4's
  // waypoint again at its end.
  MeanElements end{};
  const ManeuverSummary& m4 = g_plan.maneuvers[3];
  REQUIRE(propagate_plan(g_plan, m4.t_end_s, &end) == Status::kOk);
  CHECK(end.a == doctest::Approx(m4.waypoint.a).epsilon(1e-12));
  CHECK(end.u == doctest::Approx(m4.waypoint.u).epsilon(1e-12));
  REQUIRE(run(default_request(30.0), config(false)) == Status::kOk);
  const double e_obl = std::hypot(obl.ex, obl.ey);
  const double e_sep = std::hypot(g_plan.residuals.ex, g_plan.residuals.ey);
  MESSAGE("e-vector residual: oblique " << e_obl << ", separate " << e_sep);
  // The pairs cancel their T e-vector changes as well as the separate plan's tangential pairs
  // do (the rest is the Kozai e-vector turning, which neither plan targets).
  CHECK(e_obl < 1.5 * e_sep);
}

TEST_CASE("oblique arcs: cheaper than separate arcs at every window, and the cheapest transfer") {
  const double days[4] = {7.0, 15.0, 30.0, 60.0};
  for (const double d : days) {
    REQUIRE(run(default_request(d), config(false)) == Status::kOk);
    const double sep = g_plan.total_dv_mps;
    REQUIRE(run(default_request(d), config(true)) == Status::kOk);
    const double obl = g_plan.total_dv_mps;
    MESSAGE(d << " d: oblique " << obl << " m/s, separate " << sep << " m/s, ratio "
              << obl / sep);
    CHECK(obl < sep);
    if (d == 30.0) {
      // ground/transfer_bound.py (session 10; docs/planner.md): the cheapest first-order
      // transfer on this request, a linear programme over 300 s impulse bins re-linearised
      // about its own path, costs 25.79 m/s. The planner's oblique four-burn family reaches it
      // to within 1 %; the separate-arc plan is 35 % above it.
      CHECK(obl == doctest::Approx(25.79).epsilon(0.01));
      CHECK(sep > 1.3 * 25.79);
    }
  }
}

TEST_CASE("oblique arcs: refused in impulsive mode") {
  // (No heap after init: test_planner.cpp's allocation test covers the oblique path.)
  PlannerConfig imp = config(true);
  imp.mode = ThrustMode::kImpulsive;
  CHECK(g_planner.init(imp) == Status::kPlanBadConfig);
  CHECK(g_planner.init(config(true)) == Status::kOk);
}

TEST_CASE("oblique arcs: a sweep of requests plans, and is cheaper on the same branch") {
  // The separate-arc sweep of test_planner.cpp (windows 5..90 days, RAAN gaps -1..1 deg, phase
  // gaps -170..170 deg) with oblique arcs: every request ends with ok or a planner status, and a
  // plan closes. Where both plan on the same revolution branch the oblique plan is cheaper. The
  // oblique pricing moves 28 of the 64 to another branch (cheaper for oblique arcs); there the
  // closed form's estimate, which ignores the burns' own time (docs/planner.md "Limits"), can
  // miss: for 5 days and 1 deg of RAAN (~130 m/s of burns over days) it picked k = 72 at
  // 136.96 m/s, where the separate plan's k = 71 costs 136.06 m/s (measured; 1 of the 28).
  int n_ok = 0, n_both = 0, n_total = 0, max_newton = 0, n_other_branch = 0;
  double worst_ratio = 0.0;
  static Plan separate;
  for (const double days : {5.0, 12.0, 30.0, 90.0}) {
    for (const double draan : {-1.0, 0.0, 0.4, 1.0}) {
      for (const double du : {-170.0, -20.0, 60.0, 170.0}) {
        PlanRequest r = default_request(days);
        r.target.raan = (30.0 + draan) * kPi / 180.0;
        r.target.u = std::fmod(du + 360.0, 360.0) * kPi / 180.0;
        REQUIRE(g_planner.init(config(false)) == Status::kOk);
        const Status s_sep = g_planner.plan(r, &separate);
        const Status s = run(r, config(true));
        ++n_total;
        CHECK((s == Status::kOk || s == Status::kPlanWindowTooShort ||
               s == Status::kPlanTooManyArcs || s == Status::kPlanNoTransferInclination ||
               s == Status::kPlanPerigeeTooLow));
        if (s != Status::kOk) continue;
        ++n_ok;
        CHECK(std::fabs(g_plan.residuals.raan_rad) < kPlanClosureTol);
        CHECK(std::fabs(g_plan.residuals.u_rad) < kPlanClosureTol);
        CHECK(std::isfinite(g_plan.total_dv_mps));
        max_newton = std::max(max_newton, g_plan.residuals.newton_iterations);
        if (s_sep == Status::kOk) {
          ++n_both;
          const double ratio = g_plan.total_dv_mps / separate.total_dv_mps;
          worst_ratio = std::max(worst_ratio, ratio);
          if (g_plan.transfer.k == separate.transfer.k) {
            CHECK(ratio < 1.0);
          } else {
            ++n_other_branch;
            CHECK(ratio < 1.01);
          }
        }
      }
    }
  }
  MESSAGE(n_ok << " of " << n_total << " planned (" << n_both << " by both, " << n_other_branch
               << " on another branch), at most " << max_newton
               << " Newton steps, oblique / separate at most " << worst_ratio);
  CHECK(n_ok >= n_total / 2);
  CHECK(n_both == n_total);  // measured: every request plans both ways (docs/planner.md)
  CHECK(max_newton <= 12);
}

TEST_CASE("oblique arcs: other inclinations and the paper's node sequence plan and close") {
  for (const double i_deg : {28.5, 51.6, 90.0, 120.0}) {
    PlanRequest r;
    r.initial = cubecorr_test::mean_elements(600.0, i_deg, 10.0, 0.0);
    r.target = cubecorr_test::mean_elements(603.0, i_deg + 0.01, 10.3, 45.0);
    r.window_s = 20.0 * kDay;
    REQUIRE(run(r, config(true)) == Status::kOk);
    CHECK(std::fabs(g_plan.residuals.raan_rad) < kPlanClosureTol);
    CHECK(std::fabs(g_plan.residuals.u_rad) < kPlanClosureTol);
    CHECK(std::fabs(g_plan.residuals.i_rad) < 1e-9);
  }
  PlannerConfig nodes = config(true);
  nodes.plane_change = PlaneChange::kNodes;
  REQUIRE(run(default_request(30.0), nodes) == Status::kOk);
  CHECK_FALSE(g_plan.transfer.hybrid);
  CHECK(g_plan.maneuvers[1].phase_rad == 0.0);
  CHECK(g_plan.arcs[0].axis == ArcAxis::kOblique);
  CHECK(std::fabs(g_plan.residuals.u_rad) < kPlanClosureTol);
}
