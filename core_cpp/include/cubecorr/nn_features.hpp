// The correction network's input: one feature vector per decision epoch, built from the tick's
// DecisionInput (shared/DESIGN.md "Correction layer"; docs/learning.md). The same function
// builds the training dataset on the ground (through the bindings) and feeds the onboard
// network (NnCorrector), so the two cannot drift apart.
//
// Layout (kNnFeatures = 27), each in a fixed unit that makes it O(0.1-10); the dataset's
// normalisation statistics (mean, std) are folded into the exported network, not applied here:
//   0-5   element error estimate - planned: a [km], ex, ey [1e-4], i, RAAN, u [mrad]
//   6-11  next waypoint - planned (the jump the arc is planned to make): same units
//   12    time to the next burn [ks]
//   13-16 EKF pointing-bias estimate (b1, b2) and its 1 sigma [mrad]
//   17-19 last commanded dv, RTN [m/s]
//   20-22 last achieved dv, RTN, as estimated across the last arc [m/s] (0 when unknown)
//   23    time to the window end [days]
//   24-26 the next arc's planned dv, RTN [m/s] (0 when no arc is left)
// Features 0-22 are the DESIGN list (the nn_synthetic layout); 23-26 are added because the
// correction an arc must make depends on the time left to act and on the arc's own direction.
//
// Flight discipline: no heap, no exceptions, fixed loop bounds.
#pragma once

#include "cubecorr/corrector.hpp"
#include "cubecorr/status.hpp"

namespace cubecorr {

inline constexpr int kNnFeatures = 27;

// The feature names, in order (for the dataset's columns and telemetry).
const char* nn_feature_name(int k) noexcept;

// Writes kNnFeatures values to out. kFswBadArgument for a null out or a null plan,
// kNonFinite when the input holds a non-finite value.
Status nn_features(const DecisionInput& in, double* out) noexcept;

}  // namespace cubecorr
