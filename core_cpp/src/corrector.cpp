// Correctors of the flight-software tick (corrector.hpp; method in docs/closed-loop.md).
#include "cubecorr/corrector.hpp"

#include <cmath>

#include "cubecorr/gve.hpp"
#include "cubecorr/j2_secular.hpp"
#include "cubecorr/mean_osc.hpp"
#include "cubecorr/secular_rates.hpp"
#include "cubecorr/terminal_trim.hpp"

namespace cubecorr {

namespace {

bool finite_elements(const MeanElements& m) {
  return std::isfinite(m.a) && std::isfinite(m.ex) && std::isfinite(m.ey) &&
         std::isfinite(m.i) && std::isfinite(m.raan) && std::isfinite(m.u);
}

// First-order true argument of latitude from mean elements: the equation of the centre
// nu - M = 2 e sin M + O(e^2) (Vallado 4th ed. eq. 2-55 truncated) in quasi-nonsingular form.
double true_u_first_order(const MeanElements& m) {
  return m.u + 2.0 * (m.ex * std::sin(m.u) - m.ey * std::cos(m.u));
}

// Central-difference partials of the Kozai rates with respect to a [per m] and i [per rad].
struct RatePartials {
  double du_da{0.0}, du_di{0.0}, draan_da{0.0}, draan_di{0.0};
};

Status rate_partials(const MeanElements& m, RatePartials* out) {
  constexpr double kDa = 10.0;    // [m]: rates are smooth; 10 m keeps rounding below 1e-9
  constexpr double kDi = 1e-5;    // [rad]
  const double e = std::hypot(m.ex, m.ey);
  J2Rates ap{}, am{}, ip{}, im{};
  Status s = j2_secular_rates(m.a + kDa, e, m.i, &ap);
  if (!ok(s)) return s;
  s = j2_secular_rates(m.a - kDa, e, m.i, &am);
  if (!ok(s)) return s;
  s = j2_secular_rates(m.a, e, m.i + kDi, &ip);
  if (!ok(s)) return s;
  s = j2_secular_rates(m.a, e, m.i - kDi, &im);
  if (!ok(s)) return s;
  out->du_da = (ap.u_dot - am.u_dot) / (2.0 * kDa);
  out->draan_da = (ap.raan_dot - am.raan_dot) / (2.0 * kDa);
  out->du_di = (ip.u_dot - im.u_dot) / (2.0 * kDi);
  out->draan_di = (ip.raan_dot - im.raan_dot) / (2.0 * kDi);
  return Status::kOk;
}

// Second-order minus first-order (Kozai) secular rates of u and RAAN [rad/s] at (a, e, i).
Status extra_rates(const MeanElements& m, double* du_dot, double* draan_dot) {
  const double e = std::hypot(m.ex, m.ey);
  J2Rates k{};
  Status s = j2_secular_rates(m.a, e, m.i, &k);
  if (!ok(s)) return s;
  SecularRates r{};
  s = secular_rates_second_order(m.a, e, m.i, &r);
  if (!ok(s)) return s;
  *du_dot = r.u_dot - k.u_dot;
  *draan_dot = r.raan_dot - k.raan_dot;
  return Status::kOk;
}

}  // namespace

Status OpenLoopCorrector::decide(const DecisionInput& /*in*/, Adjustment* out) noexcept {
  if (out == nullptr) return Status::kFswBadArgument;
  *out = Adjustment{};
  return Status::kOk;
}

Status FeedbackCorrector::init(const FeedbackConfig& cfg) noexcept {
  const bool good = std::isfinite(cfg.replan_threshold_m) && cfg.replan_threshold_m > 0.0 &&
                    std::isfinite(cfg.damping_fraction) && cfg.damping_fraction >= 0.0 &&
                    std::isfinite(cfg.cap_fraction) && cfg.cap_fraction >= 0.0 &&
                    std::isfinite(cfg.cap_abs_mps) && cfg.cap_abs_mps >= 0.0 &&
                    std::isfinite(cfg.deadband_m) && cfg.deadband_m >= 0.0 &&
                    std::isfinite(cfg.trim_damping) && cfg.trim_damping >= 0.0 &&
                    std::isfinite(cfg.trim_max_dv_mps) && cfg.trim_max_dv_mps > 0.0 &&
                    !std::isnan(cfg.trim_horizon_s) && cfg.trim_horizon_s > 0.0 &&
                    std::isfinite(cfg.trim_weight_time_s) && cfg.trim_weight_time_s >= 0.0;
  if (!good) return Status::kFswBadConfig;
  cfg_ = cfg;
  return Status::kOk;
}

Status predicted_end_error_m(const MeanElements& estimate, const MeanElements& planned,
                             const double time_remaining_s, double* const miss_m) noexcept {
  if (miss_m == nullptr) return Status::kFswBadArgument;
  if (!finite_elements(estimate) || !finite_elements(planned) ||
      !std::isfinite(time_remaining_s)) {
    return Status::kNonFinite;
  }
  RatePartials p{};
  const Status s = rate_partials(planned, &p);
  if (!ok(s)) return s;
  const double t_rem = time_remaining_s > 0.0 ? time_remaining_s : 0.0;
  const double da = estimate.a - planned.a;
  const double di = estimate.i - planned.i;
  const double du = wrap_pi(true_u_first_order(estimate) - true_u_first_order(planned));
  const double draan = wrap_pi(estimate.raan - planned.raan);
  const double du_end = du + (p.du_da * da + p.du_di * di) * t_rem;
  const double draan_end = draan + (p.draan_da * da + p.draan_di * di) * t_rem;
  const double along = du_end + std::cos(planned.i) * draan_end;
  const double cross = std::sin(planned.i) * draan_end;
  *miss_m = planned.a * std::hypot(along, cross);
  return Status::kOk;
}

Status predicted_end_error_differential_m(const MeanElements& estimate,
                                          const MeanElements& planned, const Plan& plan,
                                          const double t_plan_s, const MeanElements& target,
                                          const double time_remaining_s,
                                          double* const miss_m) noexcept {
  if (miss_m == nullptr) return Status::kFswBadArgument;
  if (!finite_elements(estimate) || !finite_elements(planned) || !finite_elements(target) ||
      !std::isfinite(time_remaining_s) || !std::isfinite(t_plan_s)) {
    return Status::kNonFinite;
  }
  if (plan.n_arcs < 0 || plan.n_arcs > kPlanMaxArcs) return Status::kFswBadArgument;
  RatePartials p{};
  Status s = rate_partials(planned, &p);
  if (!ok(s)) return s;
  const double t_rem = time_remaining_s > 0.0 ? time_remaining_s : 0.0;
  double t_end = t_plan_s + t_rem;
  if (t_end > plan.window_s) t_end = plan.window_s;
  if (t_end < t_plan_s) t_end = t_plan_s;
  // Second-order drift the Kozai plan model misses over the rest of its path.
  double extra_u = 0.0, extra_raan = 0.0;
  double t_prev = t_plan_s;
  MeanElements seg = planned;
  for (int k = 0; k < plan.n_arcs; ++k) {  // bounded by kPlanMaxArcs
    const BurnArc& arc = plan.arcs[static_cast<std::size_t>(k)];
    if (arc.t_center_s <= t_plan_s) continue;
    const double t_c = arc.t_center_s < t_end ? arc.t_center_s : t_end;
    double du_dot = 0.0, draan_dot = 0.0;
    s = extra_rates(seg, &du_dot, &draan_dot);
    if (!ok(s)) return s;
    extra_u += du_dot * (t_c - t_prev);
    extra_raan += draan_dot * (t_c - t_prev);
    t_prev = t_c;
    seg = arc.waypoint;
    if (t_c >= t_end) break;
  }
  if (t_end > t_prev) {
    double du_dot = 0.0, draan_dot = 0.0;
    s = extra_rates(seg, &du_dot, &draan_dot);
    if (!ok(s)) return s;
    extra_u += du_dot * (t_end - t_prev);
    extra_raan += draan_dot * (t_end - t_prev);
  }
  MeanElements plan_end{};
  s = propagate_plan(plan, t_end, &plan_end);
  if (!ok(s)) return s;
  MeanElements target_end{};
  s = secular_propagate_second_order(target, t_rem, &target_end);
  if (!ok(s)) return s;
  const double da = estimate.a - planned.a;
  const double di = estimate.i - planned.i;
  // Mean u here, not the first-order true u of predicted_end_error_m: the plan's Kozai e-vector
  // turns (-1.6 rad in 30 days) while the estimate's and the slot's J3-frozen ones do not, so
  // 2 e |de| of the true-u difference (up to 4e-3 rad, measured) is a model artefact; the
  // estimate and the slot share their e-vector in the truth, and the plan closes in mean u.
  const double du = wrap_pi(estimate.u - planned.u);
  const double draan = wrap_pi(estimate.raan - planned.raan);
  const double du_end = du + (p.du_da * da + p.du_di * di) * t_rem + extra_u +
                        wrap_pi(plan_end.u - target_end.u);
  const double draan_end = draan + (p.draan_da * da + p.draan_di * di) * t_rem + extra_raan +
                           wrap_pi(plan_end.raan - target_end.raan);
  const double along = du_end + std::cos(target_end.i) * draan_end;
  const double cross = std::sin(target_end.i) * draan_end;
  *miss_m = target_end.a * std::hypot(along, cross);
  if (!std::isfinite(*miss_m)) return Status::kNonFinite;
  return Status::kOk;
}

Status retarget_gain(const Plan& plan, const double t_plan_s,
                     Eigen::Matrix<double, 2, 3>* const g) noexcept {
  if (g == nullptr) return Status::kFswBadArgument;
  MeanElements m{};
  Status s = propagate_plan(plan, t_plan_s, &m);
  if (!ok(s)) return s;
  QnsElements osc{};
  s = mean_to_osculating(m, &osc);
  if (!ok(s)) return s;
  Mat63 b{};
  s = gve_control_matrix(osc, &b);
  if (!ok(s)) return s;
  // B maps an acceleration to element rates, so for an impulse dx = B dv [m per m/s].
  g->row(0) = b.row(0);            // da per dv [m per m/s]
  g->row(1) = osc.a * b.row(3);    // a di per dv [m]
  return Status::kOk;
}

Status FeedbackCorrector::decide_trim(const DecisionInput& in, Adjustment* out) const noexcept {
  if (!in.have_target || !finite_elements(in.target)) return Status::kFswBadArgument;
  Vec6 x{};
  Status s = trim_relative_state(in.estimate, in.target, &x);
  if (!ok(s)) return s;
  out->predicted_miss_m = x.norm();
  Vec3 dv{};
  const bool weighted = cfg_.trim_weight_time_s > 0.0;
  s = trim_first_dv(in.estimate, in.target, in.time_to_window_end_s, in.trim_interval_s,
                    in.trim_last_start_s, weighted ? in.time_to_window_end_s : cfg_.trim_horizon_s,
                    cfg_.trim_damping, &dv, cfg_.trim_weight_time_s);
  if (!ok(s)) return s;
  const double size = dv.norm();
  if (size > cfg_.trim_max_dv_mps) dv *= cfg_.trim_max_dv_mps / size;
  out->dv_correction_rtn_mps = dv;
  return Status::kOk;
}

Status FeedbackCorrector::decide(const DecisionInput& in, Adjustment* out) noexcept {
  if (out == nullptr || in.plan == nullptr) return Status::kFswBadArgument;
  *out = Adjustment{};
  if (!finite_elements(in.estimate) || !finite_elements(in.planned)) return Status::kNonFinite;
  if (in.trim) return decide_trim(in, out);

  double miss = 0.0;
  Status s = in.have_target
                 ? predicted_end_error_differential_m(in.estimate, in.planned, *in.plan,
                                                      in.t_plan_s, in.target,
                                                      in.time_to_window_end_s, &miss)
                 : predicted_end_error_m(in.estimate, in.planned, in.time_to_window_end_s,
                                         &miss);
  if (!ok(s)) return s;
  out->predicted_miss_m = miss;
  if (in.replan_allowed && miss > cfg_.replan_threshold_m) {
    out->request_replan = true;
    return Status::kOk;  // the new plan starts from the estimate; no arc correction now
  }
  if (!in.before_arc || in.arc_index < 0 || in.arc_index >= in.plan->n_arcs) {
    return Status::kOk;
  }

  // Re-target the waypoint after the next arc in (a, i). An impulse dv changes the osculating
  // elements by B dv (gve_control_matrix is d(x_dot)/d(f), i.e. dx per unit dv for an impulse);
  // a finite arc integrates the same rows over the arc, so the gain at the arc centre is exact
  // to the arc's curvature (a sinc(phi) <= 1.1 % loss for the 15 deg half-arcs).
  const BurnArc& arc = in.plan->arcs[static_cast<std::size_t>(in.arc_index)];
  Eigen::Matrix<double, 2, 3> g{};
  s = retarget_gain(*in.plan, arc.t_center_s, &g);
  if (!ok(s)) return s;
  Eigen::Matrix<double, 2, 1> err{};
  err(0) = in.estimate.a - in.planned.a;
  err(1) = in.planned.a * (in.estimate.i - in.planned.i);
  for (int k = 0; k < 2; ++k) {
    if (std::abs(err(k)) < cfg_.deadband_m) err(k) = 0.0;
  }
  if (err.isZero(0.0)) return Status::kOk;
  // Damping: lambda = (damping_fraction * 2a/v)^2, the typical tangential gain on a.
  const double v_circ = std::sqrt(kMuEarth / in.planned.a);
  const double gain_ref = 2.0 * in.planned.a / v_circ;
  const double lambda = (cfg_.damping_fraction * gain_ref) * (cfg_.damping_fraction * gain_ref);
  const Eigen::Matrix<double, 2, 2> m2 = g * g.transpose() + lambda * Eigen::Matrix2d::Identity();
  const double det = m2.determinant();
  if (!(std::isfinite(det) && det > 0.0)) return Status::kFswBadArgument;
  Vec3 dv = -g.transpose() * (m2.inverse() * err);
  const double cap = cfg_.cap_fraction * arc.dv_rtn_mps.norm() + cfg_.cap_abs_mps;
  const double size = dv.norm();
  if (!std::isfinite(size)) return Status::kNonFinite;
  if (size > cap) dv *= cap / size;
  out->dv_correction_rtn_mps = dv;
  return Status::kOk;
}

}  // namespace cubecorr
