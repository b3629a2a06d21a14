// The flight-software tick: GNSS -> EKF -> corrector -> thrust command. The same code runs in
// the pybind11 module (ground simulation loop, ground/simulation.py) and, later, in the
// standalone HIL process. Method, figures of merit and measurements: docs/closed-loop.md.
//
// Lifecycle. init(config, corrector) validates and stores everything (the EKF, the planner and
// two Plan buffers live inside the object: 76 kB on the Cortex-M7, no heap). start(request, x0, P0, t0)
// plans the J2 sequence with the flight planner (planner.hpp) and resets the EKF. Then tick(t,
// fix, &cmd) at every GNSS fix and at every time next_event_ns() announces.
//
// One tick at t_ns (int64 ns since the scenario epoch, non-decreasing):
//   1. EKF predict to t_ns with the commanded thrust held over the part of the interval where
//      the last commanded arc is on (split at the arc's end), in chunks of at most
//      kEkfMaxSubsteps * h_max (at most kFswMaxPredictChunks chunks: a longer gap is refused).
//      At an arc's end P_vv grows by (arc_execution_sigma_rad |dv|)^2 I3 (execution error).
//   2. The optional GNSS fix -> Ekf::update_gnss (accepted, gated or rejected: counted). After
//      gate_reset_count consecutive gated fixes the EKF is re-seeded from the fix. While
//      coasting, every averaging_interval_s the a and phase errors against the plan's model
//      are sampled (coast average of a; phase-slope fit of a over >= phase_fit_min_span_s).
//   3. At a decision epoch -- decision_lead_s before every planned arc, and every
//      coast_decision_interval_s while coasting between manoeuvres -- the corrector's
//      decide() gets the estimate (plan_drift_elements of the EKF's mean elements, less the
//      external deviation D(t) with have_external_drift: external_drift.hpp), the plan's
//      own model at t, the next arc, the bias estimate and the mass. Its Adjustment adds a dv
//      correction to the next arc, shifts its start (clamped to [-decision_lead_s,
//      max_timing_shift_s]), or requests a re-plan: the flight planner re-plans the rest of the
//      sequence from the estimate to the target slot (the original plan's drift-consistent
//      target, Kozai- or second-order-propagated to t; the apparent target with
//      have_external_drift) over the rest of the window. Re-plans are allowed only at
//      coast decisions (never between two arcs of one manoeuvre, so tangential pairs stay whole),
//      at most kFswMaxReplans times, at least min_replan_interval_s apart, and only with
//      min_replan_window_s or more left.
//   4. At the (shifted) start of the next arc: a ThrustCommand. Finite: direction, thrust and
//      the duration that gives the commanded dv under mass depletion (Tsiolkovsky,
//      m1 = m0 exp(-dv / (Isp g0)), D = (m0 - m1) / mdot). With compensate_bias the direction is
//      pre-rotated so that the EKF's model of the achieved direction, ekf_thrust_rtn(cmd, b),
//      equals the desired one (kFswBiasIter fixed-point steps). Impulsive: the dv vector
//      itself; the EKF's velocity is stepped by the expected achieved dv (re-seeded with
//      Ekf::reset, same covariance plus the command's execution variance).
//
// Flight discipline: no heap after init(), no exceptions, no recursion, every loop bounded by a
// named constant, every failure a Status plus a telemetry counter.
#pragma once

#include <cstdint>

#include "cubecorr/corrector.hpp"
#include "cubecorr/ekf.hpp"
#include "cubecorr/elements.hpp"
#include "cubecorr/external_drift.hpp"
#include "cubecorr/planner.hpp"
#include "cubecorr/status.hpp"
#include "cubecorr/types.hpp"

