// Builders shared by the C++ tests: the default scenario's plan request
// (ground/data/default_scenario.toml: 747 km -> 750 km, i 98.38 -> 98.40 deg, dRAAN 0.5 deg,
// du 60 deg).
#pragma once

#include "cubecorr/constants.hpp"
#include "cubecorr/elements.hpp"
#include "cubecorr/planner.hpp"

namespace cubecorr_test {

// Mean elements with e = 0.001, argp = 90 deg (the default scenario's eccentricity vector).
inline cubecorr::MeanElements mean_elements(const double alt_km, const double i_deg,
                                            const double raan_deg, const double u_deg) {
  constexpr double kDeg = cubecorr::kPi / 180.0;
  cubecorr::MeanElements m;
  m.a = cubecorr::kREarth + alt_km * 1e3;
  m.ex = 0.0;
  m.ey = 0.001;
  m.i = i_deg * kDeg;
  m.raan = raan_deg * kDeg;
  m.u = u_deg * kDeg;
  return m;
}

// The default scenario's spacecraft and thruster (12 kg, 50 mN, Isp 220 s).
inline cubecorr::PlannerConfig default_planner_config(
    const cubecorr::ThrustMode mode = cubecorr::ThrustMode::kFinite, const bool oblique = false) {
  cubecorr::PlannerConfig c;
  c.mass_kg = 12.0;
  c.thrust_n = 0.05;
  c.isp_s = 220.0;
  c.mode = mode;
  c.oblique_arcs = oblique;
  return c;
}

inline cubecorr::PlanRequest default_request(const double window_days = 30.0) {
  constexpr double kDay = 86400.0;  // [s]
  cubecorr::PlanRequest r;
  r.initial = mean_elements(747.0, 98.38, 30.0, 0.0);
  r.target = mean_elements(750.0, 98.40, 30.5, 60.0);
  r.window_s = window_days * kDay;
  return r;
}

}  // namespace cubecorr_test
