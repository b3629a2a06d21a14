#include "propagator.hpp"

#include <cmath>

#include "cubecorr/atmosphere_exponential.hpp"
#include "cubecorr/rtn_frame.hpp"
#include "ephemeris.hpp"
#include "harris_priester.hpp"
#include "solar_radiation.hpp"

namespace cubecorr::sim {

Status check_force_model(const ForceModel& f) noexcept {
  const bool finite = std::isfinite(f.mu) && std::isfinite(f.r_ref) &&
                      f.accel_rtn_mps2.allFinite() && std::isfinite(f.mass_kg) &&
                      std::isfinite(f.area_m2) && std::isfinite(f.cd) && std::isfinite(f.cr) &&
                      std::isfinite(f.jd_tt_epoch);
  if (!finite) return Status::kBadForceModel;
  if (!(f.mass_kg > 0.0) || f.area_m2 < 0.0 || f.cd < 0.0 || f.cr < 0.0) {
    return Status::kBadForceModel;
  }
  if (f.hp_exponent < 1 || f.hp_exponent > 12) return Status::kBadForceModel;
  if (f.arc.active) {
    const ThrustArc& a = f.arc;
    if (!(a.thrust_n > 0.0) || !(a.isp_s > 0.0) || !(a.mass_start_kg > 0.0) ||
        !std::isfinite(a.thrust_n) || !std::isfinite(a.isp_s) || !std::isfinite(a.t_start_s) ||
        !std::isfinite(a.mass_start_kg) || !a.dir_rtn.allFinite() ||
        std::fabs(a.dir_rtn.norm() - 1.0) > 1e-9) {
      return Status::kBadForceModel;
    }
  }
  return Status::kOk;
}

double mass_at(const ForceModel& f, const double t_s) noexcept {
  if (!f.arc.active) return f.mass_kg;
  const double mdot = f.arc.thrust_n / (f.arc.isp_s * kG0);  // rocket equation mass flow [kg/s]
  return f.arc.mass_start_kg - mdot * (t_s - f.arc.t_start_s);
}

Vec3 force_acceleration(const ForceModel& f, const double t_s, const Vec3& r_eci,
                        const Vec3& v_eci) noexcept {
  Vec3 a_eci = zonal_acceleration(r_eci, zonal_degree(f.gravity), f.mu, f.r_ref);
  if (!f.accel_rtn_mps2.isZero(0.0)) {
    a_eci += rtn_frame(r_eci, v_eci).to_eci(f.accel_rtn_mps2);  // osculating RTN (Vallado §3.3)
  }
  const bool need_sun = f.srp || f.third_body || f.drag == DragModel::kHarrisPriester;
  if (!need_sun && f.drag == DragModel::kNone && !f.arc.active) return a_eci;

  const double mass = mass_at(f, t_s);
  const double jd_tt = f.jd_tt_epoch + t_s / 86400.0;
  const Vec3 r_sun = need_sun ? sun_position_eci(jd_tt) : Vec3::Zero();
  if (f.drag != DragModel::kNone && f.area_m2 > 0.0) {
    // Co-rotating atmosphere: v_rel = v - omega_E x r (Vallado §8.6.2, M&G eq. 3.98).
    const Vec3 omega(0.0, 0.0, kOmegaEarth);
    const Vec3 v_rel = v_eci - omega.cross(r_eci);
    const double rho = f.drag == DragModel::kExponential
                           ? exponential_density(r_eci.norm() - kREarth)
                           : harris_priester_density(r_eci, r_sun, f.hp_exponent);
    // a = -1/2 rho (Cd A / m) |v_rel| v_rel (M&G eq. 3.97).
    a_eci += -0.5 * rho * f.cd * f.area_m2 / mass * v_rel.norm() * v_rel;
  }
  if (f.srp && f.area_m2 > 0.0) a_eci += srp_acceleration(r_eci, r_sun, f.cr * f.area_m2 / mass);
  if (f.third_body) {
    a_eci += third_body_acceleration(r_eci, r_sun, kMuSun);
    a_eci += third_body_acceleration(r_eci, moon_position_eci(jd_tt), kMuMoon);
  }
  if (f.arc.active) {
    const Vec3 a_thrust = (f.arc.thrust_n / mass) * f.arc.dir_rtn;
    a_eci += f.arc.inertial ? a_thrust : rtn_frame(r_eci, v_eci).to_eci(a_thrust);
  }
  return a_eci;
}

Vec6 Propagator::Rhs::operator()(const double t, const Vec6& y) const noexcept {
  Vec6 dy;
  dy.head<3>() = y.tail<3>();
  dy.tail<3>() = force_acceleration(*force, t, y.head<3>(), y.tail<3>());
  return dy;
}

Propagator::Propagator() noexcept = default;

Propagator::Propagator(const ForceModel& force, const PropagatorOptions& options) noexcept
    : force_(force), options_(options) {}

Status Propagator::reset(const CartesianState& s0, const double t0_s) noexcept {
  ready_ = false;
  if (!std::isfinite(t0_s)) return Status::kNonFinite;
  const Status sf = check_force_model(force_);
  if (!ok(sf)) return sf;
  const Status sc = check_cartesian(s0, force_.mu);  // finiteness, |r| >= R_E / 2
  if (!ok(sc)) return sc;
  const Status so = dop_.configure(options_.rtol, options_.atol, options_.max_steps);
  if (!ok(so)) return so;
  Vec6 y0;
  y0 << s0.r_eci, s0.v_eci;
  const Status sr = dop_.reset(t0_s, y0);
  if (!ok(sr)) return sr;
  ready_ = true;
  return Status::kOk;
}

Status Propagator::change_force_model(const ForceModel& force) noexcept {
  if (!ready_) return Status::kBadRadius;
  const CartesianState s = state();
  const double t = time();
  const ForceModel previous = force_;
  force_ = force;
  const Status st = reset(s, t);
  if (!ok(st)) {
    force_ = previous;  // a rejected model changes nothing
    const Status back = reset(s, t);
    (void)back;  // the previous model was valid, so this cannot fail
  }
  return st;
}

Status Propagator::check_state() const noexcept {
  const Vec6& y = dop_.state();
  if (!y.allFinite()) return Status::kNonFinite;
  if (!(y.head<3>().norm() >= 0.5 * kREarth)) return Status::kBadRadius;
  return Status::kOk;
}

Status Propagator::propagate_to(const double t_s) noexcept {
  if (!ready_) return Status::kBadRadius;
  if (!std::isfinite(t_s)) return Status::kNonFinite;
  const Rhs rhs{&force_};
  const Status sb = dop_.begin(rhs, t_s);
  if (!ok(sb)) return sb;
  // One accepted step per iteration, each using at least one attempt of the max_steps budget
  // (advance() returns kMaxStepsExceeded when it is spent), so max_steps bounds the loop.
  // The radius is checked after every step: a trajectory that dives below R_E/2 has left the
  // domain of the gravity model even if it would come out again.
  for (long i = 0; i < options_.max_steps && !dop_.done(); ++i) {
    const Status s = dop_.advance(rhs);
    if (!ok(s)) return s;
    const Status sc = check_state();
    if (!ok(sc)) return sc;
  }
  return dop_.done() ? Status::kOk : Status::kMaxStepsExceeded;
}

Status Propagator::propagate_through(const double* const t_s, const std::size_t n,
                                     CartesianState* const out) noexcept {
  if (!ready_) return Status::kBadRadius;
  if (n == 0) return Status::kOk;
  if (t_s == nullptr || out == nullptr) return Status::kBadDuration;
  // Validate the whole grid first so that bad input changes nothing.
  const double t0 = dop_.time();
  const double dir = t_s[n - 1] >= t0 ? 1.0 : -1.0;
  double prev = t0;
  for (std::size_t i = 0; i < n; ++i) {
    if (!std::isfinite(t_s[i])) return Status::kNonFinite;
    if ((t_s[i] - prev) * dir < 0.0) return Status::kBadDuration;
    prev = t_s[i];
  }
  const Rhs rhs{&force_};
  const double t_end = t_s[n - 1];
  std::size_t next = 0;
  Vec6 y;
  // Samples at the start time need no step.
  while (next < n && t_s[next] == t0) {
    out[next].r_eci = dop_.state().head<3>();
    out[next].v_eci = dop_.state().tail<3>();
    ++next;
  }
  // The same steps as propagate_to(t_end), one accepted step at a time; every advance() uses
  // at least one attempt of the max_steps budget, so the loop is bounded by it.
  const Status sb = dop_.begin(rhs, t_end);
  if (!ok(sb)) return sb;
  while (next < n) {
    const Status s = dop_.advance(rhs);
    if (!ok(s)) return s;
    const Status sc = check_state();
    if (!ok(sc)) return sc;
    const double t_now = dop_.time();
    while (next < n && (t_now - t_s[next]) * dir >= 0.0) {
      const Status si = dop_.interpolate(rhs, t_s[next], &y);
      if (!ok(si)) return si;
      out[next].r_eci = y.head<3>();
      out[next].v_eci = y.tail<3>();
      ++next;
    }
  }
  return Status::kOk;
}

Status Propagator::interpolate(const double t_s, CartesianState* const out) noexcept {
  if (!ready_) return Status::kBadRadius;
  if (out == nullptr) return Status::kBadDuration;
  const Rhs rhs{&force_};
  Vec6 y;
  const Status s = dop_.interpolate(rhs, t_s, &y);
  if (!ok(s)) return s;
  out->r_eci = y.head<3>();
  out->v_eci = y.tail<3>();
  return Status::kOk;
}

CartesianState Propagator::state() const noexcept {
  CartesianState s;
  s.r_eci = dop_.state().head<3>();
  s.v_eci = dop_.state().tail<3>();
  return s;
}

PropagatorStats Propagator::stats() const noexcept {
  const Dop853Stats& d = dop_.stats();
  return PropagatorStats{d.steps_accepted, d.steps_rejected, d.rhs_evals};
}

Status propagate(const CartesianState& s0, const double duration_s, const ForceModel& force,
                 const PropagatorOptions& options, CartesianState* const out,
                 PropagatorStats* const stats) {
  if (!std::isfinite(duration_s) || duration_s < 0.0) return Status::kBadDuration;
  if (out == nullptr) return Status::kBadDuration;
  Propagator prop(force, options);
  Status s = prop.reset(s0, 0.0);
  if (ok(s)) s = prop.propagate_to(duration_s);
  if (stats != nullptr) *stats = prop.stats();
  if (!ok(s)) return s;
  *out = prop.state();
  return Status::kOk;
}

}  // namespace cubecorr::sim