namespace cubecorr {

inline constexpr int kFswMaxPredictChunks = 64;  // 64 x 2560 s = 1.9 days without a tick
// Bounded work per tick call (a "slice"; docs/closed-loop.md "Catch-up", docs/pil.md). One RK4
// substep of the EKF costs ~27,900 Cortex-M7 instructions, the rest of the heaviest tick (an
// LSTM decision) ~740,000, and the stm32f7 budget is 1,080,000 (5 ms at 216 MHz, CPI 1):
// a slice takes at most kFswSliceSteps substeps (~0.89 M), and the tick's own work (fix,
// decisions, commands) runs only in a slice that reached the tick's time with at most
// kFswTickSteps substeps (740 k + 8 x 27.9 k = 0.96 M).
inline constexpr int kFswSliceSteps = 32;
inline constexpr int kFswTickSteps = 8;
// Slices one tick can need: the longest accepted gap, 64 chunks of kEkfMaxSubsteps substeps,
// kFswSliceSteps per slice, plus the slice that finishes it.
inline constexpr int kFswMaxSlices = kFswMaxPredictChunks * kEkfMaxSubsteps / kFswSliceSteps + 2;
inline constexpr int kFswMaxReplans = 16;        // re-plans per start()
inline constexpr int kFswBiasIter = 4;           // bias pre-rotation: error ~ b^(n+1), b << 1
inline constexpr int kFswTargetIter = 4;         // first-order target a from its drift a
inline constexpr std::int64_t kNsPerS = 1000000000;
// Longest duration a configuration field may hold [s] (kFswBadConfig beyond): 1e9 s is 31.7
// years, and int64 ns overflow near 9.2e9 s.
inline constexpr double kFswMaxDurationS = 1.0e9;
// Smallest EKF step h_max_s the tick accepts [s] (kFswBadConfig below).
inline constexpr double kFswMinEkfStepS = 1.0e-3;
// Fewest samples of the coast-averaged a error before a decision uses the average (10 x 60 s).
inline constexpr int kFswMinAvgSamples = 10;
inline constexpr int kFswTrimManeuver = 4;       // ThrustCommand::maneuver of a trim arc
inline constexpr int kFswCoastManeuver = 5;      // ... of a coast burn (Adjustment::coast_burn)

struct FswConfig {
  EkfConfig ekf{};
  PlannerConfig planner{};
  double decision_lead_s{10.0};            // decision this long before each arc [s], >= 0
  double max_timing_shift_s{300.0};        // largest forward shift of an arc start [s], >= 0
  double coast_decision_interval_s{43200.0};  // coast decision rate [s] (0.5 day), > 0
  double min_replan_window_s{3.0 * 86400.0};  // no re-plan with less window left [s]
  // Least time between two re-plans [s] (>= 0). 0 by default: spreading 14 re-plans 2 days
  // apart was measured worse (late re-plans act on a noisy a estimate with little window left;
  // docs/closed-loop.md).
  double min_replan_interval_s{0.0};
  // Feed the EKF's pointing bias into the command. Off by default (session 12): the bias state
  // also absorbs each arc's random pointing error, so compensating with it adds the last arcs'
  // errors to the next one. Measured (30 missions each, docs/closed-loop.md "Session 12"): dv /
  // plan 1.133 -> 1.111 at alpha = 10 deg and 1.361 -> 1.297 at 20 deg when off. It pays only
  // for a large fixed misalignment with little random error.
  bool compensate_bias{false};
  // Compare with a second-order reference (secular_rates.hpp; docs/closed-loop.md): feedback's
  // end-error proxy becomes differential (the target carried with the same J2^2/J4/J6 rates),
  // re-plans aim at the second-order target and wait for the coast phase fit, and the phase
  // fit removes the common-mode second-order slope. Off by default: measured better at
  // alpha = 0 (J2-J6, seeds 1-3: 6.0/18.3/18.0 -> 0.42/4.95/17.3 km) but not at alpha = 10 deg
  // (full model: 90.9/99.3/70.0 -> 69.9/155.9/68.9 km); docs/closed-loop.md.
  bool second_order_reference{false};
  // Pointing-bias covariance added at each impulsive command, per axis [rad^2]: the per-arc
  // execution error the EKF cannot predict. (1 deg)^2 by default.
  double impulse_pointing_var_rad2{(kPi / 180.0) * (kPi / 180.0)};
  // Execution error of a finite arc the EKF cannot predict, 1 sigma per axis as a fraction of
  // the arc's |dv| [rad]: added to P_vv at the arc's end ((sigma |dv|)^2 I3). It is the
  // thruster's pointing accuracy (the paper's alpha, a spec the onboard software knows).
  double arc_execution_sigma_rad{kPi / 180.0};
  // Consecutive NIS-gated fixes after which the EKF is re-seeded from the fix (r, v from the
  // fix with the GNSS variances; bias and drag blocks kept): a filter that lost lock after an
  // unexpected burn error would otherwise gate every later fix. 30 fixes = 5 min at 10 s.
  int gate_reset_count{30};
  // The semi-major axis error the decisions use is averaged over the coast since the last arc:
  // one sample every averaging_interval_s [s] (> 0). An instantaneous EKF estimate carries
  // ~1 cm/s of velocity noise, i.e. ~12 m of drift a, i.e. ~40 km of phase after 25 days
  // (measured with the EKF defaults in the J2-J6 truth; docs/closed-loop.md).
  double averaging_interval_s{60.0};
  // Over a coast at least this long [s] the a error is taken instead from a straight-line fit
  // of the phase error: d(theta)/dt = (d u_dot / d a) da. Positions are measured far better
  // than velocities (5 m fixes: 7e-7 rad of phase each), so over 3 orbits the slope pins da to
  // centimetres where the averaged energy leaves metres. 3 orbits (~18 000 s) average the
  // orbital-period terms of the first-order mean u.
  double phase_fit_min_span_s{18000.0};
  // Terminal trim (terminal_trim.hpp; docs/closed-loop.md "Terminal trim"). The planned
  // sequence is planned for the window minus trim_reserve_s [s] (0: off, the plan ends with
  // the window); in the reserve, every trim_interval_s [s] (> 0) the corrector is asked for a
  // trim (DecisionInput::trim) against the target slot, fired at once when at least
  // trim_min_dv_mps [m/s] (a smaller one is not worth its execution error); no trim starts
  // later than trim_end_margin_s [s] before the window end.
  double trim_reserve_s{0.0};
  double trim_interval_s{1500.0};
  double trim_end_margin_s{600.0};
  double trim_min_dv_mps{5e-4};
  // The target slot's mean e-vector librates about a frozen point (J3; Cook 1966) at the
  // apsidal rate, while the first-order model turns it about zero. target_e_center (ex, ey):
  // that point, e.g. from the ground's propagation of the slot (ground/slot.py); when
  // have_target_e_center is false the J3 frozen value (0, -J3 R sin i / (2 J2 a)) is used.
  // Mass with empty tanks [kg] (>= 0, below planner.mass_kg): a command that would take the
  // onboard mass below it is clipped to the dv left (burns_clipped), and with (almost) nothing
  // left it is refused (burns_refused). 0: the whole mass is propellant.
  double dry_mass_kg{0.0};
  bool have_target_e_center{false};
  double target_e_center_ex{0.0};
  double target_e_center_ey{0.0};
  // The spacecraft's secular drift beyond the zonal model (external_drift.hpp): the Sun, the
  // Moon and SRP, as direct rates of its mean elements from the epoch of start(), e.g. the
  // ground's fit (ground/external_drift.py). When have_external_drift, the
  // decisions, re-plans and trims work in drift-removed coordinates and aim at the apparent
  // target; otherwise the zonal model alone (as before).
  bool have_external_drift{false};
  ExternalRates external_rates{};
};

// One thrust command. Finite: fire for duration_s from t_start_ns along dir_rtn at thrust_n.
// Impulsive: add dv_rtn_mps at t_start_ns (duration_s = 0).
struct ThrustCommand {
  bool fire{false};
  bool impulsive{false};
  int arc_index{-1};                  // index in the plan flown at the time
  int maneuver{-1};                   // 0..3 = M1..M4, 4 = terminal trim, 5 = coast burn
  std::int64_t t_start_ns{0};
  double duration_s{0.0};             // [s]
  double thrust_n{0.0};               // [N]
  Vec3 dir_rtn{Vec3::Zero()};         // unit commanded direction (bias-compensated)
  Vec3 dv_rtn_mps{Vec3::Zero()};      // desired achieved dv (plan + correction) [m/s]
  Vec3 dv_correction_rtn_mps{Vec3::Zero()};  // the corrector's part of it [m/s]
};

// What the tick keeps of start()'s plan: the target reference and the planned totals. The plan
// itself is not kept (a Plan is 26,888 B on the Cortex-M7, 5 % of the stm32f7's SRAM;
// docs/pil.md "Footprint").
struct InitialPlanSummary {
  double total_dv_mps{0.0};
  double window_s{0.0};
  int n_arcs{0};
  MeanElements target_drift{};  // the drift-consistent Kozai target at start()'s t0
};

// Telemetry counters since start().
struct FswCounters {
  std::uint32_t ticks{0};
  std::uint32_t ticks_rejected{0};       // bad time, gap too long or EKF predict refused
  std::uint32_t fixes_offered{0};
  std::uint32_t fixes_accepted{0};
  std::uint32_t fixes_rejected{0};       // gated, non-finite, bad time or numerical
  std::uint32_t decisions{0};            // before-arc and coast decisions
  std::uint32_t coast_decisions{0};
  std::uint32_t corrector_failures{0};   // decide() returned non-ok: plan flown unchanged
  std::uint32_t estimate_failures{0};    // EKF mean elements / drift conversion failed
  std::uint32_t commands{0};             // arcs commanded
  std::uint32_t replans{0};
  std::uint32_t replan_failures{0};      // the planner refused: the old plan is kept
  std::uint32_t ekf_reseeds{0};          // EKF re-seeded from a fix: gate_reset_count gated
                                         // fixes in a row, or a fix after a gap too long
  double dv_commanded_mps{0.0};          // sum of |dv| commanded
  double dv_corrections_mps{0.0};        // sum of |dv correction|
  double last_predicted_miss_m{0.0};     // the corrector's proxy at the last decision
  std::uint32_t trim_decisions{0};       // terminal-trim decisions
  std::uint32_t trims{0};                // trim arcs commanded
  double dv_trims_mps{0.0};              // sum of |trim dv| commanded
  std::uint32_t burns_clipped{0};        // commands cut to the propellant left (dry_mass_kg)
  std::uint32_t burns_refused{0};        // commands refused: no propellant left
  std::uint32_t ekf_reset_failures{0};   // covariance widening refused by Ekf::reset
  std::uint32_t catchup_slices{0};       // tick calls that ended before the tick's time (catch-up)
  std::uint32_t fixes_dropped{0};        // fixes of ticks replaced while catching up (also rejected)
};

class FlightSoftware {
 public:
  // Validates the configuration (EKF, planner, timing fields finite and in range) and keeps a
  // non-owning pointer to the corrector, which must outlive this object.
  Status init(const FswConfig& cfg, Corrector* corrector) noexcept;

