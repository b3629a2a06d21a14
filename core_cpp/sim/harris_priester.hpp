// Harris-Priester atmosphere with the diurnal bulge (Montenbruck & Gill, Satellite Orbits, 2000,
// §3.5.2, eqs. 3.99-3.104 and Table 3.8 for mean solar activity). Valid 100-1000 km; zero density
// above 1000 km, and the 100 km value held below (a re-entering orbit leaves the model's domain,
// which the simulation reports separately). Ground-only truth model.
#pragma once

#include "cubecorr/types.hpp"

namespace cubecorr::sim {

// Cosine exponent of the bulge, M&G: n = 2 for low-inclination, n = 6 for polar orbits.
inline constexpr int kHarrisPriesterPolarExponent = 6;
// Right-ascension lag of the bulge apex behind the Sun [rad]: 30 deg (M&G eq. 3.103).
inline constexpr double kHarrisPriesterLag = 30.0 * 3.14159265358979323846 / 180.0;

// Height above the WGS-84 ellipsoid [m], to first order in the flattening:
// h = r - a (1 - f sin^2 phi) with phi the geocentric latitude (error < 50 m in LEO).
double ellipsoid_height(const Vec3& r_eci) noexcept;

// Density [kg/m^3] at r_eci with the Sun at r_sun_eci; n is the cosine exponent.
double harris_priester_density(const Vec3& r_eci, const Vec3& r_sun_eci,
                               int n = kHarrisPriesterPolarExponent) noexcept;

// Table minimum and maximum densities [kg/m^3] at height h [m], exponentially interpolated
// (M&G eq. 3.100). Exposed for tests.
void harris_priester_min_max(double h_m, double* rho_min, double* rho_max) noexcept;

}  // namespace cubecorr::sim
