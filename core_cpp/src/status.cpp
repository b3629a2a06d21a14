#include "cubecorr/status.hpp"

namespace cubecorr {

const char* status_message(Status s) {
  switch (s) {
    case Status::kOk: return "ok";
    case Status::kNonFinite: return "input is not finite: every value must be a finite number (no NaN or Inf)";
    case Status::kBadSemiMajorAxis: return "semi-major axis a must be > 0 m (a bound, elliptic orbit)";
    case Status::kBadEccentricity: return "eccentricity e must satisfy 0 <= e < 1";
    case Status::kBadInclination: return "inclination i must satisfy 0 <= i <= pi rad (0 to 180 deg)";
    case Status::kPerigeeBelowSurface: return "perigee radius a(1 - e) must be >= the Earth's radius 6378136.3 m (perigee altitude >= 0)";
    case Status::kEquatorial: return "inclination i must satisfy sin(i) >= 1e-10: the quasi-nonsingular elements are singular for an equatorial orbit (i = 0 or 180 deg)";
    case Status::kKeplerNoConvergence: return "Kepler's equation did not converge: eccentricity e must satisfy 0 <= e < 1";
    case Status::kBadDuration: return "duration must be finite and >= 0 s";
    case Status::kBadTolerance: return "integrator tolerances rtol and atol must be finite and > 0";
    case Status::kStepSizeUnderflow: return "integrator step size fell below its minimum (dynamics too stiff or state degenerate)";
    case Status::kMaxStepsExceeded: return "integrator step budget max_steps exhausted before the end time";
    case Status::kBadRadius: return "position r_eci must have a norm >= half the Earth's radius (3189068 m)";
    case Status::kMeanOscNoConvergence: return "osculating-to-mean iteration did not converge within kMeanOscMaxIter = 20 corrections: eccentricity e must be well below 1 (e < 0.99)";
    case Status::kCount: break;
  }
  return "unknown status";
}

}  // namespace cubecorr
