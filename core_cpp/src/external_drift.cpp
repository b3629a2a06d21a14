// The spacecraft's external secular drift (external_drift.hpp).
#include "cubecorr/external_drift.hpp"

#include <cmath>

namespace cubecorr {

Status check_external_rates(const ExternalRates& r) noexcept {
  const bool good = std::isfinite(r.a_dot_mps) && std::isfinite(r.i_dot_rad_s) &&
                    std::isfinite(r.raan_dot_rad_s) && std::isfinite(r.u_dot_rad_s);
  return good ? Status::kOk : Status::kNonFinite;
}

ElementOffset external_deviation(const ExternalRates& r, const J2RatePartials& c,
                                 const double t_s) noexcept {
  // a and i drift linearly; their deviation feeds the nodal and along-track rates through the
  // Kozai partials, whose integral over [0, t] is the t^2 / 2 term.
  const double half_t2 = 0.5 * t_s * t_s;
  ElementOffset d{};
  d.a = r.a_dot_mps * t_s;
  d.i = r.i_dot_rad_s * t_s;
  d.raan = r.raan_dot_rad_s * t_s + (c.draan_da * r.a_dot_mps + c.draan_di * r.i_dot_rad_s) *
                                        half_t2;
  d.u = r.u_dot_rad_s * t_s + (c.du_da * r.a_dot_mps + c.du_di * r.i_dot_rad_s) * half_t2;
  return d;
}

ElementOffset carried_back(const ElementOffset& d, const J2RatePartials& c,
                           const double tau_s) noexcept {
  ElementOffset out = d;
  out.raan -= (c.draan_da * d.a + c.draan_di * d.i) * tau_s;
  out.u -= (c.du_da * d.a + c.du_di * d.i) * tau_s;
  return out;
}

MeanElements minus_offset(const MeanElements& m, const ElementOffset& d) noexcept {
  MeanElements out = m;
  out.a -= d.a;
  out.i -= d.i;
  out.raan = wrap_two_pi(m.raan - d.raan);
  out.u = wrap_two_pi(m.u - d.u);
  return out;
}

}  // namespace cubecorr
