// J2-optimised manoeuvre planner (the paper's high-level control layer, section 3.2, eqs. 4-8,
// corrected as in shared/paper/ERRATA.md) and the direct (no-J2) baseline. Method, equations and
// measured figures: docs/planner.md.
//
// Problem. Given the spacecraft's and the target slot's mean elements at the epoch and a window
// tau, find a transfer orbit (a_t, i_t) such that, after the four-burn sequence
//   M1  a0 -> a_t   tangential, in pairs of arcs half an orbit apart (the e-vector is untouched)
//   M2  i0 -> i_t   normal, arcs centred on the nodes (u = 0, pi), so RAAN is untouched
//   --  coast: differential J2 drift closes the RAAN and argument-of-latitude gaps
//   M3  a_t -> a_f  tangential pairs, at the end of the window
//   M4  i_t -> i_f  normal, at the nodes, the last arc ending before tau
// the spacecraft's mean RAAN and mean argument of latitude equal the target's at tau. With
// PlannerConfig::oblique_arcs M1 and M3 have no arcs: M2's and M4's arcs carry their
// tangential change as a T component (ArcAxis::kOblique; docs/planner.md "Oblique arcs").
//
// Hybrid sequence (a departure from the paper, docs/planner.md "Hybrid plane change"). Drift
// costs ~2 v / (tau dRAAN_dot/di) per rad of RAAN, a direct plane change v sin i: below ~17 days
// (default orbit) drift alone is dearer than the direct baseline. The hybrid keeps the four
// burns and their targets (M2 still ends at i_t, M4 at i_f) but centres the M2 and M4 arcs on
// u = +-psi (mod pi) instead of the nodes, so that each also turns the node by a share of the
// RAAN gap; drift closes the rest. The split minimises the eq. 8 dv of a linearised model
// (convex in the direct share; both normal burns get the same psi, which is optimal because a
// sum of plane rotations is cheapest when they are parallel). The planner flies whichever of
// the pure (psi = 0) and the hybrid sequence has the lower closed-form dv.
//
// Model ("the plan's own secular model"): first-order Kozai secular rates (j2_secular.hpp)
// between burn arcs; each arc acts at its centre as a jump of the mean elements obtained by
// integrating the Gauss variational equations (gve.hpp) over the arc on the osculating orbit
// (mean_to_osculating at 2-point Gauss-Legendre nodes). Two-point GL integrates degree 3 exactly;
// over an arc of at most 2 x 15 deg its error on the integrated inclination is ~1e-5 relative.
//
// Drift-consistent semi-major axis. The along-track phase over weeks is set by the mean motion,
// i.e. by a to a fraction of a metre (1 m of a is 5.8e-4 rad of u after 30 days at 750 km). The
// first-order mean a of mean_osc.hpp carries O(J2^2) and J3..J6 errors of 15-60 m that depend
// on where on the orbit it is evaluated; two orbits with the same first-order mean a but 60 deg
// apart in u drift 0.6 deg apart in a J2-J6 truth model over 30 days. The planner therefore
// carries the exact specific energy E = v^2/2 - U_zonal (conserved in an axisymmetric field,
// changed by a burn by v.dv + |dv|^2/2) and uses the mean a that has that energy under the
// orbit-averaged J2 potential (Brouwer's first-order mean Hamiltonian):
//   E = -mu/(2a) - mu J2 R^2 (1 - 3/2 sin^2 i) / (2 a^3 eta^3)
// Measured (docs/planner.md): with this a, the differential mean-u drift of such orbit pairs in
// the J2-J6 truth model is predicted to 6e-6 rad (40 m) over 30 days.
//
// Flight discipline: no heap (fixed arrays with compile-time maxima), no exceptions, no
// recursion, every loop bounded by a named constant, failures as Status codes.
#pragma once

#include <array>
#include <cstdint>
#include <limits>

#include "cubecorr/constants.hpp"
#include "cubecorr/elements.hpp"
#include "cubecorr/status.hpp"
#include "cubecorr/types.hpp"

