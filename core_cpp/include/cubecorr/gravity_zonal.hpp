// Zonal gravity field: point mass plus the zonal harmonics J2..J6.
//
// Flight-usable: no heap, no exceptions, fixed loop bounds. The caller guarantees a finite
// r_eci with |r_eci| > 0 (the propagator validates its state before it gets here); at r = 0
// the field is singular and the result is not finite.
#pragma once

#include "cubecorr/constants.hpp"
#include "cubecorr/types.hpp"

namespace cubecorr {

// Gravity model of the truth propagator; the scenario TOML spells them "point", "j2", "j2-j6".
// (kJ2Only, not kJ2: an enumerator kJ2 would shadow the coefficient cubecorr::kJ2, -Wshadow.)
enum class GravityModel : int {
  kPoint = 0,   // point mass only
  kJ2Only = 1,  // point mass + J2
  kJ2J6 = 2,    // point mass + J2, J3, J4, J5, J6
};

// Highest zonal degree this module implements (EGM2008 J2..J6 in constants.hpp).
inline constexpr int kMaxZonalDegree = 6;

// Highest zonal degree of a model: 0, 2 or 6.
constexpr int zonal_degree(const GravityModel g) noexcept {
  return g == GravityModel::kJ2J6 ? 6 : (g == GravityModel::kJ2Only ? 2 : 0);
}

// Unnormalised zonal coefficient J_n of EGM2008 (constants.hpp) for n = 2..6, 0 otherwise.
constexpr double zonal_coefficient(const int n) noexcept {
  return n == 2 ? kJ2 : n == 3 ? kJ3 : n == 4 ? kJ4 : n == 5 ? kJ5 : n == 6 ? kJ6 : 0.0;
}

// Gravitational acceleration [m/s^2] in ECI of point mass + zonals J2..J_max_degree.
// max_degree is clamped to [0, 6]; degree 1 has no zonal term (origin at the centre of mass),
// so max_degree 0 and 1 both give the point mass. mu [m^3/s^2], r_ref [m] (EGM2008: kMuEarth,
// kREarth).
Vec3 zonal_acceleration(const Vec3& r_eci, int max_degree, double mu = kMuEarth,
                        double r_ref = kREarth) noexcept;

// Gravitational potential U [m^2/s^2] with the sign convention a = +grad U, so that
// U = mu/r [1 - sum_n J_n (R/r)^n P_n(z/r)] (Montenbruck & Gill, Satellite Orbits, Sec. 3.2,
// zonal terms only) and the specific orbital energy is |v|^2/2 - U.
double zonal_potential(const Vec3& r_eci, int max_degree, double mu = kMuEarth,
                       double r_ref = kREarth) noexcept;

}  // namespace cubecorr
