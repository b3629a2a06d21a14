// First-order J2 mapping between mean and osculating quasi-nonsingular elements
// (Brouwer 1959 short-period terms, in Lyddane's 1963 nonsingular form).
//
// Model choice: SHORT-PERIOD TERMS ONLY (Kozai-style mean elements).
//   Brouwer's long-period J2 terms carry 1/(1 - 5 cos^2 i), singular at the critical
//   inclination 63.43 deg, and 1/tan i. They are left out: the "mean" elements here are
//   averaged over the fast angle (mean anomaly) only, so they still contain Brouwer's
//   long-period terms, which for J2 alone have amplitude O(J2 e) (below 1e-6 for e = 0.001).
//   Consequences: no singularity anywhere in 0 <= i <= pi (63.43 deg included), and the mean
//   elements are the ones the Kozai secular rates of j2_secular.hpp drive.
//
// Equations (cited once more in mean_osc.cpp where each is implemented):
//   Schaub & Junkins, Analytical Mechanics of Space Systems, 4th ed., Appendix F,
//   eqs. (F.1)-(F.17) and (F.22) with every long-period term (the delta-e1 term (F.8) and
//   everything multiplying sin 2 omega alone) removed; plus the term -e^2 dl/(eta (1 + eta)) of
//   Brouwer's (1959, AJ 64, 378) short-period l + g + h sum, as implemented in Orekit's
//   BrouwerLyddanePropagator ("delta2 z", after Phipps 1992, AFIT thesis). That term is absent
//   from the App. F transcription checked here (Basilisk orbitalMotion.c, clMeanOscMap; the
//   printed book was not available); without it the mean argument of latitude keeps an O(J2 e)
//   short-period error: in a numerical J2 propagation it halved, not quartered, with J2
//   (tests/test_mean_osc_history.py now checks the J2^2 scaling at e = 0.1).
//   i and RAAN are perturbed additively: the short-period delta-i and delta-RAAN contain no
//   1/sin i (their sin i factor makes i' = i (1 + O(J2)), so i' stays in [0, pi]); Lyddane's
//   node-vector step (F.18)-(F.21) is only needed for the long-period terms left out here.
//   The e-vector is perturbed with Lyddane's (F.14)-(F.17), which is regular at e = 0.
//
// Flight discipline: no heap, no exceptions, no recursion, fixed iteration bounds.
// The mapping is element-space only and independent of mu (only (R/a)^2 J2 enters).
#pragma once

#include "cubecorr/constants.hpp"
#include "cubecorr/elements.hpp"
#include "cubecorr/status.hpp"

namespace cubecorr {

// Fixed-point iteration budget of osculating_to_mean. The iteration matrix is -d(delta_sp)/dx,
// of order 3 gamma2' = 1.5 J2 (R/a)^2 / (1 - e^2)^2 (1.3e-3 at 750 km), so each correction
// gains about 3 digits: 1 to 4 corrections were needed over 20 000 random orbits (200 km to GEO,
// e up to 0.7). 20 leaves a wide margin; it is a bound, not an expected count.
inline constexpr int kMeanOscMaxIter = 20;

// Convergence threshold of osculating_to_mean on the scaled residual (see MeanOscInfo).
// About 100 ulp of an angle near 2 pi (ulp 8.9e-16 rad); well below the 1e-12 the tests hold.
inline constexpr double kMeanOscTol = 1e-13;

// Diagnostics of the inverse map.
struct MeanOscInfo {
  int iterations{0};   // fixed-point corrections applied (0: the first-order guess was exact)
  // Residual of the returned mean elements x: max(|da|/a, |dex|, |dey|, |di|, |draan|, |dlambda|)
  // of target - F(x), F = mean_to_osculating, in the variables (a, ex, ey, i, raan,
  // lambda = argp + M); angles in rad, wrapped to (-pi, pi].
  double residual{0.0};
};

// Mean -> osculating. Validates `mean` like check_qns (finite, a > 0, 0 <= e < 1,
// 0 <= i <= pi, perigee a(1 - e) >= kREarth). `osc` must not be null; it is written only on kOk.
// j2 [-] and r_ref [m] default to EGM2008 (constants.hpp).
Status mean_to_osculating(const MeanElements& mean, QnsElements* osc, double j2 = kJ2,
                          double r_ref = kREarth);

// Osculating -> mean: the exact inverse of mean_to_osculating (to kMeanOscTol), found by
// fixed-point corrections x <- x + (osc - F(x)) in (a, ex, ey, i, raan, lambda), started from the
// first-order inverse (the same short-period terms with -J2). Validates `osc` like check_qns.
// Returns kOk and writes `mean` on convergence. If the residual is still above kMeanOscTol after
// kMeanOscMaxIter corrections it returns kMeanOscNoConvergence and still writes the last
// iterate and `info`, so that the caller can count and report it.
// `info` is optional (may be null).
Status osculating_to_mean(const QnsElements& osc, MeanElements* mean, double j2 = kJ2,
                          double r_ref = kREarth, MeanOscInfo* info = nullptr);

}  // namespace cubecorr
