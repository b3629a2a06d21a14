// Secular rates of the mean elements to second order in the zonal harmonics: J2 (first and
// second order, J2^2) and J4 (first order), after Brouwer (1959), "Solution of the problem of
// artificial satellite theory without drag", AJ 64, 378-397, eqs. (the secular part of the
// Delaunay l'', g'', h''), in the form quoted by Lyddane (1963) and the Brouwer-Lyddane
// implementations. Method and validation: docs/closed-loop.md ("Second-order secular rates").
//
// With n0 = sqrt(mu/a^3), eta = sqrt(1 - e^2), theta = cos i, gamma2' = J2/2 (R/a)^2 / eta^4,
// gamma4' = -3/8 J4 (R/a)^4 / eta^8:
//   l_dot/n0 = 1 + 3/2 g2 eta (-1 + 3 th^2)
//            + 3/32 g2^2 eta [-15 + 16 eta + 25 eta^2 + (30 - 96 eta - 90 eta^2) th^2
//                             + (105 + 144 eta + 25 eta^2) th^4]
//            + 15/16 g4 eta e^2 (3 - 30 th^2 + 35 th^4)
//   g_dot/n0 = 3/2 g2 (-1 + 5 th^2)
//            + 3/32 g2^2 [-35 + 24 eta + 25 eta^2 + (90 - 192 eta - 126 eta^2) th^2
//                         + (385 + 360 eta + 45 eta^2) th^4]
//            + 5/16 g4 [21 - 9 eta^2 + (-270 + 126 eta^2) th^2 + (385 - 189 eta^2) th^4]
//   h_dot/n0 = -3 g2 th + 3/8 g2^2 [(-5 + 12 eta + 9 eta^2) th + (-35 - 36 eta - 5 eta^2) th^3]
//            + 5/4 g4 (5 - 3 eta^2) th (3 - 7 th^2)
// (g2 = gamma2', g4 = gamma4'). The first-order terms are the Kozai rates of j2_secular.hpp.
// Plus J6 to first order in the circular limit (Lagrange's equations with the orbit-averaged
// P6; docs/closed-loop.md): without it the RAAN rate is off by -1.5e-10 rad/s at 750 km SSO.
// `a` (SecularTerms::a_is_drift, default) is the planner's drift-consistent a and is converted
// to Brouwer's a'' = a - 2 a^2 E_x / mu, E_x the J2^2 + J4 + J6 part of the mean Hamiltonian
// (by Euler's theorem on its homogeneity in L, G, H): 2.3 m at 750 km, 1.7e-3 rad of u in 30 d.
//
// Flight discipline: no heap, no exceptions, no loops; failures as Status codes.
#pragma once

#include "cubecorr/constants.hpp"
#include "cubecorr/elements.hpp"
#include "cubecorr/status.hpp"

namespace cubecorr {

struct SecularRates {
  double mean_motion{0.0};  // dM/dt [rad/s]
  double raan_dot{0.0};     // dRAAN/dt [rad/s]
  double argp_dot{0.0};     // d(argp)/dt [rad/s]
  double u_dot{0.0};        // d(argp + M)/dt [rad/s]
};

// Which terms to include (all on by default; off reproduces j2_secular_rates).
struct SecularTerms {
  bool j2_squared{true};
  bool j4{true};
  bool j6{true};  // first order, circular limit
  // true: `a` is the planner's drift-consistent a (planner.hpp) and is converted to Brouwer's
  // a'' first; false: `a` is Brouwer's a''.
  bool a_is_drift{true};
};

// Validates (a, e, i) like check_classical with r_min = 0.
Status secular_rates_second_order(double a, double e, double i, SecularRates* out,
                                  const SecularTerms& terms = SecularTerms{},
                                  double mu = kMuEarth, double j2 = kJ2, double j4 = kJ4,
                                  double j6 = kJ6,
                                  double r_ref = kREarth) noexcept;

// Propagate mean elements over dt [s] with these rates (e-vector rotated at argp_dot).
Status secular_propagate_second_order(const MeanElements& mean, double dt_s, MeanElements* out,
                                      const SecularTerms& terms = SecularTerms{}) noexcept;

}  // namespace cubecorr
