#include "cubecorr/gve.hpp"

#include <cmath>

#include "cubecorr/j2_secular.hpp"

namespace cubecorr {

namespace {

struct OrbitGeometry {
  double p, h, r, su, cu, si, ci;
};

Status geometry(const QnsElements& x, const double mu, OrbitGeometry* g) {
  const Status s = check_qns(x, 0.0);
  if (!ok(s)) return s;
  g->si = std::sin(x.i);
  g->ci = std::cos(x.i);
  if (std::fabs(g->si) < kMinSinInclination) return Status::kEquatorial;
  const double e2 = x.ex * x.ex + x.ey * x.ey;
  g->p = x.a * (1.0 - e2);
  g->h = std::sqrt(mu * g->p);
  g->su = std::sin(x.u);
  g->cu = std::cos(x.u);
  // e cos(nu) = ex cos u + ey sin u, the conic equation r = p / (1 + e cos nu).
  g->r = g->p / (1.0 + x.ex * g->cu + x.ey * g->su);
  return Status::kOk;
}

}  // namespace

Status gve_control_matrix(const QnsElements& x, Mat63* const B, const double mu) {
  OrbitGeometry g{};
  const Status s = geometry(x, mu, &g);
  if (!ok(s)) return s;
  const double inv_h = 1.0 / g.h;
  const double e_sin_nu = x.ex * g.su - x.ey * g.cu;
  const double cot_term = g.r * g.su * g.ci / (g.h * g.si);  // r sin u cot i / h
  B->setZero();
  (*B)(0, 0) = 2.0 * x.a * x.a * inv_h * e_sin_nu;
  (*B)(0, 1) = 2.0 * x.a * x.a * inv_h * g.p / g.r;
  (*B)(1, 0) = g.p * g.su * inv_h;
  (*B)(1, 1) = ((g.p + g.r) * g.cu + g.r * x.ex) * inv_h;
  (*B)(1, 2) = x.ey * cot_term;
  (*B)(2, 0) = -g.p * g.cu * inv_h;
  (*B)(2, 1) = ((g.p + g.r) * g.su + g.r * x.ey) * inv_h;
  (*B)(2, 2) = -x.ex * cot_term;
  (*B)(3, 2) = g.r * g.cu * inv_h;
  (*B)(4, 2) = g.r * g.su / (g.h * g.si);
  (*B)(5, 2) = -cot_term;
  return Status::kOk;
}

Status gve_derivative(const QnsElements& x, const Vec3& f_rtn, Vec6* const xdot,
                      const double mu) {
  if (!f_rtn.allFinite()) return Status::kNonFinite;
  Mat63 B;
  const Status s = gve_control_matrix(x, &B, mu);
  if (!ok(s)) return s;
  OrbitGeometry g{};
  geometry(x, mu, &g);
  *xdot = B * f_rtn;
  (*xdot)(5) += g.h / (g.r * g.r);  // Keplerian motion of the true argument of latitude
  return Status::kOk;
}

Status paper_state_space(const QnsElements& x, StateSpace* const out, const double mu,
                         const double j2, const double r_ref) {
  Status s = gve_control_matrix(x, &out->B, mu);
  if (!ok(s)) return s;
  OrbitGeometry g{};
  geometry(x, mu, &g);
  J2Rates rates{};
  s = j2_secular_rates(x.a, std::hypot(x.ex, x.ey), x.i, &rates, mu, j2, r_ref);
  if (!ok(s)) return s;
  const double n = std::sqrt(mu / (x.a * x.a * x.a));
  out->A.setZero();
  out->A(1) = -rates.argp_dot * x.ey;
  out->A(2) = rates.argp_dot * x.ex;
  out->A(4) = rates.raan_dot;
  out->A(5) = g.h / (g.r * g.r) + rates.argp_dot + (rates.mean_motion - n);
  return Status::kOk;
}

}  // namespace cubecorr
