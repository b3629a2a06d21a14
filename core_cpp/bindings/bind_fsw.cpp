// Flight-software tick (core_cpp/include/cubecorr/fsw_tick.hpp) and the correctors
// (corrector.hpp). Calling errors raise InputError; sensor problems are counted, as onboard.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "bind_common.hpp"
#include "py_corrector.hpp"
#include "cubecorr/corrector.hpp"
#include "cubecorr/fsw_tick.hpp"
#include "cubecorr/secular_rates.hpp"

namespace py = pybind11;

namespace cubecorr::bind {

namespace {

using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;
using TimeArray = py::array_t<std::int64_t, py::array::c_style | py::array::forcecast>;

}  // namespace

void bind_fsw(py::module_& m) {
  py::class_<FeedbackConfig>(m, "FeedbackConfig", "feedback corrector settings (corrector.hpp)")
      .def(py::init<>())
      .def_readwrite("replan_threshold_m", &FeedbackConfig::replan_threshold_m)
      .def_readwrite("damping_fraction", &FeedbackConfig::damping_fraction)
      .def_readwrite("cap_fraction", &FeedbackConfig::cap_fraction)
      .def_readwrite("cap_abs_mps", &FeedbackConfig::cap_abs_mps)
      .def_readwrite("deadband_m", &FeedbackConfig::deadband_m)
      .def_readwrite("trim_damping", &FeedbackConfig::trim_damping)
      .def_readwrite("trim_max_dv_mps", &FeedbackConfig::trim_max_dv_mps)
      .def_readwrite("trim_horizon_s", &FeedbackConfig::trim_horizon_s)
      .def_readwrite("trim_weight_time_s", &FeedbackConfig::trim_weight_time_s)
      .def_readwrite("retarget_raan", &FeedbackConfig::retarget_raan)
      .def_readwrite("retarget_e", &FeedbackConfig::retarget_e)
      .def_readwrite("coast_phase_keeping", &FeedbackConfig::coast_phase_keeping)
      .def_readwrite("coast_keep_min_time_s", &FeedbackConfig::coast_keep_min_time_s)
      .def_readwrite("coast_keep_min_dv_mps", &FeedbackConfig::coast_keep_min_dv_mps)
      .def_readwrite("spread_corrections", &FeedbackConfig::spread_corrections);

  py::class_<Corrector, PyCorrector>(m, "Corrector",
                                     "Low-level corrector interface (decide at each epoch); "
                                     "subclass it in Python with __init__(name) and decide(inp)")
      .def(py::init<std::string>(), py::arg("name"))
      .def_property_readonly("name", &Corrector::name)
      .def_property_readonly("python_error",
                             [](const Corrector& c) {
                               const auto* p = dynamic_cast<const PyCorrector*>(&c);
                               return p ? p->error() : std::string();
                             })
      .def("clear_python_error", [](Corrector& c) {
        if (auto* p = dynamic_cast<PyCorrector*>(&c)) p->clear_error();
      });
  py::class_<OpenLoopCorrector, Corrector>(m, "OpenLoopCorrector", "the plan as is")
      .def(py::init<>());
  py::class_<FeedbackCorrector, Corrector>(m, "FeedbackCorrector",
                                           "linearised-GVE re-targeting plus re-planning")
      .def(py::init([](const FeedbackConfig& c) {
             auto f = std::make_unique<FeedbackCorrector>();
             raise_if_error(f->init(c), "FeedbackCorrector");
             return f;
           }),
           py::arg("config") = FeedbackConfig{})
      // For the ground's composite correctors (the oracle's trims, lstm-float's residual form,
      // the dataset's labeller): feedback's answer to one decision.
      .def(
          "decide",
          [](FeedbackCorrector& c, const DecisionInput& in) {
            Adjustment a;
            raise_if_error(c.decide(in, &a), "FeedbackCorrector.decide");
            return a;
          },
          py::arg("inp"))
      .def_property_readonly("config", &FeedbackCorrector::config);

  m.def(
      "predicted_end_error_m",
      [](const MeanElements& est, const MeanElements& planned, double t_rem) {
        double miss = 0.0;
        raise_if_error(predicted_end_error_m(est, planned, t_rem, &miss),
                       "predicted_end_error_m");
        return miss;
      },
      py::arg("estimate"), py::arg("planned"), py::arg("time_remaining_s"),
      "feedback's end-of-window position error proxy [m] (corrector.hpp)");

  m.def(
      "predicted_end_error_differential_m",
      [](const MeanElements& est, const MeanElements& planned, const Plan& plan, double t_plan_s,
         const MeanElements& target, double t_rem) {
        double miss = 0.0;
        raise_if_error(predicted_end_error_differential_m(est, planned, plan, t_plan_s, target,
                                                          t_rem, &miss),
                       "predicted_end_error_differential_m");
        return miss;
      },
      py::arg("estimate"), py::arg("planned"), py::arg("plan"), py::arg("t_plan_s"),
      py::arg("target"), py::arg("time_remaining_s"),
      "feedback's differential end-of-window error proxy [m] (corrector.hpp)");
  m.def(
      "secular_propagate_second_order",
      [](const MeanElements& x, double dt_s) {
        MeanElements out;
        raise_if_error(secular_propagate_second_order(x, dt_s, &out),
                       "secular_propagate_second_order");
        return out;
      },
      py::arg("mean"), py::arg("dt_s"), "mean elements carried with the second-order rates");
  py::class_<SecularRates>(m, "SecularRates", "Second-order secular rates [rad/s]")
      .def_readonly("mean_motion", &SecularRates::mean_motion)
      .def_readonly("raan_dot", &SecularRates::raan_dot)
      .def_readonly("argp_dot", &SecularRates::argp_dot)
      .def_readonly("u_dot", &SecularRates::u_dot);
  m.def(
      "secular_rates_second_order",
      [](double a, double e, double i, bool j2_squared, bool j4, bool j6, bool a_is_drift) {
        SecularRates r;
        SecularTerms t;
        t.j2_squared = j2_squared;
        t.j4 = j4;
        t.j6 = j6;
        t.a_is_drift = a_is_drift;
        raise_if_error(secular_rates_second_order(a, e, i, &r, t), "secular_rates_second_order");
        return r;
      },
      py::arg("a"), py::arg("e"), py::arg("i"), py::arg("j2_squared") = true,
      py::arg("j4") = true, py::arg("j6") = true,
      py::arg("a_is_drift") = true, "Brouwer secular rates with J2^2 and J4 (secular_rates.hpp)");

  py::class_<ExternalRates>(m, "ExternalRates",
                            "direct secular rates beyond the zonal model (external_drift.hpp)")
      .def(py::init<>())
      .def_readwrite("a_dot_mps", &ExternalRates::a_dot_mps)
      .def_readwrite("i_dot_rad_s", &ExternalRates::i_dot_rad_s)
      .def_readwrite("raan_dot_rad_s", &ExternalRates::raan_dot_rad_s)
      .def_readwrite("u_dot_rad_s", &ExternalRates::u_dot_rad_s);

  py::class_<FswConfig>(m, "FswConfig", "flight-software tick configuration (fsw_tick.hpp)")
      .def(py::init<>())
      .def_readwrite("ekf", &FswConfig::ekf)
      .def_readwrite("planner", &FswConfig::planner)
      .def_readwrite("decision_lead_s", &FswConfig::decision_lead_s)
      .def_readwrite("max_timing_shift_s", &FswConfig::max_timing_shift_s)
      .def_readwrite("coast_decision_interval_s", &FswConfig::coast_decision_interval_s)
      .def_readwrite("min_replan_window_s", &FswConfig::min_replan_window_s)
      .def_readwrite("min_replan_interval_s", &FswConfig::min_replan_interval_s)
      .def_readwrite("compensate_bias", &FswConfig::compensate_bias)
      .def_readwrite("second_order_reference", &FswConfig::second_order_reference)
      .def_readwrite("impulse_pointing_var_rad2", &FswConfig::impulse_pointing_var_rad2)
      .def_readwrite("arc_execution_sigma_rad", &FswConfig::arc_execution_sigma_rad)
      .def_readwrite("gate_reset_count", &FswConfig::gate_reset_count)
      .def_readwrite("averaging_interval_s", &FswConfig::averaging_interval_s)
      .def_readwrite("phase_fit_min_span_s", &FswConfig::phase_fit_min_span_s)
      .def_readwrite("trim_reserve_s", &FswConfig::trim_reserve_s)
      .def_readwrite("trim_interval_s", &FswConfig::trim_interval_s)
      .def_readwrite("trim_end_margin_s", &FswConfig::trim_end_margin_s)
      .def_readwrite("trim_min_dv_mps", &FswConfig::trim_min_dv_mps)
      .def_readwrite("have_target_e_center", &FswConfig::have_target_e_center)
      .def_readwrite("target_e_center_ex", &FswConfig::target_e_center_ex)
      .def_readwrite("target_e_center_ey", &FswConfig::target_e_center_ey)
      .def_readwrite("dry_mass_kg", &FswConfig::dry_mass_kg)
      .def_readwrite("have_external_drift", &FswConfig::have_external_drift)
      .def_readwrite("external_rates", &FswConfig::external_rates);

  py::class_<ThrustCommand>(m, "ThrustCommand", "one thrust command of the tick")
      .def(py::init<>())
      .def_readonly("fire", &ThrustCommand::fire)
      .def_readonly("impulsive", &ThrustCommand::impulsive)
      .def_readonly("arc_index", &ThrustCommand::arc_index)
      .def_readonly("maneuver", &ThrustCommand::maneuver)
      .def_readonly("t_start_ns", &ThrustCommand::t_start_ns)
      .def_readonly("duration_s", &ThrustCommand::duration_s)
      .def_readonly("thrust_n", &ThrustCommand::thrust_n)
      .def_readonly("dir_rtn", &ThrustCommand::dir_rtn)
      .def_readonly("dv_rtn_mps", &ThrustCommand::dv_rtn_mps)
      .def_readonly("dv_correction_rtn_mps", &ThrustCommand::dv_correction_rtn_mps);

  py::class_<InitialPlanSummary>(m, "InitialPlanSummary",
                                 "what FlightSoftware keeps of start()'s plan")
      .def_readonly("total_dv_mps", &InitialPlanSummary::total_dv_mps)
      .def_readonly("window_s", &InitialPlanSummary::window_s)
      .def_readonly("n_arcs", &InitialPlanSummary::n_arcs)
      .def_readonly("target_drift", &InitialPlanSummary::target_drift);

  py::class_<FswCounters>(m, "FswCounters", "flight-software telemetry counters")
      .def_readonly("ticks", &FswCounters::ticks)
      .def_readonly("ticks_rejected", &FswCounters::ticks_rejected)
      .def_readonly("fixes_offered", &FswCounters::fixes_offered)
      .def_readonly("fixes_accepted", &FswCounters::fixes_accepted)
      .def_readonly("fixes_rejected", &FswCounters::fixes_rejected)
      .def_readonly("decisions", &FswCounters::decisions)
      .def_readonly("coast_decisions", &FswCounters::coast_decisions)
      .def_readonly("corrector_failures", &FswCounters::corrector_failures)
      .def_readonly("estimate_failures", &FswCounters::estimate_failures)
      .def_readonly("commands", &FswCounters::commands)
      .def_readonly("replans", &FswCounters::replans)
      .def_readonly("replan_failures", &FswCounters::replan_failures)
      .def_readonly("ekf_reseeds", &FswCounters::ekf_reseeds)
      .def_readonly("dv_commanded_mps", &FswCounters::dv_commanded_mps)
      .def_readonly("dv_corrections_mps", &FswCounters::dv_corrections_mps)
      .def_readonly("last_predicted_miss_m", &FswCounters::last_predicted_miss_m)
      .def_readonly("trim_decisions", &FswCounters::trim_decisions)
      .def_readonly("trims", &FswCounters::trims)
      .def_readonly("dv_trims_mps", &FswCounters::dv_trims_mps)
      .def_readonly("burns_clipped", &FswCounters::burns_clipped)
      .def_readonly("burns_refused", &FswCounters::burns_refused)
      .def_readonly("ekf_reset_failures", &FswCounters::ekf_reset_failures)
      .def_readonly("catchup_slices", &FswCounters::catchup_slices)
      .def_readonly("fixes_dropped", &FswCounters::fixes_dropped)
      .def("as_dict", [](const FswCounters& c) {
        py::dict d;
        d["ticks"] = c.ticks;
        d["ticks_rejected"] = c.ticks_rejected;
        d["fixes_offered"] = c.fixes_offered;
        d["fixes_accepted"] = c.fixes_accepted;
        d["fixes_rejected"] = c.fixes_rejected;
        d["decisions"] = c.decisions;
        d["coast_decisions"] = c.coast_decisions;
        d["corrector_failures"] = c.corrector_failures;
        d["estimate_failures"] = c.estimate_failures;
        d["commands"] = c.commands;
        d["replans"] = c.replans;
        d["replan_failures"] = c.replan_failures;
        d["ekf_reseeds"] = c.ekf_reseeds;
        d["dv_commanded_mps"] = c.dv_commanded_mps;
        d["dv_corrections_mps"] = c.dv_corrections_mps;
        d["last_predicted_miss_m"] = c.last_predicted_miss_m;
        d["trim_decisions"] = c.trim_decisions;
        d["trims"] = c.trims;
        d["dv_trims_mps"] = c.dv_trims_mps;
        d["burns_clipped"] = c.burns_clipped;
        d["burns_refused"] = c.burns_refused;
        d["ekf_reset_failures"] = c.ekf_reset_failures;
        d["catchup_slices"] = c.catchup_slices;
        d["fixes_dropped"] = c.fixes_dropped;
        return d;
      });

  py::class_<FlightSoftware>(m, "FlightSoftware",
                             "The flight-software tick: FlightSoftware(config, corrector), "
                             "start(request, x0, P0, t0_ns), then tick(t_ns, fix) at every fix "
                             "and at next_event_ns")
      .def(py::init([](const FswConfig& cfg, Corrector& c) {
             auto f = std::make_unique<FlightSoftware>();
             raise_if_error(f->init(cfg, &c), "FlightSoftware");
             return f;
           }),
           py::arg("config"), py::arg("corrector"), py::keep_alive<1, 3>())
      .def(
          "start",
          [](FlightSoftware& f, const PlanRequest& req, const EkfVec& x0, const EkfMat& p0,
             std::int64_t t0_ns) { raise_if_error(f.start(req, x0, p0, t0_ns),
                                                  "FlightSoftware.start"); },
          py::arg("request"), py::arg("x0"), py::arg("P0"), py::arg("t0_ns") = 0)
      .def(
          "tick",
          [](FlightSoftware& f, std::int64_t t_ns, std::optional<Vec3> r,
             std::optional<Vec3> v) {
            ThrustCommand cmd;
            Status s = Status::kOk;
            if (r.has_value() != v.has_value()) {
              throw InputError("FlightSoftware.tick: give both r_eci and v_eci or neither");
            }
            if (r.has_value()) {
              const GnssMeasurement fix{t_ns, *r, *v};
              s = tick_complete(f, t_ns, &fix, &cmd);
            } else {
              s = tick_complete(f, t_ns, nullptr, &cmd);
            }
            raise_if_error(s, "FlightSoftware.tick");
            return cmd;
          },
          py::arg("t_ns"), py::arg("r_eci") = py::none(), py::arg("v_eci") = py::none(),
          "one complete tick with an optional GNSS fix (its catch-up slices back to back, "
          "tick_complete); returns the ThrustCommand (fire may be False)")
      .def(
          "tick_slice",
          [](FlightSoftware& f, std::int64_t t_ns, std::optional<Vec3> r,
             std::optional<Vec3> v) {
            ThrustCommand cmd;
            Status s = Status::kOk;
            if (r.has_value() != v.has_value()) {
              throw InputError("FlightSoftware.tick_slice: give both r_eci and v_eci or neither");
            }
            if (r.has_value()) {
              const GnssMeasurement fix{t_ns, *r, *v};
              s = f.tick(t_ns, &fix, &cmd);
            } else {
              s = f.tick(t_ns, nullptr, &cmd);
            }
            raise_if_error(s, "FlightSoftware.tick_slice");
            return cmd;
          },
          py::arg("t_ns"), py::arg("r_eci") = py::none(), py::arg("v_eci") = py::none(),
          "one bounded call of the C++ tick (at most kFswSliceSteps EKF substeps); see "
          "catching_up")
      .def_property_readonly("catching_up", &FlightSoftware::catching_up,
                             "the last tick_slice ended before its time: call it again")
      .def(
          "run_fixes",
          [](FlightSoftware& f, const TimeArray& t, const Array& z) {
            if (t.ndim() != 1 || z.ndim() != 2 || z.shape(1) != 6 || z.shape(0) != t.shape(0)) {
              throw InputError("FlightSoftware.run_fixes: t_ns must be (N,) int64 and "
                               "fixes (N, 6) [r, v]");
            }
            const auto tt = t.unchecked<1>();
            const auto zz = z.unchecked<2>();
            py::ssize_t k = 0;
            Status s = Status::kOk;
            {
              py::gil_scoped_release release;
              for (; k < t.shape(0); ++k) {
                if (tt(k) >= f.next_event_ns()) break;  // the caller serves the event first
                const GnssMeasurement fix{tt(k), Vec3(zz(k, 0), zz(k, 1), zz(k, 2)),
                                          Vec3(zz(k, 3), zz(k, 4), zz(k, 5))};
                ThrustCommand cmd;
                s = tick_complete(f, tt(k), &fix, &cmd);
                if (!ok(s)) break;
              }
            }
            raise_if_error(s, "FlightSoftware.run_fixes");
            return k;
          },
          py::arg("t_ns"), py::arg("fixes"),
          "tick every fix before next_event_ns (no command can fire there); returns the count")
      .def("next_event_ns", &FlightSoftware::next_event_ns)
      .def_property_readonly("ekf", &FlightSoftware::ekf, py::return_value_policy::reference_internal)
      .def_property_readonly("plan", &FlightSoftware::plan,
                             py::return_value_policy::reference_internal)
      .def_property_readonly("initial_plan", &FlightSoftware::initial_plan,
                             py::return_value_policy::reference_internal)
      .def_property_readonly("plan_offset_ns", &FlightSoftware::plan_offset_ns)
      .def_property_readonly("window_end_ns", &FlightSoftware::window_end_ns)
      .def_property_readonly("next_arc", &FlightSoftware::next_arc)
      .def_property_readonly("mass_kg", &FlightSoftware::mass_kg)
      .def_property_readonly("counters", &FlightSoftware::counters)
      .def("estimate_drift",
           [](const FlightSoftware& f) {
             MeanElements me;
             raise_if_error(f.estimate_drift(&me), "FlightSoftware.estimate_drift");
             return me;
           })
      .def(
          "target_drift_at",
          [](const FlightSoftware& f, std::int64_t t_ns) {
            MeanElements me;
            raise_if_error(f.target_drift_at(t_ns, &me), "FlightSoftware.target_drift_at");
            return me;
          },
          py::arg("t_ns"));
}

}  // namespace cubecorr::bind
