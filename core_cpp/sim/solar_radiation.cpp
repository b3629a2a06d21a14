#include "solar_radiation.hpp"

#include <cmath>

#include "ephemeris.hpp"

namespace cubecorr::sim {

double sunlit_fraction(const Vec3& r_eci, const Vec3& r_sun_eci) noexcept {
  const Vec3 to_sun = r_sun_eci - r_eci;
  const double d_sun = to_sun.norm();
  const double d_earth = r_eci.norm();
  // Apparent radii of the Sun (a) and the Earth (b) and their angular separation (c).
  const double a = std::asin(kSunRadius / d_sun);
  const double b = std::asin(kShadowEarthRadius / d_earth);
  double cos_c = -r_eci.dot(to_sun) / (d_earth * d_sun);
  cos_c = std::fmax(-1.0, std::fmin(1.0, cos_c));
  const double c = std::acos(cos_c);
  if (c >= a + b) return 1.0;          // discs apart: full sunlight
  if (c <= b - a) return 0.0;          // Sun disc behind the Earth: umbra
  if (c <= a - b) return 1.0 - (b * b) / (a * a);  // annular (not reachable in LEO)
  // Partial overlap of two discs (M&G eqs. 3.85-3.87).
  const double x = (c * c + a * a - b * b) / (2.0 * c);
  const double y = std::sqrt(std::fmax(a * a - x * x, 0.0));
  const double area = a * a * std::acos(x / a) + b * b * std::acos((c - x) / b) - c * y;
  return 1.0 - area / (3.14159265358979323846 * a * a);
}

Vec3 srp_acceleration(const Vec3& r_eci, const Vec3& r_sun_eci,
                      const double cr_area_over_mass) noexcept {
  const Vec3 d = r_eci - r_sun_eci;
  const double dist = d.norm();
  const double nu = sunlit_fraction(r_eci, r_sun_eci);
  return nu * kSolarPressure1Au * cr_area_over_mass * (kAu / dist) * (kAu / dist) * (d / dist);
}

Vec3 third_body_acceleration(const Vec3& r_eci, const Vec3& s_eci, const double mu_body) noexcept {
  const Vec3 d = s_eci - r_eci;
  const double dn = d.norm();
  const double sn = s_eci.norm();
  return mu_body * (d / (dn * dn * dn) - s_eci / (sn * sn * sn));
}

}  // namespace cubecorr::sim
