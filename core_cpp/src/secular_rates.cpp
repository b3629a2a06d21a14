// Second-order secular rates (secular_rates.hpp; Brouwer 1959). Derivations and validation:
// docs/closed-loop.md ("Second-order secular rates").
#include "cubecorr/secular_rates.hpp"

#include <cmath>

#include "cubecorr/j2_secular.hpp"

namespace cubecorr {

namespace {

// Brouwer's secular brackets (rates divided by n0) at Brouwer mean a, and the J2^2 + J4 + J6
// part of the mean Hamiltonian as a specific energy [J/kg].
struct Brackets {
  double l{0.0}, g{0.0}, h{0.0};  // dl/dt / n0, dg/dt / n0, dh/dt / n0
  double energy_extra{0.0};       // E2 (J2^2) + E4 + E6 of the mean Hamiltonian [J/kg]
};

Brackets brackets(const double a, const double e, const double i, const SecularTerms& terms,
                  const double mu, const double j2, const double j4, const double j6,
                  const double r_ref) {
  Brackets b{};
  const double eta2 = (1.0 - e) * (1.0 + e);
  const double eta = std::sqrt(eta2);
  const double ra2 = (r_ref / a) * (r_ref / a);
  const double g2 = 0.5 * j2 * ra2 / (eta2 * eta2);
  const double g4 = -0.375 * j4 * ra2 * ra2 / (eta2 * eta2 * eta2 * eta2);
  const double th = std::cos(i);
  const double th2 = th * th;
  const double th4 = th2 * th2;
  const double mu_a = mu / a;
  b.l = 1.0 + 1.5 * g2 * eta * (-1.0 + 3.0 * th2);
  b.g = 1.5 * g2 * (-1.0 + 5.0 * th2);
  b.h = -3.0 * g2 * th;
  if (terms.j2_squared) {
    const double g22 = g2 * g2;
    const double l2 = 3.0 / 32.0 * g22 * eta *
                      (-15.0 + 16.0 * eta + 25.0 * eta2 + (30.0 - 96.0 * eta - 90.0 * eta2) * th2 +
                       (105.0 + 144.0 * eta + 25.0 * eta2) * th4);
    const double gg2 = 3.0 / 32.0 * g22 *
                       (-35.0 + 24.0 * eta + 25.0 * eta2 +
                        (90.0 - 192.0 * eta - 126.0 * eta2) * th2 +
                        (385.0 + 360.0 * eta + 45.0 * eta2) * th4);
    const double h2 = 3.0 / 8.0 * g22 *
                      ((-5.0 + 12.0 * eta + 9.0 * eta2) * th +
                       (-35.0 - 36.0 * eta - 5.0 * eta2) * th2 * th);
    b.l += l2;
    b.g += gg2;
    b.h += h2;
    // F2 is homogeneous of degree -10 in (L, G, H): L dF/dL + G dF/dG + H dF/dH = -10 F2, and
    // the rates are -dF/d(L, G, H) with L n0 = mu/a, G = eta L, H = theta G.
    b.energy_extra += -mu_a * (l2 + eta * gg2 + eta * th * h2) / 10.0;
  }
  if (terms.j4) {
    const double l4 = 15.0 / 16.0 * g4 * eta * e * e * (3.0 - 30.0 * th2 + 35.0 * th4);
    const double g4r = 5.0 / 16.0 * g4 *
                       (21.0 - 9.0 * eta2 + (-270.0 + 126.0 * eta2) * th2 +
                        (385.0 - 189.0 * eta2) * th4);
    const double h4 = 1.25 * g4 * (5.0 - 3.0 * eta2) * th * (3.0 - 7.0 * th2);
    b.l += l4;
    b.g += g4r;
    b.h += h4;
    b.energy_extra += -mu_a * (l4 + eta * g4r + eta * th * h4) / 10.0;  // also degree -10
  }
  if (terms.j6) {
    // First order in J6, circular limit (e^2 terms dropped): Lagrange's equations with the
    // orbit average of R6 = -(mu/a) J6 (R/a)^6 P6(sin i sin u). dl/dt + dg/dt is regular at
    // e = 0; the J6 part is put on g (l carries none to this order).
    const double s2 = 1.0 - th2;
    const double k6 = j6 * ra2 * ra2 * ra2;
    const double p6 = ((1155.0 / 16.0) * s2 * s2 * s2 - (945.0 / 8.0) * s2 * s2 +
                       (105.0 / 2.0) * s2 - 5.0) /
                      16.0;                                               // <P6>
    const double dp6 = (433.125 * s2 * s2 - 472.5 * s2 + 105.0) / 16.0;  // (1/s) d<P6>/ds
    b.h += -k6 * th * dp6;
    b.g += k6 * (-14.0 * p6 + th2 * dp6);
    b.energy_extra += mu_a * k6 * p6;  // -<R6>
  }
  return b;
}

}  // namespace

Status secular_rates_second_order(const double a, const double e, const double i,
                                  SecularRates* const out, const SecularTerms& terms,
                                  const double mu, const double j2, const double j4,
                                  const double j6, const double r_ref) noexcept {
  if (out == nullptr) return Status::kFswBadArgument;
  const Status s = check_secular_elements(a, e, i);
  if (!ok(s)) return s;
  double a_b = a;
  if (terms.a_is_drift) {
    // The drift-consistent a has the orbit's exact energy under -mu/(2a) + E1(a) alone
    // (planner.hpp); Brouwer's a'' has it under the whole mean Hamiltonian. To first order in
    // the extra terms: mu/(2 a^2) (a'' - a) = -E_extra.
    const Brackets b0 = brackets(a, e, i, terms, mu, j2, j4, j6, r_ref);
    a_b = a - 2.0 * a * a * b0.energy_extra / mu;
    if (!(std::isfinite(a_b) && a_b > 0.0)) return Status::kNonFinite;
  }
  const Brackets b = brackets(a_b, e, i, terms, mu, j2, j4, j6, r_ref);
  const double n0 = std::sqrt(mu / (a_b * a_b * a_b));
  out->mean_motion = n0 * b.l;
  out->argp_dot = n0 * b.g;
  out->raan_dot = n0 * b.h;
  out->u_dot = out->mean_motion + out->argp_dot;
  if (!std::isfinite(out->u_dot) || !std::isfinite(out->raan_dot) ||
      !std::isfinite(out->argp_dot)) {
    return Status::kNonFinite;
  }
  return Status::kOk;
}

Status secular_propagate_second_order(const MeanElements& mean, const double dt_s,
                                      MeanElements* const out,
                                      const SecularTerms& terms) noexcept {
  if (out == nullptr) return Status::kFswBadArgument;
  if (!std::isfinite(dt_s)) return Status::kNonFinite;
  SecularRates r{};
  const Status s =
      secular_rates_second_order(mean.a, std::hypot(mean.ex, mean.ey), mean.i, &r, terms);
  if (!ok(s)) return s;
  *out = advance_secular(mean, r.argp_dot, r.raan_dot, r.u_dot, dt_s);
  return Status::kOk;
}

}  // namespace cubecorr