  // Plan the J2 sequence for req (times relative to t0_ns) and reset the EKF to (x0, P0).
  Status start(const PlanRequest& req, const EkfVec& x0, const EkfMat& P0,
               std::int64_t t0_ns) noexcept;

  // One tick (see the header comment). fix may be null. cmd is always written (fire = false
  // when no arc starts now). A refused tick leaves the filter and the schedule as they were.
  //
  // Catch-up (bounded work per call). One call does at most kFswSliceSteps RK4 substeps of the
  // EKF predict to t_ns. When the predict needs more (a burn without fixes, an outage, a long
  // gap), the call is a catch-up slice: it returns kOk with nothing fired, the fix is held,
  // catching_up() is true and next_event_ns() is t_ns; the caller calls tick(t_ns) again (no
  // fix needed) until catching_up() is false, and the slice that completes the tick does the
  // fix, the decisions and the command at t_ns. The predict is resumed exactly where it
  // stopped (Ekf::predict_steps), so the results are bit-identical to one unbounded call (the
  // ground loop, the HIL node and the PIL serve the slices back to back: tick_complete).
  // A later t_ns while catching up replaces the tick: the held fix is dropped (fixes_dropped,
  // counted as offered and rejected), the predict in progress is finished and carried on to
  // the new time. An earlier t_ns is kFswBadTime.
  Status tick(std::int64_t t_ns, const GnssMeasurement* fix, ThrustCommand* cmd) noexcept;
  // A tick is being caught up (the last call was a catch-up slice).
  bool catching_up() const noexcept { return pending_; }

