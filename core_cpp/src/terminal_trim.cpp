// Terminal trim (terminal_trim.hpp; method in docs/closed-loop.md).
#include "cubecorr/terminal_trim.hpp"

#include <Eigen/Cholesky>
#include <cmath>

#include "cubecorr/constants.hpp"
#include "cubecorr/j2_secular.hpp"

namespace cubecorr {

namespace {

bool finite_elements(const MeanElements& m) {
  return std::isfinite(m.a) && std::isfinite(m.ex) && std::isfinite(m.ey) &&
         std::isfinite(m.i) && std::isfinite(m.raan) && std::isfinite(m.u);
}

// Free-motion transition of the relative state over tau (header comment).
struct TrimDynamics {
  double a{0.0};
  double lam_a{0.0}, lam_i{0.0};  // d(x1)/dt per x0 [1/s], per x4 [1/s]
  double iy_a{0.0}, iy_i{0.0};    // d(x5)/dt per x0, per x4 [1/s]
  double w{0.0};                  // argp_dot [rad/s]
  double u_dot{0.0};              // [rad/s]

  Mat6 phi(const double tau) const {
    Mat6 p = Mat6::Identity();
    p(1, 0) = lam_a * tau;
    p(1, 4) = lam_i * tau;
    p(5, 0) = iy_a * tau;
    p(5, 4) = iy_i * tau;
    const double c = std::cos(w * tau), s = std::sin(w * tau);
    p(2, 2) = c;
    p(2, 3) = -s;
    p(3, 2) = s;
    p(3, 3) = c;
    return p;
  }
};

Status trim_dynamics(const MeanElements& target, TrimDynamics* d) {
  constexpr double kDa = 10.0;  // [m]
  constexpr double kDi = 1e-5;  // [rad]
  const double e = std::hypot(target.ex, target.ey);
  J2Rates r0{}, ap{}, am{}, ip{}, im{};
  Status s = j2_secular_rates(target.a, e, target.i, &r0);
  if (!ok(s)) return s;
  s = j2_secular_rates(target.a + kDa, e, target.i, &ap);
  if (!ok(s)) return s;
  s = j2_secular_rates(target.a - kDa, e, target.i, &am);
  if (!ok(s)) return s;
  s = j2_secular_rates(target.a, e, target.i + kDi, &ip);
  if (!ok(s)) return s;
  s = j2_secular_rates(target.a, e, target.i - kDi, &im);
  if (!ok(s)) return s;
  const double ci = std::cos(target.i), si = std::sin(target.i);
  const double lam_da = ((ap.u_dot - am.u_dot) + ci * (ap.raan_dot - am.raan_dot)) / (2 * kDa);
  const double lam_di = ((ip.u_dot - im.u_dot) + ci * (ip.raan_dot - im.raan_dot)) / (2 * kDi);
  const double ra_da = (ap.raan_dot - am.raan_dot) / (2.0 * kDa);
  const double ra_di = (ip.raan_dot - im.raan_dot) / (2.0 * kDi);
  d->a = target.a;
  d->lam_a = target.a * lam_da;
  d->lam_i = lam_di;
  d->iy_a = target.a * si * ra_da;
  d->iy_i = si * ra_di;
  d->w = r0.argp_dot;
  d->u_dot = r0.u_dot;
  return Status::kOk;
}

// The impulse control matrix B(u) [m per m/s] (header comment).
Mat63 trim_control(const double a, const double v, const double u) {
  const double g = a / v;
  const double c = std::cos(u), s = std::sin(u);
  Mat63 b = Mat63::Zero();
  b(0, 1) = 2.0 * g;
  b(1, 0) = -2.0 * g;
  b(2, 0) = s * g;
  b(2, 1) = 2.0 * c * g;
  b(3, 0) = -c * g;
  b(3, 1) = 2.0 * s * g;
  b(4, 2) = c * g;
  b(5, 2) = s * g;
  return b;
}

}  // namespace

Status trim_relative_state(const MeanElements& chaser, const MeanElements& target,
                           Vec6* const x_m) noexcept {
  if (x_m == nullptr) return Status::kFswBadArgument;
  if (!finite_elements(chaser) || !finite_elements(target)) return Status::kNonFinite;
  if (!(target.a > 0.0)) return Status::kFswBadArgument;
  const double a = target.a;
  const double draan = wrap_pi(chaser.raan - target.raan);
  (*x_m)(0) = chaser.a - target.a;
  (*x_m)(1) = a * (wrap_pi(chaser.u - target.u) + std::cos(target.i) * draan);
  (*x_m)(2) = a * (chaser.ex - target.ex);
  (*x_m)(3) = a * (chaser.ey - target.ey);
  (*x_m)(4) = a * (chaser.i - target.i);
  (*x_m)(5) = a * std::sin(target.i) * draan;
  return Status::kOk;
}

Status trim_first_dv(const MeanElements& estimate, const MeanElements& target,
                     const double time_to_end_s, const double interval_s,
                     const double last_start_s, const double horizon_s,
                     const double damping,
                     Vec3* const dv_rtn_mps, const double weight_time_s) noexcept {
  if (dv_rtn_mps == nullptr) return Status::kFswBadArgument;
  *dv_rtn_mps = Vec3::Zero();
  if (!std::isfinite(time_to_end_s) || !std::isfinite(interval_s) ||
      !std::isfinite(last_start_s) || !std::isfinite(damping) || std::isnan(horizon_s)) {
    return Status::kNonFinite;
  }
  if (!(interval_s > 0.0) || damping < 0.0 || !(horizon_s > 0.0) ||
      !(weight_time_s >= 0.0) || !std::isfinite(weight_time_s)) {
    return Status::kFswBadArgument;
  }
  if (last_start_s < 0.0 || time_to_end_s < last_start_s) return Status::kOk;  // none left
  Vec6 x{};
  Status s = trim_relative_state(estimate, target, &x);
  if (!ok(s)) return s;
  TrimDynamics dyn{};
  s = trim_dynamics(target, &dyn);
  if (!ok(s)) return s;
  const double v = std::sqrt(kMuEarth / target.a);
  const Vec6 y = dyn.phi(time_to_end_s) * x;
  // The estimate's own u carried along: where on the orbit each opportunity falls.
  Mat6 ggt = Mat6::Zero();
  Mat63 g0 = Mat63::Zero();
  int n = 0;
  for (int k = 0; k < kTrimMaxSlots; ++k) {
    const double tau = static_cast<double>(k) * interval_s;
    if (tau > last_start_s || tau > horizon_s) break;
    const Mat63 gk = dyn.phi(time_to_end_s - tau) *
                     trim_control(dyn.a, v, estimate.u + dyn.u_dot * tau);
    if (k == 0) g0 = gk;
    // Weighted least norm: min sum w_k |dv_k|^2 -> dv_k = -(1/w_k) G_k^T (sum G G^T / w)^-1 y.
    const double inv_w = weight_time_s > 0.0 ? std::exp(-tau / weight_time_s) : 1.0;
    ggt += inv_w * (gk * gk.transpose());
    ++n;
  }
  if (n == 0) return Status::kOk;
  const double lambda = damping * ggt.trace() / 6.0;
  const Mat6 m = ggt + lambda * Mat6::Identity();
  const Eigen::LDLT<Mat6> ldlt(m);
  if (ldlt.info() != Eigen::Success || !ldlt.isPositive()) return Status::kFswBadArgument;
  const Vec6 z = ldlt.solve(y);
  const Vec3 dv = -g0.transpose() * z;
  if (!dv.allFinite()) return Status::kNonFinite;
  *dv_rtn_mps = dv;
  return Status::kOk;
}

}  // namespace cubecorr
