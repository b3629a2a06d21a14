// Shared helpers for the pybind11 bindings: Status -> Python exception, and the per-concept
// registration functions called from module.cpp.
#pragma once

#include <pybind11/pybind11.h>

#include <stdexcept>
#include <string>

#include "cubecorr/status.hpp"

namespace cubecorr::bind {

// Thrown only inside the bindings; registered as flight._core.InputError (a ValueError).
class InputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Raise InputError carrying status_message(s) when s is not ok.
inline void raise_if_error(const Status s, const char* context = nullptr) {
  if (ok(s)) return;
  std::string msg = context ? std::string(context) + ": " : std::string();
  msg += status_message(s);
  throw InputError(msg);
}

void bind_status(pybind11::module_& m);
void bind_constants(pybind11::module_& m);
void bind_elements(pybind11::module_& m);
void bind_gve(pybind11::module_& m);
// -- further concepts declare their bind_* function below this line --
void bind_nn(pybind11::module_& m);
void bind_planner(pybind11::module_& m);
void bind_environment(pybind11::module_& m);
void bind_ekf(pybind11::module_& m);
void bind_propagator(pybind11::module_& m);
void bind_mean_osc(pybind11::module_& m);
void bind_fsw(pybind11::module_& m);
void bind_learning(pybind11::module_& m);

}  // namespace cubecorr::bind
