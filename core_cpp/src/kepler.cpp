#include "cubecorr/kepler.hpp"

#include <cmath>

#include "cubecorr/constants.hpp"

namespace cubecorr {

Status solve_kepler(const double mean_anomaly, const double e, double* const eccentric_anomaly) {
  if (!std::isfinite(mean_anomaly) || !std::isfinite(e)) return Status::kNonFinite;
  if (e < 0.0 || e >= 1.0) return Status::kBadEccentricity;
  // Reduce to (-pi, pi] for the iteration, restore the branch at the end.
  const double branch = mean_anomaly - std::remainder(mean_anomaly, kTwoPi);
  const double m = mean_anomaly - branch;
  // f(E) = E - e sin E - M is increasing (f' = 1 - e cos E >= 1 - e > 0) and E - M = e sin E,
  // so the root lies in [M - e, M + e]: Newton steps that leave the bracket are replaced by
  // bisection, which guarantees convergence for every e < 1.
  double lo = m - e;
  double hi = m + e;
  // Danby's starter E0 = M + 0.85 e sign(sin M) (Vallado §2.2.5) is good up to e -> 1.
  double E = m + 0.85 * e * (std::sin(m) >= 0.0 ? 1.0 : -1.0);
  if (E < lo || E > hi) E = 0.5 * (lo + hi);
  for (int k = 0; k < kKeplerMaxIter; ++k) {
    const double f = E - e * std::sin(E) - m;
    if (f == 0.0) break;
    if (f > 0.0) {
      hi = E;
    } else {
      lo = E;
    }
    const double fp = 1.0 - e * std::cos(E);
    double E_next = E - f / fp;
    // A converged Newton iterate may land exactly on the bracket: keep it.
    if (!(E_next >= lo && E_next <= hi)) E_next = 0.5 * (lo + hi);
    const double step = std::fabs(E_next - E);
    E = E_next;
    if (step <= 4.0 * 2.220446049250313e-16 * (1.0 + std::fabs(E))) {
      *eccentric_anomaly = E + branch;
      return Status::kOk;
    }
  }
  if (E - e * std::sin(E) - m == 0.0) {
    *eccentric_anomaly = E + branch;
    return Status::kOk;
  }
  return Status::kKeplerNoConvergence;
}

double true_from_eccentric(const double E, const double e) {
  const double beta = std::sqrt((1.0 - e) * (1.0 + e));
  return std::atan2(beta * std::sin(E), std::cos(E) - e);
}

double eccentric_from_true(const double nu, const double e) {
  const double beta = std::sqrt((1.0 - e) * (1.0 + e));
  return std::atan2(beta * std::sin(nu), e + std::cos(nu));
}

double mean_from_eccentric(const double E, const double e) { return E - e * std::sin(E); }

double mean_from_true(const double nu, const double e) {
  // Keep the revolution count of nu so that M and nu advance together.
  const double branch = nu - std::remainder(nu, kTwoPi);
  return mean_from_eccentric(eccentric_from_true(nu, e), e) + branch;
}

Status true_from_mean(const double mean_anomaly, const double e, double* const true_anomaly) {
  double E = 0.0;
  const Status s = solve_kepler(mean_anomaly, e, &E);
  if (!ok(s)) return s;
  const double branch = E - std::remainder(E, kTwoPi);
  *true_anomaly = true_from_eccentric(E, e) + branch;
  return Status::kOk;
}

}  // namespace cubecorr
