// Vallado (2013) exponential atmosphere, §8.6.2 and Table 8-4 (see the header).
#include "cubecorr/atmosphere_exponential.hpp"

#include <cmath>

namespace cubecorr {

int exponential_band(const double altitude_m) noexcept {
  int band = 0;
  // Fixed bound: 28 comparisons. For NaN every comparison is false, so band 0 is returned.
  for (int k = 1; k < kExponentialBandCount; ++k) {
    if (altitude_m >= kExponentialBands[k].h0_m) band = k;
  }
  return band;
}

double exponential_density(const double altitude_m, double* drho_dh) noexcept {
  const ExponentialBand& b = kExponentialBands[exponential_band(altitude_m)];
  const double rho = b.rho0_kgm3 * std::exp(-(altitude_m - b.h0_m) / b.H_m);  // rho0 exp(-(h - h0)/H)
  if (drho_dh != nullptr) *drho_dh = -rho / b.H_m;
  return rho;
}

double exponential_density(const double altitude_m) noexcept {
  return exponential_density(altitude_m, nullptr);
}

}  // namespace cubecorr
