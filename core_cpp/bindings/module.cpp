// pybind11 module flight._core. Each concept registers itself from its own bind_*.cpp file.
// Exceptions exist only here, at the Python boundary: a non-ok Status from the core becomes
// flight.errors.InputError (a ValueError) whose message names the field and its range.
#include <pybind11/pybind11.h>

#include "bind_common.hpp"

namespace py = pybind11;

PYBIND11_MODULE(_core, m) {
  m.doc() = "cubecorr flight core (C++17/Eigen), see docs/";
  cubecorr::bind::bind_status(m);
  cubecorr::bind::bind_constants(m);
  cubecorr::bind::bind_elements(m);
  cubecorr::bind::bind_gve(m);
  // -- registration of further concepts below this line --
  cubecorr::bind::bind_nn(m);
  cubecorr::bind::bind_planner(m);
  cubecorr::bind::bind_environment(m);
  cubecorr::bind::bind_ekf(m);
  cubecorr::bind::bind_propagator(m);
  cubecorr::bind::bind_mean_osc(m);
  cubecorr::bind::bind_fsw(m);
  cubecorr::bind::bind_learning(m);
}
