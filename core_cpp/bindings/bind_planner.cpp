// J2-optimised manoeuvre planner (core_cpp/include/cubecorr/planner.hpp) and the direct baseline.
// A non-ok Status becomes flight._core.InputError; infeasible windows add the shortest feasible
// window to the message. plan_bench times N solves inside one call (native timing).
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "bind_common.hpp"
#include "cubecorr/planner.hpp"

namespace py = pybind11;

namespace cubecorr::bind {

namespace {

// InputError message for a failed plan: the status message, plus the shortest feasible window
// where the planner found one.
void raise_plan(const Status s, const Plan& plan) {
  if (ok(s)) return;
  std::string msg = std::string("plan: ") + status_message(s);
  if (std::isfinite(plan.shortest_window_s)) {
    char buf[160];
    std::snprintf(buf, sizeof buf, "; shortest feasible window %.0f s (%.3f days)",
                  plan.shortest_window_s, plan.shortest_window_s / 86400.0);
    msg += buf;
  }
  throw InputError(msg);
}

std::vector<BurnArc> arcs_of(const Plan& p) {
  return std::vector<BurnArc>(p.arcs.begin(), p.arcs.begin() + p.n_arcs);
}

}  // namespace

void bind_planner(py::module_& m) {
  m.attr("PLAN_MANEUVERS") = kPlanManeuvers;
  m.attr("PLAN_MAX_ARCS_PER_MANEUVER") = kPlanMaxArcsPerManeuver;
  m.attr("PLAN_MAX_ARCS") = kPlanMaxArcs;
  m.attr("PLAN_MAX_NEWTON_ITER") = kPlanMaxNewtonIter;
  m.attr("PLAN_MAX_PASSES") = kPlanMaxPasses;
  m.attr("PLAN_CLOSURE_TOL") = kPlanClosureTol;

  py::enum_<ThrustMode>(m, "ThrustMode", "Finite arcs at thrust/mass, or impulsive dv")
      .value("finite", ThrustMode::kFinite)
      .value("impulsive", ThrustMode::kImpulsive);
  py::enum_<ArcAxis>(m, "ArcAxis", "Thrust axis of an arc in the RTN frame")
      .value("transverse", ArcAxis::kTransverse)
      .value("normal", ArcAxis::kNormal)
      .value("oblique", ArcAxis::kOblique);
  py::enum_<PlaneChange>(m, "PlaneChange",
                         "Where M2/M4 may go: cheapest of pure and hybrid, or the nodes only")
      .value("cheapest", PlaneChange::kCheapest)
      .value("nodes", PlaneChange::kNodes);

  py::class_<PlannerConfig>(m, "PlannerConfig", "Planner configuration (SI)")
      .def(py::init<>())
      .def_readwrite("mass_kg", &PlannerConfig::mass_kg)
      .def_readwrite("thrust_n", &PlannerConfig::thrust_n)
      .def_readwrite("isp_s", &PlannerConfig::isp_s)
      .def_readwrite("mode", &PlannerConfig::mode)
      .def_readwrite("min_perigee_altitude_m", &PlannerConfig::min_perigee_altitude_m)
      .def_readwrite("max_arc_half_angle_rad", &PlannerConfig::max_arc_half_angle_rad)
      .def_readwrite("arc_half_angle_rad", &PlannerConfig::arc_half_angle_rad)
      .def_readwrite("start_delay_s", &PlannerConfig::start_delay_s)
      .def_readwrite("end_margin_s", &PlannerConfig::end_margin_s)
      .def_readwrite("min_arc_gap_s", &PlannerConfig::min_arc_gap_s)
      .def_readwrite("energy_degree", &PlannerConfig::energy_degree)
      .def_readwrite("plane_change", &PlannerConfig::plane_change)
      .def_readwrite("oblique_arcs", &PlannerConfig::oblique_arcs);

  py::class_<PlanRequest>(m, "PlanRequest", "Initial and target mean elements, window [s]")
      .def(py::init([](const MeanElements& initial, const MeanElements& target, double window_s) {
             return PlanRequest{initial, target, window_s};
           }),
           py::arg("initial"), py::arg("target"), py::arg("window_s"))
      .def_readwrite("initial", &PlanRequest::initial)
      .def_readwrite("target", &PlanRequest::target)
      .def_readwrite("window_s", &PlanRequest::window_s)
      .def_readwrite("hybrid_phase_hint_rad", &PlanRequest::hybrid_phase_hint_rad);

  py::class_<BurnArc>(m, "BurnArc", "One thrust arc (finite) or impulse")
      .def_readonly("maneuver", &BurnArc::maneuver, "0..3 = M1..M4")
      .def_readonly("axis", &BurnArc::axis)
      .def_readonly("t_start_s", &BurnArc::t_start_s)
      .def_readonly("duration_s", &BurnArc::duration_s)
      .def_readonly("t_center_s", &BurnArc::t_center_s)
      .def_readonly("u_anchor_rad", &BurnArc::u_anchor_rad)
      .def_readonly("dv_rtn_mps", &BurnArc::dv_rtn_mps)
      .def_readonly("accel_mps2", &BurnArc::accel_mps2)
      .def_readonly("mass_kg", &BurnArc::mass_kg)
      .def_readonly("waypoint", &BurnArc::waypoint);

  py::class_<ManeuverSummary>(m, "ManeuverSummary", "One of the four manoeuvres")
      .def_readonly("first_arc", &ManeuverSummary::first_arc)
      .def_readonly("n_arcs", &ManeuverSummary::n_arcs)
      .def_readonly("t_start_s", &ManeuverSummary::t_start_s)
      .def_readonly("t_end_s", &ManeuverSummary::t_end_s)
      .def_readonly("burn_time_s", &ManeuverSummary::burn_time_s)
      .def_readonly("dv_mps", &ManeuverSummary::dv_mps)
      .def_readonly("waypoint", &ManeuverSummary::waypoint)
      .def_readonly("phase_rad", &ManeuverSummary::phase_rad)
      .def_readonly("raan_jump_rad", &ManeuverSummary::raan_jump_rad);

  py::class_<TransferOrbit>(m, "TransferOrbit", "The coast orbit of the J2 plan")
      .def_readonly("a_m", &TransferOrbit::a_m)
      .def_readonly("i_rad", &TransferOrbit::i_rad)
      .def_readonly("k", &TransferOrbit::k)
      .def_readonly("raan_rate_radps", &TransferOrbit::raan_rate_radps)
      .def_readonly("u_rate_radps", &TransferOrbit::u_rate_radps)
      .def_readonly("guess_a_m", &TransferOrbit::guess_a_m)
      .def_readonly("guess_i_rad", &TransferOrbit::guess_i_rad)
      .def_readonly("hybrid", &TransferOrbit::hybrid)
      .def_readonly("split_raan_rad", &TransferOrbit::split_raan_rad)
      .def_readonly("pure_estimate_mps", &TransferOrbit::pure_estimate_mps)
      .def_readonly("hybrid_estimate_mps", &TransferOrbit::hybrid_estimate_mps);

  py::class_<PlanResiduals>(m, "PlanResiduals", "Model residuals at tau (spacecraft - target)")
      .def_readonly("raan_rad", &PlanResiduals::raan_rad)
      .def_readonly("u_rad", &PlanResiduals::u_rad)
      .def_readonly("a_m", &PlanResiduals::a_m)
      .def_readonly("i_rad", &PlanResiduals::i_rad)
      .def_readonly("ex", &PlanResiduals::ex)
      .def_readonly("ey", &PlanResiduals::ey)
      .def_readonly("newton_iterations", &PlanResiduals::newton_iterations)
      .def_readonly("passes", &PlanResiduals::passes);

  py::class_<BaselinePlan>(m, "BaselinePlan", "Direct (no-J2) baseline")
      .def(py::init<>())
      .def_readonly("plane_angle_rad", &BaselinePlan::plane_angle_rad)
      .def_readonly("u_burn_rad", &BaselinePlan::u_burn_rad)
      .def_readonly("plane_change_dv_mps", &BaselinePlan::plane_change_dv_mps)
      .def_readonly("phasing_a_m", &BaselinePlan::phasing_a_m)
      .def_readonly("k", &BaselinePlan::k)
      .def_readonly("phasing_dv_mps", &BaselinePlan::phasing_dv_mps)
      .def_readonly("total_dv_mps", &BaselinePlan::total_dv_mps);

  py::class_<Plan>(m, "Plan", "A J2-optimised four-burn plan")
      .def(py::init<>())
      .def_readonly("mode", &Plan::mode)
      .def_readonly("window_s", &Plan::window_s)
      .def_readonly("transfer", &Plan::transfer)
      .def_property_readonly("arcs", &arcs_of)
      .def_readonly("n_arcs", &Plan::n_arcs)
      .def_property_readonly("maneuvers",
                             [](const Plan& p) {
                               return std::vector<ManeuverSummary>(p.maneuvers.begin(),
                                                                   p.maneuvers.end());
                             })
      .def_readonly("total_dv_mps", &Plan::total_dv_mps)
      .def_readonly("final_mass_kg", &Plan::final_mass_kg)
      .def_readonly("residuals", &Plan::residuals)
      .def_readonly("baseline", &Plan::baseline)
      .def_readonly("initial_drift", &Plan::initial_drift)
      .def_readonly("target_drift", &Plan::target_drift)
      .def_readonly("initial_energy_jpkg", &Plan::initial_energy_jpkg)
      .def_readonly("target_energy_jpkg", &Plan::target_energy_jpkg)
      .def_readonly("shortest_window_s", &Plan::shortest_window_s)
      .def_readonly("arc_half_angle_rad", &Plan::arc_half_angle_rad);

  py::class_<Planner>(m, "Planner", "The flight planner: init(config) once, then plan(request)")
      .def(py::init([](const PlannerConfig& cfg) {
             auto p = std::make_unique<Planner>();
             raise_if_error(p->init(cfg), "Planner");
             return p;
           }),
           py::arg("config"))
      .def_property_readonly("config", &Planner::config)
      .def(
          "plan",
          [](Planner& p, const PlanRequest& req) {
            auto plan = std::make_unique<Plan>();
            raise_plan(p.plan(req, plan.get()), *plan);
            return plan;
          },
          py::arg("request"), "Plan; raises InputError on bad or infeasible input")
      .def(
          "try_plan",
          [](Planner& p, const PlanRequest& req) {
            auto plan = std::make_unique<Plan>();
            const Status s = p.plan(req, plan.get());
            return py::make_tuple(s, std::move(plan));
          },
          py::arg("request"), "(Status, Plan) without raising");

  m.def(
      "plan_energy",
      [](const MeanElements& mean, int degree) {
        double e = 0.0;
        raise_if_error(plan_energy(mean, degree, &e), "plan_energy");
        return e;
      },
      py::arg("mean"), py::arg("degree") = 6,
      "Exact specific energy [J/kg] of the osculating state of mean elements (zonals to degree)");
  m.def(
      "drift_a_from_energy",
      [](double energy, double e, double i) {
        double a = 0.0;
        raise_if_error(drift_a_from_energy(energy, e, i, &a), "drift_a_from_energy");
        return a;
      },
      py::arg("energy_jpkg"), py::arg("e"), py::arg("i"));
  m.def("energy_from_drift_a", &energy_from_drift_a, py::arg("a_m"), py::arg("e"), py::arg("i"));
  m.def(
      "plan_drift_elements",
      [](const MeanElements& mean, int degree) {
        MeanElements d;
        double e = 0.0;
        raise_if_error(plan_drift_elements(mean, degree, &d, &e), "plan_drift_elements");
        return py::make_tuple(d, e);
      },
      py::arg("mean"), py::arg("degree") = 6,
      "(drift-consistent mean elements, energy [J/kg])");
  m.def(
      "plan_direct_baseline",
      [](const PlanRequest& req, const PlannerConfig& cfg) {
        BaselinePlan b;
        raise_if_error(plan_direct_baseline(req, cfg, &b), "plan_direct_baseline");
        return b;
      },
      py::arg("request"), py::arg("config"));
  m.def(
      "propagate_plan",
      [](const Plan& plan, double t_s) {
        MeanElements out;
        raise_if_error(propagate_plan(plan, t_s, &out), "propagate_plan");
        return out;
      },
      py::arg("plan"), py::arg("t_s"),
      "The plan's own secular model (Kozai coast + arc jumps) at t_s (drift-consistent mean)");
  m.def(
      "plan_bench",
      [](const PlanRequest& req, const PlannerConfig& cfg, int n) {
        if (n < 1) throw InputError("plan_bench: n must be >= 1");
        auto p = std::make_unique<Planner>();
        raise_if_error(p->init(cfg), "plan_bench");
        auto plan = std::make_unique<Plan>();
        Status s = Status::kOk;
        double best = 1e300, total = 0.0;
        {
          py::gil_scoped_release release;
          for (int k = 0; k < n && ok(s); ++k) {
            const auto t0 = std::chrono::steady_clock::now();
            s = p->plan(req, plan.get());
            const auto t1 = std::chrono::steady_clock::now();
            const double dt = std::chrono::duration<double>(t1 - t0).count();
            best = dt < best ? dt : best;
            total += dt;
          }
        }
        raise_plan(s, *plan);
        return py::make_tuple(best, total / n);
      },
      py::arg("request"), py::arg("config"), py::arg("n") = 1000,
      "Native timing: (best, mean) seconds per solve over n solves inside one call");
}

}  // namespace cubecorr::bind
