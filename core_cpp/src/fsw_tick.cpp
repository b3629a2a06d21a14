// The flight-software tick (fsw_tick.hpp; method in docs/closed-loop.md).
#include "cubecorr/fsw_tick.hpp"

#include <cmath>
#include <initializer_list>
#include <limits>

#include "cubecorr/arc_estimate.hpp"
#include "cubecorr/j2_secular.hpp"
#include "cubecorr/rtn_frame.hpp"
#include "cubecorr/secular_rates.hpp"
#include "cubecorr/terminal_trim.hpp"

namespace cubecorr {

namespace {

constexpr std::int64_t kNever = std::numeric_limits<std::int64_t>::max();

bool finite_nonneg(const double x) { return std::isfinite(x) && x >= 0.0; }

std::int64_t seconds_to_ns(const double s) {
  return static_cast<std::int64_t>(std::llround(s * static_cast<double>(kNsPerS)));
}

double ns_to_seconds(const std::int64_t ns) {
  return static_cast<double>(ns) / static_cast<double>(kNsPerS);
}

}  // namespace

Status FlightSoftware::init(const FswConfig& cfg, Corrector* const corrector) noexcept {
  configured_ = false;
  started_ = false;
  if (corrector == nullptr) return Status::kFswBadArgument;
  const bool good = finite_nonneg(cfg.decision_lead_s) && finite_nonneg(cfg.max_timing_shift_s) &&
                    std::isfinite(cfg.coast_decision_interval_s) &&
                    cfg.coast_decision_interval_s > 0.0 && finite_nonneg(cfg.min_replan_window_s) &&
                    finite_nonneg(cfg.impulse_pointing_var_rad2) &&
                    finite_nonneg(cfg.arc_execution_sigma_rad) && cfg.gate_reset_count > 0 &&
                    std::isfinite(cfg.averaging_interval_s) && cfg.averaging_interval_s > 0.0 &&
                    finite_nonneg(cfg.phase_fit_min_span_s) && finite_nonneg(cfg.trim_reserve_s) &&
                    std::isfinite(cfg.trim_interval_s) && cfg.trim_interval_s > 0.0 &&
                    finite_nonneg(cfg.trim_end_margin_s) && finite_nonneg(cfg.trim_min_dv_mps) &&
                    std::isfinite(cfg.target_e_center_ex) &&
                    std::isfinite(cfg.target_e_center_ey) && finite_nonneg(cfg.dry_mass_kg) &&
                    cfg.dry_mass_kg < cfg.planner.mass_kg &&
                    ok(check_external_rates(cfg.external_rates));
  if (!good) return Status::kFswBadConfig;
  // Durations become int64 ns in the event arithmetic: beyond kFswMaxDurationS it would
  // overflow (undefined behaviour, found by the HIL packet fuzzer, docs/hil.md).
  for (const double d : {cfg.decision_lead_s, cfg.max_timing_shift_s, cfg.coast_decision_interval_s,
                         cfg.min_replan_window_s, cfg.min_replan_interval_s,
                         cfg.averaging_interval_s, cfg.phase_fit_min_span_s, cfg.trim_reserve_s,
                         cfg.trim_interval_s, cfg.trim_end_margin_s}) {
    if (!(std::fabs(d) <= kFswMaxDurationS)) return Status::kFswBadConfig;
  }
  // The EKF chunk (kEkfMaxSubsteps steps of h_max_s) must be at least 1 ns: a vanishing step
  // made it 0 and the chunk count a division by zero (fuzzer finding).
  if (!(cfg.ekf.h_max_s >= kFswMinEkfStepS)) return Status::kFswBadConfig;
  Status s = check_ekf_config(cfg.ekf);
  if (!ok(s)) return s;
  s = ekf_.init(cfg.ekf);
  if (!ok(s)) return s;
  s = planner_.init(cfg.planner);
  if (!ok(s)) return s;
  cfg_ = cfg;
  corrector_ = corrector;
  configured_ = true;
  return Status::kOk;
}

Status FlightSoftware::start(const PlanRequest& req, const EkfVec& x0, const EkfMat& P0,
                             const std::int64_t t0_ns) noexcept {
  if (!configured_) return Status::kFswNotStarted;
  started_ = false;
  Status s = planner_.init(cfg_.planner);  // the configured wet mass (a re-plan changes it)
  if (!ok(s)) return s;
  // The planned sequence leaves the trim reserve at the end of the window.
  if (!(cfg_.trim_reserve_s < req.window_s)) return Status::kFswBadArgument;
  PlanRequest planned_req = req;
  planned_req.window_s = req.window_s - cfg_.trim_reserve_s;
  // The reference the tick carries on: the slot's drift-consistent elements at t0 (what the
  // planner derives from req.target, planner.cpp).
  MeanElements target_drift{};
  double energy = 0.0;
  s = plan_drift_elements(req.target, cfg_.planner.energy_degree, &target_drift, &energy);
  if (!ok(s)) return s;
  ext_partials_ = J2RatePartials{};
  ext_end_ = ElementOffset{};
  if (cfg_.have_external_drift) {
    // The first plan aims at the apparent target at t0 (external_drift.hpp).
    s = j2_rate_partials(target_drift, &ext_partials_);
    if (!ok(s)) return s;
    ext_end_ = external_deviation(cfg_.external_rates, ext_partials_, req.window_s);
    const ElementOffset shift = carried_back(ext_end_, ext_partials_, req.window_s);
    planned_req.target = minus_offset(req.target, shift);
    // The drift-consistent a depends on i and u too: keep the shifted target's drift a at the
    // slot's less the shift (1 cm of drift a is ~40 m of phase in 30 days).
    s = match_drift_a(target_drift.a - shift.a, &planned_req.target);
    if (!ok(s)) return s;
  }
  s = planner_.plan(planned_req, &scratch_);
  if (!ok(s)) return s;
  s = ekf_.reset(x0, P0, t0_ns);
  if (!ok(s)) return s;
  plan_ = scratch_;
  first_plan_.total_dv_mps = scratch_.total_dv_mps;
  first_plan_.window_s = scratch_.window_s;
  first_plan_.n_arcs = scratch_.n_arcs;
  first_plan_.target_drift = target_drift;
  request_ = req;
  t0_ns_ = t0_ns;
  plan_offset_ns_ = t0_ns;
  window_end_ns_ = t0_ns + seconds_to_ns(req.window_s);
  next_arc_ = 0;
  decided_ = false;
  arc_start_ns_ = 0;
  pending_correction_ = Vec3::Zero();
  coast_burn_pending_ = false;
  coast_burn_dv_ = Vec3::Zero();
  next_coast_ns_ = t0_ns + seconds_to_ns(cfg_.coast_decision_interval_s);
  replans_ = 0;
  last_replan_ns_ = t0_ns;
  last_maneuver_ = -1;
  arc_on_ = false;
  arc_end_ns_ = 0;
  arc_accel_rtn_ = Vec3::Zero();
  mass_kg_ = cfg_.planner.mass_kg;
  last_cmd_dv_ = Vec3::Zero();
  arc_dv_norm_ = 0.0;
  gated_run_ = 0;
  reset_average();
  next_trim_ns_ = window_end_ns_ - seconds_to_ns(cfg_.trim_reserve_s);
  counters_ = FswCounters{};
  reset_arc_estimate();
  pending_ = false;
  pending_t_ns_ = t0_ns;
  have_held_fix_ = false;
  started_ = true;
  return Status::kOk;
}

double FlightSoftware::arc_start_s_plan(const int k) const noexcept {
  return plan_.arcs[static_cast<std::size_t>(k)].t_start_s;
}

std::int64_t FlightSoftware::plan_to_ns(const double t_plan_s) const noexcept {
  return plan_offset_ns_ + seconds_to_ns(t_plan_s);
}

std::int64_t FlightSoftware::chunk_ns() const noexcept {
  // kEkfMaxSubsteps RK4 steps, shortened by 0.1 % so that the filter's ceil(dt / h_max)
  // never rounds up to kEkfMaxSubsteps + 1.
  return seconds_to_ns(0.999 * static_cast<double>(kEkfMaxSubsteps) * cfg_.ekf.h_max_s);
}

std::int64_t FlightSoftware::next_event_ns() const noexcept {
  if (!started_) return kNever;
  if (pending_) return pending_t_ns_;  // catching up: serve the same tick again, now
  std::int64_t t = kNever;
  if (next_arc_ < plan_.n_arcs) {
    if (decided_) {
      t = arc_on_ && arc_end_ns_ > arc_start_ns_ ? arc_end_ns_ : arc_start_ns_;
    } else {
      t = plan_to_ns(arc_start_s_plan(next_arc_)) - seconds_to_ns(cfg_.decision_lead_s);
    }
  }
  if (next_coast_ns_ < window_end_ns_ && next_coast_ns_ < t) t = next_coast_ns_;
  if (cfg_.trim_reserve_s > 0.0 && next_arc_ >= plan_.n_arcs) {
    const std::int64_t tt = arc_on_ && arc_end_ns_ > next_trim_ns_ ? arc_end_ns_ : next_trim_ns_;
    if (in_trim_phase(tt) && tt < t) t = tt;
  }
  if (ekf_.time_ns() < window_end_ns_ && window_end_ns_ < t) t = window_end_ns_;
  // No longer than the EKF chunk budget ahead, so that an event-only caller never meets
  // kFswGapTooLong.
  if (t != kNever) {
    const std::int64_t horizon = ekf_.time_ns() + (kFswMaxPredictChunks - 1) * chunk_ns();
    if (horizon < t) t = horizon;
  }
  // Never in the filter's past: a late tick is served now.
  if (t != kNever && t < ekf_.time_ns()) t = ekf_.time_ns();
  return t;
}

// The filter at t_ns from a fix: position and velocity from it at the GNSS sigmas (no
// correlation with the rest), the pointing-bias and drag states and their covariance kept.
Status FlightSoftware::reseed(const GnssMeasurement& fix, const std::int64_t t_ns) noexcept {
  EkfVec x = ekf_.state();
  x.segment<3>(kEkfIdxR) = fix.r_eci;
  x.segment<3>(kEkfIdxV) = fix.v_eci;
  EkfMat p = ekf_.covariance();
  p.topRows<6>().setZero();
  p.leftCols<6>().setZero();
  p.block<3, 3>(kEkfIdxR, kEkfIdxR) = cfg_.ekf.sigma_pos_m * cfg_.ekf.sigma_pos_m * Mat3::Identity();
  p.block<3, 3>(kEkfIdxV, kEkfIdxV) =
      cfg_.ekf.sigma_vel_mps * cfg_.ekf.sigma_vel_mps * Mat3::Identity();
  const Status s = ekf_.reset(x, p, t_ns);
  if (ok(s)) ++counters_.ekf_reseeds;
  return s;
}

// After a gap longer than the filter predicts (kFswGapTooLong: more than 1.9 days without a
// tick, e.g. a computer held in reset or safe mode), every later tick would be further from
// the filter's time and refused as well, until start(). A finite fix at the tick's time ends
// that: the filter is re-seeded there, position and velocity from the fix at the GNSS sigmas
// (as after gate_reset_count gated fixes, after_fix), the pointing-bias and drag states and
// their covariance kept. Arcs whose start passed in the gap are skipped, not flown late (at
// another argument of latitude they would add to the error), with the rest of a manoeuvre
// the gap cut; the corrector takes the missed dv and the drift from the next decision on
// (feedback: its re-targeting and re-plan). A tick without a fix, or with a fix of another
// time, cannot re-seed and stays refused.
Status FlightSoftware::reacquire(const std::int64_t t_ns, const GnssMeasurement* const fix) noexcept {
  if (fix == nullptr) return Status::kFswGapTooLong;
  // The fix must be of this tick (an old buffered one would seed the filter days off, as
  // Ekf::update_gnss refuses it with kBadTime) and finite; Ekf::reset checks the radius.
  if (fix->t_ns != t_ns || !fix->r_eci.allFinite() || !fix->v_eci.allFinite()) {
    ++counters_.fixes_offered;
    ++counters_.fixes_rejected;
    return Status::kFswGapTooLong;
  }
  const Status s = reseed(*fix, t_ns);
  ++counters_.fixes_offered;
  if (!ok(s)) {
    ++counters_.fixes_rejected;
    return s;
  }
  ++counters_.fixes_accepted;  // used as the re-seed, not updated on again
  drop_held_fix();  // the tick that was catching up is replaced by this one
  arc_on_ = false;  // any arc on before the gap ended in it (the thruster runs its duration)
  decided_ = false;
  pending_correction_ = Vec3::Zero();
  coast_burn_pending_ = false;
  // Skip the arcs that should have started by now, and the rest of a manoeuvre the gap cut
  // (a tangential pair flown half would leave the e and a errors it was planned to cancel);
  // an arc still ahead is decided and flown as usual, from this tick on.
  const int first_skipped = next_arc_;
  for (int k = 0; k < kPlanMaxArcs && next_arc_ < plan_.n_arcs; ++k) {
    if (plan_to_ns(arc_start_s_plan(next_arc_)) > t_ns) break;
    ++next_arc_;
  }
  if (next_arc_ > first_skipped) {
    const int cut = plan_.arcs[static_cast<std::size_t>(next_arc_ - 1)].maneuver;
    for (int k = 0; k < kPlanMaxArcs && next_arc_ < plan_.n_arcs; ++k) {
      if (plan_.arcs[static_cast<std::size_t>(next_arc_)].maneuver != cut) break;
      ++next_arc_;
    }
    last_maneuver_ = cut;
  }
  gated_run_ = 0;
  reset_arc_estimate();
  reset_average();
  return Status::kOk;
}

Status FlightSoftware::check_gap(const std::int64_t t_ns) const noexcept {
  // The chunks predict_to would take from the filter's time (split at the arc's end).
  const std::int64_t t_now = ekf_.time_ns();
  const std::int64_t chunk = chunk_ns();
  const std::int64_t t_thrust_end = arc_on_ ? (arc_end_ns_ < t_ns ? arc_end_ns_ : t_ns) : t_now;
  const std::int64_t seg1 = t_thrust_end > t_now ? t_thrust_end - t_now : 0;
  const std::int64_t seg2 = t_ns - (t_now + seg1);
  const std::int64_t n1 = (seg1 + chunk - 1) / chunk;
  const std::int64_t n2 = (seg2 + chunk - 1) / chunk;
  return n1 + n2 > kFswMaxPredictChunks ? Status::kFswGapTooLong : Status::kOk;
}

Status FlightSoftware::predict_to(const std::int64_t t_ns, const int max_steps, int* const steps,
                                  bool* const done) noexcept {
  // The chunks of one predict to t_ns: the thrust segment to min(arc end, t_ns) in chunks of
  // chunk_ns() from the filter's time, the arc-end widening, then the coast in chunks to t_ns.
  // Each chunk is one Ekf predict run (predict_begin / predict_steps), stepped at most
  // max_steps RK4 substeps per call and resumed where it stopped, so the sequence of runs, and
  // hence every double, is that of an unbounded predict to t_ns (fsw_tick.hpp, "Catch-up").
  // Bounded: every pass either steps (at most max_steps in all), begins a run, or ends the arc;
  // 2 passes per chunk, at most kFswMaxPredictChunks + 1 chunks, and one arc end.
  const std::int64_t chunk = chunk_ns();
  *steps = 0;
  *done = false;
  for (int pass = 0; pass < 2 * kFswMaxPredictChunks + 4; ++pass) {
    if (ekf_.predicting()) {
      if (*steps >= max_steps) return Status::kOk;
      int taken = 0;
      const Status s = ekf_.predict_steps(max_steps - *steps, &taken);
      *steps += taken;
      if (!ok(s)) return s;
      continue;
    }
    const std::int64_t t = ekf_.time_ns();
    const std::int64_t t_thrust_end = arc_on_ ? (arc_end_ns_ < t_ns ? arc_end_ns_ : t_ns) : t;
    if (arc_on_ && t < t_thrust_end) {
      const std::int64_t t_next = (t_thrust_end - t) > chunk ? t + chunk : t_thrust_end;
      const Status s = ekf_.predict_begin(t_next, arc_accel_rtn_);
      if (!ok(s)) return s;
      continue;
    }
    if (arc_on_ && t >= arc_end_ns_) {
      arc_on_ = false;
      arc_accel_rtn_ = Vec3::Zero();
      const double sd = cfg_.arc_execution_sigma_rad * arc_dv_norm_;
      inflate_velocity(sd * sd);
      reset_average();
      continue;
    }
    if (t < t_ns) {
      const std::int64_t t_next = (t_ns - t) > chunk ? t + chunk : t_ns;
      const Status s = ekf_.predict_begin(t_next, arc_on_ ? arc_accel_rtn_ : Vec3::Zero());
      if (!ok(s)) return s;
      continue;
    }
    *done = true;
    return Status::kOk;
  }
  return Status::kFswGapTooLong;  // not reached: the pass bound covers every chunk
}

void FlightSoftware::inflate_velocity(const double var_m2s2) noexcept {
  if (!(var_m2s2 > 0.0)) return;
  EkfMat p = ekf_.covariance();
  p.block<3, 3>(kEkfIdxV, kEkfIdxV) += var_m2s2 * Mat3::Identity();
  // Same state, so only a non-finite or indefinite widening can be refused: counted, and the
  // filter keeps its (narrower) covariance.
  if (!ok(ekf_.reset(ekf_.state(), p, ekf_.time_ns()))) ++counters_.ekf_reset_failures;
}

void FlightSoftware::reset_average() noexcept {
  avg_da_sum_ = 0.0;
  avg_n_ = 0;
  next_avg_ns_ = ekf_.time_ns();
  fit_t0_ns_ = ekf_.time_ns();
  fit_st_ = fit_stt_ = fit_sy_ = fit_sty_ = fit_span_s_ = 0.0;
}

bool FlightSoftware::coast_a_error(const MeanElements& planned, double* const da_m) const
    noexcept {
  if (avg_n_ < kFswMinAvgSamples) return false;
  const double n = static_cast<double>(avg_n_);
  *da_m = avg_da_sum_ / n;
  if (fit_span_s_ < cfg_.phase_fit_min_span_s) return true;
  const double den = n * fit_stt_ - fit_st_ * fit_st_;
  if (!(den > 0.0)) return true;
  const double slope = (n * fit_sty_ - fit_st_ * fit_sy_) / den;  // [rad/s]
  // d(u_dot)/da of the Kozai rates.
  const double e = std::hypot(planned.ex, planned.ey);
  J2Rates d_da{};
  if (!ok(j2_secular_rates_da(planned.a, e, planned.i, &d_da))) return true;
  const double du_da = d_da.u_dot;
  if (!(std::abs(du_da) > 0.0) || !std::isfinite(slope)) return true;
  // The estimate follows the second-order secular rates, the plan's model the Kozai rates: the
  // common-mode part of the phase slope (J2^2, J4, J6; secular_rates.hpp) is not an a error.
  J2Rates k1{};
  SecularRates k2{};
  double extra = 0.0;
  if (cfg_.second_order_reference && ok(j2_secular_rates(planned.a, e, planned.i, &k1)) &&
      ok(secular_rates_second_order(planned.a, e, planned.i, &k2))) {
    extra = k2.u_dot - k1.u_dot;
  }
  *da_m = (slope - extra) / du_da;
  return true;
}

void FlightSoftware::after_fix(const GnssMeasurement& fix) noexcept {
  const EkfUpdateResult r = ekf_.last_update();
  if (r == EkfUpdateResult::kAccepted) {
    ++counters_.fixes_accepted;
    gated_run_ = 0;
  } else {
    ++counters_.fixes_rejected;
    if (r == EkfUpdateResult::kGated) ++gated_run_;
  }
  if (gated_run_ >= cfg_.gate_reset_count && fix.r_eci.allFinite() && fix.v_eci.allFinite()) {
    (void)reseed(fix, ekf_.time_ns());  // a refusal keeps the filter (Ekf::reset's checks)
    gated_run_ = 0;
    reset_average();
    return;
  }
  // Coast average of the drift-a error (only while no arc is on).
  if (r != EkfUpdateResult::kAccepted || arc_on_ || ekf_.time_ns() < next_avg_ns_) return;
  next_avg_ns_ = ekf_.time_ns() + seconds_to_ns(cfg_.averaging_interval_s);
  MeanElements est{}, pl{};
  double t_plan = ns_to_seconds(ekf_.time_ns() - plan_offset_ns_);
  if (t_plan < 0.0 || t_plan > plan_.window_s) return;
  if (!ok(estimate_drift(&est)) || !ok(propagate_plan(plan_, t_plan, &pl))) return;
  avg_da_sum_ += est.a - pl.a;
  ++avg_n_;
  // Phase error between the first-order true arguments of latitude (corrector.hpp): the
  // e-vector model difference cancels to first order in e.
  const double th_est = est.u + 2.0 * (est.ex * std::sin(est.u) - est.ey * std::cos(est.u));
  const double th_pl = pl.u + 2.0 * (pl.ex * std::sin(pl.u) - pl.ey * std::cos(pl.u));
  const double y = wrap_pi(th_est - th_pl);
  const double tf = ns_to_seconds(ekf_.time_ns() - fit_t0_ns_);
  fit_st_ += tf;
  fit_stt_ += tf * tf;
  fit_sy_ += y;
  fit_sty_ += tf * y;
  fit_span_s_ = tf;
}

Status FlightSoftware::estimate_drift(MeanElements* const out) const noexcept {
  if (out == nullptr) return Status::kFswBadArgument;
  MeanElements m{};
  Status s = ekf_.mean_elements(&m);
  if (!ok(s)) return s;
  double energy = 0.0;
  s = plan_drift_elements(m, cfg_.planner.energy_degree, out, &energy);
  if (!ok(s)) return s;
  if (cfg_.have_external_drift) *out = minus_offset(*out, external_deviation_at(ekf_.time_ns()));
  return Status::kOk;
}

ElementOffset FlightSoftware::external_deviation_at(const std::int64_t t_ns) const noexcept {
  if (!cfg_.have_external_drift) return ElementOffset{};
  return external_deviation(cfg_.external_rates, ext_partials_, ns_to_seconds(t_ns - t0_ns_));
}

Status FlightSoftware::apparent_target_at(const std::int64_t t_ns, const bool second_order,
                                          MeanElements* const out) const noexcept {
  const Status s = second_order ? target_second_order_at(t_ns, out) : target_drift_at(t_ns, out);
  if (!ok(s) || !cfg_.have_external_drift) return s;
  *out = minus_offset(*out, carried_back(ext_end_, ext_partials_,
                                         ns_to_seconds(window_end_ns_ - t_ns)));
  return Status::kOk;
}

Status FlightSoftware::target_drift_at(const std::int64_t t_ns, MeanElements* const out) const
    noexcept {
  if (out == nullptr) return Status::kFswBadArgument;
  return j2_secular_propagate(first_plan_.target_drift, ns_to_seconds(t_ns - t0_ns_), out);
}

Status FlightSoftware::target_second_order_at(const std::int64_t t_ns,
                                              MeanElements* const out) const noexcept {
  if (out == nullptr) return Status::kFswBadArgument;
  const MeanElements& t0 = first_plan_.target_drift;
  const Status s = secular_propagate_second_order(t0, ns_to_seconds(t_ns - t0_ns_), out);
  if (!ok(s)) return s;
  // The e-vector librates about the frozen point c at argp_dot: e(t) = c + R(w t) (e0 - c),
  // where the propagation above gave R(w t) e0.
  double cx = cfg_.target_e_center_ex, cy = cfg_.target_e_center_ey;
  if (!cfg_.have_target_e_center) {
    cx = 0.0;
    cy = -kJ3 * kREarth * std::sin(t0.i) / (2.0 * kJ2 * t0.a);  // J3 frozen e, argp = 90 deg
  }
  const double e0 = std::hypot(t0.ex, t0.ey), e1 = std::hypot(out->ex, out->ey);
  double c = 1.0, sn = 0.0;
  if (e0 > 0.0) {  // the rotation R(w t) recovered from e0 -> R e0 (|e| is unchanged)
    c = (t0.ex * out->ex + t0.ey * out->ey) / (e0 * e1);
    sn = (t0.ex * out->ey - t0.ey * out->ex) / (e0 * e1);
  }
  out->ex += cx - (c * cx - sn * cy);
  out->ey += cy - (sn * cx + c * cy);
  return Status::kOk;
}

Status FlightSoftware::match_drift_a(const double drift_a, MeanElements* const m) const noexcept {
  for (int k = 0; k < kFswTargetIter; ++k) {
    MeanElements d{};
    double energy = 0.0;
    const Status s = plan_drift_elements(*m, cfg_.planner.energy_degree, &d, &energy);
    if (!ok(s)) return s;
    m->a += drift_a - d.a;
  }
  return Status::kOk;
}

Status FlightSoftware::replan(const std::int64_t t_ns) noexcept {
  PlanRequest req{};
  Status s = ekf_.mean_elements(&req.initial);
  if (!ok(s)) return s;
  // In drift-removed coordinates like every decision (external_drift.hpp).
  if (cfg_.have_external_drift) {
    req.initial = minus_offset(req.initial, external_deviation_at(ekf_.time_ns()));
  }
  {
    // Replace the instantaneous drift-a error by the coast value (the first-order a moves
    // one for one with the drift a at a fixed position on the orbit).
    MeanElements est{}, pl{};
    s = estimate_drift(&est);
    if (!ok(s)) return s;
    s = propagate_plan(plan_, ns_to_seconds(t_ns - plan_offset_ns_), &pl);
    if (!ok(s)) return s;
    // The first-order a whose drift a is the decisions' (the shift by D(t) above moved i and
    // u, on which the drift a also depends: match_drift_a, as for start()'s target).
    double da_coast = 0.0;
    const double drift_a = coast_a_error(pl, &da_coast) ? pl.a + da_coast : est.a;
    s = match_drift_a(drift_a, &req.initial);
    if (!ok(s)) return s;
  }
  // The target where the second-order secular model puts it now (the plan then carries it on
  // with Kozai rates, like the spacecraft: the common-mode drift cancels at the window end).
  MeanElements td{};
  s = apparent_target_at(t_ns, cfg_.second_order_reference, &td);
  if (!ok(s)) return s;
  // The planner takes first-order mean elements and derives the drift-consistent a from their
  // exact energy, which depends on where on the orbit they are; find the first-order a whose
  // drift a is the target's (fixed point, the map's slope is 1 + O(J2)).
  MeanElements tm = td;
  tm.a = request_.target.a;
  s = match_drift_a(td.a, &tm);
  if (!ok(s)) return s;
  req.target = tm;
  req.window_s = ns_to_seconds(window_end_ns_ - t_ns) - cfg_.trim_reserve_s;
  // Continue the plane change the old plan set up (PlanRequest::hybrid_phase_hint_rad): with
  // the planner's own choice every re-plan moved ~1e-5 rad of RAAN between the M4 share and
  // the drift and opened with a normal arc of 0.065-0.093 m/s (docs/planner.md "Re-plans").
  const ManeuverSummary& m4 = plan_.maneuvers[kPlanManeuvers - 1];
  if (plan_.transfer.hybrid && m4.n_arcs > 0 && next_arc_ <= m4.first_arc) {
    req.hybrid_phase_hint_rad = m4.phase_rad;
  }
  PlannerConfig pc = cfg_.planner;
  pc.mass_kg = mass_kg_;  // the onboard estimate after the arcs flown so far
  s = planner_.init(pc);
  if (!ok(s)) return s;
  s = planner_.plan(req, &scratch_);
  if (!ok(s)) return s;
  plan_ = scratch_;
  plan_offset_ns_ = t_ns;
  next_arc_ = 0;
  decided_ = false;
  pending_correction_ = Vec3::Zero();
  last_maneuver_ = -1;
  reset_arc_estimate();
  reset_average();
  ++replans_;
  last_replan_ns_ = t_ns;
  return Status::kOk;
}

void FlightSoftware::decide(const std::int64_t t_ns, const bool before_arc) noexcept {
  ++counters_.decisions;
  if (!before_arc) ++counters_.coast_decisions;
  DecisionInput in{};
  in.t_ns = t_ns;
  double t_plan = ns_to_seconds(t_ns - plan_offset_ns_);
  if (t_plan < 0.0) t_plan = 0.0;
  if (t_plan > plan_.window_s) t_plan = plan_.window_s;
  in.t_plan_s = t_plan;
  in.time_to_window_end_s = ns_to_seconds(window_end_ns_ - t_ns);
  in.before_arc = before_arc;
  in.arc_index = next_arc_ < plan_.n_arcs ? next_arc_ : -1;
  in.replan_allowed = !before_arc && replans_ < kFswMaxReplans &&
                      in.time_to_window_end_s >= cfg_.min_replan_window_s &&
                      (replans_ == 0 ||
                       ns_to_seconds(t_ns - last_replan_ns_) >= cfg_.min_replan_interval_s);
  in.plan = &plan_;
  in.bias_rad = ekf_.pointing_bias();
  in.bias_sigma_rad = ekf_.pointing_bias_sigma();
  in.mass_kg = mass_kg_;
  in.last_cmd_dv_rtn_mps = last_cmd_dv_;

  Adjustment adj{};
  const bool have_input = ok(estimate_drift(&in.estimate)) &&
                          ok(propagate_plan(plan_, t_plan, &in.planned));
  double da_coast = 0.0;
  if (have_input && coast_a_error(in.planned, &da_coast)) in.estimate.a = in.planned.a + da_coast;
  if (have_input) update_arc_estimate(element_error(in.estimate, in.planned), before_arc);
  in.have_last_achieved = have_achieved_;
  in.last_achieved_dv_rtn_mps = last_achieved_dv_;
  if (in.arc_index >= 0) {
    const BurnArc& next = plan_.arcs[static_cast<std::size_t>(in.arc_index)];
    in.next_waypoint = next.waypoint;
    in.next_arc_dv_rtn_mps = next.dv_rtn_mps;
    const double to_burn = ns_to_seconds(plan_to_ns(next.t_start_s) - t_ns);
    in.time_to_next_burn_s = to_burn > 0.0 ? to_burn : 0.0;
  }
  in.have_target = cfg_.second_order_reference && have_input &&
                   ok(apparent_target_at(t_ns, true, &in.target));
  // A re-plan on the instantaneous a error alone (12 m of EKF noise reads as tens of km at the
  // window end) is not allowed: wait until the coast phase fit pins a.
  if (in.have_target && !(avg_n_ >= kFswMinAvgSamples &&
                          fit_span_s_ >= cfg_.phase_fit_min_span_s)) {
    in.replan_allowed = false;
  }
  if (!have_input) {
    ++counters_.estimate_failures;
  } else if (!ok(corrector_->decide(in, &adj)) || !adj.dv_correction_rtn_mps.allFinite() ||
             !std::isfinite(adj.timing_shift_s)) {
    ++counters_.corrector_failures;
    adj = Adjustment{};
  }
  if (have_input) counters_.last_predicted_miss_m = adj.predicted_miss_m;

  if (have_input && adj.request_replan && in.replan_allowed) {
    if (ok(replan(t_ns))) {
      ++counters_.replans;
      return;  // the new plan's first arc gets its own decision
    }
    ++counters_.replan_failures;
  }
  if (!before_arc) {
    // A coast burn (Adjustment::coast_burn) is fired by the tick right after this decision.
    if (have_input && adj.coast_burn && adj.dv_correction_rtn_mps.allFinite()) {
      coast_burn_pending_ = true;
      coast_burn_dv_ = adj.dv_correction_rtn_mps;
    }
    return;
  }
  pending_correction_ = adj.dv_correction_rtn_mps;
  double shift = adj.timing_shift_s;
  if (shift < -cfg_.decision_lead_s) shift = -cfg_.decision_lead_s;
  if (shift > cfg_.max_timing_shift_s) shift = cfg_.max_timing_shift_s;
  std::int64_t start = plan_to_ns(arc_start_s_plan(next_arc_)) + seconds_to_ns(shift);
  // A forward shift must not push the arc past the window end (the arc's planned duration,
  // scaled to the corrected dv).
  const BurnArc& arc = plan_.arcs[static_cast<std::size_t>(next_arc_)];
  const double dv_plan = arc.dv_rtn_mps.norm();
  const double dv_new = (arc.dv_rtn_mps + pending_correction_).norm();
  const double dur = dv_plan > 0.0 ? arc.duration_s * dv_new / dv_plan : 0.0;
  const std::int64_t latest = window_end_ns_ - seconds_to_ns(std::isfinite(dur) ? dur : 0.0);
  if (shift > 0.0 && start > latest) start = latest;
  if (start < t_ns) start = t_ns;
  arc_start_ns_ = start;
  decided_ = true;
}

Status FlightSoftware::issue(const std::int64_t t_ns, ThrustCommand* const cmd) noexcept {
  const BurnArc& arc = plan_.arcs[static_cast<std::size_t>(next_arc_)];
  const Vec3 dv = arc.dv_rtn_mps + pending_correction_;
  const double size = dv.norm();
  const int index = next_arc_;
  ++next_arc_;
  decided_ = false;
  last_maneuver_ = arc.maneuver;
  const Vec3 correction = pending_correction_;
  pending_correction_ = Vec3::Zero();
  if (!(std::isfinite(size) && size > 0.0)) return Status::kOk;  // nothing to fly
  return fire(t_ns, dv, correction, index, arc.maneuver, cmd);
}

Status FlightSoftware::fire(const std::int64_t t_ns, const Vec3& dv, const Vec3& correction,
                            const int index, const int maneuver,
                            ThrustCommand* const cmd) noexcept {
  double size = dv.norm();
  if (!(std::isfinite(size) && size > 0.0)) return Status::kOk;  // nothing to fly
  const double ve = cfg_.planner.isp_s * kG0;  // effective exhaust velocity [m/s]
  // Propellant left: dv_max = ve ln(m / m_dry) (Tsiolkovsky). Below 1 mm/s nothing is flown.
  constexpr double kMinDvLeft = 1e-3;  // [m/s]
  double dv_scale = 1.0;
  if (cfg_.dry_mass_kg > 0.0) {
    const double dv_left = mass_kg_ > cfg_.dry_mass_kg
                               ? ve * std::log(mass_kg_ / cfg_.dry_mass_kg) : 0.0;
    if (!(dv_left >= kMinDvLeft)) {
      ++counters_.burns_refused;
      return Status::kOk;
    }
    if (size > dv_left) {
      ++counters_.burns_clipped;
      dv_scale = dv_left / size;
      size = dv_left;
    }
  }
  // The achieved-dv estimate (arc_estimate.hpp) follows planned arcs only, not trims.
  achieved_pending_ = (index >= 0 && index == err_arc_index_);

  // Desired achieved direction d; pre-rotate the command so that the EKF's model of the
  // achieved direction under its bias estimate equals d (fixed point: each step removes the
  // first-order error, so the residual shrinks like |b|^k).
  const Vec3 d = dv / dv.norm();
  Vec3 dir = d;
  if (cfg_.compensate_bias) {
    const Vec2 b = ekf_.pointing_bias();
    for (int k = 0; k < kFswBiasIter; ++k) {
      const Vec3 w = ekf_thrust_rtn(dir, b);
      const double wn = w.norm();
      if (!(std::isfinite(wn) && wn > 0.0)) break;
      const Vec3 next = dir + (d - w / wn);
      const double nn = next.norm();
      if (!(std::isfinite(nn) && nn > 0.0)) break;
      dir = next / nn;
    }
  }
  const double m0 = mass_kg_;
  const double m1 = m0 * std::exp(-size / ve);  // Tsiolkovsky
  cmd->fire = true;
  cmd->arc_index = index;
  cmd->maneuver = maneuver;
  cmd->t_start_ns = t_ns;
  cmd->dir_rtn = dir;
  cmd->dv_rtn_mps = dv_scale * dv;
  cmd->dv_correction_rtn_mps = correction;
  cmd->thrust_n = cfg_.planner.thrust_n;
  if (plan_.mode == ThrustMode::kImpulsive) {
    cmd->impulsive = true;
    cmd->duration_s = 0.0;
    // The EKF steps its velocity by the expected achieved dv and widens P_vv by the execution
    // variance it cannot predict (|dv|^2 var per axis).
    EkfVec x = ekf_.state();
    EkfMat p = ekf_.covariance();
    const Mat3 rtn = rtn_frame(x.segment<3>(kEkfIdxR), x.segment<3>(kEkfIdxV)).eci_from_rtn();
    x.segment<3>(kEkfIdxV) += rtn * ekf_thrust_rtn(size * dir, ekf_.pointing_bias());
    p.block<3, 3>(kEkfIdxV, kEkfIdxV) +=
        (size * size * cfg_.impulse_pointing_var_rad2) * Mat3::Identity();
    const Status s = ekf_.reset(x, p, ekf_.time_ns());
    if (!ok(s)) {
      *cmd = ThrustCommand{};  // refused: nothing fires, the filter is unchanged
      return s;
    }
  } else {
    const double mdot = cfg_.planner.thrust_n / ve;  // [kg/s]
    const double duration = (m0 - m1) / mdot;
    cmd->duration_s = duration;
    arc_on_ = true;
    arc_end_ns_ = t_ns + seconds_to_ns(duration);
    // Zero-order hold for the EKF: the arc's mean acceleration dv / D along the command.
    arc_accel_rtn_ = (size / duration) * dir;
    arc_dv_norm_ = size;
  }
  mass_kg_ = m1;
  last_cmd_dv_ = dv_scale * dv;
  ++counters_.commands;
  counters_.dv_commanded_mps += size;
  counters_.dv_corrections_mps += correction.norm();
  return Status::kOk;
}

Status FlightSoftware::tick(const std::int64_t t_ns, const GnssMeasurement* const fix,
                            ThrustCommand* const cmd) noexcept {
  if (cmd == nullptr) return Status::kFswBadArgument;
  *cmd = ThrustCommand{};
  if (!started_) return Status::kFswNotStarted;
  if (t_ns < ekf_.time_ns() || (pending_ && t_ns < pending_t_ns_)) {
    ++counters_.ticks_rejected;
    return Status::kFswBadTime;
  }
  const GnssMeasurement* use_fix = fix;
  if (!pending_ || t_ns > pending_t_ns_) {
    // A new tick time: refused when its predict is longer than kFswMaxPredictChunks chunks
    // (then nothing changes) unless its fix re-seeds the filter there (reacquire); else it
    // replaces a tick still catching up, whose fix is dropped.
    Status g = check_gap(t_ns);
    bool reacquired = false;
    if (g == Status::kFswGapTooLong) {
      g = reacquire(t_ns, fix);  // a refusal changes nothing (a tick caught up keeps its fix)
      reacquired = ok(g);
    }
    if (!ok(g)) {
      ++counters_.ticks_rejected;
      return g;
    }
    if (reacquired) use_fix = nullptr;  // the re-seed used it: no second update with it
    drop_held_fix();
    pending_ = true;
    pending_t_ns_ = t_ns;
  }
  if (use_fix != nullptr) {
    drop_held_fix();  // a second fix for the same time replaces the first
    held_fix_ = *use_fix;
    have_held_fix_ = true;
  }
  int steps = 0;
  bool done = false;
  Status s = predict_to(t_ns, kFswSliceSteps, &steps, &done);
  if (!ok(s)) {
    // The EKF refused a chunk: the tick is abandoned with its fix, as a refused tick was before
    // the catch-up (counted in ticks_rejected; the chunks before it stay predicted).
    pending_ = false;
    have_held_fix_ = false;
    ++counters_.ticks_rejected;
    return s;
  }
  if (!done || steps > kFswTickSteps) {
    // Catch-up slice: the filter is not at t_ns yet, or got there with so many substeps that
    // the rest of the tick (fix, decisions, LSTM) would not fit the slice. The caller serves
    // next_event_ns() (== t_ns) again.
    ++counters_.catchup_slices;
    return Status::kOk;
  }
  pending_ = false;
  ++counters_.ticks;
  if (have_held_fix_) {
    have_held_fix_ = false;
    ++counters_.fixes_offered;
    (void)ekf_.update_gnss(held_fix_);  // every outcome is in last_update() and the counters
    after_fix(held_fix_);
  }
  // Coast decision: only between manoeuvres (never between two arcs of one manoeuvre, so that
  // a re-plan keeps tangential pairs whole) and only while no arc is on.
  if (t_ns >= next_coast_ns_) {
    const bool inside = arc_on_ || decided_ ||
                        (next_arc_ < plan_.n_arcs && last_maneuver_ >= 0 &&
                         plan_.arcs[static_cast<std::size_t>(next_arc_)].maneuver ==
                             last_maneuver_);
    if (!inside && t_ns < window_end_ns_) decide(t_ns, false);
    next_coast_ns_ = t_ns + seconds_to_ns(cfg_.coast_decision_interval_s);
    if (coast_burn_pending_) {
      coast_burn_pending_ = false;
      s = fire(t_ns, coast_burn_dv_, coast_burn_dv_, -1, kFswCoastManeuver, cmd);
      if (!ok(s)) return s;
    }
  }
  if (next_arc_ < plan_.n_arcs && !decided_ &&
      t_ns >= plan_to_ns(arc_start_s_plan(next_arc_)) - seconds_to_ns(cfg_.decision_lead_s)) {
    decide(t_ns, true);
  }
  if (next_arc_ < plan_.n_arcs && decided_ && t_ns >= arc_start_ns_ && !arc_on_ && !cmd->fire) {
    s = issue(t_ns, cmd);
    if (!ok(s)) return s;
  }
  if (cfg_.trim_reserve_s > 0.0 && next_arc_ >= plan_.n_arcs && !arc_on_ && !cmd->fire &&
      t_ns >= next_trim_ns_ && in_trim_phase(t_ns)) {
    s = trim(t_ns, cmd);
    if (!ok(s)) return s;
  }
  return Status::kOk;
}

void FlightSoftware::drop_held_fix() noexcept {
  if (!have_held_fix_) return;
  // The filter never reached the fix's time inside its tick: offered, not used.
  have_held_fix_ = false;
  ++counters_.fixes_offered;
  ++counters_.fixes_rejected;
  ++counters_.fixes_dropped;
}

Status tick_complete(FlightSoftware& fsw, const std::int64_t t_ns, const GnssMeasurement* fix,
                     ThrustCommand* const cmd, int* const slices) noexcept {
  Status s = Status::kOk;
  int k = 0;
  for (; k < kFswMaxSlices; ++k) {
    s = fsw.tick(t_ns, k == 0 ? fix : nullptr, cmd);
    if (!ok(s) || !fsw.catching_up()) break;
  }
  if (slices != nullptr) *slices = k + 1;
  return s;
}

bool FlightSoftware::in_trim_phase(const std::int64_t t_ns) const noexcept {
  return t_ns >= window_end_ns_ - seconds_to_ns(cfg_.trim_reserve_s) &&
         t_ns <= window_end_ns_ - seconds_to_ns(cfg_.trim_end_margin_s);
}

Status FlightSoftware::trim(const std::int64_t t_ns, ThrustCommand* const cmd) noexcept {
  next_trim_ns_ = t_ns + seconds_to_ns(cfg_.trim_interval_s);
  ++counters_.decisions;
  ++counters_.trim_decisions;
  DecisionInput in{};
  in.t_ns = t_ns;
  in.t_plan_s = plan_.window_s;
  in.time_to_window_end_s = ns_to_seconds(window_end_ns_ - t_ns);
  in.trim = true;
  in.trim_interval_s = cfg_.trim_interval_s;
  in.trim_last_start_s = in.time_to_window_end_s - cfg_.trim_end_margin_s;
  in.plan = &plan_;
  in.bias_rad = ekf_.pointing_bias();
  in.bias_sigma_rad = ekf_.pointing_bias_sigma();
  in.mass_kg = mass_kg_;
  in.last_cmd_dv_rtn_mps = last_cmd_dv_;
  const bool have_input = ok(estimate_drift(&in.estimate)) &&
                          ok(propagate_plan(plan_, plan_.window_s, &in.planned)) &&
                          ok(apparent_target_at(t_ns, true, &in.target));
  if (!have_input) {
    ++counters_.estimate_failures;
    return Status::kOk;
  }
  in.have_target = true;
  Adjustment adj{};
  if (!ok(corrector_->decide(in, &adj)) || !adj.dv_correction_rtn_mps.allFinite()) {
    ++counters_.corrector_failures;
    return Status::kOk;
  }
  counters_.last_predicted_miss_m = adj.predicted_miss_m;
  const Vec3 dv = adj.dv_correction_rtn_mps;
  if (!(dv.norm() >= cfg_.trim_min_dv_mps)) return Status::kOk;
  const Status s = fire(t_ns, dv, dv, -1, kFswTrimManeuver, cmd);
  if (!ok(s)) return s;
  if (cmd->fire) {
    ++counters_.trims;
    counters_.dv_trims_mps += dv.norm();
  }
  return Status::kOk;
}

void FlightSoftware::reset_arc_estimate() noexcept {
  err_before_arc_ = Vec6::Zero();
  err_arc_index_ = -1;
  achieved_pending_ = false;
  have_achieved_ = false;
  last_achieved_dv_ = Vec3::Zero();
}

void FlightSoftware::update_arc_estimate(const Vec6& err_now, const bool before_arc) noexcept {
  // The arc ended before this decision (arcs end before the next arc's decision, and coast
  // decisions are never taken while one is on): its execution error is in err_now.
  if (achieved_pending_ && !arc_on_) {
    Vec3 v{};
    if (ok(estimate_achieved_dv(plan_, err_arc_index_, err_before_arc_, err_now, last_cmd_dv_,
                                &v))) {
      last_achieved_dv_ = v;
      have_achieved_ = true;
    }
    achieved_pending_ = false;
    err_arc_index_ = -1;
  }
  if (before_arc) {
    err_before_arc_ = err_now;
    err_arc_index_ = next_arc_;
  }
}

}  // namespace cubecorr
