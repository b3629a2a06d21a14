// Correctors of the flight-software tick (corrector.hpp; method in docs/closed-loop.md).
#include "cubecorr/corrector.hpp"

#include <Eigen/Cholesky>
#include <cmath>

#include "cubecorr/j2_secular.hpp"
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

// The e-vector jump of an impulse at `arc`'s centre, a de per dv [m per m/s] (D'Amico 2010
// eq. 2.38: a de = (a/v) [sin u dv_R + 2 cos u dv_T, -cos u dv_R + 2 sin u dv_T]).
Eigen::Matrix<double, 2, 3> e_jump(const double a, const BurnArc& arc) {
  const double v = std::sqrt(kMuEarth / a);
  const double c = std::cos(arc.u_anchor_rad), sn = std::sin(arc.u_anchor_rad);
  Eigen::Matrix<double, 2, 3> b;
  b << sn, 2.0 * c, 0.0, -c, 2.0 * sn, 0.0;
  b *= a / v;
  return b;
}

// A relative e-vector (or the columns of a gain) turned by the angle w: the difference to the
// target slot turns at argp_dot (fsw_tick.hpp target_second_order_at).
template <int C>
Eigen::Matrix<double, 2, C> turn(const double w, const Eigen::Matrix<double, 2, C>& x) {
  const double cw = std::cos(w), sw = std::sin(w);
  Eigen::Matrix<double, 2, C> out;
  out.row(0) = cw * x.row(0) - sw * x.row(1);
  out.row(1) = sw * x.row(0) + cw * x.row(1);
  return out;
}

Status target_rates(const DecisionInput& in, J2Rates* r) {
  return j2_secular_rates(in.target.a, std::hypot(in.target.ex, in.target.ey), in.target.i, r);
}

// Rows 3, 4 of g: the plan-end e-vector gain of an impulse at `arc`'s centre [m per m/s], the
// jump turned from the arc's centre to the plan's end.
Status end_e_gain(const DecisionInput& in, const BurnArc& arc, Eigen::Matrix<double, 5, 3>* g) {
  J2Rates r{};
  const Status s = target_rates(in, &r);
  if (!ok(s)) return s;
  g->bottomRows<2>() = turn(r.argp_dot * (in.plan->window_s - arc.t_center_s),
                            e_jump(in.target.a, arc));
  return g->allFinite() ? Status::kOk : Status::kNonFinite;
}

// The e-vector rows of the re-targeting (FeedbackConfig::retarget_e): rows 3, 4 of g [m per
// m/s] and err [m]. The relative e-vector of the estimate against the target slot is carried to
// the plan's end T, with the e-vector jumps of the remaining planned arcs added, each turned
// from its arc's centre to T; the next arc's gain is end_e_gain.
Status end_e_rows(const DecisionInput& in, const BurnArc& next, Eigen::Matrix<double, 5, 3>* g,
                  Eigen::Matrix<double, 5, 1>* err) {
  const Plan& plan = *in.plan;
  J2Rates r{};
  const Status s = target_rates(in, &r);
  if (!ok(s)) return s;
  const double a = in.target.a;
  const double t_end = plan.window_s;
  Eigen::Vector2d de = turn(r.argp_dot * (t_end - in.t_plan_s),
                            Eigen::Vector2d(a * Eigen::Vector2d(in.estimate.ex - in.target.ex,
                                                                in.estimate.ey - in.target.ey)));
  for (int k = in.arc_index; k < plan.n_arcs; ++k) {  // bounded by kPlanMaxArcs
    const BurnArc& arc = plan.arcs[static_cast<std::size_t>(k)];
    de += turn(r.argp_dot * (t_end - arc.t_center_s),
               Eigen::Vector2d(e_jump(a, arc) * arc.dv_rtn_mps));
  }
  const Status gs = end_e_gain(in, next, g);
  if (!ok(gs)) return gs;
  (*err)(3) = de(0);
  (*err)(4) = de(1);
  if (!err->allFinite() || !g->allFinite()) return Status::kNonFinite;
  return Status::kOk;
}

