// Physical constants used by the flight core and the truth model.
// SI units throughout. Every value names its source.
#pragma once

namespace cubecorr {

// Earth gravitational parameter GM [m^3/s^2]. EGM2008 (Pavlis et al. 2012, JGR 117 B04406),
// the same model the zonal coefficients below come from, so the field is self-consistent.
inline constexpr double kMuEarth = 3.986004415e14;

// Reference radius of EGM2008 [m]. The zonal coefficients are defined against it.
// (WGS-84's equatorial radius is 6378137.0 m; the 0.7 m difference is below every tolerance
// used here, but one radius is used everywhere so that altitude and J2 agree.)
inline constexpr double kREarth = 6378136.3;

// Unnormalised zonal coefficients J_n = -sqrt(2n+1) * Cbar_n0, from the EGM2008 tide-free
// normalised coefficients Cbar_20 = -0.484165143790815e-3, Cbar_30 = 0.957161207093473e-6,
// Cbar_40 = 0.539965866638991e-6, Cbar_50 = 0.686702913736681e-7,
// Cbar_60 = -0.149953927978527e-6 (Montenbruck & Gill, Satellite Orbits, eq. 3.26).
inline constexpr double kJ2 = 1.0826261738522227e-3;
inline constexpr double kJ3 = -2.5324105185677225e-6;
inline constexpr double kJ4 = -1.6198975999169731e-6;
inline constexpr double kJ5 = -2.2775359073083618e-7;
inline constexpr double kJ6 = 5.406665762838132e-7;

// Earth rotation rate [rad/s], WGS-84 (NIMA TR8350.2) / IERS nominal value. Used for the
// atmosphere's co-rotation in drag (v_rel = v - omega x r).
inline constexpr double kOmegaEarth = 7.292115e-5;

// Standard gravity [m/s^2], for Isp (CGPM 1901, exact by definition).
inline constexpr double kG0 = 9.80665;

inline constexpr double kPi = 3.14159265358979323846;
inline constexpr double kTwoPi = 2.0 * kPi;

}  // namespace cubecorr
