#include "cubecorr/gravity_zonal.hpp"

#include <cmath>

namespace cubecorr {

namespace {

constexpr int clamp_degree(const int max_degree) noexcept {
  return max_degree < 0 ? 0 : (max_degree > kMaxZonalDegree ? kMaxZonalDegree : max_degree);
}

// Coefficients of Bonnet's recursion n P_n = (2n-1) s P_{n-1} - (n-1) P_{n-2}, divided by n
// at compile time so that the hot loop has no division (index n = 0..6; 0 and 1 unused).
constexpr double kBonnetA[kMaxZonalDegree + 1] = {0.0, 0.0, 3.0 / 2.0, 5.0 / 3.0,
                                                  7.0 / 4.0, 9.0 / 5.0, 11.0 / 6.0};
constexpr double kBonnetB[kMaxZonalDegree + 1] = {0.0, 0.0, 1.0 / 2.0, 2.0 / 3.0,
                                                  3.0 / 4.0, 4.0 / 5.0, 5.0 / 6.0};
// J_n by degree (constants.hpp, EGM2008), as a table for the loop.
constexpr double kJn[kMaxZonalDegree + 1] = {0.0, 0.0, kJ2, kJ3, kJ4, kJ5, kJ6};

// The sum up to a compile-time degree, so that the fixed loop unrolls completely (the truth
// propagator calls this ~9000 times per simulated day).
template <int NMax>
Vec3 zonal_acceleration_upto(const Vec3& r_eci, const double mu, const double r_ref) noexcept {
  static_assert(NMax >= 0 && NMax <= kMaxZonalDegree, "degree out of range");
  // r and 1/r^2 are independent (sqrt and divide overlap), 1/r = r / r^2 follows with a multiply:
  // this function sits on the serial chain of the Runge-Kutta stages, so latency counts.
  const double r2 = r_eci.squaredNorm();
  const double r = std::sqrt(r2);
  const double inv_r2 = 1.0 / r2;
  const double inv_r = r * inv_r2;
  const Vec3 r_hat = r_eci * inv_r;
  const double s = r_hat.z();  // sin(geocentric latitude)
  const double mu_r2 = mu * inv_r2;
  const double rr = r_ref * inv_r;

  // Each zonal term is the gradient of U_n = -mu J_n R^n r^-(n+1) P_n(s), with
  // grad s = (z_hat - s r_hat)/r:
  //   a_n = mu J_n R^n / r^(n+2) [((n+1) P_n + s P_n') r_hat - P_n' z_hat]
  // (Montenbruck & Gill, Satellite Orbits, Sec. 3.2, geopotential restricted to m = 0).
  // Legendre polynomials by Bonnet's recursion n P_n = (2n-1) s P_{n-1} - (n-1) P_{n-2} and
  // derivatives by P_n' = s P_{n-1}' + n P_{n-1} (the standard derivative recurrence).
  double p_nm2 = 1.0;   // P_0
  double p_nm1 = s;     // P_1
  double dp_nm1 = 1.0;  // P_1'
  double radial = 0.0;  // sum of the r_hat coefficients, in units of mu/r^2
  double polar = 0.0;   // sum of the z_hat coefficients, in units of mu/r^2
  double rr_n = rr;     // (R/r)^n, starting at n = 1
  for (int n = 2; n <= NMax; ++n) {
    const double dn = static_cast<double>(n);
    const double p_n = kBonnetA[n] * s * p_nm1 - kBonnetB[n] * p_nm2;
    const double dp_n = s * dp_nm1 + dn * p_nm1;
    rr_n *= rr;
    const double c = kJn[n] * rr_n;
    radial += c * ((dn + 1.0) * p_n + s * dp_n);
    polar -= c * dp_n;
    p_nm2 = p_nm1;
    p_nm1 = p_n;
    dp_nm1 = dp_n;
  }
  // Point mass -mu r_hat / r^2 plus the zonal sums.
  return mu_r2 * ((radial - 1.0) * r_hat + polar * Vec3::UnitZ());
}

}  // namespace

Vec3 zonal_acceleration(const Vec3& r_eci, const int max_degree, const double mu,
                        const double r_ref) noexcept {
  switch (clamp_degree(max_degree)) {
    case 2: return zonal_acceleration_upto<2>(r_eci, mu, r_ref);
    case 3: return zonal_acceleration_upto<3>(r_eci, mu, r_ref);
    case 4: return zonal_acceleration_upto<4>(r_eci, mu, r_ref);
    case 5: return zonal_acceleration_upto<5>(r_eci, mu, r_ref);
    case 6: return zonal_acceleration_upto<6>(r_eci, mu, r_ref);
    default: return zonal_acceleration_upto<0>(r_eci, mu, r_ref);  // degrees 0 and 1
  }
}

double zonal_potential(const Vec3& r_eci, const int max_degree, const double mu,
                       const double r_ref) noexcept {
  const int n_max = clamp_degree(max_degree);
  const double r = r_eci.norm();
  const double inv_r = 1.0 / r;
  const double s = r_eci.z() * inv_r;
  double p_nm2 = 1.0;
  double p_nm1 = s;
  const double rr = r_ref * inv_r;
  double rr_n = rr;
  double sum = 0.0;
  for (int n = 2; n <= kMaxZonalDegree && n <= n_max; ++n) {
    const double p_n = kBonnetA[n] * s * p_nm1 - kBonnetB[n] * p_nm2;
    rr_n *= rr;
    sum += kJn[n] * rr_n * p_n;
    p_nm2 = p_nm1;
    p_nm1 = p_n;
  }
  // Montenbruck & Gill Sec. 3.2 (zonal part): U = mu/r [1 - sum J_n (R/r)^n P_n(sin phi)].
  return mu * inv_r * (1.0 - sum);
}

}  // namespace cubecorr