// First closing manoeuvre (0-based: M3; no re-plan follows M3 and M4): its arcs and M4's
// re-target the plan-end RAAN error and e-vector as well (FeedbackConfig::retarget_raan,
// ::retarget_e).
constexpr int kClosingFirstManeuver = 2;

}  // namespace

Status OpenLoopCorrector::decide(const DecisionInput& /*in*/, Adjustment* out) noexcept {
  if (out == nullptr) return Status::kFswBadArgument;
  *out = Adjustment{};
  return Status::kOk;
}

Status FeedbackCorrector::init(const FeedbackConfig& cfg) noexcept {
  const bool good = std::isfinite(cfg.coast_keep_min_time_s) && cfg.coast_keep_min_time_s >= 0.0 &&
                    std::isfinite(cfg.coast_keep_min_dv_mps) && cfg.coast_keep_min_dv_mps >= 0.0 &&
                    std::isfinite(cfg.replan_threshold_m) && cfg.replan_threshold_m > 0.0 &&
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
  J2RatePartials p{};
  const Status s = j2_rate_partials(planned, &p);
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

namespace {

// The plan-end errors of the differential proxy (header comment of
// predicted_end_error_differential_m): true-u and RAAN [rad], and the target's i there.
struct EndErrors {
  double du{0.0}, draan{0.0}, i{0.0}, a{0.0};
};

Status differential_end_errors(const MeanElements& estimate, const MeanElements& planned,
                               const Plan& plan, const double t_plan_s,
                               const MeanElements& target, const double time_remaining_s,
                               EndErrors* const out) noexcept {
  if (!finite_elements(estimate) || !finite_elements(planned) || !finite_elements(target) ||
      !std::isfinite(time_remaining_s) || !std::isfinite(t_plan_s)) {
    return Status::kNonFinite;
  }
  if (plan.n_arcs < 0 || plan.n_arcs > kPlanMaxArcs) return Status::kFswBadArgument;
  J2RatePartials p{};
  Status s = j2_rate_partials(planned, &p);
  if (!ok(s)) return s;
  double t_end = t_plan_s + (time_remaining_s > 0.0 ? time_remaining_s : 0.0);
  if (t_end > plan.window_s) t_end = plan.window_s;
  if (t_end < t_plan_s) t_end = t_plan_s;
  // Everything is compared at the plan's end: with a trim reserve (fsw_tick.hpp) the plan ends
  // trim_reserve_s before the window, and carrying the target on to the window end while the
  // plan stops one day earlier read ~14.6 orbits of phase (wrapped: up to 20 000 km) as error
  // and spent every re-plan on it (docs/closed-loop.md "dv budget").
  const double t_rem = t_end - t_plan_s;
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
  out->du = du_end;
  out->draan = draan_end;
  out->i = target_end.i;
  out->a = target_end.a;
  return Status::kOk;
}

}  // namespace

Status predicted_end_error_differential_m(const MeanElements& estimate,
                                          const MeanElements& planned, const Plan& plan,
                                          const double t_plan_s, const MeanElements& target,
                                          const double time_remaining_s,
                                          double* const miss_m) noexcept {
  if (miss_m == nullptr) return Status::kFswBadArgument;
  EndErrors e{};
  const Status s = differential_end_errors(estimate, planned, plan, t_plan_s, target,
                                           time_remaining_s, &e);
  if (!ok(s)) return s;
  const double along = e.du + std::cos(e.i) * e.draan;
  const double cross = std::sin(e.i) * e.draan;
  *miss_m = e.a * std::hypot(along, cross);
  if (!std::isfinite(*miss_m)) return Status::kNonFinite;
  return Status::kOk;
}

Status retarget_gain(const Plan& plan, const double t_plan_s,
                     Eigen::Matrix<double, 2, 3>* const g) noexcept {
  if (g == nullptr) return Status::kFswBadArgument;
  QnsElements osc{};
  Mat63 b{};
  const Status s = plan_control_matrix(plan, t_plan_s, &osc, &b);
  if (!ok(s)) return s;
  // B maps an acceleration to element rates, so for an impulse dx = B dv [m per m/s].
  g->row(0) = b.row(0);            // da per dv [m per m/s]
  g->row(1) = osc.a * b.row(3);    // a di per dv [m]
  return Status::kOk;
}

Status FeedbackCorrector::phase_keeping(const DecisionInput& in, Adjustment* out) const
    noexcept {
  const double t_next = in.arc_index >= 0 ? in.time_to_next_burn_s : 0.0;
  if (!(t_next >= cfg_.coast_keep_min_time_s) || !(t_next > 0.0)) return Status::kOk;
  EndErrors e{};
  Status s = differential_end_errors(in.estimate, in.planned, *in.plan, in.t_plan_s, in.target,
                                     in.time_to_window_end_s, &e);
  if (!ok(s)) return s;
  const double along_m = e.a * (e.du + std::cos(e.i) * e.draan);
  J2RatePartials p{};
  s = j2_rate_partials(in.planned, &p);
  if (!ok(s)) return s;
  const double dlam_da = p.du_da + std::cos(in.planned.i) * p.draan_da;  // [rad/s per m]
  const double v = std::sqrt(kMuEarth / in.planned.a);
  const double gain = in.planned.a * dlam_da * t_next * (2.0 * in.planned.a / v);  // [m/(m/s)]
  if (!(std::isfinite(gain) && std::abs(gain) > 0.0)) return Status::kOk;
  const double dv_t = -along_m / gain;
  if (!std::isfinite(dv_t)) return Status::kNonFinite;
  if (!(std::abs(dv_t) >= cfg_.coast_keep_min_dv_mps)) return Status::kOk;
  out->dv_correction_rtn_mps = Vec3(0.0, dv_t, 0.0);
  out->coast_burn = true;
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
  if (!in.before_arc && cfg_.coast_phase_keeping && in.have_target) {
    return phase_keeping(in, out);
  }
  if (!in.before_arc || in.arc_index < 0 || in.arc_index >= in.plan->n_arcs) {
    return Status::kOk;
  }

  // Re-target the waypoint after the next arc in (a, i). An impulse dv changes the osculating
  // elements by B dv (gve_control_matrix is d(x_dot)/d(f), i.e. dx per unit dv for an impulse);
  // a finite arc integrates the same rows over the arc, so the gain at the arc centre is exact
  // to the arc's curvature (a sinc(phi) <= 1.1 % loss for the 15 deg half-arcs).
  const BurnArc& arc = in.plan->arcs[static_cast<std::size_t>(in.arc_index)];
  using Mat53 = Eigen::Matrix<double, 5, 3>;
  using Vec5 = Eigen::Matrix<double, 5, 1>;
  using Mat5 = Eigen::Matrix<double, 5, 5>;
  Mat53 g = Mat53::Zero();
  {
    Eigen::Matrix<double, 2, 3> g2{};
    s = retarget_gain(*in.plan, arc.t_center_s, &g2);
    if (!ok(s)) return s;
    g.topRows<2>() = g2;
  }
  Vec5 err = Vec5::Zero();
  err(0) = in.estimate.a - in.planned.a;
  err(1) = in.planned.a * (in.estimate.i - in.planned.i);
  // With the differential reference, the arc also takes out the cross-track error predicted
  // at the plan's end, a sin i dRAAN_end [m], through the RAAN row of its control matrix: the
  // normal error of a tangential arc at u = +-pi/2 goes into RAAN, which the (a, i) rows
  // leave to the terminal trim, where a cross-track km costs ~1 m/s (v * 1 km / a); folded
  // into the next arc it costs ~|c|^2 / (2 |dv_arc|) (docs/closed-loop.md "dv budget").
  // Only on the closing manoeuvres (M3, M4: no re-plan follows them); earlier, the re-plans
  // take the RAAN error out, and a correction of the predicted 30-day drift fought them
  // (measured: alpha = 0, seeds 1, 2: +1.5 m/s of corrections).
  if (cfg_.retarget_raan && in.have_target && arc.maneuver >= kClosingFirstManeuver) {
    EndErrors e{};
    s = differential_end_errors(in.estimate, in.planned, *in.plan, in.t_plan_s, in.target,
                                in.time_to_window_end_s, &e);
    if (!ok(s)) return s;
    QnsElements osc{};
    Mat63 b{};
    s = plan_control_matrix(*in.plan, arc.t_center_s, &osc, &b);
    if (!ok(s)) return s;
    const double scale = osc.a * std::sin(osc.i);
    g.row(2) = scale * b.row(4);  // a sin i dRAAN per dv [m per m/s]
    err(2) = scale * e.draan;
  }
  if (cfg_.retarget_e && in.have_target && arc.maneuver >= kClosingFirstManeuver) {
    s = end_e_rows(in, arc, &g, &err);
    if (!ok(s)) return s;
  }
  for (int k = 0; k < 5; ++k) {
    if (std::abs(err(k)) < cfg_.deadband_m) err(k) = 0.0;
  }
  if (err.isZero(0.0)) return Status::kOk;
  // Damping: lambda = (damping_fraction * 2a/v)^2, the typical tangential gain on a.
  const double v_circ = std::sqrt(kMuEarth / in.planned.a);
  const double gain_ref = 2.0 * in.planned.a / v_circ;
  const double lambda = (cfg_.damping_fraction * gain_ref) * (cfg_.damping_fraction * gain_ref);
  Mat5 m5 = g * g.transpose() + lambda * Mat5::Identity();
  if (cfg_.spread_corrections) {
    // The later arcs of the same manoeuvre (FeedbackConfig::spread_corrections): their a, i
    // (and, where the next arc has it, plan-end RAAN) rows at their own centres, weighted by
    // their size relative to the next arc's. Bounded by kPlanMaxArcs.
    const double dv0 = arc.dv_rtn_mps.norm();
    const bool raan_row = g.row(2).squaredNorm() > 0.0;
    for (int k = in.arc_index + 1; k < in.plan->n_arcs && dv0 > 0.0; ++k) {
      const BurnArc& later = in.plan->arcs[static_cast<std::size_t>(k)];
      if (later.maneuver != arc.maneuver) break;
      QnsElements osc{};
      Mat63 b{};
      s = plan_control_matrix(*in.plan, later.t_center_s, &osc, &b);
      if (!ok(s)) return s;
      Mat53 gk = Mat53::Zero();
      gk.row(0) = b.row(0);
      gk.row(1) = osc.a * b.row(3);
      if (raan_row) gk.row(2) = osc.a * std::sin(osc.i) * b.row(4);
      if (cfg_.retarget_e && in.have_target && arc.maneuver >= kClosingFirstManeuver) {
        s = end_e_gain(in, later, &gk);
        if (!ok(s)) return s;
      }
      m5 += (later.dv_rtn_mps.norm() / dv0) * gk * gk.transpose();
    }
  }
  const Eigen::LDLT<Mat5> ldlt(m5);
  if (ldlt.info() != Eigen::Success || !ldlt.isPositive()) return Status::kFswBadArgument;
  Vec3 dv = -g.transpose() * ldlt.solve(err);
  const double cap = cfg_.cap_fraction * arc.dv_rtn_mps.norm() + cfg_.cap_abs_mps;
  const double size = dv.norm();
  if (!std::isfinite(size)) return Status::kNonFinite;
  if (size > cap) dv *= cap / size;
  out->dv_correction_rtn_mps = dv;
  return Status::kOk;
}

}  // namespace cubecorr
