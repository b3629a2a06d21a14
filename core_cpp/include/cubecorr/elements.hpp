// Orbit state representations and the conversions between them.
//
// Angles in rad, lengths in m, velocities in m/s. The frame is ECI (mean equator and equinox of
// J2000). Classical elements are a derived view; the flight core works in the quasi-nonsingular
// set [a, ex, ey, i, raan, u] (shared/paper/ERRATA.md), which is regular at e = 0.
#pragma once

#include "cubecorr/constants.hpp"
#include "cubecorr/status.hpp"
#include "cubecorr/types.hpp"

namespace cubecorr {

struct CartesianState {
  Vec3 r_eci{Vec3::Zero()};  // position [m]
  Vec3 v_eci{Vec3::Zero()};  // velocity [m/s]
};

// Osculating classical elements with the true anomaly.
struct ClassicalElements {
  double a{0.0};     // semi-major axis [m]
  double e{0.0};     // eccentricity [-], 0 <= e < 1
  double i{0.0};     // inclination [rad], 0 <= i <= pi
  double raan{0.0};  // right ascension of the ascending node [rad]
  double argp{0.0};  // argument of perigee [rad]
  double nu{0.0};    // true anomaly [rad]
};

// Osculating quasi-nonsingular elements. u is the *true* argument of latitude argp + nu.
struct QnsElements {
  double a{0.0};     // semi-major axis [m]
  double ex{0.0};    // e cos(argp) [-]
  double ey{0.0};    // e sin(argp) [-]
  double i{0.0};     // inclination [rad]
  double raan{0.0};  // RAAN [rad]
  double u{0.0};     // true argument of latitude argp + nu [rad]
};

// Mean (secular, first-order J2) quasi-nonsingular elements. u is the *mean* argument of
// latitude argp + M, the angle that the Kozai secular rates drive linearly in time.
// A distinct type so that mean and osculating sets cannot be mixed by accident.
struct MeanElements {
  double a{0.0};     // mean semi-major axis [m]
  double ex{0.0};    // mean e cos(argp) [-]
  double ey{0.0};    // mean e sin(argp) [-]
  double i{0.0};     // mean inclination [rad]
  double raan{0.0};  // mean RAAN [rad]
  double u{0.0};     // mean argument of latitude argp + M [rad]
};

// QNS-like elements (QnsElements, MeanElements) from six doubles in the order a, ex, ey, i,
// raan, u: the layout of packets (hil_packets.hpp) and of the bindings' to_array/from_array.
template <typename Elements>
constexpr Elements qns_from_array(const double* v) {
  Elements q;
  q.a = v[0];
  q.ex = v[1];
  q.ey = v[2];
  q.i = v[3];
  q.raan = v[4];
  q.u = v[5];
  return q;
}

// Eccentricity below which cartesian_to_classical reports a circular orbit (e = 0, argp = 0):
// about 50 ulp, the rounding noise of the eccentricity vector of an exactly circular state.
inline constexpr double kCircularEccentricity = 1e-14;

// Validation of user/ground input. Checks finiteness, a > 0, 0 <= e < 1, 0 <= i <= pi and
// perigee radius a(1-e) >= r_min (default: the Earth's surface).
Status check_classical(const ClassicalElements& el, double r_min = kREarth);
Status check_qns(const QnsElements& el, double r_min = kREarth);
Status check_cartesian(const CartesianState& s, double mu = kMuEarth);

// Perifocal to ECI: R3(-raan) R1(-i) R3(-argp) (Vallado, Fundamentals of Astrodynamics, 4th ed.,
// Algorithm 10 COE2RV). Validates first (check_classical).
Status classical_to_cartesian(const ClassicalElements& el, double mu, CartesianState* out);

// Vallado Algorithm 9 RV2COE, written with atan2 throughout so that it is accurate near
// e = 0 and i = 0 or pi. Conventions for the undefined angles: raan = 0 when the orbit is
// exactly equatorial (node line taken along +x), e = 0 and argp = 0 when e < kCircularEccentricity.
// Rejects unbound (e >= 1) and degenerate states.
Status cartesian_to_classical(const CartesianState& s, double mu, ClassicalElements* out);

// Pure re-parameterisations (no validation beyond finiteness).
QnsElements classical_to_qns(const ClassicalElements& el);
ClassicalElements qns_to_classical(const QnsElements& q);

Status qns_to_cartesian(const QnsElements& q, double mu, CartesianState* out);
Status cartesian_to_qns(const CartesianState& s, double mu, QnsElements* out);

// Wrap an angle to [0, 2 pi).
double wrap_two_pi(double x);
// Wrap an angle to (-pi, pi].
double wrap_pi(double x);

}  // namespace cubecorr
