// Onboard EKF (see ekf.hpp for the model and docs/ekf.md for the derivations and tuning).
#include "cubecorr/ekf.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>

#include "cubecorr/atmosphere_exponential.hpp"
#include "cubecorr/mean_osc.hpp"
#include "cubecorr/rtn_frame.hpp"

namespace cubecorr {

namespace {

using Mat32 = Eigen::Matrix<double, 3, 2>;
using Vec6m = Eigen::Matrix<double, kEkfMeasDim, 1>;
using Mat6m = Eigen::Matrix<double, kEkfMeasDim, kEkfMeasDim>;

// Below this |z_t x N| the command is taken as (anti-)normal and x_t is built from R instead:
// 1e-3 rad keeps the cross product well conditioned (relative rounding < 1e-13).
// |R - (R . z_t) z_t| below which a command counts as radial (within ~1e-3 rad of +-R).
constexpr double kRadialCommandTol = 1e-3;

// Smallest radius a state may have [m]: half the Earth's radius, as the truth propagator.
constexpr double kMinRadius = 0.5 * kREarth;

// [a]x, the cross-product matrix: skew(a) b = a x b.
Mat3 skew(const Vec3& a) {
  Mat3 s;
  s << 0.0, -a(2), a(1), a(2), 0.0, -a(0), -a(1), a(0), 0.0;
  return s;
}

bool finite(const EkfVec& x) { return x.allFinite(); }

// Thruster frame of a non-zero command u (ekf.hpp): columns x_t, y_t, z_t in RTN. x_t is R
// made perpendicular to z_t: continuous over every direction in the T-N plane, where all
// planned arcs lie (tangential, normal, oblique). The earlier unit(z_t x N) turned by up to
// 90 deg between two normal arcs whose small T corrections had opposite signs, so one bias
// estimate tilted them different ways and its compensation made them worse (docs/ekf.md).
Mat3 thruster_frame(const Vec3& u_rtn) {
  const Vec3 z = u_rtn.normalized();
  Vec3 xt = Vec3::UnitX() - z(0) * z;  // R minus its z_t part
  if (xt.norm() < kRadialCommandTol) xt = Vec3::UnitZ() - z(2) * z;  // N, for a radial command
  xt.normalize();
  Mat3 f;
  f.col(0) = xt;
  f.col(1) = z.cross(xt);
  f.col(2) = z;
  return f;
}

// w(u, b) and dw/db (3x2) in RTN.
Vec3 thrust_rtn_and_partial(const Vec3& u_rtn, const Vec2& b, Mat32* dw_db) {
  const double mag = u_rtn.norm();
  if (!(mag > 0.0)) {
    if (dw_db != nullptr) dw_db->setZero();
    return Vec3::Zero();
  }
  const Mat3 f = thruster_frame(u_rtn);
  const double c1 = std::cos(b(0));
  const double s1 = std::sin(b(0));
  const double c2 = std::cos(b(1));
  const double s2 = std::sin(b(1));
  // Direction (s1 c2, s2, c1 c2) in (x_t, y_t, z_t).
  const Vec3 w = mag * (f.col(2) * (c1 * c2) + f.col(0) * (s1 * c2) + f.col(1) * s2);
  if (dw_db != nullptr) {
    dw_db->col(0) = mag * (f.col(2) * (-s1 * c2) + f.col(0) * (c1 * c2));
    dw_db->col(1) = mag * (f.col(2) * (-c1 * s2) + f.col(0) * (-s1 * s2) + f.col(1) * c2);
  }
  return w;
}

// Point mass + J2 acceleration and its gradient G = da/dr.
// a = -mu r / r^3 + c / r^5 D(s) r, c = -3/2 J2 mu R^2, s = z^2/r^2, D = diag(1-5s, 1-5s, 3-5s)
// (the J2 term of Montenbruck & Gill §3.2, eq. 3.13 differentiated; in Cartesian form as e.g.
// Vallado §8.6.1). Gradient: point mass mu/r^3 (3 rhat rhat^T - I); J2 term
// c r^-5 (D - 5 r grad(s)^T) - 5 c r^-7 (D r) r^T with grad(s) = 2z/r^2 e_z - 2 z^2/r^4 r.
Vec3 gravity_j2(const EkfConfig& cfg, const Vec3& r, Mat3* G) {
  const double r2 = r.squaredNorm();
  const double rn = std::sqrt(r2);
  const double r3 = r2 * rn;
  const double r5 = r3 * r2;
  const double z = r(2);
  const double s = z * z / r2;
  const double c = -1.5 * cfg.j2 * cfg.mu * cfg.r_ref * cfg.r_ref;
  const Vec3 d(1.0 - 5.0 * s, 1.0 - 5.0 * s, 3.0 - 5.0 * s);
  const Vec3 g = d.cwiseProduct(r);
  const Vec3 a = -cfg.mu / r3 * r + (c / r5) * g;
  if (G != nullptr) {
    const Vec3 rhat = r / rn;
    Vec3 grad_s = (-2.0 * z * z / (r2 * r2)) * r;
    grad_s(2) += 2.0 * z / r2;
    Mat3 dg = d.asDiagonal();
    dg -= 5.0 * r * grad_s.transpose();
    *G = (cfg.mu / r3) * (3.0 * rhat * rhat.transpose() - Mat3::Identity()) + (c / r5) * dg -
         (5.0 * c / (r5 * r2)) * g * r.transpose();
  }
  return a;
}

}  // namespace

Vec3 ekf_thrust_rtn(const Vec3& thrust_cmd_rtn, const Vec2& bias) noexcept {
  return thrust_rtn_and_partial(thrust_cmd_rtn, bias, nullptr);
}

void ekf_dynamics(const EkfConfig& c, const EkfVec& x, const Vec3& thrust_rtn, EkfVec* xdot,
                  EkfMatTop* a_top) noexcept {
  const Vec3 r = x.segment<3>(kEkfIdxR);
  const Vec3 v = x.segment<3>(kEkfIdxV);
  const Vec2 b = x.segment<2>(kEkfIdxBias);
  const double k = x(kEkfIdxDrag);

  // Gravity.
  Mat3 G;
  Vec3 acc = gravity_j2(c, r, a_top != nullptr ? &G : nullptr);

  // Drag with a co-rotating atmosphere (Vallado §8.6.2): v_rel = v - w x r.
  const Vec3 omega(0.0, 0.0, c.omega_earth);
  const Vec3 vrel = v - omega.cross(r);
  const double vrel_n = vrel.norm();
  const double rn = r.norm();
  double drho_dh = 0.0;
  const double rho = exponential_density(rn - c.r_ref, &drho_dh);
  const double half_b = 0.5 * c.ballistic_m2kg;
  const Vec3 drag_nominal = -half_b * rho * vrel_n * vrel;  // k = 1 drag [m/s^2]
  acc += k * drag_nominal;

  // Thrust: a = C w(u, b), C = [R T N] of the current state.
  const RtnFrame rtn = rtn_frame(r, v);
  const double hn = rtn.h_norm_m2ps;
  const Vec3& R = rtn.r_hat;
  const Vec3& N = rtn.n_hat;
  const Vec3& T = rtn.t_hat;
  Mat32 dw_db;
  const Vec3 w = thrust_rtn_and_partial(thrust_rtn, b, a_top != nullptr ? &dw_db : nullptr);
  acc += rtn.to_eci(w);

  if (xdot != nullptr) {
    xdot->segment<3>(kEkfIdxR) = v;
    xdot->segment<3>(kEkfIdxV) = acc;
    xdot->segment<3>(kEkfIdxBias).setZero();  // bias (2) and k_drag: constants
  }
  if (a_top == nullptr) return;

  EkfMatTop& A = *a_top;
  A.setZero();
  A.block<3, 3>(0, kEkfIdxV).setIdentity();  // dr'/dv

  // Drag partials. d(|vr| vr)/d vr = |vr| I + vr vr^T / |vr|; d vr / dr = -[w]x.
  Mat3 dq_dvrel = vrel_n * Mat3::Identity();
  if (vrel_n > 0.0) dq_dvrel += vrel * vrel.transpose() / vrel_n;
  const Mat3 dad_dv = -k * half_b * rho * dq_dvrel;
  const Mat3 dad_dr = -k * half_b * drho_dh * vrel_n * vrel * R.transpose() - dad_dv * skew(omega);

  // Thrust partials through the RTN frame: dR/dr = (I - R R^T)/|r|; dN = (I - N N^T)/|h| dh with
  // dh/dr = -[v]x, dh/dv = [r]x; dT = -[R]x dN + [N]x dR (T = N x R).
  const Mat3 dR_dr = (Mat3::Identity() - R * R.transpose()) / rn;
  const Mat3 pN = (Mat3::Identity() - N * N.transpose()) / hn;
  const Mat3 dN_dr = -pN * skew(v);
  const Mat3 dN_dv = pN * skew(r);
  const Mat3 dT_dr = -skew(R) * dN_dr + skew(N) * dR_dr;
  const Mat3 dT_dv = -skew(R) * dN_dv;
  const Mat3 dat_dr = w(0) * dR_dr + w(1) * dT_dr + w(2) * dN_dr;
  const Mat3 dat_dv = w(1) * dT_dv + w(2) * dN_dv;
  Mat3 C;
  C.col(0) = R;
  C.col(1) = T;
  C.col(2) = N;

  A.block<3, 3>(3, kEkfIdxR) = G + dad_dr + dat_dr;
  A.block<3, 3>(3, kEkfIdxV) = dad_dv + dat_dv;
  A.block<3, 2>(3, kEkfIdxBias) = C * dw_db;
  A.block<3, 1>(3, kEkfIdxDrag) = drag_nominal;
}

namespace {

// Derivative of the augmented state (x, Phi_top): x' = f(x), Phi_top' = A_top Phi with
// Phi = [Phi_top; 0 I3] (the bias and drag rows of Phi never change).
struct Augmented {
  EkfVec x;
  EkfMatTop phi;  // rows 0..5 of Phi
};

void augmented_rhs(const EkfConfig& c, const Vec3& u, const Augmented& y, Augmented* dy) {
  EkfMatTop A;
  ekf_dynamics(c, y.x, u, &dy->x, &A);
  // A_top Phi = A[:, 0:6] Phi_top + A[:, 6:9] [0 I3]. Rows 0..2 of A are [0 I 0]: Phi_r' = Phi_v.
  dy->phi.topRows<3>() = y.phi.bottomRows<3>();
  dy->phi.bottomRows<3>().noalias() = A.block<3, 6>(3, 0) * y.phi;
  dy->phi.block<3, 3>(3, kEkfIdxBias) += A.block<3, 3>(3, kEkfIdxBias);
}

bool state_ok(const EkfVec& x) {
  if (!finite(x)) return false;
  const Vec3 r = x.segment<3>(kEkfIdxR);
  const Vec3 v = x.segment<3>(kEkfIdxV);
  return r.norm() >= kMinRadius && r.cross(v).norm() > 0.0;
}

}  // namespace

namespace {

// The substep count and size of a propagation over dt_s (checks of ekf_propagate).
Status propagate_setup(const EkfConfig& c, const EkfVec& x, const double dt_s,
                       const Vec3& thrust_rtn, int* n_out, double* h_out) {
  if (!finite(x) || !thrust_rtn.allFinite() || !std::isfinite(dt_s)) return Status::kNonFinite;
  if (dt_s < 0.0) return Status::kBadDuration;
  if (!state_ok(x)) return Status::kBadRadius;
  const double n_real = std::ceil(dt_s / c.h_max_s);
  if (!(n_real <= static_cast<double>(kEkfMaxSubsteps))) return Status::kBadDuration;
  const int n = static_cast<int>(n_real);
  *n_out = n;
  *h_out = n > 0 ? dt_s / n : 0.0;
  return Status::kOk;
}

// One classic RK4 step (Montenbruck & Gill §4.1.1) of size h on the augmented system. The one
// step of ekf_propagate's loop and of the resumable Ekf::predict_steps: the same operations in
// the same order, so a run split over calls gives the same doubles.
void rk4_step(const EkfConfig& c, const Vec3& thrust_rtn, const double h, Augmented* y_io) {
  Augmented& y = *y_io;
  Augmented k1;
  Augmented k2;
  Augmented k3;
  Augmented k4;
  Augmented tmp;
  augmented_rhs(c, thrust_rtn, y, &k1);
  tmp.x = y.x + (0.5 * h) * k1.x;
  tmp.phi = y.phi + (0.5 * h) * k1.phi;
  augmented_rhs(c, thrust_rtn, tmp, &k2);
  tmp.x = y.x + (0.5 * h) * k2.x;
  tmp.phi = y.phi + (0.5 * h) * k2.phi;
  augmented_rhs(c, thrust_rtn, tmp, &k3);
  tmp.x = y.x + h * k3.x;
  tmp.phi = y.phi + h * k3.phi;
  augmented_rhs(c, thrust_rtn, tmp, &k4);
  y.x += (h / 6.0) * (k1.x + 2.0 * k2.x + 2.0 * k3.x + k4.x);
  y.phi += (h / 6.0) * (k1.phi + 2.0 * k2.phi + 2.0 * k3.phi + k4.phi);
}

void full_phi(const EkfMatTop& top, EkfMat* phi) {
  phi->topRows<6>() = top;
  phi->bottomRows<3>().setZero();
  phi->block<3, 3>(6, 6).setIdentity();
}

}  // namespace

Status ekf_propagate(const EkfConfig& c, const EkfVec& x, const double dt_s,
                     const Vec3& thrust_rtn, EkfVec* x_out, EkfMat* phi) noexcept {
  int n = 0;
  double h = 0.0;
  const Status s = propagate_setup(c, x, dt_s, thrust_rtn, &n, &h);
  if (!ok(s)) return s;
  Augmented y{x, EkfMatTop::Zero()};
  y.phi.leftCols<6>().setIdentity();
  for (int step = 0; step < n; ++step) rk4_step(c, thrust_rtn, h, &y);  // n <= kEkfMaxSubsteps
  if (!state_ok(y.x) || !y.phi.allFinite()) return Status::kBadRadius;
  *x_out = y.x;
  if (phi != nullptr) full_phi(y.phi, phi);
  return Status::kOk;
}

int ekf_substeps(const EkfConfig& c, const std::int64_t dt_ns) noexcept {
  const double dt = static_cast<double>(dt_ns) * 1e-9;  // as Ekf::predict
  const double n = std::ceil(dt / c.h_max_s);
  if (!(n >= 0.0 && n <= static_cast<double>(kEkfMaxSubsteps))) return -1;
  return static_cast<int>(n);
}

EkfMat ekf_process_noise(const EkfConfig& c, const double dt_s) noexcept {
  // Bar-Shalom et al. (2001) §6.2.2: continuous white-noise acceleration, per axis
  // [dt^3/3, dt^2/2; dt^2/2, dt] q_a; random walks q dt on the bias and drag scale.
  const double qa = c.q_accel_m2s3;
  const double dt2 = dt_s * dt_s;
  EkfMat Q = EkfMat::Zero();
  const Mat3 I = Mat3::Identity();
  Q.block<3, 3>(kEkfIdxR, kEkfIdxR) = (qa * dt2 * dt_s / 3.0) * I;
  Q.block<3, 3>(kEkfIdxR, kEkfIdxV) = (qa * dt2 / 2.0) * I;
  Q.block<3, 3>(kEkfIdxV, kEkfIdxR) = (qa * dt2 / 2.0) * I;
  Q.block<3, 3>(kEkfIdxV, kEkfIdxV) = (qa * dt_s) * I;
  Q(kEkfIdxBias, kEkfIdxBias) = c.q_bias_rad2s * dt_s;
  Q(kEkfIdxBias + 1, kEkfIdxBias + 1) = c.q_bias_rad2s * dt_s;
  Q(kEkfIdxDrag, kEkfIdxDrag) = c.q_drag_1s * dt_s;
  return Q;
}

Eigen::Matrix<double, kEkfMeasDim, kEkfMeasDim> ekf_measurement_noise(
    const EkfConfig& c) noexcept {
  Vec6m d;
  const double sr = c.sigma_pos_m * c.sigma_pos_m;
  const double sv = c.sigma_vel_mps * c.sigma_vel_mps;
  d << sr, sr, sr, sv, sv, sv;
  return d.asDiagonal();
}

Status check_ekf_config(const EkfConfig& c, const char** message) noexcept {
  const char* msg = nullptr;
  Status s = Status::kOk;
  const double fields[] = {c.mu,           c.j2,           c.r_ref,          c.omega_earth,
                           c.ballistic_m2kg, c.h_max_s,    c.q_accel_m2s3,   c.q_bias_rad2s,
                           c.q_drag_1s,    c.sigma_pos_m,  c.sigma_vel_mps};
  bool all_finite = true;
  for (const double f : fields) all_finite = all_finite && std::isfinite(f);
  if (!all_finite) {
    s = Status::kNonFinite;
    msg = "EkfConfig: every field except gate_nis must be finite (no NaN or Inf)";
  } else if (std::isnan(c.gate_nis) || !(c.gate_nis > 0.0)) {
    s = Status::kBadTolerance;
    msg = "EkfConfig.gate_nis must be > 0 (chi-square threshold; +inf disables gating)";
  } else if (!(c.mu > 0.0)) {
    s = Status::kBadTolerance;
    msg = "EkfConfig.mu must be > 0 m^3/s^2";
  } else if (!(c.r_ref > 0.0)) {
    s = Status::kBadTolerance;
    msg = "EkfConfig.r_ref must be > 0 m";
  } else if (!(c.j2 >= 0.0 && c.j2 < 0.1)) {
    s = Status::kBadTolerance;
    msg = "EkfConfig.j2 must be in [0, 0.1)";
  } else if (!(std::fabs(c.omega_earth) < 1e-3)) {
    s = Status::kBadTolerance;
    msg = "EkfConfig.omega_earth must satisfy |omega_earth| < 1e-3 rad/s";
  } else if (!(c.ballistic_m2kg >= 0.0 && c.ballistic_m2kg <= 10.0)) {
    s = Status::kBadTolerance;
    msg = "EkfConfig.ballistic_m2kg (Cd A / m) must be in [0, 10] m^2/kg";
  } else if (!(c.h_max_s > 0.0 && c.h_max_s <= kEkfMaxStep)) {
    s = Status::kBadDuration;
    msg = "EkfConfig.h_max_s must be in (0, 60] s";
  } else if (!(c.q_accel_m2s3 >= 0.0 && c.q_bias_rad2s >= 0.0 && c.q_drag_1s >= 0.0)) {
    s = Status::kBadTolerance;
    msg = "EkfConfig.q_accel_m2s3, q_bias_rad2s, q_drag_1s must be >= 0";
  } else if (!(c.sigma_pos_m > 0.0 && c.sigma_vel_mps > 0.0)) {
    s = Status::kBadTolerance;
    msg = "EkfConfig.sigma_pos_m and sigma_vel_mps must be > 0";
  }
  if (message != nullptr) *message = msg;
  return s;
}

Status Ekf::init(const EkfConfig& c) noexcept {
  const Status s = check_ekf_config(c);
  if (!ok(s)) return s;
  cfg_ = c;
  configured_ = true;
  ready_ = false;
  counters_ = EkfCounters{};
  last_update_ = EkfUpdateResult::kNone;
  last_nis_ = std::numeric_limits<double>::quiet_NaN();
  return Status::kOk;
}

Status Ekf::reset(const EkfVec& x0, const EkfMat& P0, const std::int64_t t0_ns) noexcept {
  if (!configured_) return Status::kBadTolerance;
  if (!finite(x0) || !P0.allFinite()) return Status::kNonFinite;
  if (!state_ok(x0)) return Status::kBadRadius;
  // Symmetric to rounding (relative 1e-12 of the largest entry) and positive definite.
  const double scale = P0.cwiseAbs().maxCoeff();
  if (!((P0 - P0.transpose()).cwiseAbs().maxCoeff() <= 1e-12 * scale)) {
    return Status::kBadTolerance;
  }
  const Eigen::LLT<EkfMat> llt(P0);
  if (llt.info() != Eigen::Success) return Status::kBadTolerance;
  x_ = x0;
  P_ = 0.5 * (P0 + P0.transpose());
  t_ns_ = t0_ns;
  ready_ = true;
  run_active_ = false;  // a predict in progress is abandoned
  last_update_ = EkfUpdateResult::kNone;
  last_nis_ = std::numeric_limits<double>::quiet_NaN();
  return Status::kOk;
}

Status Ekf::predict(const std::int64_t t_ns, const Vec3& thrust_cmd_rtn) noexcept {
  const Status s = predict_begin(t_ns, thrust_cmd_rtn);
  if (!ok(s)) return s;
  int taken = 0;
  return predict_steps(kEkfMaxSubsteps, &taken);
}

Status Ekf::predict_begin(const std::int64_t t_ns, const Vec3& thrust_cmd_rtn) noexcept {
  run_active_ = false;
  if (!ready_) return Status::kBadRadius;
  if (t_ns < t_ns_) {
    ++counters_.predicts_rejected;
    return Status::kBadDuration;
  }
  // Exact in double for intervals below 2^53 ns (104 days).
  const double dt = static_cast<double>(t_ns - t_ns_) * 1e-9;
  int n = 0;
  double h = 0.0;
  const Status s = propagate_setup(cfg_, x_, dt, thrust_cmd_rtn, &n, &h);
  if (!ok(s)) {
    ++counters_.predicts_rejected;
    return s;
  }
  run_x_ = x_;
  run_phi_.setZero();
  run_phi_.leftCols<6>().setIdentity();
  run_u_ = thrust_cmd_rtn;
  run_dt_s_ = dt;
  run_h_s_ = h;
  run_n_ = n;
  run_k_ = 0;
  run_t_ns_ = t_ns;
  run_active_ = true;
  return Status::kOk;
}

Status Ekf::predict_steps(const int max_steps, int* const taken) noexcept {
  *taken = 0;
  if (!run_active_) return Status::kOk;
  Augmented y{run_x_, run_phi_};
  int k = 0;
  for (; k < max_steps && k < kEkfMaxSubsteps && run_k_ < run_n_; ++k, ++run_k_) {
    rk4_step(cfg_, run_u_, run_h_s_, &y);
  }
  *taken = k;
  run_x_ = y.x;
  run_phi_ = y.phi;
  if (run_k_ < run_n_) return Status::kOk;  // more to do: x, P, t unchanged until the last step
  run_active_ = false;
  if (!state_ok(y.x) || !y.phi.allFinite()) {
    ++counters_.predicts_rejected;
    return Status::kBadRadius;
  }
  EkfMat phi;
  full_phi(y.phi, &phi);
  EkfMat P_new = phi * P_ * phi.transpose() + ekf_process_noise(cfg_, run_dt_s_);
  P_new = (0.5 * (P_new + P_new.transpose())).eval();  // eval: no aliasing through transpose()
  if (!P_new.allFinite()) {
    ++counters_.predicts_rejected;
    return Status::kNonFinite;
  }
  x_ = y.x;
  P_ = P_new;
  t_ns_ = run_t_ns_;
  ++counters_.predicts;
  return Status::kOk;
}

Status Ekf::update_gnss(const GnssMeasurement& m) noexcept {
  if (!ready_) {
    last_update_ = EkfUpdateResult::kNotReady;
    return Status::kBadRadius;
  }
  if (!m.r_eci.allFinite() || !m.v_eci.allFinite()) {
    ++counters_.meas_non_finite;
    last_update_ = EkfUpdateResult::kNonFinite;
    return Status::kNonFinite;
  }
  if (m.t_ns != t_ns_) {
    ++counters_.meas_bad_time;
    last_update_ = EkfUpdateResult::kBadTime;
    return Status::kBadDuration;
  }
  Vec6m y;
  y.head<3>() = m.r_eci - x_.segment<3>(kEkfIdxR);
  y.tail<3>() = m.v_eci - x_.segment<3>(kEkfIdxV);
  const Mat6m R = ekf_measurement_noise(cfg_);
  const Mat6m S = P_.topLeftCorner<6, 6>() + R;  // H P H^T + R with H = [I6 0]
  const Eigen::LLT<Mat6m> llt(S);
  if (llt.info() != Eigen::Success) {
    ++counters_.meas_numerical;
    last_update_ = EkfUpdateResult::kNumerical;
    return Status::kNonFinite;
  }
  const double nis = y.dot(llt.solve(y));
  if (!std::isfinite(nis)) {
    ++counters_.meas_numerical;
    last_update_ = EkfUpdateResult::kNumerical;
    return Status::kNonFinite;
  }
  last_nis_ = nis;
  if (nis > cfg_.gate_nis) {
    ++counters_.meas_gated;
    last_update_ = EkfUpdateResult::kGated;
    return Status::kOk;
  }
  // K = P H^T S^-1 = (S^-1 H P)^T (S and P symmetric).
  const Eigen::Matrix<double, kEkfStateDim, kEkfMeasDim> K =
      llt.solve(P_.topRows<6>()).transpose();
  EkfMat ikh = EkfMat::Identity();
  ikh.leftCols<6>() -= K;  // I - K H
  EkfMat P_new = ikh * P_ * ikh.transpose() + K * R * K.transpose();  // Joseph form
  P_new = (0.5 * (P_new + P_new.transpose())).eval();
  const EkfVec x_new = x_ + K * y;
  if (!P_new.allFinite() || !finite(x_new)) {
    ++counters_.meas_numerical;
    last_update_ = EkfUpdateResult::kNumerical;
    return Status::kNonFinite;
  }
  x_ = x_new;
  P_ = P_new;
  ++counters_.meas_accepted;
  last_update_ = EkfUpdateResult::kAccepted;
  return Status::kOk;
}

CartesianState Ekf::cartesian() const noexcept {
  CartesianState s;
  s.r_eci = x_.segment<3>(kEkfIdxR);
  s.v_eci = x_.segment<3>(kEkfIdxV);
  return s;
}

Vec2 Ekf::pointing_bias_sigma() const noexcept {
  // P is kept symmetric positive definite, so a negative diagonal is rounding only: read 0
  // rather than a NaN sigma.
  return Vec2(std::sqrt(std::max(P_(kEkfIdxBias, kEkfIdxBias), 0.0)),
              std::sqrt(std::max(P_(kEkfIdxBias + 1, kEkfIdxBias + 1), 0.0)));
}

Status Ekf::mean_elements(MeanElements* out) const noexcept {
  if (!ready_) return Status::kBadRadius;
  QnsElements osc;
  const Status s = cartesian_to_qns(cartesian(), cfg_.mu, &osc);
  if (!ok(s)) return s;
  return osculating_to_mean(osc, out, cfg_.j2, cfg_.r_ref);
}

}  // namespace cubecorr
