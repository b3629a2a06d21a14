// Low-level correctors of the flight-software tick (fsw_tick.hpp): the interface the tick asks
// at each decision epoch, and the classical correctors `open-loop` and `feedback`.
// Method and figures: docs/closed-loop.md.
//
// A corrector sees only what is available onboard (shared/DESIGN.md "Correction layer"): the
// EKF estimate as drift-consistent mean elements (planner.hpp plan_drift_elements), the plan's
// own model at the same time (propagate_plan), the next arc, the pointing-bias estimate and
// the mass. It answers with an Adjustment: a dv correction in RTN for the next arc, a timing
// shift, and optionally a request to re-plan the rest of the sequence. The interface is a pure
// virtual class so that the learned correctors (lstm, gru: a fixed-point network behind the
// same decide()) plug in without changes to the tick.
//
// Flight discipline: no heap, no exceptions, no recursion, fixed loop bounds.
#pragma once

#include <cstdint>

#include "cubecorr/elements.hpp"
#include "cubecorr/planner.hpp"
#include "cubecorr/status.hpp"
#include "cubecorr/types.hpp"

namespace cubecorr {

using CorrVec2 = Eigen::Matrix<double, 2, 1>;

// What the tick hands the corrector at a decision epoch.
struct DecisionInput {
  std::int64_t t_ns{0};          // decision time [ns since the scenario epoch]
  double t_plan_s{0.0};          // the same time in the current plan's clock [s]
  double time_to_window_end_s{0.0};
  bool before_arc{false};        // true: decision before plan->arcs[arc_index]; false: coast
  bool replan_allowed{false};    // at a manoeuvre boundary with enough window left
  // Terminal trim (terminal_trim.hpp; fsw_tick.hpp FswConfig::trim_reserve_s): true at a trim
  // decision in the reserve after the planned sequence. dv_correction_rtn_mps is then the
  // whole trim arc, fired now; `target` holds the target slot (have_target is true).
  bool trim{false};
  double trim_interval_s{0.0};    // spacing of the trim decisions [s]
  double trim_last_start_s{0.0};  // latest trim start, from t_ns [s]
  int arc_index{-1};             // next arc of the plan (-1: none left)
  const Plan* plan{nullptr};     // the plan being flown (never null when the tick calls)
  MeanElements estimate{};       // EKF estimate, drift-consistent mean elements (planner form)
  MeanElements planned{};        // the plan's own model at t_plan_s (propagate_plan)
  CorrVec2 bias_rad{CorrVec2::Zero()};        // EKF pointing-bias estimate (b1, b2) [rad]
  CorrVec2 bias_sigma_rad{CorrVec2::Zero()};  // its 1 sigma [rad]
  double mass_kg{0.0};           // onboard mass estimate [kg]
  Vec3 last_cmd_dv_rtn_mps{Vec3::Zero()};     // dv of the last commanded arc [m/s]
  // The target slot at t_ns under the second-order secular rates (secular_rates.hpp), drift-
  // consistent a. When have_target, feedback predicts the end-of-window error differentially
  // (predicted_end_error_differential_m); otherwise with predicted_end_error_m.
  bool have_target{false};
  MeanElements target{};
  // Learning features (shared/DESIGN.md "Correction layer"; nn_features.hpp).
  // The last arc's achieved dv in RTN as the EKF sees it across the arc (arc_estimate.hpp):
  // the commanded dv plus the least-squares dv that explains the change of the (a, e-vector,
  // i, RAAN) error from the decision before the arc to this one. have_last_achieved is false
  // before the first arc and after a re-plan (the reference changed under the error).
  bool have_last_achieved{false};
  Vec3 last_achieved_dv_rtn_mps{Vec3::Zero()};
  // The next arc's waypoint (drift-consistent mean elements after it) and its planned dv; zero
  // when no arc is left (arc_index = -1).
  MeanElements next_waypoint{};
  Vec3 next_arc_dv_rtn_mps{Vec3::Zero()};
  double time_to_next_burn_s{0.0};  // scheduled start of the next arc minus t_ns [s], >= 0
};

// The corrector's answer.
struct Adjustment {
  Vec3 dv_correction_rtn_mps{Vec3::Zero()};  // added to the next arc's planned dv [m/s]
  double timing_shift_s{0.0};                // added to the next arc's start [s] (clamped)
  bool request_replan{false};                // re-plan the rest (honoured only if allowed)
  // At a coast decision: fly dv_correction_rtn_mps now, as an arc of its own (the tick
  // ignores a coast decision's correction otherwise). feedback's phase keeping.
  bool coast_burn{false};
  double predicted_miss_m{0.0};              // the corrector's own end-of-window error proxy
};

class Corrector {
 public:
  virtual ~Corrector() = default;
  // Must not allocate, throw or block. A non-ok Status makes the tick fly the plan unchanged
  // for this decision (counted in FswCounters::corrector_failures).
  virtual Status decide(const DecisionInput& in, Adjustment* out) noexcept = 0;
  virtual const char* name() const noexcept = 0;
};

// `open-loop`: the plan as is (the paper's Fig. 2 baseline).
class OpenLoopCorrector final : public Corrector {
 public:
  Status decide(const DecisionInput& in, Adjustment* out) noexcept override;
  const char* name() const noexcept override { return "open-loop"; }
};

struct FeedbackConfig {
  // Re-plan when the predicted end-of-window position error (below) exceeds this [m]. 500 m:
  // half the 1 km requirement of the Closed-loop issue; the zero-error plan itself ends 104 m
  // (the paper's node sequence: 244 m) from the slot in the J2-J6 truth (docs/planner.md), so
  // a much lower threshold would re-plan on model error alone.
  double replan_threshold_m{500.0};
  // Damping of the re-targeting least squares, as a fraction of the typical gain 2a/v of a
  // tangential dv on a (~1900 s at 750 km): directions whose gain is below ~5 % of that are
  // not pushed (e.g. i from a tangential arc at u = pi/2). Dimensionless.
  double damping_fraction{0.05};
  // Largest correction: cap_fraction |dv_arc| + cap_abs_mps. Keeps a bad estimate from
  // commanding more than twice an arc's planned dv (the plan's arcs are at most 2 x 15 deg).
  double cap_fraction{1.0};
  double cap_abs_mps{0.1};
  // Dead band [m] on each re-targeted error (a, and i as a di): below it the arc flies as
  // planned. Off by default: 10 m was measured no better (docs/closed-loop.md).
  double deadband_m{0.0};
  // Terminal trim (terminal_trim.hpp): least-squares damping as a fraction of the mean
  // diagonal of G G^T (regularises the last, short horizons) and the largest trim [m/s].
  double trim_damping{1e-6};
  double trim_max_dv_mps{2.0};
  // Latest trim opportunity the horizon uses [s] (terminal_trim.hpp: front-loads the trims).
  double trim_horizon_s{21600.0};
  // When > 0: the horizon reaches the last opportunity and opportunity k costs
  // exp(tau_k / trim_weight_time_s) |dv_k|^2 instead of the hard trim_horizon_s cut-off [s].
  double trim_weight_time_s{21600.0};
  // With the differential reference (DecisionInput::have_target), also re-target the
  // cross-track error predicted at the plan's end (a sin i dRAAN_end) with the next arc: its
  // normal component at u = +-pi/2 moves RAAN almost for free (a correction c perpendicular
  // to the arc costs ~|c|^2 / (2 |dv_arc|)); docs/closed-loop.md "dv budget".
  bool retarget_raan{true};
  // With the differential reference, the arcs of the closing manoeuvres (M3, M4) also
  // re-target the e-vector error predicted at the plan's end against the target slot (its
  // frozen-point model), the remaining planned arcs' jumps included, in the same least squares
  // as a, i and RAAN (spread over the manoeuvre's later arcs with spread_corrections). The
  // arcs' radial and tangential execution errors otherwise reach the trim reserve, where
  // v |de| / 2 closes them; on the mostly normal arcs of M4 the correction is perpendicular
  // and costs ~|c|^2 / (2 |dv_arc|). On every manoeuvre it was dearer (the plan-end e-vector
  // predicted over up to 28 days, the re-plans after M1, M2 undoing it: 10 runs, 1.131 ->
  // 1.175 x plan at 10 deg; docs/closed-loop.md "Session 4"); on the closing ones, 12 paired
  // missions: 1.154 -> 1.126 x plan at 10 deg, trims 2.64 -> 1.17 m/s (docs/closed-loop.md
  // "Session 9").
  bool retarget_e{true};
  // Phase keeping (docs/closed-loop.md "dv budget"): at a coast decision that does not
  // re-plan, a tangential burn that cancels the along-track error predicted at the plan's end,
  // through the drift of a until the next planned arc re-targets a. The end-of-window along-track
  // error otherwise builds up over the ~20-day coast after the last re-plan (drag, the a
  // estimate at that re-plan) and reached the trim reserve as ~300 km (seed 2, alpha = 20 deg),
  // which the trims close in one day for ~3 m/s; 20 days ahead the same phase costs ~0.1 m/s.
  // Fired only with at least coast_keep_min_time_s [s] to the next arc and when at least
  // coast_keep_min_dv_mps [m/s].
  bool coast_phase_keeping{true};
  double coast_keep_min_time_s{86400.0};
  double coast_keep_min_dv_mps{1e-3};
  // Spread each re-targeting correction over the remaining arcs of the same manoeuvre instead
  // of folding all of it into the next arc (docs/closed-loop.md "dv budget"). A correction c
  // perpendicular to an arc of |dv| costs ~|c|^2 / (2 |dv|) when folded into it, so the same
  // error taken out by N equal arcs costs 1/N as much; the least-weighted-norm solution
  //   min sum_k |c_k|^2 / w_k  s.t.  sum_k G_k c_k = -err,   w_k = |dv_k| / |dv_next|,
  // is c_next = -G_next^T (sum_k w_k G_k G_k^T + lambda I)^-1 err, and only c_next is flown
  // (the next decision solves again: a receding horizon). Only the arcs of the next arc's own
  // manoeuvre take part: a later manoeuvre is weeks away (the a error would drift the phase).
  bool spread_corrections{true};
};

// `feedback`: linearised-GVE re-targeting of the next waypoint from the EKF's mean elements,
// and a re-plan request when the predicted end-of-window error grows past the threshold.
//   * Before an arc: the error d = estimate - planned in (a, i) -- and, with the differential
//     reference and retarget_raan, the cross-track error predicted at the plan's end, a sin i
//     dRAAN_end, through the RAAN row of B -- is carried to the arc's end
//     (it does not change under the secular model) and cancelled there by a dv correction
//     dv = -B^T (B B^T + lambda I)^-1 W d, with B the a and i rows of gve_control_matrix at the
//     plan's osculating state at the arc centre (Schaub & Junkins §12.7, quasi-nonsingular
//     form of gve.hpp), W = diag(1, a) to express both rows in metres, and the damping lambda.
//     RAAN and u are not targeted by the arc (normal arcs at the nodes cannot move RAAN; u
//     is moved only through a), nor is the e-vector (the plan's Kozai e-vector turns while a
//     J3-frozen one does not: docs/planner.md), so targeting it would fight a model error.
//   * Everywhere: the predicted end-of-window error. With the secular partials of the Kozai
//     rates (j2_secular.hpp) by central differences,
//       du_end   = du   + (du_dot/da da + du_dot/di di) T_rem
//       dRA_end  = dRA  + (dRA_dot/da da + dRA_dot/di di) T_rem
//       miss     = a sqrt((du_end + cos i dRA_end)^2 + (sin i dRA_end)^2)
//     where du compares the *true* argument of latitude reconstructed from each element set,
//     u_true ~ u_mean + 2 (ex sin u - ey cos u) (equation of the centre, first order in e), so
//     that the e-vector model difference does not read as a phase error.
//   * At a coast decision without a re-plan (coast_phase_keeping): a tangential burn now,
//       dv_T = -L / (a (dlam_dot/da) T_next (2 a / v)),
//     L = a (du_end + cos i dRA_end) the along-track error of the differential proxy at the
//     plan's end, dlam_dot/da the Kozai partial of the along-track rate, T_next the time to
//     the next planned arc (whose a re-targeting removes the burn's da again).
//   * In the trim reserve (DecisionInput::trim): the first dv of the terminal-trim horizon
//     against the target slot (terminal_trim.hpp), capped at trim_max_dv_mps.
class FeedbackCorrector final : public Corrector {
 public:
  Status init(const FeedbackConfig& cfg) noexcept;
  Status decide(const DecisionInput& in, Adjustment* out) noexcept override;
  const char* name() const noexcept override { return "feedback"; }
  const FeedbackConfig& config() const noexcept { return cfg_; }

