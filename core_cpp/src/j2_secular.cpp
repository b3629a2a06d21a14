#include "cubecorr/j2_secular.hpp"

#include <cmath>

namespace cubecorr {

Status j2_secular_rates(const double a, const double e, const double i, J2Rates* const out,
                        const double mu, const double j2, const double r_ref) {
  ClassicalElements el;
  el.a = a;
  el.e = e;
  el.i = i;
  const Status s = check_classical(el, 0.0);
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
  // Under constant rates the e-vector rotates rigidly by argp_dot dt.
  const double dw = r.argp_dot * dt_s;
  const double c = std::cos(dw), sn = std::sin(dw);
  *out = mean;
  out->ex = c * mean.ex - sn * mean.ey;
  out->ey = sn * mean.ex + c * mean.ey;
  out->raan = wrap_two_pi(mean.raan + r.raan_dot * dt_s);
  out->u = wrap_two_pi(mean.u + r.u_dot * dt_s);
  return Status::kOk;
}

}  // namespace cubecorr