namespace cubecorr {

// --- Compile-time bounds -----------------------------------------------------------------------
inline constexpr int kPlanManeuvers = 4;             // M1..M4 (paper eq. 8)
inline constexpr int kPlanMaxArcsPerManeuver = 48;   // 48 x 2 x 15 deg arcs: > 100 m/s per burn
inline constexpr int kPlanMaxArcs = kPlanManeuvers * kPlanMaxArcsPerManeuver;
inline constexpr int kPlanMaxNewtonIter = 20;        // Newton on (a_t, i_t); 3-5 are typical
inline constexpr int kPlanMaxPasses = 4;             // arc-coefficient refresh passes; 2 typical
inline constexpr int kPlanMaxScheduleTries = 3;      // re-anchoring of the arcs after a solve
inline constexpr int kPlanRevSearch = 4;             // revolution candidates j0 - 4 .. j0 + 4
inline constexpr int kPlanGuessIter = 6;             // fixed-point sweeps of eqs. 5-7 (at most)
inline constexpr double kPlanGuessTolA = 1e-3;       // [m] they stop when a_t moves less
inline constexpr int kPlanEnergyIter = 8;            // Newton on a(E); quadratic, 3 suffice
inline constexpr int kPlanWindowDoublings = 12;      // shortest-window search: up to 4096 tau
inline constexpr int kPlanWindowBisections = 40;     // then bisection to < 1e-9 relative
inline constexpr int kPlanSplitIter = 30;            // golden section on the RAAN split
// Arc widths past PlannerConfig::arc_half_angle_rad, evenly up to max_arc_half_angle_rad: a
// request that does not plan at the preferred width (a window its burns do not fit) is planned
// at the narrowest of them that plans (planner.cpp, width_of and solve_widening).
inline constexpr int kPlanWidenSteps = 2;
// Closed-form candidates are screened in the order of a linearised dv; one whose linear dv
// exceeds the best closed-form dv by this fraction is not evaluated (docs/planner.md).
inline constexpr double kPlanScreenMargin = 0.10;
// [rad] Largest hybrid arc phase psi: an inclination burn at psi costs 1/cos(psi) of its di
// (5.8 at 80 deg), and the optimum is below 80 deg for windows above ~1.3 days (docs).
inline constexpr double kPlanMaxSplitPhase = 80.0 * kPi / 180.0;
// [rad] RAAN and u residual of the inner model (or 8 ulp of the unwrapped goal angle when that is
// larger: ~1.5e-11 rad for u after 90 days).
inline constexpr double kPlanNewtonTol = 1e-12;
// [rad] residual of the full model at which a plan is accepted: 1e-8 rad is 7 cm at 750 km,
// far below what the first-order model itself can promise against a truth model (docs).
inline constexpr double kPlanClosureTol = 1e-8;

// --- Configuration and request -----------------------------------------------------------------
enum class ThrustMode : std::uint8_t {
  kFinite = 0,     // finite arcs at thrust/mass, long burns split over several orbits
  kImpulsive = 1,  // instantaneous dv: tangential manoeuvres as a pair half an orbit apart,
                   // normal manoeuvres as one exact plane rotation at a node
};

// kOblique (PlannerConfig::oblique_arcs): a normal arc that also carries a tangential
// component, fixed in RTN over the arc, so that M1 flies inside M2's arcs and M3 inside M4's.
enum class ArcAxis : std::uint8_t { kTransverse = 0, kNormal = 1, kOblique = 2 };

// Where the inclination burns M2 and M4 may go.
enum class PlaneChange : std::uint8_t {
  kCheapest = 0,   // the pure sequence or the hybrid, whichever the closed form finds cheaper
  kNodes = 1,      // the paper's pure sequence: M2 and M4 at the nodes, RAAN by drift alone
};

struct PlannerConfig {
  double mass_kg{12.0};     // spacecraft wet mass at the epoch [kg]
  double thrust_n{0.05};    // thrust [N]
  double isp_s{220.0};      // specific impulse [s] (mass depletion between arcs, rocket eq.)
  ThrustMode mode{ThrustMode::kFinite};
  // Lowest admissible transfer perigee altitude [m]. 300 km: below it drag at solar maximum
  // decays a 12 kg 6U CubeSat's orbit by km per day (Vallado Table 8-4 densities), which the
  // drag-free secular model cannot plan for.
  double min_perigee_altitude_m{300.0e3};
  // Largest half-width of one thrust arc in argument of latitude [rad]. A normal arc of
  // half-width phi centred on a node changes i by sin(phi)/phi of its dv: 15 deg costs 1.1 %.
  double max_arc_half_angle_rad{15.0 * kPi / 180.0};
  // Half-width the arcs are split to [rad], in (0, max_arc_half_angle_rad]. Widened to
  // max_arc_half_angle_rad where a manoeuvre would otherwise need more than
  // kPlanMaxArcsPerManeuver arcs, and the whole plan to the narrowest of kPlanWidenSteps even
  // steps up to it that plans where the preferred width does not, e.g. a window its burns do
  // not fit (Plan::arc_half_angle_rad says which). Shorter arcs carry smaller execution errors, and the
  // last arc of M2 and of M4 has no later arc of its manoeuvre to fold its error into: it is
  // paid by coast burns and trims at about its own size. 7.5 deg against 15 (30 paired
  // missions, docs/closed-loop.md "Session 14"): 1.103 -> 1.086 x plan at alpha = 10 deg and
  // 1.293 -> 1.246 at 20 deg, 0.1 % dearer plans.
  double arc_half_angle_rad{7.5 * kPi / 180.0};
  double start_delay_s{0.0};   // earliest start of the first arc after the epoch [s]
  double end_margin_s{60.0};   // the last arc ends at least this long before tau [s]
  double min_arc_gap_s{30.0};  // least coast between two arcs [s] (attitude slew)
  // Zonal degree (2..6) of the potential in the energy that defines the drift-consistent a.
  // 6 matches the J2-J6 truth model (EGM2008, constants.hpp).
  int energy_degree{6};
  PlaneChange plane_change{PlaneChange::kCheapest};
  // Finite mode only. Fly each phasing change as the tangential component of the next
  // plane-change arcs (M1 inside M2, M3 inside M4: ArcAxis::kOblique) instead of in tangential
  // pairs of its own. An arc carrying t along T and n along N costs hypot(t, n) instead of
  // |t| + |n|; on the default scenario the plan falls from 34.87 to ~26 m/s, the cheapest
  // first-order transfer's 25.79 (docs/planner.md "Oblique arcs"). M1 and M3 then have no arcs.
  bool oblique_arcs{false};
};

// Largest |u| and |raan| of a plan request [rad] (kPlanBadAngle beyond): 1e6 rad is 159 000
// revolutions, far past any unwrapped angle a mission uses.
inline constexpr double kPlanMaxAngleRad = 1.0e6;
// Longest window [s] (kPlanBadWindow beyond): 1e9 s is 31.7 years; the revolution count of the
// window (an int) overflows near 1e13 s.
inline constexpr double kPlanMaxWindowS = 1.0e9;

struct PlanRequest {
  MeanElements initial{};  // spacecraft, first-order mean elements at the epoch
  MeanElements target{};   // target slot, first-order mean elements at the epoch
  double window_s{0.0};    // tau [s] > 0
  // Re-plans (fsw_tick.cpp): the M4 arc phase of the plan being replaced [rad] (its
  // ManeuverSummary::phase_rad), or NaN (default: the planner chooses). When finite and the
  // hybrid sequence is feasible, the hybrid is flown with M4 centred at this phase (M2 at the
  // same |psi|, signed by its di) instead of best_split's: the closed form's split is the
  // optimum of a linearised model and misses the full model's by ~1 % of the RAAN share, so a
  // re-plan from a state on the old plan's path would otherwise move that 1e-5 rad between the
  // M4 share and the drift and pay for it with a new M2 arc of ~0.07 m/s that grows as
  // 1 / tau (measured: docs/planner.md "Re-plans"). With the old phase the old plan's
  // remainder solves the new request exactly (Newton keeps the phases and solves a_t, i_t).
  double hybrid_phase_hint_rad{std::numeric_limits<double>::quiet_NaN()};
};

// --- Plan ----------------------------------------------------------------------------------------
// One thrust arc (the unit the executor flies). Finite: constant acceleration accel_mps2 along
// the fixed RTN direction of dv_rtn_mps (+-T, +-N, or for kOblique a T-N direction) of the
// instantaneous RTN frame over [t_start_s, t_start_s + duration_s].
// Impulsive: dv_rtn_mps added at t_start_s (duration_s = 0).
struct BurnArc {
  int maneuver{0};                 // 0..3 = M1..M4
  ArcAxis axis{ArcAxis::kTransverse};
  double t_start_s{0.0};           // [s] since the epoch
  double duration_s{0.0};          // [s]
  double t_center_s{0.0};          // [s], where the secular model applies the arc's jump
  double u_anchor_rad{0.0};        // unwrapped mean argument of latitude at the centre [rad]
  double quad_half_s{0.0};         // half-width of the arc's quadrature nodes [s] (model detail)
  Vec3 dv_rtn_mps{Vec3::Zero()};   // dv in the RTN frame [m/s]
  double accel_mps2{0.0};          // thrust / mass at the arc start [m/s^2] (0 if impulsive)
  double mass_kg{0.0};             // mass at the arc start [kg]
  MeanElements waypoint{};         // drift-consistent mean elements after the arc, at its end
};

// An oblique plan's M1 and M3 have n_arcs = 0, dv_mps = 0 and burn_time_s = 0, and carry the
// span, waypoint and phase of the manoeuvre that flies them (M2, M4).
struct ManeuverSummary {
  int first_arc{0};
  int n_arcs{0};
  double t_start_s{0.0};       // start of the first arc [s]
  double t_end_s{0.0};         // end of the last arc [s]
  double burn_time_s{0.0};     // sum of the arc durations [s]
  double dv_mps{0.0};          // sum of |dv| over the arcs [m/s] (its eq. 8 term)
  MeanElements waypoint{};     // after the last arc, at t_end_s
  // Mean u of the arc centres modulo pi [rad]: pi/2 for tangential pairs; for M2 and M4 0 (the
  // nodes) in the pure sequence, +-psi in the hybrid one (oblique arcs too).
  double phase_rad{0.0};
  // RAAN the manoeuvre's arcs change directly in the plan's model (sum of their jumps) [rad];
  // ~0 for node burns, the manoeuvre's share of the RAAN gap in the hybrid sequence.
  double raan_jump_rad{0.0};
};

struct TransferOrbit {
  double a_m{0.0};             // drift-consistent mean semi-major axis of the coast [m]
  double i_rad{0.0};           // mean inclination of the coast [rad]
  int k{0};                    // whole revolutions of mean u the spacecraft makes in tau
  double raan_rate_radps{0.0}; // Kozai RAAN rate on the coast [rad/s]
  double u_rate_radps{0.0};    // Kozai mean-u rate on the coast [rad/s]
  double guess_a_m{0.0};       // the closed-form initial guess (eqs. 5-7 corrected) [m]
  double guess_i_rad{0.0};     // [rad]
  bool hybrid{false};          // M2/M4 off the nodes, taking a share of the RAAN gap
  double split_raan_rad{0.0};  // that share as the closed form planned it [rad] (0 if pure)
  double pure_estimate_mps{0.0};    // closed-form eq. 8 dv of the best pure candidate [m/s]
  double hybrid_estimate_mps{0.0};  // and of the best hybrid one (NaN where none is feasible)
};

// Final-state errors of the plan's own model at tau (spacecraft minus target slot).
struct PlanResiduals {
  double raan_rad{0.0};        // mean RAAN
  double u_rad{0.0};           // mean argument of latitude (modulo 2 pi)
  double a_m{0.0};             // drift-consistent mean a
  double i_rad{0.0};           // mean inclination
  double ex{0.0};              // e-vector (not controlled by the four-burn sequence)
  double ey{0.0};
  int newton_iterations{0};    // summed over passes
  int passes{0};
};

// Direct baseline (does not use J2): one plane change from the initial plane to the target
// plane at a line of intersection of the two planes (RAAN and inclination together), and a
// two-burn phasing manoeuvre a0 -> a_ph -> a_f for u. Impulsive dv, plus the same arc
// efficiency loss as the J2 plan's normal arcs in finite mode.
struct BaselinePlan {
  double plane_angle_rad{0.0};     // angle between the initial and the target plane
  double u_burn_rad{0.0};          // argument of latitude of the plane change on the initial orbit
  double plane_change_dv_mps{0.0};
  double phasing_a_m{0.0};         // drift-consistent mean a of the phasing orbit
  int k{0};                        // whole revolutions in tau
  double phasing_dv_mps{0.0};
  double total_dv_mps{0.0};
};

struct Plan {
  ThrustMode mode{ThrustMode::kFinite};
  double window_s{0.0};
  TransferOrbit transfer{};
  std::array<BurnArc, kPlanMaxArcs> arcs{};
  int n_arcs{0};
  std::array<ManeuverSummary, kPlanManeuvers> maneuvers{};
  double total_dv_mps{0.0};        // eq. 8: the sum of the four manoeuvres' dv
  double final_mass_kg{0.0};
  PlanResiduals residuals{};
  BaselinePlan baseline{};
  // Planner's drift-consistent mean elements at the epoch and the exact specific energies
  // [J/kg] they come from (inputs to propagate_plan).
  MeanElements initial_drift{};
  MeanElements target_drift{};
  double initial_energy_jpkg{0.0};
  double target_energy_jpkg{0.0};
  // On an infeasible request: the shortest window [s] for which the closed-form stage finds a
  // feasible plan, or NaN when there is none (or the failure does not depend on the window).
  double shortest_window_s{0.0};
  // Half-width [rad] the plan's arcs were split to: PlannerConfig::arc_half_angle_rad, or the
  // narrowest wider step that planned (a manoeuvre past kPlanMaxArcsPerManeuver arcs may still
  // widen further on its own). NaN for impulsive plans and infeasible requests.
  double arc_half_angle_rad{0.0};
};

// --- Functions -----------------------------------------------------------------------------------
// Exact specific orbital energy [J/kg] of the osculating state of first-order mean elements:
// v^2/2 - U with U the zonal potential up to `degree` (gravity_zonal.hpp).
Status plan_energy(const MeanElements& mean, int degree, double* energy_jpkg);

// Drift-consistent mean semi-major axis for energy E, mean e and mean i (first-order Brouwer
// mean Hamiltonian with the averaged J2 potential; Newton, kPlanEnergyIter steps), and back.
Status drift_a_from_energy(double energy_jpkg, double e, double i, double* a_m);
double energy_from_drift_a(double a_m, double e, double i);

// The planner's mean elements: `mean` with a replaced by the drift-consistent a of its exact
// energy. The low-level layer compares its estimates with the waypoints in this form.
Status plan_drift_elements(const MeanElements& mean, int degree, MeanElements* drift,
                           double* energy_jpkg);

// The direct baseline alone.
Status plan_direct_baseline(const PlanRequest& req, const PlannerConfig& cfg,
                            BaselinePlan* out);

// Propagate the plan's own secular model from the epoch to t_s (0 <= t_s <= plan.window_s):
// Kozai rates between arcs, each arc's jump at its centre (the same code the planner uses).
// The closure check: at t_s = tau, RAAN and u equal the target's to the plan's residuals.
Status propagate_plan(const Plan& plan, double t_s, MeanElements* out);

// The plan's osculating state at t_s (propagate_plan, then mean_to_osculating) and its GVE
// control matrix there (gve_control_matrix): the linearisation the correctors and the
// achieved-dv estimate share.
Status plan_control_matrix(const Plan& plan, double t_s, QnsElements* osc, Mat63* b);

class Planner {
 public:
  // Validate and store the configuration (finite, positive mass/thrust/Isp, arc half-angle in
  // (0, pi/2), margins >= 0, energy_degree in 2..6). Nothing is allocated here or later.
  Status init(const PlannerConfig& cfg);

