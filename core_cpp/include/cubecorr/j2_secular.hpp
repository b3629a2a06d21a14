// First-order secular J2 rates of the mean elements (Kozai 1959, AJ 64; Vallado 4th ed. §9.6;
// shared/paper/ERRATA.md "J2 secular rates").
#pragma once

#include "cubecorr/constants.hpp"
#include "cubecorr/elements.hpp"
#include "cubecorr/status.hpp"
#include "cubecorr/types.hpp"

namespace cubecorr {

struct J2Rates {
  double mean_motion{0.0};  // nbar = dM/dt [rad/s], J2-perturbed mean motion
  double raan_dot{0.0};     // dRAAN/dt [rad/s]
  double argp_dot{0.0};     // d(argp)/dt [rad/s]
  double u_dot{0.0};        // d(argp + M)/dt [rad/s], rate of the mean argument of latitude
};

// With p = a(1 - e^2), eta = sqrt(1 - e^2), n = sqrt(mu/a^3):
//   nbar     = n [1 + 3/4 J2 (R/p)^2 eta (2 - 3 sin^2 i)]
//   raan_dot = -3/2 nbar J2 (R/p)^2 cos i
//   argp_dot =  3/4 nbar J2 (R/p)^2 (4 - 5 sin^2 i)
//   u_dot    = argp_dot + nbar
// Validates (a, e, i) like check_classical with r_min = 0.
Status j2_secular_rates(double a, double e, double i, J2Rates* out, double mu = kMuEarth,
                        double j2 = kJ2, double r_ref = kREarth);

// d(rates)/da [rad/s per m] of j2_secular_rates by central differences with a 10 m step (the
// rates are smooth in a; 10 m keeps the rounding of the difference below 1e-9 relative).
// The one du_dot/da the correctors and the flight-software tick share.
Status j2_secular_rates_da(double a, double e, double i, J2Rates* d_da, double mu = kMuEarth,
                           double j2 = kJ2, double r_ref = kREarth);

// Partials of the Kozai rates of u and RAAN with respect to a [rad/s per m] and i [rad/s per
// rad] at the mean elements m: the a partials from j2_secular_rates_da, the i partials by
// central differences with a 1e-5 rad step. They carry an element difference in time
// (d(du)/dt = du_da da + du_di di, the same for RAAN): the correctors' end-of-window proxy
// and the flight software's external-drift model (external_drift.hpp) share them.
struct J2RatePartials {
  double du_da{0.0}, du_di{0.0}, draan_da{0.0}, draan_di{0.0};
};
Status j2_rate_partials(const MeanElements& m, J2RatePartials* out);

// Set-up common to the first- and second-order secular rates (secular_rates.hpp): validates
// (a, e, i) like check_classical with r_min = 0.
Status check_secular_elements(double a, double e, double i);

// The mean elements after dt [s] under constant secular rates [rad/s]: the e-vector rotates
// rigidly by argp_dot dt, RAAN and u advance linearly (both wrapped to [0, 2 pi)).
MeanElements advance_secular(const MeanElements& mean, double argp_dot, double raan_dot,
                             double u_dot, double dt_s);

// Time derivative of the mean quasi-nonsingular elements under secular J2 alone:
// [0, -argp_dot ey, argp_dot ex, 0, raan_dot, u_dot]. The e-vector rotates at argp_dot.
Status j2_secular_drift(const MeanElements& mean, Vec6* xdot, double mu = kMuEarth,
                        double j2 = kJ2, double r_ref = kREarth);

// Propagate mean elements over dt [s] with the secular rates (exact for constant rates).
Status j2_secular_propagate(const MeanElements& mean, double dt_s, MeanElements* out,
                            double mu = kMuEarth, double j2 = kJ2, double r_ref = kREarth);

}  // namespace cubecorr
