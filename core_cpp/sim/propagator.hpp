// Cartesian truth propagator, integrated with DOP853 (dop853.hpp). Force model: point mass +
// zonal J2..J6 gravity, drag (exponential or Harris-Priester, co-rotating atmosphere), cannonball
// SRP with conical shadow, Sun and Moon point masses, a finite thrust arc with mass depletion,
// and a constant RTN acceleration (a test hook for the GVE checks).
//
// Contract (Basilisk-like): reset() with a state and epoch, then propagate_to() any target time,
// forward or backward. No heap allocation after construction; failures are Status codes.
// Ground-only truth model (core_cpp/sim).
#pragma once

#include <cstddef>

#include "cubecorr/elements.hpp"
#include "cubecorr/gravity_zonal.hpp"
#include "cubecorr/status.hpp"
#include "cubecorr/types.hpp"
#include "dop853.hpp"

namespace cubecorr::sim {

enum class DragModel : int { kNone = 0, kExponential, kHarrisPriester };

// One finite burn arc: constant thrust along a direction fixed in the RTN frame of the current
// state (the attitude tracks the orbit frame), with the mass depleting linearly,
// m(t) = m0 - F/(Isp g0) (t - t0), so the achieved dV is Isp g0 ln(m0/m1) (Tsiolkovsky).
// The arc is active for every t the propagator evaluates: the caller switches it on at the
// burn start and off at the burn end, which are exact integration stops.
struct ThrustArc {
  bool active{false};
  // If true, dir_rtn is read as a fixed ECI direction instead (an inertially held attitude).
  bool inertial{false};
  Vec3 dir_rtn{Vec3::UnitY()};  // unit thrust direction in RTN (or ECI, see inertial) [-]
  double thrust_n{0.0};         // [N]
  double isp_s{0.0};            // [s]
  double t_start_s{0.0};        // arc start [s since epoch]
  double mass_start_kg{0.0};    // mass at the arc start [kg]
};

struct ForceModel {
  GravityModel gravity{GravityModel::kJ2J6};
  // Constant acceleration [m/s^2] in the RTN frame of the current state: R = r/|r|,
  // N = (r x v)/|r x v|, T = N x R. Zero means none.
  Vec3 accel_rtn_mps2{Vec3::Zero()};
  double mu{kMuEarth};     // gravitational parameter [m^3/s^2] (EGM2008)
  double r_ref{kREarth};   // reference radius of the zonal coefficients [m] (EGM2008)
  DragModel drag{DragModel::kNone};
  bool srp{false};
  bool third_body{false};  // Sun and Moon
  double mass_kg{1.0};     // spacecraft mass outside thrust arcs [kg]
  double area_m2{0.0};     // cross-section for drag and SRP [m^2]
  double cd{2.2};          // drag coefficient [-]
  double cr{1.3};          // radiation-pressure coefficient [-]
  double jd_tt_epoch{2451545.0};  // TT Julian date of t = 0 (ephemerides, the diurnal bulge)
  int hp_exponent{6};      // Harris-Priester cosine exponent (M&G: 2 low inclination, 6 polar)
  ThrustArc arc{};
};

// Validates a force model: finite values, mass > 0, area >= 0, cd, cr >= 0, and for an active
// arc thrust > 0, Isp > 0, a unit direction and a start mass > 0. Returns kBadForceModel.
Status check_force_model(const ForceModel& force) noexcept;

// Spacecraft mass [kg] at time t [s]: the arc's depleting mass while it is active.
double mass_at(const ForceModel& force, double t_s) noexcept;

// Integrator settings. The error test scales each state component by
// atol + rtol max(|y_old|, |y_new|) with the state [r (m), v (m/s)], so one atol applies to metres
// and metres per second alike (as SciPy's scalar atol does). Defaults, with the values measured
// over one day at 750 km altitude in core_cpp/tests/test_propagator.cpp:
//  - rtol = 1e-12: two-body error after one day 0.074 mm (e = 0.001) and 1.8 mm (e = 0.1; use
//    rtol = 1e-13 for 0.29 mm there); ~720 steps per day; J2-J6 energy drift 2.5e-13.
//  - atol = 1e-6: below rtol |r| = 7e-6 m, so position error is controlled relatively
//    everywhere; for velocity (rtol |v| = 7.5e-9 m/s) it is the absolute floor, which keeps a
//    velocity component passing through zero from forcing short steps. Against atol = 1e-9 it
//    gives the same accuracy (0.074 vs 0.071 mm at e = 0.001) with no rejected steps (e = 0.1:
//    0 instead of 4) and ~2% fewer steps.
//  - max_steps = 2,000,000 attempted steps per propagate_to() call (~4.5 years at the ~120 s
//    steps of the defaults in LEO): a runaway bound, not a working limit.
struct PropagatorOptions {
  double rtol{1e-12};
  double atol{1e-6};
  long max_steps{2000000};
};

struct PropagatorStats {
  long steps_accepted{0};
  long steps_rejected{0};
  long rhs_evals{0};
};

// Acceleration [m/s^2, ECI] of the force model at time t [s] and state (r, v); no validation.
Vec3 force_acceleration(const ForceModel& force, double t_s, const Vec3& r_eci,
                        const Vec3& v_eci) noexcept;

class Propagator {
 public:
  using Integrator = Dop853<6>;