  // Plan the four-burn J2 sequence (and the direct baseline) for `req` into `out`.
  // Infeasible requests return kPlanNoTransferInclination, kPlanPerigeeTooLow,
  // kPlanWindowTooShort or kPlanTooManyArcs with out->shortest_window_s set.
  Status plan(const PlanRequest& req, Plan* out);

  const PlannerConfig& config() const { return cfg_; }
  bool initialised() const { return initialised_; }

  // Per-arc coefficients of the inner model (an implementation detail, public only so that the
  // type is complete for the member array below).
  struct ArcCoeffs {
    double primary{0.0};   // T: mean transverse speed over the arc [m/s];
                           // N: di per unit dv at the arc centre (sinc removed) [rad s/m]
    double dex{0.0};       // d(ex)/d(dv) [s/m]
    double dey{0.0};
    double draan{0.0};     // N only [rad s/m]
    double du{0.0};        // mean-u jump per unit dv [rad s/m]
    double rate{0.0};      // mean-u rate at the centre [rad/s] (for the arc's sinc)
    double vt{0.0};        // osculating transverse speed at the centre [m/s]
    double vt_e{0.0};      // its e-vector part n a (ex cos u + ey sin u), mean elements [m/s]
    double t_dex{0.0};     // impulsive normal arcs: rates per unit T dv of the rotation's
    double t_dey{0.0};     //   (cos delta - 1) v_t component
    double t_du{0.0};
    double a_ref{0.0};     // mean a at which the coefficients were evaluated [m]
    double i_ref{0.0};     // and mean i [rad]
  };

 private:
  PlannerConfig cfg_{};
  bool initialised_{false};
  std::array<ArcCoeffs, kPlanMaxArcs> coeffs_{};
};

}  // namespace cubecorr
