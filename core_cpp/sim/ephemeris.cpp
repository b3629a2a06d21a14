#include "ephemeris.hpp"

#include <cmath>

namespace cubecorr::sim {

namespace {

constexpr double kDeg = 3.14159265358979323846 / 180.0;
constexpr double kArcsec = kDeg / 3600.0;

// Ecliptic (J2000) to EME2000: rotation about x by -obliquity.
Vec3 ecliptic_to_equatorial(const Vec3& v) {
  const double c = std::cos(kObliquityJ2000);
  const double s = std::sin(kObliquityJ2000);
  return Vec3(v.x(), c * v.y() - s * v.z(), s * v.y() + c * v.z());
}

}  // namespace

Vec3 sun_position_eci(const double jd_tt) noexcept {
  const double T = julian_centuries_tt(jd_tt);
  // M&G eq. 3.43: Omega + omega = 282.9400 deg, mean anomaly M.
  const double M = (357.5256 + 35999.049 * T) * kDeg;
  // M&G eq. 3.44: ecliptic longitude and distance.
  const double lambda =
      282.9400 * kDeg + M + 6892.0 * kArcsec * std::sin(M) + 72.0 * kArcsec * std::sin(2.0 * M);
  const double r = (149.619 - 2.499 * std::cos(M) - 0.021 * std::cos(2.0 * M)) * 1e9;  // [m]
  return ecliptic_to_equatorial(Vec3(r * std::cos(lambda), r * std::sin(lambda), 0.0));
}

Vec3 moon_position_eci(const double jd_tt) noexcept {
  const double T = julian_centuries_tt(jd_tt);
  // M&G eq. 3.46: mean arguments of the lunar theory.
  const double L0 = (218.31617 + 481267.88088 * T - 1.3972 * T) * kDeg;  // mean longitude
  const double l = (134.96292 + 477198.86753 * T) * kDeg;                 // Moon mean anomaly
  const double lp = (357.52543 + 35999.04944 * T) * kDeg;                 // Sun mean anomaly
  const double F = (93.27283 + 483202.01873 * T) * kDeg;                  // mean arg. of latitude
  const double D = (297.85027 + 445267.11135 * T) * kDeg;                 // mean elongation
  // M&G eq. 3.47: ecliptic longitude [arcsec terms].
  const double lambda =
      L0 + kArcsec * (22640.0 * std::sin(l) + 769.0 * std::sin(2.0 * l) -
                      4586.0 * std::sin(l - 2.0 * D) + 2370.0 * std::sin(2.0 * D) -
                      668.0 * std::sin(lp) - 412.0 * std::sin(2.0 * F) -
                      212.0 * std::sin(2.0 * l - 2.0 * D) - 206.0 * std::sin(l + lp - 2.0 * D) +
                      192.0 * std::sin(l + 2.0 * D) - 165.0 * std::sin(lp - 2.0 * D) +
                      148.0 * std::sin(l - lp) - 125.0 * std::sin(D) -
                      110.0 * std::sin(l + lp) - 55.0 * std::sin(2.0 * F - 2.0 * D));
  // M&G eq. 3.48: ecliptic latitude.
  const double beta =
      kArcsec * (18520.0 * std::sin(F + lambda - L0 + kArcsec * (412.0 * std::sin(2.0 * F) +
                                                                  541.0 * std::sin(lp))) -
                 526.0 * std::sin(F - 2.0 * D) + 44.0 * std::sin(l + F - 2.0 * D) -
                 31.0 * std::sin(-l + F - 2.0 * D) - 25.0 * std::sin(-2.0 * l + F) -
                 23.0 * std::sin(lp + F - 2.0 * D) + 21.0 * std::sin(-l + F) +
                 11.0 * std::sin(-lp + F - 2.0 * D));
  // M&G eq. 3.49: distance [km].
  const double r_km = 385000.0 - 20905.0 * std::cos(l) - 3699.0 * std::cos(2.0 * D - l) -
                      2956.0 * std::cos(2.0 * D) - 570.0 * std::cos(2.0 * l) +
                      246.0 * std::cos(2.0 * l - 2.0 * D) - 205.0 * std::cos(lp - 2.0 * D) -
                      171.0 * std::cos(l + 2.0 * D) - 152.0 * std::cos(l + lp - 2.0 * D);
  const double r = r_km * 1e3;
  const double cb = std::cos(beta);
  return ecliptic_to_equatorial(
      Vec3(r * cb * std::cos(lambda), r * cb * std::sin(lambda), r * std::sin(beta)));
}

}  // namespace cubecorr::sim
