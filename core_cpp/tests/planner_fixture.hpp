// One planner and one plan in static storage (~40 kB, as on the flight computer), shared by the
// planner test files, and the init-then-plan step they all take.
#pragma once

#include <doctest/doctest.h>

#include <cmath>

#include "cubecorr/constants.hpp"
#include "cubecorr/planner.hpp"

namespace cubecorr_test {

inline cubecorr::Planner g_planner;
inline cubecorr::Plan g_plan;

inline cubecorr::Status run(const cubecorr::PlanRequest& req,
                            const cubecorr::PlannerConfig& cfg) {
  REQUIRE(g_planner.init(cfg) == cubecorr::Status::kOk);
  return g_planner.plan(req, &g_plan);
}

// The checks every solved plan of the default request passes, separate or oblique arcs: the
// last arc ends end_margin_s before tau, the total is the arcs' sum `total`, after M1 (for an
// oblique plan: its host M2) the transfer a, after M2 the transfer i, after M4 the target's i,
// and the final mass is the rocket equation over the total dv.
inline void check_plan_end(const cubecorr::PlanRequest& req, const cubecorr::PlannerConfig& cfg,
                           const double last_arc_end_s, const double total) {
  CHECK(last_arc_end_s <= req.window_s - cfg.end_margin_s);
  CHECK(g_plan.total_dv_mps == doctest::Approx(total));
  CHECK(g_plan.maneuvers[0].waypoint.a == doctest::Approx(g_plan.transfer.a_m).epsilon(1e-5));
  CHECK(g_plan.maneuvers[1].waypoint.i == doctest::Approx(g_plan.transfer.i_rad).epsilon(1e-12));
  CHECK(g_plan.maneuvers[3].waypoint.i ==
        doctest::Approx(g_plan.target_drift.i).epsilon(1e-12));
  CHECK(g_plan.final_mass_kg ==
        doctest::Approx(cfg.mass_kg * std::exp(-total / (cfg.isp_s * cubecorr::kG0)))
            .epsilon(1e-9));
}

}  // namespace cubecorr_test
