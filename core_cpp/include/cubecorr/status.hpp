// Status codes returned by the flight core. The flight path never throws: every function that
// can meet bad input returns a Status, and the caller counts it in telemetry (F Prime style).
#pragma once

#include <cstdint>

namespace cubecorr {

enum class Status : std::uint8_t {
  kOk = 0,
  kNonFinite,            // an input is NaN or Inf
  kBadSemiMajorAxis,     // a <= 0 (or hyperbolic energy)
  kBadEccentricity,      // e outside [0, 1)
  kBadInclination,       // i outside [0, pi]
  kPerigeeBelowSurface,  // a (1 - e) < R_earth
  kEquatorial,           // sin i too small for the quasi-nonsingular GVE (1/sin i)
  kKeplerNoConvergence,  // Kepler solver did not reach tolerance in its fixed iteration budget
  kBadDuration,          // negative or non-finite propagation interval
  kBadTolerance,         // integrator tolerances not strictly positive
  kStepSizeUnderflow,    // integrator step fell below its minimum
  kMaxStepsExceeded,     // integrator step budget exhausted
  kBadRadius,            // position vector of zero length or inside the Earth
  kMeanOscNoConvergence, // osculating -> mean fixed point exceeded its iteration budget
  kCount
};

// A static, human-readable message naming the field and its allowed range.
const char* status_message(Status s);

inline constexpr bool ok(Status s) { return s == Status::kOk; }

}  // namespace cubecorr
