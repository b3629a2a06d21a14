// Exponential atmosphere of Vallado, Fundamentals of Astrodynamics and Applications, 4th ed.
// (2013), §8.6.2 (atmospheric drag), Table 8-4 ("Exponential Atmospheric Model"):
//
//   rho(h) = rho0 exp(-(h - h0) / H)        for h0 <= h < h0_next (the band containing h)
//
// with h the altitude above a spherical Earth of radius kREarth (constants.hpp), h0 the band's
// base altitude, rho0 its nominal density and H its scale height. The 28 bands run from 0 km to
// the open top band 1000+ km.
//
// Out-of-table input, by design (both documented in docs/ekf.md):
//  - h > 1000 km: the top band's formula is used unchanged (rho keeps falling with H = 268 km);
//  - h < 0 (below the reference sphere, or NaN-free garbage from a bad state): the first band's
//    formula (h0 = 0, rho0 = 1.225 kg/m^3, H = 7.249 km), i.e. sea-level density extrapolated
//    exponentially. Callers that must reject such states check the radius themselves.
//  - NaN altitude: returns NaN (no band test is true for NaN; the first band is then evaluated,
//    and exp(NaN) is NaN), so a non-finite input can never produce a finite, plausible density.
//
// Flight-usable: noexcept, no heap, a fixed 28-entry table scanned with a fixed loop bound.
// Independent of the EKF so that the truth model can reuse it.
#pragma once

namespace cubecorr {

// One band of Vallado Table 8-4, in SI units (the table is in km and kg/m^3).
struct ExponentialBand {
  double h0_m;       // base altitude [m]
  double rho0_kgm3;  // nominal density at h0 [kg/m^3]
  double H_m;        // scale height [m]
};

inline constexpr int kExponentialBandCount = 28;

// Vallado (2013) Table 8-4, converted from km to m (values copied digit for digit).
inline constexpr ExponentialBand kExponentialBands[kExponentialBandCount] = {
    {0.0e3, 1.225, 7.249e3},         {25.0e3, 3.899e-2, 6.349e3},
    {30.0e3, 1.774e-2, 6.682e3},     {40.0e3, 3.972e-3, 7.554e3},
    {50.0e3, 1.057e-3, 8.382e3},     {60.0e3, 3.206e-4, 7.714e3},
    {70.0e3, 8.770e-5, 6.549e3},     {80.0e3, 1.905e-5, 5.799e3},
    {90.0e3, 3.396e-6, 5.382e3},     {100.0e3, 5.297e-7, 5.877e3},
    {110.0e3, 9.661e-8, 7.263e3},    {120.0e3, 2.438e-8, 9.473e3},
    {130.0e3, 8.484e-9, 12.636e3},   {140.0e3, 3.845e-9, 16.149e3},
    {150.0e3, 2.070e-9, 22.523e3},   {180.0e3, 5.464e-10, 29.740e3},
    {200.0e3, 2.789e-10, 37.105e3},  {250.0e3, 7.248e-11, 45.546e3},
    {300.0e3, 2.418e-11, 53.628e3},  {350.0e3, 9.518e-12, 53.298e3},
    {400.0e3, 3.725e-12, 58.515e3},  {450.0e3, 1.585e-12, 60.828e3},
    {500.0e3, 6.967e-13, 63.822e3},  {600.0e3, 1.454e-13, 71.835e3},
    {700.0e3, 3.614e-14, 88.667e3},  {800.0e3, 1.170e-14, 124.64e3},
    {900.0e3, 5.245e-15, 181.05e3},  {1000.0e3, 3.019e-15, 268.00e3},
};

// Index of the band whose formula applies at altitude_m [m]: the last band with h0 <= h,
// 0 for h < 0 (and for NaN), kExponentialBandCount - 1 above 1000 km.
int exponential_band(double altitude_m) noexcept;

// Density [kg/m^3] at altitude_m [m] above the reference sphere (formula above).
double exponential_density(double altitude_m) noexcept;

// Density [kg/m^3] and its altitude derivative d rho / d h = -rho / H [kg/m^4] of the band in
// use (the model is piecewise, so the derivative is that of the active band's formula; the
// density itself is discontinuous at band edges by up to a few per cent, as in the table).
double exponential_density(double altitude_m, double* drho_dh) noexcept;

}  // namespace cubecorr
