// Kepler's equation and the anomaly conversions (elliptic orbits only).
#pragma once

#include "cubecorr/status.hpp"

namespace cubecorr {

// Iteration budget of the Kepler solver. Safeguarded Newton converges quadratically; the
// bracket guarantees progress, so this bound is never reached for 0 <= e <= 0.99.
inline constexpr int kKeplerMaxIter = 64;

// Solve M = E - e sin E for E (Vallado §2.2, Algorithm 2) with Newton's method safeguarded by the
// bracket E - M in [-e, e]. Valid for 0 <= e < 1; returns E in the same 2 pi branch as M.
Status solve_kepler(double mean_anomaly, double e, double* eccentric_anomaly);

double true_from_eccentric(double eccentric_anomaly, double e);   // Vallado §2.2 (atan2 form)
double eccentric_from_true(double true_anomaly, double e);        // Vallado §2.2 (atan2 form)
double mean_from_eccentric(double eccentric_anomaly, double e);   // Kepler's equation
double mean_from_true(double true_anomaly, double e);
Status true_from_mean(double mean_anomaly, double e, double* true_anomaly);

}  // namespace cubecorr
