// Gauss variational equations in the quasi-nonsingular set x = [a, ex, ey, i, raan, u] with
// a perturbing acceleration f_rtn = [f_r, f_t, f_n] (radial, transverse, normal) [m/s^2].
//
// The classical form (Schaub & Junkins, Analytical Mechanics of Space Systems, §12.7;
// Vallado, Fundamentals of Astrodynamics, 4th ed., §9.6) is singular at e = 0 in the argp row. With ex = e cos(argp),
// ey = e sin(argp), u = argp + nu the rows combine into (derivation in docs/gve.md):
//   da/dt  = 2a^2/h [(ex sin u - ey cos u) f_r + (p/r) f_t]
//   dex/dt = (1/h) [p sin u f_r + ((p + r) cos u + r ex) f_t] + (ey r sin u cot i / h) f_n
//   dey/dt = (1/h) [-p cos u f_r + ((p + r) sin u + r ey) f_t] - (ex r sin u cot i / h) f_n
//   di/dt  = (r cos u / h) f_n
//   dO/dt  = (r sin u / (h sin i)) f_n
//   du/dt  = h/r^2 - (r sin u cot i / h) f_n
// with p = a(1 - e^2), h = sqrt(mu p), r = p / (1 + ex cos u + ey sin u). Regular for every
// e < 1 including e = 0; singular only at sin i = 0 (returns Status::kEquatorial).
#pragma once

#include "cubecorr/constants.hpp"
#include "cubecorr/elements.hpp"
#include "cubecorr/status.hpp"
#include "cubecorr/types.hpp"

namespace cubecorr {

// Smallest sin(i) the quasi-nonsingular GVE accept (1/sin i and cot i appear).
inline constexpr double kMinSinInclination = 1e-10;

// B(x): the 6x3 control-influence matrix, so that x_dot = A_kepler(x) + B(x) f_rtn.
Status gve_control_matrix(const QnsElements& x, Mat63* B, double mu = kMuEarth);

// Osculating element rates under a perturbing acceleration: Keplerian drift h/r^2 in u plus B f.
Status gve_derivative(const QnsElements& x, const Vec3& f_rtn, Vec6* xdot, double mu = kMuEarth);

// The paper's state-space form x_dot = A(x) + B(x) f + d (paper eqs. 1-3, corrected per
// shared/paper/ERRATA.md). A(x) is the natural motion: the osculating Keplerian rate h/r^2 of u
// plus the first-order secular J2 drift of raan, of the e-vector (rotation at argp_dot) and of
// u (argp_dot + nbar - n). The paper's printed u row has the sign of its eta terms reversed.
// B(x) is gve_control_matrix. d (drag, SRP, third body) is left to the caller.
struct StateSpace {
  Vec6 A{Vec6::Zero()};
  Mat63 B{Mat63::Zero()};
};
Status paper_state_space(const QnsElements& x, StateSpace* out, double mu = kMuEarth,
                         double j2 = kJ2, double r_ref = kREarth);

}  // namespace cubecorr