 private:
  // In the trim reserve: the first dv of the terminal-trim horizon (terminal_trim.hpp).
  Status decide_trim(const DecisionInput& in, Adjustment* out) const noexcept;
  // At a coast decision: the phase-keeping burn (above).
  Status phase_keeping(const DecisionInput& in, Adjustment* out) const noexcept;
  FeedbackConfig cfg_{};
};

// The end-of-window error proxy of FeedbackCorrector (exposed for tests and telemetry).
Status predicted_end_error_m(const MeanElements& estimate, const MeanElements& planned,
                             double time_remaining_s, double* miss_m) noexcept;

// The differential end-of-window error proxy: the estimate carried to the plan's end (the
// window end, or the start of the trim reserve when the plan leaves one) along the plan's
// remaining path with the second-order secular rates (secular_rates.hpp), against the
// target slot carried there with the same rates, so that their common J2^2/J4/J6 drift
// cancels as it does in the truth:
//   x_end   = planned(T) + [x_est - x_planned](t) + (Kozai partials) T_rem
//             + integral_t^T (rate2 - rate1)(plan path) ds        (x = true u, RAAN)
//   miss    = a sqrt((du_end + cos i dRA_end)^2 + (sin i dRA_end)^2),  d.._end = x_end - target(T)
// with T_rem = min(time_remaining_s, plan.window_s - t_plan_s) and T = t_plan_s + T_rem;
// planned(T) = propagate_plan(plan, T); the path integral is piecewise constant
// between the remaining arcs' centres (a, e, i of planned, then of each arc's waypoint).
Status predicted_end_error_differential_m(const MeanElements& estimate,
                                          const MeanElements& planned, const Plan& plan,
                                          double t_plan_s, const MeanElements& target,
                                          double time_remaining_s, double* miss_m) noexcept;

// The a and i rows of the control matrix (per unit dv [m/s]) at the plan's state at t_plan_s,
// scaled to metres: row 0 da [m], row 1 a di [m].
Status retarget_gain(const Plan& plan, double t_plan_s, Eigen::Matrix<double, 2, 3>* g) noexcept;

}  // namespace cubecorr
