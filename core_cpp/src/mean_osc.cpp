// First-order J2 short-period mapping, mean <-> osculating (see mean_osc.hpp for the model
// choice and docs/mean-osculating.md for the derivation notes and the test tolerances).
//
// Notation (Brouwer 1959 / Schaub & Junkins App. F): gamma2 = J2/2 (R/a)^2, eta = sqrt(1 - e^2),
// gamma2' = gamma2 / eta^4, f true anomaly, M mean anomaly, omega argument of perigee,
// theta = cos i. Every delta below is evaluated at the input ("primed-free") elements; with
// +J2 the map takes mean to osculating, with -J2 it is the first-order inverse.
#include "cubecorr/mean_osc.hpp"

#include <cmath>

#include "cubecorr/kepler.hpp"

namespace cubecorr {

namespace {

// The variables of the map and of its inversion: lambda = omega + M (mean argument of
// latitude). All six are smooth functions of the state at e = 0, unlike (e, omega, M).
struct Nonsingular {
  double a{0.0};       // [m]
  double ex{0.0};      // [-]
  double ey{0.0};      // [-]
  double i{0.0};       // [rad]
  double raan{0.0};    // [rad]
  double lambda{0.0};  // omega + M [rad]
};

bool finite6(const Nonsingular& x) {
  return std::isfinite(x.a) && std::isfinite(x.ex) && std::isfinite(x.ey) &&
         std::isfinite(x.i) && std::isfinite(x.raan) && std::isfinite(x.lambda);
}

// Argument of perigee from the e-vector, with qns_to_classical's convention omega = 0 for an
// exactly circular orbit (any value is valid there: every term below is then independent of it).
double argp_of(const double ex, const double ey) {
  return (ex != 0.0 || ey != 0.0) ? std::atan2(ey, ex) : 0.0;
}

// x -> x + delta_sp(x; j2): Brouwer's first-order short-period J2 terms in Lyddane's form.
// j2 carries the sign: +kJ2 mean -> osculating, -kJ2 the first-order inverse (S&J App. F, the
// sign of gamma2 in (F.1) vs (F.2)).
Status short_period(const Nonsingular& x, const double j2, const double r_ref,
                    Nonsingular* const out) {
  if (!finite6(x) || !std::isfinite(j2) || !std::isfinite(r_ref)) return Status::kNonFinite;
  if (!(x.a > 0.0)) return Status::kBadSemiMajorAxis;
  const double e = std::hypot(x.ex, x.ey);
  if (!(e < 1.0)) return Status::kBadEccentricity;

  const double argp = argp_of(x.ex, x.ey);
  const double mean_anom = wrap_pi(x.lambda - argp);
  double nu = 0.0;
  const Status st = true_from_mean(mean_anom, e, &nu);
  if (!ok(st)) return st;
  // Equation of the centre f - M, taken in (-pi, pi] so that it is the small angle that
  // vanishes at e = 0 (it multiplies a secular-looking coefficient in (F.11), (F.13)).
  const double f_minus_m = wrap_pi(nu - mean_anom);
  const double f = mean_anom + f_minus_m;

  const double rr = r_ref / x.a;
  const double gamma2 = 0.5 * j2 * rr * rr;          // S&J (F.1)/(F.2)
  const double eta2 = (1.0 - e) * (1.0 + e);          // 1 - e^2 without cancellation near e = 1
  const double eta = std::sqrt(eta2);
  const double eta3 = eta2 * eta;
  const double gamma2p = gamma2 / (eta2 * eta2);      // S&J (F.3)
  const double cf = std::cos(f);
  const double sf = std::sin(f);
  const double a_r = (1.0 + e * cf) / eta2;           // a/r, S&J (F.6)
  const double a_r3 = a_r * a_r * a_r;
  const double a_r_eta2 = a_r * a_r * eta2;           // (a/r)^2 eta^2

  const double ci = std::cos(x.i);
  const double si = std::sin(x.i);
  const double c2 = ci * ci;
  const double s2 = si * si;                          // sin^2 i directly: exact near i = 0, pi

  // Harmonics of 2 omega + k f. 2 omega + 2 f = 2 u (true argument of latitude).
  const double w2 = 2.0 * argp;
  const double c_2w_f = std::cos(w2 + f);
  const double s_2w_f = std::sin(w2 + f);
  const double c_2w_2f = std::cos(2.0 * (argp + f));
  const double s_2w_2f = std::sin(2.0 * (argp + f));
  const double c_2w_3f = std::cos(w2 + 3.0 * f);
  const double s_2w_3f = std::sin(w2 + 3.0 * f);

  // Semi-major axis, S&J (F.7).
  const double da =
      x.a * gamma2 * ((3.0 * c2 - 1.0) * (a_r3 - 1.0 / eta3) + 3.0 * s2 * a_r3 * c_2w_2f);

  // Eccentricity, S&J (F.9) without the long-period delta-e1 of (F.8). The gamma2 eta^2/eta^6
  // factor of (F.9) is written as gamma2'.
  const double w20 = cf * (3.0 + e * cf * (3.0 + e * cf));  // 3 cos f + 3 e cos^2 f + e^2 cos^3 f
  const double de = 0.5 * gamma2p *
                        ((3.0 * c2 - 1.0) * (e * eta + e / (1.0 + eta) + w20) +
                         3.0 * s2 * (e + w20) * c_2w_2f) -
                    0.5 * gamma2p * eta2 * s2 * (3.0 * c_2w_f + c_2w_3f);

  // Inclination, S&J (F.10) without the long-period -e de1 / (eta^2 tan i) term.
  const double di =
      0.5 * gamma2p * ci * si * (3.0 * c_2w_2f + 3.0 * e * c_2w_f + e * c_2w_3f);

  // Common groups of (F.11) and (F.13).
  const double w17 = f_minus_m + e * sf;                                   // f - M + e sin f
  const double w21 = 3.0 * s_2w_2f + 3.0 * e * s_2w_f + e * s_2w_3f;

  // RAAN, S&J (F.13) short-period part.
  const double draan = -0.5 * gamma2p * ci * (6.0 * w17 - w21);

  // e dM, S&J (F.12) short-period part.
  const double e_dm =
      -0.25 * gamma2p * eta3 *
      (2.0 * (3.0 * c2 - 1.0) * (a_r_eta2 + a_r + 1.0) * sf +
       3.0 * s2 * ((-a_r_eta2 - a_r + 1.0) * s_2w_f + (a_r_eta2 + a_r + 1.0 / 3.0) * s_2w_3f));

  // d(M + omega + RAAN), S&J (F.11) short-period part, plus Brouwer's -e (e dl)/(eta (1 + eta))
  // (Orekit BrouwerLyddanePropagator delta2 z: e (e d2l)(t8 - 1)/eta^3, t8 - 1 = eta^2/(1+eta)).
  const double dsum = 0.25 * gamma2p * (-6.0 * (1.0 - 5.0 * c2) * w17 + (3.0 - 5.0 * c2) * w21) +
                      draan - e * e_dm / (eta * (1.0 + eta));

  // lambda' = (M + omega + RAAN)' - RAAN', S&J (F.22) rearranged.
  const double lambda_p = x.lambda + (dsum - draan);

  // Lyddane's e-vector step, S&J (F.14)-(F.15): (d2, d1) = e' (cos M', sin M').
  const double sm = std::sin(mean_anom);
  const double cm = std::cos(mean_anom);
  const double d1 = (e + de) * sm + e_dm * cm;
  const double d2 = (e + de) * cm - e_dm * sm;
  // e' (cos w', sin w') with w' = lambda' - M': the rotation of (d2, -d1) by lambda'. This is
  // (F.16), (F.17), (F.22) without the atan2, so it stays smooth when e' -> 0.
  const double cl = std::cos(lambda_p);
  const double sl = std::sin(lambda_p);

  Nonsingular y;
  y.a = x.a + da;
  y.ex = cl * d2 + sl * d1;
  y.ey = sl * d2 - cl * d1;
  // Additive i and RAAN: the short-period di, draan have no 1/sin i (di carries sin i, so
  // i' = i (1 + O(J2))). The clamp only absorbs rounding at i = 0 or pi exactly.
  y.i = std::fmin(std::fmax(x.i + di, 0.0), kPi);
  y.raan = x.raan + draan;
  y.lambda = lambda_p;
  if (!finite6(y)) return Status::kNonFinite;
  if (!(y.a > 0.0)) return Status::kBadSemiMajorAxis;
  if (!(std::hypot(y.ex, y.ey) < 1.0)) return Status::kBadEccentricity;
  *out = y;
  return Status::kOk;
}

// Validation shared by both directions: check_qns on the field values (u's meaning, true or
// mean, does not matter to the checks).
Status validate(const double a, const double ex, const double ey, const double i,
                const double raan, const double u) {
  QnsElements q;
  q.a = a;
  q.ex = ex;
  q.ey = ey;
  q.i = i;
  q.raan = raan;
  q.u = u;
  return check_qns(q);
}

// Mean argument of latitude lambda = omega + M from the true one u = omega + nu:
// lambda = u - (nu - M), regular at e = 0 where nu - M -> 0.
double lambda_from_u(const double ex, const double ey, const double u) {
  const double e = std::hypot(ex, ey);
  const double nu = wrap_pi(u - argp_of(ex, ey));
  return wrap_two_pi(u - wrap_pi(nu - mean_from_true(nu, e)));
}

// True argument of latitude from lambda: u = lambda + (nu - M), Kepler's equation for nu.
Status u_from_lambda(const double ex, const double ey, const double lambda, double* const u) {
  const double e = std::hypot(ex, ey);
  const double m = wrap_pi(lambda - argp_of(ex, ey));
  double nu = 0.0;
  const Status st = true_from_mean(m, e, &nu);
  if (!ok(st)) return st;
  *u = wrap_two_pi(lambda + wrap_pi(nu - m));
  return Status::kOk;
}

}  // namespace

Status mean_to_osculating(const MeanElements& mean, QnsElements* const osc, const double j2,
                          const double r_ref) {
  const Status sv = validate(mean.a, mean.ex, mean.ey, mean.i, mean.raan, mean.u);
  if (!ok(sv)) return sv;
  Nonsingular x;
  x.a = mean.a;
  x.ex = mean.ex;
  x.ey = mean.ey;
  x.i = mean.i;
  x.raan = mean.raan;
  x.lambda = mean.u;  // the mean argument of latitude is lambda itself
  Nonsingular y;
  Status st = short_period(x, j2, r_ref, &y);
  if (!ok(st)) return st;
  double u = 0.0;
  st = u_from_lambda(y.ex, y.ey, y.lambda, &u);
  if (!ok(st)) return st;
  osc->a = y.a;
  osc->ex = y.ex;
  osc->ey = y.ey;
  osc->i = y.i;
  osc->raan = wrap_two_pi(y.raan);
  osc->u = u;
  return Status::kOk;
}

Status osculating_to_mean(const QnsElements& osc, MeanElements* const mean, const double j2,
                          const double r_ref, MeanOscInfo* const info) {
  const Status sv = check_qns(osc);
  if (!ok(sv)) return sv;

  Nonsingular target;
  target.a = osc.a;
  target.ex = osc.ex;
  target.ey = osc.ey;
  target.i = osc.i;
  target.raan = osc.raan;
  target.lambda = lambda_from_u(osc.ex, osc.ey, osc.u);

  // First-order inverse: the same terms with -J2 evaluated at the osculating elements
  // (S&J App. F, eq. (F.2)). Its error is O(J2^2).
  Nonsingular x;
  Status st = short_period(target, -j2, r_ref, &x);
  if (!ok(st)) return st;

  // Fixed-point corrections x <- x + (target - F(x)). The iteration matrix is -dF_sp/dx, of
  // order 3 gamma2' (about 1.3e-3 at 750 km), so the error shrinks by that factor per pass.
  double residual = 0.0;
  int iterations = 0;
  bool converged = false;
  for (int k = 0; k <= kMeanOscMaxIter; ++k) {
    Nonsingular y;
    st = short_period(x, j2, r_ref, &y);
    if (!ok(st)) return st;
    const double ra = target.a - y.a;
    const double rex = target.ex - y.ex;
    const double rey = target.ey - y.ey;
    const double ri = target.i - y.i;
    const double rraan = wrap_pi(target.raan - y.raan);
    const double rlambda = wrap_pi(target.lambda - y.lambda);
    residual = std::fmax(std::fmax(std::fabs(ra) / target.a, std::fabs(rex)),
                         std::fmax(std::fmax(std::fabs(rey), std::fabs(ri)),
                                   std::fmax(std::fabs(rraan), std::fabs(rlambda))));
    if (!std::isfinite(residual)) return Status::kNonFinite;
    if (residual <= kMeanOscTol) {
      converged = true;
      break;
    }
    if (k == kMeanOscMaxIter) break;  // budget spent: report x with its residual
    x.a += ra;
    x.ex += rex;
    x.ey += rey;
    x.i = std::fmin(std::fmax(x.i + ri, 0.0), kPi);
    x.raan += rraan;
    x.lambda += rlambda;
    iterations = k + 1;
  }

  mean->a = x.a;
  mean->ex = x.ex;
  mean->ey = x.ey;
  mean->i = x.i;
  mean->raan = wrap_two_pi(x.raan);
  mean->u = wrap_two_pi(x.lambda);
  if (info != nullptr) {
    info->iterations = iterations;
    info->residual = residual;
  }
  return converged ? Status::kOk : Status::kMeanOscNoConvergence;
}

}  // namespace cubecorr