  Propagator() noexcept;
  Propagator(const ForceModel& force, const PropagatorOptions& options) noexcept;

  // Switch the force model at the current time and restart the integrator from the current
  // state: a burn start or end is a discontinuity of the right-hand side, so the step history
  // (FSAL stage, step size) must not cross it. Counters restart too.
  Status change_force_model(const ForceModel& force) noexcept;

  // Replace force model / options (takes effect at the next reset()).
  void set_force_model(const ForceModel& force) noexcept { force_ = force; }
  void set_options(const PropagatorOptions& options) noexcept { options_ = options; }
  const ForceModel& force_model() const noexcept { return force_; }
  const PropagatorOptions& options() const noexcept { return options_; }

  // Start at state s0 at time t0_s [s]. Rejects non-finite input (kNonFinite), |r| < R_E/2
  // (kBadRadius), non-positive tolerances (kBadTolerance), max_steps <= 0 (kMaxStepsExceeded).
  Status reset(const CartesianState& s0, double t0_s) noexcept;

  // Integrate to t_s [s], before or after time(). Lands exactly on t_s. On error the state stays
  // at the last accepted step. kBadRadius when an accepted step ends below R_E/2, and before the
  // first successful reset() (no state).
  Status propagate_to(double t_s) noexcept;

  // Integrate through the n times t_s[0..n-1] (monotonic in one direction, starting at or after
  // time() in that direction) in one sweep: the integrator takes the steps of a single
  // propagate_to(t_s[n-1]) and each sample comes from the order-7 dense output of the step that
  // contains it, so sampling neither shortens steps nor changes the result at t_s[n-1].
  // Unsorted input gives kBadDuration before any step is taken.
  Status propagate_through(const double* t_s, std::size_t n, CartesianState* out) noexcept;

  // Dense output inside the last accepted step (kBadDuration outside it).
  Status interpolate(double t_s, CartesianState* out) noexcept;

  CartesianState state() const noexcept;
  double time() const noexcept { return dop_.time(); }
  PropagatorStats stats() const noexcept;

 private:
  // y' = [v, a(r, v)] with the force model unpacked once per call of the integrator.
  struct Rhs {
    const ForceModel* force;
    Vec6 operator()(double t, const Vec6& y) const noexcept;
  };
  Status check_state() const noexcept;

  ForceModel force_{};
  PropagatorOptions options_{};
  Integrator dop_{};
  bool ready_{false};
};

// One-shot propagation of s0 over duration_s >= 0 [s] (kBadDuration when negative or not
// finite). stats may be null.
Status propagate(const CartesianState& s0, double duration_s, const ForceModel& force,
                 const PropagatorOptions& options, CartesianState* out, PropagatorStats* stats);

}  // namespace cubecorr::sim