  // The next time at which the tick must run even without a fix: the next decision epoch or
  // arc start, or the window end, and never more than kFswMaxPredictChunks - 1 EKF chunks
  // ahead; INT64_MAX after the window end.
  std::int64_t next_event_ns() const noexcept;

  const Ekf& ekf() const noexcept { return ekf_; }
  const Plan& plan() const noexcept { return plan_; }       // the plan being flown
  const InitialPlanSummary& initial_plan() const noexcept { return first_plan_; }
  std::int64_t plan_offset_ns() const noexcept { return plan_offset_ns_; }
  std::int64_t window_end_ns() const noexcept { return window_end_ns_; }
  int next_arc() const noexcept { return next_arc_; }
  double mass_kg() const noexcept { return mass_kg_; }
  const FswCounters& counters() const noexcept { return counters_; }
  bool started() const noexcept { return started_; }
  // The estimate as the planner's drift-consistent mean elements (kOk or the conversion's);
  // with have_external_drift in drift-removed coordinates (less D(t), external_drift.hpp).
  Status estimate_drift(MeanElements* out) const noexcept;
  // The target slot's planner-model mean elements at t (drift-consistent a).
  Status target_drift_at(std::int64_t t_ns, MeanElements* out) const noexcept;
  // The same target carried from the epoch with the second-order secular rates
  // (secular_rates.hpp).
  Status target_second_order_at(std::int64_t t_ns, MeanElements* out) const noexcept;
  // The target the decisions, re-plans and trims aim at (external_drift.hpp): the second-order
  // (or, without second_order_reference, the Kozai) target at t_ns less the external deviation
  // still to come, carried back to t_ns; the target itself without have_external_drift.
  Status apparent_target_at(std::int64_t t_ns, bool second_order, MeanElements* out) const
      noexcept;
  // The external deviation D(t) at t_ns (zero without have_external_drift).
  ElementOffset external_deviation_at(std::int64_t t_ns) const noexcept;

