// Solar radiation pressure, cannonball model with a conical Earth shadow
// (Montenbruck & Gill, Satellite Orbits, 2000, §3.4.1 eq. 3.75 and §3.4.2 eqs. 3.79-3.87).
// Ground-only truth model.
#pragma once

#include "cubecorr/types.hpp"

namespace cubecorr::sim {

// Solar radiation pressure at 1 AU [N/m^2]: 4.56e-6 (M&G eq. 3.74, from 1367 W/m^2 / c).
inline constexpr double kSolarPressure1Au = 4.56e-6;
// Radius of the Sun [m] (IAU 2015 nominal solar radius) and of the Earth for the shadow cone:
// the WGS-84 equatorial radius.
inline constexpr double kSunRadius = 6.957e8;
inline constexpr double kShadowEarthRadius = 6378137.0;

// Fraction of the solar disc visible from r_eci [-]: 1 in sunlight, 0 in the umbra, in between
// in the penumbra (M&G §3.4.2, apparent radii a, b and separation c of the Sun and Earth discs).
double sunlit_fraction(const Vec3& r_eci, const Vec3& r_sun_eci) noexcept;

// Cannonball SRP acceleration [m/s^2]: nu P_sun Cr (A/m) (AU/d)^2 d_hat, d = r - r_sun
// (M&G eq. 3.75), with cr_area_over_mass = Cr A / m [m^2/kg].
Vec3 srp_acceleration(const Vec3& r_eci, const Vec3& r_sun_eci,
                      double cr_area_over_mass) noexcept;

// Point-mass third-body perturbation [m/s^2] on a geocentric satellite (M&G eq. 3.37):
// mu (s - r)/|s - r|^3 - mu s/|s|^3, the direct minus the indirect term.
Vec3 third_body_acceleration(const Vec3& r_eci, const Vec3& s_eci, double mu_body) noexcept;

}  // namespace cubecorr::sim
