// The spacecraft's secular drift from the forces outside the flight planner's zonal model:
// the Sun's and the Moon's attraction and SRP (docs/closed-loop.md "External drift"; the
// model takes a drag decay too, but the ground's fit leaves drag to the EKF).
//
// The planner, the re-plans and feedback's end-of-window proxy carry the spacecraft with the
// Kozai (and second-order zonal) rates. The target slot is flown in the zonal field alone
// (shared/DESIGN.md "Target slot"), but the spacecraft is not: in the default scenario the Sun
// and the Moon turn its plane by 4.5 mdeg of i in 30 days (560 m cross-track), which through
// the J2 nodal rate is 920 m of RAAN more and 3.9 km along-track (ground/external_drift.py).
// Unmodelled, every re-plan met a new plane error and every closing arc
// corrected it after the fact (0.69 m/s of the 1.55 m/s overhead at alpha = 0).
//
// The model: the spacecraft's mean (a, i, RAAN, u) deviate from the zonal-only path by
//   D(t) = r t + C r t^2 / 2,
// r the direct rates (a ground product, fitted to a flight of the initial orbit with and
// without those forces) and C the Kozai coupling of a and i into u and RAAN
// (j2_rate_partials: dRAAN_dot/da, dRAAN_dot/di, du_dot/da, du_dot/di). It is first order:
// D does not depend on the burns. The flight software then works in drift-removed
// coordinates, the estimate minus D(t), in which the spacecraft follows the zonal model, and
// aims at the target slot minus the deviation still to come, carried back to now:
//   apparent target(t) = target(t) - (I - C tau) D(T),  tau = T - t, T the window end,
// which the zonal model carries to target(T) - D(T) at the window end (C C = 0, so
// (I - C tau)^-1 = I + C tau). At t = T the estimate and the target are shifted by the same
// D(T), so the relative state the terminal trim closes is the true one: it aims at the slot.
//
// Flight discipline: no heap, no exceptions, no recursion.
#pragma once

#include "cubecorr/elements.hpp"
#include "cubecorr/j2_secular.hpp"
#include "cubecorr/status.hpp"

namespace cubecorr {

// Direct secular rates of the spacecraft's mean elements beyond the zonal model (SI).
struct ExternalRates {
  double a_dot_mps{0.0};       // da/dt [m/s]
  double i_dot_rad_s{0.0};     // di/dt [rad/s]
  double raan_dot_rad_s{0.0};  // dRAAN/dt [rad/s], beyond the J2 coupling of a and i
  double u_dot_rad_s{0.0};     // du/dt [rad/s], beyond the J2 coupling of a and i
};

// A deviation of the mean (a, i, RAAN, u): a [m], the angles [rad].
struct ElementOffset {
  double a{0.0}, i{0.0}, raan{0.0}, u{0.0};
};

// kOk when every rate is finite.
Status check_external_rates(const ExternalRates& r) noexcept;

// D(t) = r t + C r t^2 / 2 (above), t [s] since the epoch of the rates.
ElementOffset external_deviation(const ExternalRates& r, const J2RatePartials& c,
                                 double t_s) noexcept;

// The offset that the zonal model carries to d over tau [s]: (I - C tau) d.
ElementOffset carried_back(const ElementOffset& d, const J2RatePartials& c, double tau_s) noexcept;

// m minus d (RAAN and u wrapped to [0, 2 pi), like the secular propagation).
MeanElements minus_offset(const MeanElements& m, const ElementOffset& d) noexcept;

}  // namespace cubecorr
