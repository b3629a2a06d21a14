// Helpers shared by the flight-software tests (test_fsw_tick.cpp, test_nn_corrector.cpp): the
// EKF's initial state and covariance for a plan request, and a driver that ticks at every event
// to the window end.
#pragma once

#include <cstdint>
#include <limits>

#include "cubecorr/constants.hpp"
#include "cubecorr/ekf.hpp"
#include "cubecorr/elements.hpp"
#include "cubecorr/fsw_tick.hpp"
#include "cubecorr/mean_osc.hpp"
#include "cubecorr/planner.hpp"

namespace cubecorr_test {

// The EKF state at the request's initial mean elements: the osculating r, v [m, m/s], no
// pointing bias, drag scale 1.
inline cubecorr::Status initial_state(const cubecorr::PlanRequest& req, cubecorr::EkfVec* x) {
  cubecorr::QnsElements osc;
  cubecorr::Status s = cubecorr::mean_to_osculating(req.initial, &osc);
  if (!cubecorr::ok(s)) return s;
  cubecorr::CartesianState cs;
  s = cubecorr::qns_to_cartesian(osc, cubecorr::kMuEarth, &cs);
  if (!cubecorr::ok(s)) return s;
  *x = cubecorr::EkfVec::Zero();
  x->segment<3>(0) = cs.r_eci;
  x->segment<3>(3) = cs.v_eci;
  (*x)(8) = 1.0;
  return cubecorr::Status::kOk;
}

// The tests' initial covariance, 1 sigma: 5 m, 5 cm/s, 17 mrad pointing bias, 0.5 drag scale.
inline cubecorr::EkfMat initial_cov() {
  cubecorr::EkfVec d;
  d << 25, 25, 25, 2.5e-3, 2.5e-3, 2.5e-3, 3e-4, 3e-4, 0.25;
  return d.asDiagonal();
}

// FlightSoftware::start at the request's initial state, t = 0.
inline cubecorr::Status start_at(cubecorr::FlightSoftware* f, const cubecorr::PlanRequest& req) {
  cubecorr::EkfVec x;
  const cubecorr::Status s = initial_state(req, &x);
  return cubecorr::ok(s) ? f->start(req, x, initial_cov(), 0) : s;
}

// Ticks at every event only (no fixes) until the window end: the number of fired commands, or
// -1 when a tick fails.
inline int run_events(cubecorr::FlightSoftware* f, const int max_ticks = 100000) {
  int commands = 0;
  for (int k = 0; k < max_ticks; ++k) {
    const std::int64_t t = f->next_event_ns();
    if (t == std::numeric_limits<std::int64_t>::max()) break;
    cubecorr::ThrustCommand cmd;
    if (!cubecorr::ok(cubecorr::tick_complete(*f, t, nullptr, &cmd))) return -1;
    if (cmd.fire) ++commands;
    if (t >= f->window_end_ns()) break;
  }
  return commands;
}

}  // namespace cubecorr_test