 private:
  // Predict towards t_ns with at most max_steps RK4 substeps (*steps), resuming a predict in
  // progress; *done when the filter is at t_ns.
  Status predict_to(std::int64_t t_ns, int max_steps, int* steps, bool* done) noexcept;
  Status check_gap(std::int64_t t_ns) const noexcept;  // kFswGapTooLong beyond the chunk bound
  // A fix after a gap check_gap refuses: re-seed the filter at t_ns from it (tick()).
  Status reacquire(std::int64_t t_ns, const GnssMeasurement* fix) noexcept;
  // The filter re-seeded at t_ns from a finite fix (ekf_reseeds on success).
  Status reseed(const GnssMeasurement& fix, std::int64_t t_ns) noexcept;
  void drop_held_fix() noexcept;
  void after_fix(const GnssMeasurement& fix) noexcept;
  void inflate_velocity(double var_m2s2) noexcept;
  void reset_average() noexcept;
  // The a error [m] the decisions use: the phase-fit value over a long coast, else the
  // averaged energy value; false when there are too few samples for either.
  bool coast_a_error(const MeanElements& planned, double* da_m) const noexcept;
  void decide(std::int64_t t_ns, bool before_arc) noexcept;
  Status replan(std::int64_t t_ns) noexcept;
  // m->a moved so that m's drift-consistent a is drift_a (kFswTargetIter fixed-point steps:
  // the map's slope is 1 + O(J2)).
  Status match_drift_a(double drift_a, MeanElements* m) const noexcept;
  Status issue(std::int64_t t_ns, ThrustCommand* cmd) noexcept;
  // Command dv (RTN, desired achieved) now: bias pre-rotation, duration, EKF hold/step, mass.
  Status fire(std::int64_t t_ns, const Vec3& dv, const Vec3& correction, int arc_index,
              int maneuver, ThrustCommand* cmd) noexcept;
  bool in_trim_phase(std::int64_t t_ns) const noexcept;
  Status trim(std::int64_t t_ns, ThrustCommand* cmd) noexcept;
  double arc_start_s_plan(int k) const noexcept;
  std::int64_t chunk_ns() const noexcept;
  std::int64_t plan_to_ns(double t_plan_s) const noexcept;

