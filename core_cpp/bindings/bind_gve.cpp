// Gauss variational equations, the paper's state-space form and the secular J2 rates.
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>

#include "bind_common.hpp"
#include "cubecorr/gve.hpp"
#include "cubecorr/j2_secular.hpp"

namespace py = pybind11;

namespace cubecorr::bind {

void bind_gve(py::module_& m) {
  m.def(
      "gve_control_matrix",
      [](const QnsElements& x, double mu) {
        Mat63 B;
        raise_if_error(gve_control_matrix(x, &B, mu), "gve_control_matrix");
        return B;
      },
      py::arg("x"), py::arg("mu") = kMuEarth,
      "B(x), 6x3: d[a, ex, ey, i, raan, u]/dt per unit RTN acceleration [m/s^2]");
  m.def(
      "gve_derivative",
      [](const QnsElements& x, const Vec3& f_rtn, double mu) {
        Vec6 xdot;
        raise_if_error(gve_derivative(x, f_rtn, &xdot, mu), "gve_derivative");
        return xdot;
      },
      py::arg("x"), py::arg("f_rtn"), py::arg("mu") = kMuEarth);

  py::class_<StateSpace>(m, "StateSpace", "x_dot = A + B f + d (paper eq. 1, corrected)")
      .def_readonly("A", &StateSpace::A)
      .def_readonly("B", &StateSpace::B);
  m.def(
      "paper_state_space",
      [](const QnsElements& x, double mu, double j2, double r_ref) {
        StateSpace ss;
        raise_if_error(paper_state_space(x, &ss, mu, j2, r_ref), "paper_state_space");
        return ss;
      },
      py::arg("x"), py::arg("mu") = kMuEarth, py::arg("j2") = kJ2, py::arg("r_ref") = kREarth);

  py::class_<J2Rates>(m, "J2Rates", "First-order secular J2 rates [rad/s]")
      .def_readonly("mean_motion", &J2Rates::mean_motion)
      .def_readonly("raan_dot", &J2Rates::raan_dot)
      .def_readonly("argp_dot", &J2Rates::argp_dot)
      .def_readonly("u_dot", &J2Rates::u_dot);
  m.def(
      "j2_secular_rates",
      [](double a, double e, double i, double mu, double j2, double r_ref) {
        J2Rates r;
        raise_if_error(j2_secular_rates(a, e, i, &r, mu, j2, r_ref), "j2_secular_rates");
        return r;
      },
      py::arg("a"), py::arg("e"), py::arg("i"), py::arg("mu") = kMuEarth, py::arg("j2") = kJ2,
      py::arg("r_ref") = kREarth);
  py::class_<J2RatePartials>(m, "J2RatePartials",
                             "Kozai rate partials: du_dot, dRAAN_dot per m of a and per rad of i")
      .def_readonly("du_da", &J2RatePartials::du_da)
      .def_readonly("du_di", &J2RatePartials::du_di)
      .def_readonly("draan_da", &J2RatePartials::draan_da)
      .def_readonly("draan_di", &J2RatePartials::draan_di);
  m.def(
      "j2_rate_partials",
      [](const MeanElements& x) {
        J2RatePartials p;
        raise_if_error(j2_rate_partials(x, &p), "j2_rate_partials");
        return p;
      },
      py::arg("mean"));
  m.def(
      "j2_secular_drift",
      [](const MeanElements& x, double mu, double j2, double r_ref) {
        Vec6 xdot;
        raise_if_error(j2_secular_drift(x, &xdot, mu, j2, r_ref), "j2_secular_drift");
        return xdot;
      },
      py::arg("mean"), py::arg("mu") = kMuEarth, py::arg("j2") = kJ2, py::arg("r_ref") = kREarth);
  m.def(
      "j2_secular_propagate",
      [](const MeanElements& x, double dt_s, double mu, double j2, double r_ref) {
        MeanElements out;
        raise_if_error(j2_secular_propagate(x, dt_s, &out, mu, j2, r_ref),
                       "j2_secular_propagate");
        return out;
      },
      py::arg("mean"), py::arg("dt_s"), py::arg("mu") = kMuEarth, py::arg("j2") = kJ2,
      py::arg("r_ref") = kREarth);
}

}  // namespace cubecorr::bind
