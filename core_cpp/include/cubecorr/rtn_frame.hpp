// The RTN (radial, transverse, normal) frame of a Cartesian state; Vallado 4th ed. §3.3 ("RSW"):
//   r_hat = r / |r|,  n_hat = (r x v) / |r x v|,  t_hat = n_hat x r_hat
// (t_hat is along-track for e = 0 and completes the right-handed set). The one place the flight
// core, the truth propagator and the EKF build it, so that their thrust directions agree bit for
// bit.
//
// Flight-usable: header-only, fixed-size Eigen, no heap, no exceptions. The caller guarantees
// |r| > 0 and |r x v| > 0 (a non-rectilinear orbit; every caller works on validated states):
// at either zero the frame is undefined and the result is not finite.
#pragma once

#include "cubecorr/types.hpp"

namespace cubecorr {

struct RtnFrame {
  Vec3 r_hat{Vec3::Zero()};  // radial unit vector, ECI
  Vec3 t_hat{Vec3::Zero()};  // transverse unit vector (n_hat x r_hat), ECI
  Vec3 n_hat{Vec3::Zero()};  // orbit-normal unit vector (along r x v), ECI
  double r_norm_m{0.0};      // |r| [m]
  double h_norm_m2ps{0.0};   // |r x v|, specific angular momentum [m^2/s]

  // An RTN vector in ECI: x_R r_hat + x_T t_hat + x_N n_hat.
  Vec3 to_eci(const Vec3& x_rtn) const noexcept {
    return x_rtn.x() * r_hat + x_rtn.y() * t_hat + x_rtn.z() * n_hat;
  }

  // The rotation ECI <- RTN: columns r_hat, t_hat, n_hat (its transpose maps ECI to RTN).
  Mat3 eci_from_rtn() const noexcept {
    Mat3 m;
    m.col(0) = r_hat;
    m.col(1) = t_hat;
    m.col(2) = n_hat;
    return m;
  }
};

inline RtnFrame rtn_frame(const Vec3& r_eci, const Vec3& v_eci) noexcept {
  RtnFrame f;
  const Vec3 h = r_eci.cross(v_eci);
  f.r_norm_m = r_eci.norm();
  f.h_norm_m2ps = h.norm();
  f.r_hat = r_eci / f.r_norm_m;
  f.n_hat = h / f.h_norm_m2ps;
  f.t_hat = f.n_hat.cross(f.r_hat);
  return f;
}

}  // namespace cubecorr
