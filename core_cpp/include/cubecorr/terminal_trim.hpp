// Terminal trim: a receding-horizon least-squares controller on relative mean elements that
// closes the last errors to the target slot in the reserve at the end of the window (after the
// planned sequence). Method and measurements: docs/closed-loop.md ("Terminal trim").
//
// State (metres): the target's a times the near-circular relative orbital elements of the
// estimate with respect to the target (D'Amico 2010, PhD thesis TU Delft, eq. 2.2),
//   x = a_t [da/a_t, du + cos i dRAAN, dex, dey, di, sin i dRAAN].
// Free motion over tau (secular J2: the Kozai partials of the lambda and RAAN rates, the
// relative e-vector rotating at argp_dot about the frozen point it shares with the target):
//   x1 += a (dlam_dot/da) tau x0 + (dlam_dot/di) tau x4,   x5 += a sin i (dRA_dot/da x0 +
//   dRA_dot/di x4 / a) tau,   (x2, x3) rotated by argp_dot tau.
// An impulse dv (RTN) at argument of latitude u (Gauss, near-circular; D'Amico eq. 2.38):
//   dx = (a / v) [[0, 2, 0], [-2, 0, 0], [sin u, 2 cos u, 0], [-cos u, 2 sin u, 0],
//                 [0, 0, cos u], [0, 0, sin u]] dv.
// Trim opportunities at tau_k = k * interval (k = 0 .. K-1, tau_k <= min(last_start,
// horizon)); the dv of
// all of them that cancels the free end state Phi(T) x with the least sum |dv_k|^2 is
//   dv = -G^T (G G^T + lambda I)^-1 Phi(T) x,   G_k = Phi(T - tau_k) B(u_k),
// and only dv_0 is flown now: the next decision solves again from the new estimate, so each
// trim's execution error (about sin(alpha) of its size) is taken out by the following ones.
// A short horizon, or weights exp(tau_k / T_w) on the later opportunities' cost, front-load
// the correction: with every opportunity equal, the least-squares spread closes the error
// linearly in time and leaves the largest trims, and so the largest execution errors, for the
// last orbits (measured: docs/closed-loop.md).
//
// Flight discipline: no heap, no exceptions, no recursion, loops bounded by kTrimMaxSlots.
#pragma once

#include "cubecorr/elements.hpp"
#include "cubecorr/status.hpp"
#include "cubecorr/types.hpp"

namespace cubecorr {

inline constexpr int kTrimMaxSlots = 256;  // trim opportunities in one horizon

// The relative state x [m] of `chaser` against `target` (both drift-consistent mean elements).
Status trim_relative_state(const MeanElements& chaser, const MeanElements& target,
                           Vec6* x_m) noexcept;

// The first trim dv [m/s, RTN] of the horizon (see the header comment). time_to_end_s: time
// to the window end; interval_s: spacing of the opportunities; last_start_s: the latest
// opportunity (from now) that may still fire; horizon_s: the latest opportunity used (> 0);
// damping: lambda as a fraction of the mean diagonal of G G^T (>= 0, regularises a horizon
// with few opportunities); weight_time_s: when > 0, opportunity k costs
// exp(tau_k / weight_time_s) |dv_k|^2 (later trims dearer, but still available to stop a
// phasing drift); 0: all equal.
Status trim_first_dv(const MeanElements& estimate, const MeanElements& target,
                     double time_to_end_s, double interval_s, double last_start_s,
                     double horizon_s, double damping, Vec3* dv_rtn_mps,
                     double weight_time_s = 0.0) noexcept;

}  // namespace cubecorr
