#include "cubecorr/j2_secular.hpp"

#include <cmath>

namespace cubecorr {

Status check_secular_elements(const double a, const double e, const double i) {
  ClassicalElements el;
  el.a = a;
  el.e = e;
  el.i = i;
  return check_classical(el, 0.0);
}

MeanElements advance_secular(const MeanElements& mean, const double argp_dot,
                             const double raan_dot, const double u_dot, const double dt_s) {
  const double dw = argp_dot * dt_s;
  const double c = std::cos(dw), sn = std::sin(dw);
  MeanElements out = mean;
  out.ex = c * mean.ex - sn * mean.ey;
  out.ey = sn * mean.ex + c * mean.ey;
  out.raan = wrap_two_pi(mean.raan + raan_dot * dt_s);
  out.u = wrap_two_pi(mean.u + u_dot * dt_s);
  return out;
}

Status j2_secular_rates(const double a, const double e, const double i, J2Rates* const out,
                        const double mu, const double j2, const double r_ref) {
  const Status s = check_secular_elements(a, e, i);
  if (!ok(s)) return s;
  const double p = a * (1.0 - e) * (1.0 + e);
  const double eta = std::sqrt((1.0 - e) * (1.0 + e));
  const double n = std::sqrt(mu / (a * a * a));
  const double k = j2 * (r_ref / p) * (r_ref / p);
  const double s2 = std::sin(i) * std::sin(i);
  // Kozai's first-order secular rates (Vallado, 4th ed., §9.6).
  out->mean_motion = n * (1.0 + 0.75 * k * eta * (2.0 - 3.0 * s2));
  out->raan_dot = -1.5 * out->mean_motion * k * std::cos(i);
  out->argp_dot = 0.75 * out->mean_motion * k * (4.0 - 5.0 * s2);
  out->u_dot = out->argp_dot + out->mean_motion;
  return Status::kOk;
}

Status j2_secular_drift(const MeanElements& mean, Vec6* const xdot, const double mu,
                        const double j2, const double r_ref) {
  J2Rates r{};
  const Status s =
      j2_secular_rates(mean.a, std::hypot(mean.ex, mean.ey), mean.i, &r, mu, j2, r_ref);
  if (!ok(s)) return s;
  *xdot << 0.0, -r.argp_dot * mean.ey, r.argp_dot * mean.ex, 0.0, r.raan_dot, r.u_dot;
  return Status::kOk;
}

Status j2_secular_propagate(const MeanElements& mean, const double dt_s, MeanElements* const out,
                            const double mu, const double j2, const double r_ref) {
  if (!std::isfinite(dt_s)) return Status::kNonFinite;
  J2Rates r{};
  const Status s =
      j2_secular_rates(mean.a, std::hypot(mean.ex, mean.ey), mean.i, &r, mu, j2, r_ref);
  if (!ok(s)) return s;
  *out = advance_secular(mean, r.argp_dot, r.raan_dot, r.u_dot, dt_s);
  return Status::kOk;
}

Status j2_secular_rates_da(const double a, const double e, const double i, J2Rates* const d_da,
                           const double mu, const double j2, const double r_ref) {
  constexpr double kDa = 10.0;  // [m]
  J2Rates ap{}, am{};
  Status s = j2_secular_rates(a + kDa, e, i, &ap, mu, j2, r_ref);
  if (!ok(s)) return s;
  s = j2_secular_rates(a - kDa, e, i, &am, mu, j2, r_ref);
  if (!ok(s)) return s;
  d_da->mean_motion = (ap.mean_motion - am.mean_motion) / (2.0 * kDa);
  d_da->raan_dot = (ap.raan_dot - am.raan_dot) / (2.0 * kDa);
  d_da->argp_dot = (ap.argp_dot - am.argp_dot) / (2.0 * kDa);
  d_da->u_dot = (ap.u_dot - am.u_dot) / (2.0 * kDa);
  return Status::kOk;
}

Status j2_rate_partials(const MeanElements& m, J2RatePartials* const out) {
  constexpr double kDi = 1e-5;  // [rad]
  const double e = std::hypot(m.ex, m.ey);
  J2Rates d_da{}, ip{}, im{};
  Status s = j2_secular_rates_da(m.a, e, m.i, &d_da);
  if (!ok(s)) return s;
  s = j2_secular_rates(m.a, e, m.i + kDi, &ip);
  if (!ok(s)) return s;
  s = j2_secular_rates(m.a, e, m.i - kDi, &im);
  if (!ok(s)) return s;
  out->du_da = d_da.u_dot;
  out->draan_da = d_da.raan_dot;
  out->du_di = (ip.u_dot - im.u_dot) / (2.0 * kDi);
  out->draan_di = (ip.raan_dot - im.raan_dot) / (2.0 * kDi);
  return Status::kOk;
}

}  // namespace cubecorr
