// The achieved dv of a flown arc as the onboard estimate sees it (a learning feature,
// shared/DESIGN.md "Correction layer": "last commanded and last achieved dV").
//
// The tick stores the element error e = estimate - planned (drift-consistent mean elements) at
// the decision before an arc and again at the next decision. The plan's model carries the arc's
// planned jump, so the change of the error is the element effect of the execution error:
//   de = B (dv_achieved - dv_commanded),   B = gve_control_matrix at the arc centre
// (Schaub & Junkins §12.7, quasi-nonsingular form of gve.hpp; an impulse changes the elements by
// B dv). The u row is left out (u also moves through the a error times the elapsed time) and
// the rest are weighted to metres, W = diag(1, a, a, a, a sin i) on (a, ex, ey, i, RAAN):
//   dv_err = (B^T W^2 B + lambda I)^-1 B^T W^2 de,   lambda = (kArcEstimateDamping a / v)^2.
// The damping only guards a singular B (every direction has a gain of order a/v here).
//
// Flight discipline: no heap, no exceptions, fixed-size Eigen types.
#pragma once

#include "cubecorr/elements.hpp"
#include "cubecorr/planner.hpp"
#include "cubecorr/status.hpp"
#include "cubecorr/types.hpp"

namespace cubecorr {

// Fraction of the typical element gain a/v below which a dv direction is damped [-].
inline constexpr double kArcEstimateDamping = 1e-3;

// Element error estimate - planned: a [m], ex, ey [-], i, RAAN, u [rad] (RAAN, u wrapped).
Vec6 element_error(const MeanElements& estimate, const MeanElements& planned) noexcept;

// The achieved dv [m/s, RTN] of plan.arcs[arc_index] commanded as cmd_dv_rtn_mps, from the
// element errors before and after it (element_error). kFswBadArgument on a bad index or a null
// output; the mean -> osculating and GVE statuses otherwise.
Status estimate_achieved_dv(const Plan& plan, int arc_index, const Vec6& err_before,
                            const Vec6& err_after, const Vec3& cmd_dv_rtn_mps,
                            Vec3* achieved_dv_rtn_mps) noexcept;

}  // namespace cubecorr
