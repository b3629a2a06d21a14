// Low-precision analytic Sun and Moon positions (Montenbruck & Gill, Satellite Orbits, 2000,
// §3.3.2, eqs. 3.43-3.49). Accuracy about 0.1 deg for the Sun and a few tenths of a degree for
// the Moon (M&G), which tests/test_ephemeris_de421.py checks against JPL DE421.
// Ground-only truth model.
#pragma once

#include "cubecorr/types.hpp"

namespace cubecorr::sim {

// Julian date of the J2000 epoch, 2000-01-01 12:00 TT [d].
inline constexpr double kJdJ2000 = 2451545.0;
// Obliquity of the ecliptic at J2000 [rad]: 23.43929111 deg (M&G eq. 3.43 context, IAU 1976).
inline constexpr double kObliquityJ2000 = 23.43929111 * 3.14159265358979323846 / 180.0;
// Astronomical unit [m] (IAU 2012 Resolution B2, exact).
inline constexpr double kAu = 149597870700.0;
// Gravitational parameters [m^3/s^2]: Sun (IAU 2015 nominal / DE421 GM_sun = 1.32712440018e20),
// Moon (DE421, GM = 4902.800 km^3/s^2).
inline constexpr double kMuSun = 1.32712440018e20;
inline constexpr double kMuMoon = 4.902800e12;

// Julian centuries of TT since J2000 for a TT Julian date.
inline constexpr double julian_centuries_tt(double jd_tt) { return (jd_tt - kJdJ2000) / 36525.0; }

// Geocentric Sun position in EME2000 [m] (M&G eqs. 3.43-3.45: mean anomaly, ecliptic longitude
// referred to the J2000 equinox, distance; rotated from the ecliptic by -obliquity).
Vec3 sun_position_eci(double jd_tt) noexcept;

// Geocentric Moon position in EME2000 [m] (M&G eqs. 3.46-3.49, Brown's lunar theory truncated:
// mean arguments, longitude, latitude and distance series; -1.3972 deg/century refers the mean
// longitude to the J2000 equinox).
Vec3 moon_position_eci(double jd_tt) noexcept;

}  // namespace cubecorr::sim
