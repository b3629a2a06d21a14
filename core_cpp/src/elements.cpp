#include "cubecorr/elements.hpp"

#include <cmath>

namespace cubecorr {

namespace {

bool all_finite(const double a, const double b, const double c, const double d, const double e,
                const double f) {
  return std::isfinite(a) && std::isfinite(b) && std::isfinite(c) && std::isfinite(d) &&
         std::isfinite(e) && std::isfinite(f);
}

}  // namespace

double wrap_two_pi(const double x) {
  double y = std::fmod(x, kTwoPi);
  if (y < 0.0) y += kTwoPi;
  // fmod of a tiny negative number plus 2 pi can round to exactly 2 pi.
  return y >= kTwoPi ? 0.0 : y;
}

double wrap_pi(const double x) {
  const double y = std::remainder(x, kTwoPi);
  return y <= -kPi ? y + kTwoPi : y;
}

Status check_classical(const ClassicalElements& el, const double r_min) {
  if (!all_finite(el.a, el.e, el.i, el.raan, el.argp, el.nu)) return Status::kNonFinite;
  if (!(el.a > 0.0)) return Status::kBadSemiMajorAxis;
  if (!(el.e >= 0.0 && el.e < 1.0)) return Status::kBadEccentricity;
  if (!(el.i >= 0.0 && el.i <= kPi)) return Status::kBadInclination;
  if (el.a * (1.0 - el.e) < r_min) return Status::kPerigeeBelowSurface;
  return Status::kOk;
}

Status check_qns(const QnsElements& q, const double r_min) {
  if (!all_finite(q.a, q.ex, q.ey, q.i, q.raan, q.u)) return Status::kNonFinite;
  return check_classical(qns_to_classical(q), r_min);
}

Status check_cartesian(const CartesianState& s, const double mu) {
  if (!s.r_eci.allFinite() || !s.v_eci.allFinite() || !std::isfinite(mu)) {
    return Status::kNonFinite;
  }
  if (!(s.r_eci.norm() >= 0.5 * kREarth)) return Status::kBadRadius;
  return Status::kOk;
}

Status classical_to_cartesian(const ClassicalElements& el, const double mu,
                              CartesianState* const out) {
  const Status s = check_classical(el, 0.0);
  if (!ok(s)) return s;
  // Vallado Algorithm 10: state in the perifocal frame, then R3(-raan) R1(-i) R3(-argp).
  const double p = el.a * (1.0 - el.e) * (1.0 + el.e);
  const double cnu = std::cos(el.nu);
  const double snu = std::sin(el.nu);
  const double r = p / (1.0 + el.e * cnu);
  const double sqrt_mu_p = std::sqrt(mu / p);
  const Vec3 r_pqw(r * cnu, r * snu, 0.0);
  const Vec3 v_pqw(-sqrt_mu_p * snu, sqrt_mu_p * (el.e + cnu), 0.0);

  const double cO = std::cos(el.raan), sO = std::sin(el.raan);
  const double ci = std::cos(el.i), si = std::sin(el.i);
  const double cw = std::cos(el.argp), sw = std::sin(el.argp);
  Mat3 rot;
  rot << cO * cw - sO * sw * ci, -cO * sw - sO * cw * ci, sO * si,
         sO * cw + cO * sw * ci, -sO * sw + cO * cw * ci, -cO * si,
         sw * si, cw * si, ci;
  out->r_eci = rot * r_pqw;
  out->v_eci = rot * v_pqw;
  return Status::kOk;
}

Status cartesian_to_classical(const CartesianState& s, const double mu,
                              ClassicalElements* const out) {
  if (!s.r_eci.allFinite() || !s.v_eci.allFinite() || !std::isfinite(mu)) {
    return Status::kNonFinite;
  }
  const double r = s.r_eci.norm();
  const Vec3 h = s.r_eci.cross(s.v_eci);
  const double h_norm = h.norm();
  if (!(r > 0.0) || !(h_norm > 0.0)) return Status::kBadRadius;  // rectilinear or null state

  // Specific energy from vis-viva (Vallado §2.3); e >= 1 is not a bound orbit.
  const double energy = 0.5 * s.v_eci.squaredNorm() - mu / r;
  if (!(energy < 0.0)) return Status::kBadEccentricity;
  const double a = -mu / (2.0 * energy);

  // Eccentricity vector (Vallado Algorithm 9).
  const Vec3 e_vec = ((s.v_eci.squaredNorm() - mu / r) * s.r_eci - s.r_eci.dot(s.v_eci) * s.v_eci) / mu;
  double e = e_vec.norm();
  if (!(e < 1.0)) return Status::kBadEccentricity;
  // The e-vector of an exactly circular state comes out as rounding noise of a few ulp; below
  // kCircularEccentricity argp carries no information, so report the circular convention.
  if (e < kCircularEccentricity) e = 0.0;

  const Vec3 h_hat = h / h_norm;
  // atan2 form of the inclination keeps full precision near 0 and pi, where acos does not.
  const double i = std::atan2(std::hypot(h_hat.x(), h_hat.y()), h_hat.z());

  // Node line n = z x h. When it vanishes the orbit is exactly equatorial: take it along +x.
  Vec3 n(-h.y(), h.x(), 0.0);
  const double n_norm = n.norm();
  Vec3 n_hat = Vec3::UnitX();
  double raan = 0.0;
  if (n_norm > 1e-14 * h_norm) {
    n_hat = n / n_norm;
    raan = std::atan2(n_hat.y(), n_hat.x());
  }
  // In-plane axes (n_hat, m_hat = h_hat x n_hat) measure the argument of latitude and perigee.
  const Vec3 m_hat = h_hat.cross(n_hat);
  const double u = std::atan2(s.r_eci.dot(m_hat), s.r_eci.dot(n_hat));
  const double argp = (e > 0.0) ? std::atan2(e_vec.dot(m_hat), e_vec.dot(n_hat)) : 0.0;

  out->a = a;
  out->e = e;
  out->i = i;
  out->raan = wrap_two_pi(raan);
  out->argp = wrap_two_pi(argp);
  out->nu = wrap_two_pi(u - argp);
  return Status::kOk;
}

QnsElements classical_to_qns(const ClassicalElements& el) {
  QnsElements q;
  q.a = el.a;
  q.ex = el.e * std::cos(el.argp);
  q.ey = el.e * std::sin(el.argp);
  q.i = el.i;
  q.raan = el.raan;
  q.u = wrap_two_pi(el.argp + el.nu);
  return q;
}

ClassicalElements qns_to_classical(const QnsElements& q) {
  ClassicalElements el;
  el.a = q.a;
  el.e = std::hypot(q.ex, q.ey);
  el.i = q.i;
  el.raan = q.raan;
  el.argp = (el.e > 0.0) ? wrap_two_pi(std::atan2(q.ey, q.ex)) : 0.0;
  el.nu = wrap_two_pi(q.u - el.argp);
  return el;
}

Status qns_to_cartesian(const QnsElements& q, const double mu, CartesianState* const out) {
  if (!all_finite(q.a, q.ex, q.ey, q.i, q.raan, q.u)) return Status::kNonFinite;
  return classical_to_cartesian(qns_to_classical(q), mu, out);
}

Status cartesian_to_qns(const CartesianState& s, const double mu, QnsElements* const out) {
  ClassicalElements el;
  const Status st = cartesian_to_classical(s, mu, &el);
  if (!ok(st)) return st;
  *out = classical_to_qns(el);
  return Status::kOk;
}

}  // namespace cubecorr
