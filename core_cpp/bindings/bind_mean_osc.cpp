// First-order J2 mean <-> osculating mapping (core_cpp/include/cubecorr/mean_osc.hpp).
// A non-ok Status becomes flight._core.InputError (ValueError) via raise_if_error.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <cstdio>
#include <string>

#include "bind_common.hpp"
#include "cubecorr/constants.hpp"
#include "cubecorr/elements.hpp"
#include "cubecorr/mean_osc.hpp"

namespace py = pybind11;

namespace cubecorr::bind {

namespace {

using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;

// Raise for a failed inverse, with the residual reached when the fixed-point budget is spent.
void raise_inverse(const Status s, const MeanOscInfo& info, const std::string& where) {
  if (ok(s)) return;
  if (s == Status::kMeanOscNoConvergence) {
    char buf[160];
    std::snprintf(buf, sizeof buf,
                  ": the mean-element fixed point did not converge in %d iterations "
                  "(residual %.3g > %.3g); eccentricity e must be well below 1",
                  kMeanOscMaxIter, info.residual, kMeanOscTol);
    throw InputError(where + buf);
  }
  raise_if_error(s, where.c_str());
}

Array check_n6(const Array& x, const char* name) {
  if (x.ndim() != 2 || x.shape(1) != 6) {
    throw InputError(std::string(name) + ": array must have shape (N, 6) [a, ex, ey, i, raan, u]");
  }
  return x;
}

}  // namespace

void bind_mean_osc(py::module_& m) {
  m.attr("MEAN_OSC_MAX_ITER") = kMeanOscMaxIter;
  m.attr("MEAN_OSC_TOL") = kMeanOscTol;

  m.def(
      "mean_to_osculating",
      [](const MeanElements& mean, double j2, double r_ref) {
        QnsElements osc;
        raise_if_error(mean_to_osculating(mean, &osc, j2, r_ref), "mean_to_osculating");
        return osc;
      },
      py::arg("mean"), py::arg("j2") = kJ2, py::arg("r_ref") = kREarth,
      "Mean (Brouwer short-period, first-order J2) -> osculating quasi-nonsingular elements");

  m.def(
      "osculating_to_mean",
      [](const QnsElements& osc, double j2, double r_ref) {
        MeanElements mean;
        MeanOscInfo info;
        raise_inverse(osculating_to_mean(osc, &mean, j2, r_ref, &info), info,
                      "osculating_to_mean");
        return mean;
      },
      py::arg("osc"), py::arg("j2") = kJ2, py::arg("r_ref") = kREarth,
      "Osculating -> mean elements: exact inverse of mean_to_osculating (to MEAN_OSC_TOL)");

  m.def(
      "osculating_to_mean_info",
      [](const QnsElements& osc, double j2, double r_ref) {
        MeanElements mean;
        MeanOscInfo info;
        raise_inverse(osculating_to_mean(osc, &mean, j2, r_ref, &info), info,
                      "osculating_to_mean_info");
        return py::make_tuple(mean, info.iterations, info.residual);
      },
      py::arg("osc"), py::arg("j2") = kJ2, py::arg("r_ref") = kREarth,
      "As osculating_to_mean, returning (mean, iterations, residual)");

  m.def(
      "osculating_to_mean_array",
      [](const Array& qns, double j2, double r_ref) {
        const Array x = check_n6(qns, "osculating_to_mean_array");
        const py::ssize_t n = x.shape(0);
        Array out({n, static_cast<py::ssize_t>(6)});
        const auto in = x.unchecked<2>();
        auto o = out.mutable_unchecked<2>();
        for (py::ssize_t k = 0; k < n; ++k) {
          QnsElements q;
          q.a = in(k, 0);
          q.ex = in(k, 1);
          q.ey = in(k, 2);
          q.i = in(k, 3);
          q.raan = in(k, 4);
          q.u = in(k, 5);
          MeanElements mean;
          MeanOscInfo info;
          raise_inverse(osculating_to_mean(q, &mean, j2, r_ref, &info), info,
                        "osculating_to_mean_array: row " + std::to_string(k));
          o(k, 0) = mean.a;
          o(k, 1) = mean.ex;
          o(k, 2) = mean.ey;
          o(k, 3) = mean.i;
          o(k, 4) = mean.raan;
          o(k, 5) = mean.u;
        }
        return out;
      },
      py::arg("qns"), py::arg("j2") = kJ2, py::arg("r_ref") = kREarth,
      "Rows of osculating [a, ex, ey, i, raan, u(true)] -> rows of mean [.., u(mean)], (N, 6)");

  m.def(
      "mean_to_osculating_array",
      [](const Array& mean_rows, double j2, double r_ref) {
        const Array x = check_n6(mean_rows, "mean_to_osculating_array");
        const py::ssize_t n = x.shape(0);
        Array out({n, static_cast<py::ssize_t>(6)});
        const auto in = x.unchecked<2>();
        auto o = out.mutable_unchecked<2>();
        for (py::ssize_t k = 0; k < n; ++k) {
          MeanElements mean;
          mean.a = in(k, 0);
          mean.ex = in(k, 1);
          mean.ey = in(k, 2);
          mean.i = in(k, 3);
          mean.raan = in(k, 4);
          mean.u = in(k, 5);
          QnsElements q;
          const std::string where = "mean_to_osculating_array: row " + std::to_string(k);
          raise_if_error(mean_to_osculating(mean, &q, j2, r_ref), where.c_str());
          o(k, 0) = q.a;
          o(k, 1) = q.ex;
          o(k, 2) = q.ey;
          o(k, 3) = q.i;
          o(k, 4) = q.raan;
          o(k, 5) = q.u;
        }
        return out;
      },
      py::arg("mean"), py::arg("j2") = kJ2, py::arg("r_ref") = kREarth,
      "Rows of mean [a, ex, ey, i, raan, u(mean)] -> rows of osculating [.., u(true)], (N, 6)");
}

}  // namespace cubecorr::bind
