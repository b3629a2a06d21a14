// Element sets, conversions, Kepler's equation, validation and constants.
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <array>
#include <sstream>

#include "bind_common.hpp"
#include "cubecorr/constants.hpp"
#include "cubecorr/elements.hpp"
#include "cubecorr/kepler.hpp"

namespace py = pybind11;

namespace cubecorr::bind {

namespace {

// The six element fields, in the order of to_array()/from_array().
template <typename T>
std::array<double, 6> qns_fields(const T& q) {
  return {q.a, q.ex, q.ey, q.i, q.raan, q.u};
}

template <typename T>
T qns_from(const std::array<double, 6>& v) {
  return qns_from_array<T>(v.data());
}

template <typename T>
void bind_qns_like(py::module_& m, const char* name, const char* doc) {
  py::class_<T>(m, name, doc)
      .def(py::init([](double a, double ex, double ey, double i, double raan, double u) {
             return qns_from<T>({a, ex, ey, i, raan, u});
           }),
           py::arg("a"), py::arg("ex"), py::arg("ey"), py::arg("i"), py::arg("raan"),
           py::arg("u"))
      .def_readwrite("a", &T::a, "semi-major axis [m]")
      .def_readwrite("ex", &T::ex, "e cos(argp) [-]")
      .def_readwrite("ey", &T::ey, "e sin(argp) [-]")
      .def_readwrite("i", &T::i, "inclination [rad]")
      .def_readwrite("raan", &T::raan, "right ascension of the ascending node [rad]")
      .def_readwrite("u", &T::u, "argument of latitude [rad]")
      .def("to_array", &qns_fields<T>, "[a, ex, ey, i, raan, u] in SI units")
      .def_static("from_array", &qns_from<T>, py::arg("x"))
      .def("__repr__", [name](const T& q) {
        std::ostringstream os;
        os.precision(17);
        os << name << "(a=" << q.a << ", ex=" << q.ex << ", ey=" << q.ey << ", i=" << q.i
           << ", raan=" << q.raan << ", u=" << q.u << ")";
        return os.str();
      });
}

}  // namespace

void bind_status(py::module_& m) {
  py::register_exception<InputError>(m, "InputError", PyExc_ValueError);
  py::enum_<Status>(m, "Status", "Status codes of the flight core")
      .value("ok", Status::kOk)
      .value("non_finite", Status::kNonFinite)
      .value("bad_semi_major_axis", Status::kBadSemiMajorAxis)
      .value("bad_eccentricity", Status::kBadEccentricity)
      .value("bad_inclination", Status::kBadInclination)
      .value("perigee_below_surface", Status::kPerigeeBelowSurface)
      .value("equatorial", Status::kEquatorial)
      .value("kepler_no_convergence", Status::kKeplerNoConvergence)
      .value("bad_duration", Status::kBadDuration)
      .value("bad_tolerance", Status::kBadTolerance)
      .value("step_size_underflow", Status::kStepSizeUnderflow)
      .value("max_steps_exceeded", Status::kMaxStepsExceeded)
      .value("bad_radius", Status::kBadRadius)
      .value("mean_osc_no_convergence", Status::kMeanOscNoConvergence)
      .value("bad_force_model", Status::kBadForceModel)
      .value("plan_bad_config", Status::kPlanBadConfig)
      .value("plan_bad_window", Status::kPlanBadWindow)
      .value("plan_no_transfer_inclination", Status::kPlanNoTransferInclination)
      .value("plan_perigee_too_low", Status::kPlanPerigeeTooLow)
      .value("plan_window_too_short", Status::kPlanWindowTooShort)
      .value("plan_too_many_arcs", Status::kPlanTooManyArcs)
      .value("plan_no_convergence", Status::kPlanNoConvergence)
      .value("nn_blob_truncated", Status::kNnBlobTruncated)
      .value("nn_blob_bad_magic", Status::kNnBlobBadMagic)
      .value("nn_blob_bad_version", Status::kNnBlobBadVersion)
      .value("nn_blob_bad_crc", Status::kNnBlobBadCrc)
      .value("nn_blob_bad_kind", Status::kNnBlobBadKind)
      .value("nn_blob_bad_dims", Status::kNnBlobBadDims)
      .value("nn_blob_bad_size", Status::kNnBlobBadSize)
      .value("nn_blob_bad_value", Status::kNnBlobBadValue)
      .value("nn_not_loaded", Status::kNnNotLoaded)
      .value("nn_bad_shape", Status::kNnBadShape)
      .value("fsw_bad_config", Status::kFswBadConfig)
      .value("fsw_bad_argument", Status::kFswBadArgument)
      .value("fsw_not_started", Status::kFswNotStarted)
      .value("fsw_bad_time", Status::kFswBadTime)
      .value("fsw_gap_too_long", Status::kFswGapTooLong)
      .value("pkt_truncated", Status::kPktTruncated)
      .value("pkt_bad_header", Status::kPktBadHeader)
      .value("pkt_bad_length", Status::kPktBadLength)
      .value("pkt_bad_crc", Status::kPktBadCrc)
      .value("pkt_unknown_apid", Status::kPktUnknownApid)
      .value("pkt_bad_payload_length", Status::kPktBadPayloadLength)
      .value("pkt_buffer_too_small", Status::kPktBufferTooSmall)
      .value("tc_bad_value", Status::kTcBadValue)
      .value("tc_mode_refused", Status::kTcModeRefused)
      .value("tc_bad_segment", Status::kTcBadSegment)
      .value("plan_bad_angle", Status::kPlanBadAngle);
  m.def("status_message", &status_message, py::arg("status"));
}

void bind_constants(py::module_& m) {
  m.attr("MU_EARTH") = kMuEarth;
  m.attr("R_EARTH") = kREarth;
  m.attr("J2") = kJ2;
  m.attr("J3") = kJ3;
  m.attr("J4") = kJ4;
  m.attr("J5") = kJ5;
  m.attr("J6") = kJ6;
  m.attr("G0") = kG0;
  m.attr("OMEGA_EARTH") = kOmegaEarth;
}

void bind_elements(py::module_& m) {
  py::class_<CartesianState>(m, "CartesianState", "ECI position [m] and velocity [m/s]")
      .def(py::init([](const Vec3& r, const Vec3& v) { return CartesianState{r, v}; }),
           py::arg("r_eci"), py::arg("v_eci"))
      .def_readwrite("r_eci", &CartesianState::r_eci)
      .def_readwrite("v_eci", &CartesianState::v_eci);

  py::class_<ClassicalElements>(m, "ClassicalElements",
                                "Osculating classical elements with the true anomaly (SI, rad)")
      .def(py::init([](double a, double e, double i, double raan, double argp, double nu) {
             return ClassicalElements{a, e, i, raan, argp, nu};
           }),
           py::arg("a"), py::arg("e"), py::arg("i"), py::arg("raan"), py::arg("argp"),
           py::arg("nu"))
      .def_readwrite("a", &ClassicalElements::a, "semi-major axis [m]")
      .def_readwrite("e", &ClassicalElements::e, "eccentricity [-]")
      .def_readwrite("i", &ClassicalElements::i, "inclination [rad]")
      .def_readwrite("raan", &ClassicalElements::raan, "RAAN [rad]")
      .def_readwrite("argp", &ClassicalElements::argp, "argument of perigee [rad]")
      .def_readwrite("nu", &ClassicalElements::nu, "true anomaly [rad]")
      .def("to_array", [](const ClassicalElements& c) {
        return std::array<double, 6>{c.a, c.e, c.i, c.raan, c.argp, c.nu};
      })
      .def("__repr__", [](const ClassicalElements& c) {
        std::ostringstream os;
        os.precision(17);
        os << "ClassicalElements(a=" << c.a << ", e=" << c.e << ", i=" << c.i
           << ", raan=" << c.raan << ", argp=" << c.argp << ", nu=" << c.nu << ")";
        return os.str();
      });

  bind_qns_like<QnsElements>(
      m, "QnsElements", "Osculating quasi-nonsingular elements; u = argp + nu (true) [SI, rad]");
  bind_qns_like<MeanElements>(
      m, "MeanElements", "Mean quasi-nonsingular elements; u = argp + M (mean) [SI, rad]");

  m.def(
      "check_classical",
      [](const ClassicalElements& el, double r_min) { return check_classical(el, r_min); },
      py::arg("el"), py::arg("r_min") = kREarth);
  m.def(
      "classical_to_cartesian",
      [](const ClassicalElements& el, double mu) {
        CartesianState s;
        raise_if_error(classical_to_cartesian(el, mu, &s), "classical_to_cartesian");
        return s;
      },
      py::arg("el"), py::arg("mu") = kMuEarth);
  m.def(
      "cartesian_to_classical",
      [](const CartesianState& s, double mu) {
        ClassicalElements el;
        raise_if_error(cartesian_to_classical(s, mu, &el), "cartesian_to_classical");
        return el;
      },
      py::arg("state"), py::arg("mu") = kMuEarth);
  m.def("classical_to_qns", &classical_to_qns, py::arg("el"));
  m.def("qns_to_classical", &qns_to_classical, py::arg("q"));
  m.def(
      "qns_to_cartesian",
      [](const QnsElements& q, double mu) {
        CartesianState s;
        raise_if_error(qns_to_cartesian(q, mu, &s), "qns_to_cartesian");
        return s;
      },
      py::arg("q"), py::arg("mu") = kMuEarth);
  m.def(
      "cartesian_to_qns",
      [](const CartesianState& s, double mu) {
        QnsElements q;
        raise_if_error(cartesian_to_qns(s, mu, &q), "cartesian_to_qns");
        return q;
      },
      py::arg("state"), py::arg("mu") = kMuEarth);
  m.def(
      "solve_kepler",
      [](double mean_anomaly, double e) {
        double E = 0.0;
        raise_if_error(solve_kepler(mean_anomaly, e, &E), "solve_kepler");
        return E;
      },
      py::arg("mean_anomaly"), py::arg("e"));
  m.def("true_from_eccentric", &true_from_eccentric, py::arg("eccentric_anomaly"), py::arg("e"));
  m.def("eccentric_from_true", &eccentric_from_true, py::arg("true_anomaly"), py::arg("e"));
  m.def("mean_from_true", &mean_from_true, py::arg("true_anomaly"), py::arg("e"));
  m.def(
      "true_from_mean",
      [](double mean_anomaly, double e) {
        double nu = 0.0;
        raise_if_error(true_from_mean(mean_anomaly, e, &nu), "true_from_mean");
        return nu;
      },
      py::arg("mean_anomaly"), py::arg("e"));
  m.def("wrap_two_pi", &wrap_two_pi, py::arg("angle"));
  m.def("wrap_pi", &wrap_pi, py::arg("angle"));
}

}  // namespace cubecorr::bind
