// Learning layer (docs/learning.md): the tick's DecisionInput / Adjustment as Python objects,
// the feature builder (nn_features.hpp) and the learned corrector NnCorrector
// (nn_corrector.hpp). The Python trampoline for ground correctors is in py_corrector.hpp.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "bind_common.hpp"
#include "cubecorr/corrector.hpp"
#include "cubecorr/nn_corrector.hpp"
#include "cubecorr/nn_features.hpp"

namespace py = pybind11;

namespace cubecorr::bind {

void bind_learning(py::module_& m) {
  py::class_<Adjustment>(m, "Adjustment", "a corrector's answer at a decision (corrector.hpp)")
      .def(py::init<>())
      .def_readwrite("dv_correction_rtn_mps", &Adjustment::dv_correction_rtn_mps)
      .def_readwrite("timing_shift_s", &Adjustment::timing_shift_s)
      .def_readwrite("request_replan", &Adjustment::request_replan)
      .def_readwrite("coast_burn", &Adjustment::coast_burn)
      .def_readwrite("predicted_miss_m", &Adjustment::predicted_miss_m);

  py::class_<DecisionInput>(m, "DecisionInput",
                            "what the tick hands a corrector at a decision (corrector.hpp)")
      .def(py::init<>())
      .def_readwrite("t_ns", &DecisionInput::t_ns)
      .def_readwrite("t_plan_s", &DecisionInput::t_plan_s)
      .def_readwrite("time_to_window_end_s", &DecisionInput::time_to_window_end_s)
      .def_readwrite("before_arc", &DecisionInput::before_arc)
      .def_readwrite("replan_allowed", &DecisionInput::replan_allowed)
      .def_readwrite("trim", &DecisionInput::trim)
      .def_readwrite("trim_interval_s", &DecisionInput::trim_interval_s)
      .def_readwrite("trim_last_start_s", &DecisionInput::trim_last_start_s)
      .def_readwrite("arc_index", &DecisionInput::arc_index)
      .def_property(
          "plan",
          py::cpp_function([](const DecisionInput& in) -> const Plan* { return in.plan; },
                           py::return_value_policy::reference),
          py::cpp_function([](DecisionInput& in, const Plan* p) { in.plan = p; },
                           py::keep_alive<1, 2>()),
          "the plan being flown (a reference into the FlightSoftware)")
      .def_readwrite("estimate", &DecisionInput::estimate)
      .def_readwrite("planned", &DecisionInput::planned)
      .def_readwrite("bias_rad", &DecisionInput::bias_rad)
      .def_readwrite("bias_sigma_rad", &DecisionInput::bias_sigma_rad)
      .def_readwrite("mass_kg", &DecisionInput::mass_kg)
      .def_readwrite("last_cmd_dv_rtn_mps", &DecisionInput::last_cmd_dv_rtn_mps)
      .def_readwrite("have_target", &DecisionInput::have_target)
      .def_readwrite("target", &DecisionInput::target)
      .def_readwrite("have_last_achieved", &DecisionInput::have_last_achieved)
      .def_readwrite("last_achieved_dv_rtn_mps", &DecisionInput::last_achieved_dv_rtn_mps)
      .def_readwrite("next_waypoint", &DecisionInput::next_waypoint)
      .def_readwrite("next_arc_dv_rtn_mps", &DecisionInput::next_arc_dv_rtn_mps)
      .def_readwrite("time_to_next_burn_s", &DecisionInput::time_to_next_burn_s);

  m.attr("NN_FEATURES") = kNnFeatures;
  m.attr("NN_OUTPUTS") = kNnOutputs;
  {
    std::vector<std::string> names;
    for (int k = 0; k < kNnFeatures; ++k) names.emplace_back(nn_feature_name(k));
    m.attr("NN_FEATURE_NAMES") = py::tuple(py::cast(names));
  }
  m.def(
      "nn_features",
      [](const DecisionInput& in) {
        py::array_t<double> out(kNnFeatures);
        raise_if_error(nn_features(in, out.mutable_data()), "nn_features");
        return out;
      },
      py::arg("inp"), "the correction network's feature vector (nn_features.hpp)");

  py::class_<NnCorrectorConfig>(m, "NnCorrectorConfig", "learned corrector settings")
      .def(py::init<>())
      .def_readwrite("cap_fraction", &NnCorrectorConfig::cap_fraction)
      .def_readwrite("cap_abs_mps", &NnCorrectorConfig::cap_abs_mps)
      .def_readwrite("residual", &NnCorrectorConfig::residual)
      .def_readwrite("feedback", &NnCorrectorConfig::feedback);

  py::class_<NnCorrector, Corrector>(m, "NnCorrector",
                                     "lstm / gru: the flight blob's fixed-point network behind "
                                     "the corrector interface (nn_corrector.hpp)")
      .def(py::init([](const py::bytes& blob, const NnCorrectorConfig& cfg) {
             const std::string s = blob;
             auto c = std::make_unique<NnCorrector>();
             raise_if_error(c->init(reinterpret_cast<const std::uint8_t*>(s.data()), s.size(),
                                    cfg),
                            "NnCorrector");
             return c;
           }),
           py::arg("blob"), py::arg("config") = NnCorrectorConfig{})
      .def("reset", [](NnCorrector& c) { raise_if_error(c.reset(), "NnCorrector.reset"); })
      .def(
          "decide",
          [](NnCorrector& c, const DecisionInput& in) {
            Adjustment a;
            raise_if_error(c.decide(in, &a), "NnCorrector.decide");
            return a;
          },
          py::arg("inp"))
      .def_property_readonly("residual", &NnCorrector::residual)
      .def_property_readonly("config", &NnCorrector::config,
                             "the NnCorrectorConfig it was built with (a copy)")
      .def_property_readonly("steps", [](const NnCorrector& c) {
        return c.network().counters().steps;
      })
      .def_property_readonly("inputs_clamped", [](const NnCorrector& c) {
        return c.network().counters().inputs_clamped;
      });
}

}  // namespace cubecorr::bind
