#include "harris_priester.hpp"

#include <array>
#include <cmath>

namespace cubecorr::sim {

namespace {

// M&G Table 3.8: height [km], minimum and maximum density [g/km^3] (= 1e-12 kg/m^3) for mean
// solar activity.
struct HpRow {
  double h_km, rho_min, rho_max;
};
constexpr std::array<HpRow, 50> kTable{{
    {100.0, 497400.0, 497400.0}, {120.0, 24900.0, 24900.0}, {130.0, 8377.0, 8710.0},
    {140.0, 3899.0, 4059.0},     {150.0, 2122.0, 2215.0},   {160.0, 1263.0, 1344.0},
    {170.0, 800.8, 875.8},       {180.0, 528.3, 601.0},     {190.0, 361.7, 429.7},
    {200.0, 255.7, 316.2},       {210.0, 183.9, 239.6},     {220.0, 134.1, 185.3},
    {230.0, 99.49, 145.5},       {240.0, 74.88, 115.7},     {250.0, 57.09, 93.08},
    {260.0, 44.03, 75.55},       {270.0, 34.30, 61.82},     {280.0, 26.97, 50.95},
    {290.0, 21.39, 42.26},       {300.0, 17.08, 35.26},     {320.0, 10.99, 25.11},
    {340.0, 7.214, 18.19},       {360.0, 4.824, 13.37},     {380.0, 3.274, 9.955},
    {400.0, 2.249, 7.492},       {420.0, 1.558, 5.684},     {440.0, 1.091, 4.355},
    {460.0, 0.7701, 3.362},      {480.0, 0.5474, 2.612},    {500.0, 0.3916, 2.042},
    {520.0, 0.2819, 1.605},      {540.0, 0.2042, 1.267},    {560.0, 0.1488, 1.005},
    {580.0, 0.1092, 0.7997},     {600.0, 0.08070, 0.6390},  {620.0, 0.06012, 0.5123},
    {640.0, 0.04519, 0.4121},    {660.0, 0.03430, 0.3325},  {680.0, 0.02632, 0.2691},
    {700.0, 0.02043, 0.2185},    {720.0, 0.01607, 0.1779},  {740.0, 0.01281, 0.1452},
    {760.0, 0.01036, 0.1190},    {780.0, 0.008496, 0.09776}, {800.0, 0.007069, 0.08059},
    {840.0, 0.004680, 0.05741},  {880.0, 0.003200, 0.04210}, {920.0, 0.002210, 0.03130},
    {960.0, 0.001560, 0.02360},  {1000.0, 0.001150, 0.01810},
}};
constexpr double kGPerKm3 = 1e-12;  // g/km^3 -> kg/m^3

// WGS-84 ellipsoid (NIMA TR8350.2): a = 6378137 m, f = 1/298.257223563.
constexpr double kWgs84A = 6378137.0;
constexpr double kWgs84F = 1.0 / 298.257223563;

}  // namespace

double ellipsoid_height(const Vec3& r_eci) noexcept {
  const double r = r_eci.norm();
  const double s = r_eci.z() / r;
  return r - kWgs84A * (1.0 - kWgs84F * s * s);
}

void harris_priester_min_max(const double h_m, double* const rho_min,
                             double* const rho_max) noexcept {
  const double h = h_m / 1000.0;
  if (h >= kTable.back().h_km) {
    *rho_min = 0.0;
    *rho_max = 0.0;
    return;
  }
  if (h <= kTable.front().h_km) {
    *rho_min = kTable.front().rho_min * kGPerKm3;
    *rho_max = kTable.front().rho_max * kGPerKm3;
    return;
  }
  std::size_t k = 0;
  while (k + 2 < kTable.size() && kTable[k + 1].h_km <= h) ++k;  // bounded by the table size
  const HpRow& lo = kTable[k];
  const HpRow& hi = kTable[k + 1];
  // M&G eq. 3.100: exponential interpolation with the local scale heights.
  const double frac = (h - lo.h_km) / (hi.h_km - lo.h_km);
  *rho_min = lo.rho_min * std::pow(hi.rho_min / lo.rho_min, frac) * kGPerKm3;
  *rho_max = lo.rho_max * std::pow(hi.rho_max / lo.rho_max, frac) * kGPerKm3;
}

double harris_priester_density(const Vec3& r_eci, const Vec3& r_sun_eci, const int n) noexcept {
  double rho_min = 0.0, rho_max = 0.0;
  harris_priester_min_max(ellipsoid_height(r_eci), &rho_min, &rho_max);
  if (rho_max <= 0.0) return 0.0;
  // M&G eq. 3.103: apex of the bulge, the Sun's direction rotated by the lag in right ascension.
  const double ra_sun = std::atan2(r_sun_eci.y(), r_sun_eci.x());
  const double dec_sun = std::atan2(r_sun_eci.z(), std::hypot(r_sun_eci.x(), r_sun_eci.y()));
  const double ra_b = ra_sun + kHarrisPriesterLag;
  const Vec3 e_bulge(std::cos(dec_sun) * std::cos(ra_b), std::cos(dec_sun) * std::sin(ra_b),
                     std::sin(dec_sun));
  // M&G eq. 3.102: cos^n(psi/2) = (1/2 + cos(psi)/2)^(n/2).
  const double cos_psi = r_eci.dot(e_bulge) / r_eci.norm();
  const double half = 0.5 + 0.5 * cos_psi;
  const double weight = std::pow(half > 0.0 ? half : 0.0, 0.5 * n);
  return rho_min + (rho_max - rho_min) * weight;
}

}  // namespace cubecorr::sim