  FswConfig cfg_{};
  Corrector* corrector_{nullptr};
  bool configured_{false};
  bool started_{false};
  Ekf ekf_{};
  Planner planner_{};
  Plan plan_{};          // the plan being flown
  InitialPlanSummary first_plan_{};  // start()'s plan: target reference, dv planned
  Plan scratch_{};       // re-plan buffer (a failed plan leaves plan_ untouched)
  PlanRequest request_{};
  J2RatePartials ext_partials_{};  // the Kozai coupling of the external drift, at start()
  ElementOffset ext_end_{};        // D(window end), the whole external deviation
  std::int64_t t0_ns_{0};
  std::int64_t plan_offset_ns_{0};
  std::int64_t window_end_ns_{0};
  int next_arc_{0};
  bool decided_{false};                 // decision taken for next_arc_
  std::int64_t arc_start_ns_{0};        // scheduled start of next_arc_ (after the decision)
  Vec3 pending_correction_{Vec3::Zero()};
  bool coast_burn_pending_{false};      // a coast decision asked for a burn now
  Vec3 coast_burn_dv_{Vec3::Zero()};
  std::int64_t next_coast_ns_{0};
  int replans_{0};
  std::int64_t last_replan_ns_{0};
  int last_maneuver_{-1};               // manoeuvre of the last flown arc
  // The arc in flight (finite mode): EKF thrust command held over [start, end).
  bool arc_on_{false};
  std::int64_t arc_end_ns_{0};
  Vec3 arc_accel_rtn_{Vec3::Zero()};    // commanded acceleration [m/s^2], RTN
  double mass_kg_{0.0};
  Vec3 last_cmd_dv_{Vec3::Zero()};
  double arc_dv_norm_{0.0};             // |dv| of the arc in flight [m/s]
  int gated_run_{0};                    // consecutive gated fixes
  double avg_da_sum_{0.0};              // coast average of (estimate - plan) drift a [m]
  int avg_n_{0};
  // Least-squares line through the phase error theta(t) over the coast (t from fit_t0_ns_).
  std::int64_t fit_t0_ns_{0};
  double fit_st_{0.0}, fit_stt_{0.0}, fit_sy_{0.0}, fit_sty_{0.0}, fit_span_s_{0.0};
  std::int64_t next_avg_ns_{0};
  std::int64_t next_trim_ns_{0};        // next terminal-trim decision
  FswCounters counters_{};
  // Catch-up: the tick at pending_t_ns_ is in progress, with its fix held until the filter
  // reaches that time.
  bool pending_{false};
  std::int64_t pending_t_ns_{0};
  bool have_held_fix_{false};
  GnssMeasurement held_fix_{};
  // Learning features (DecisionInput, arc_estimate.hpp): the element error at the decision
  // before arc err_arc_index_, and the achieved-dv estimate of the last flown arc.
  void reset_arc_estimate() noexcept;
  void update_arc_estimate(const Vec6& err_now, bool before_arc) noexcept;
  Vec6 err_before_arc_{Vec6::Zero()};
  int err_arc_index_{-1};
  bool achieved_pending_{false};   // that arc was commanded; estimate at the next decision
  bool have_achieved_{false};
  Vec3 last_achieved_dv_{Vec3::Zero()};
};

// Serve one tick completely: tick() slice after slice at the same time t_ns until it is no
// longer catching up (at most kFswMaxSlices calls; the fix goes with the first). For callers
// that run the slices back to back: the ground loop (bindings), the HIL node, tests. A flight
// scheduler runs one slice per period instead. *slices (may be null): calls made.
Status tick_complete(FlightSoftware& fsw, std::int64_t t_ns, const GnssMeasurement* fix,
                     ThrustCommand* cmd, int* slices = nullptr) noexcept;

}  // namespace cubecorr
