// Achieved-dv estimate of a flown arc (arc_estimate.hpp).
#include "cubecorr/arc_estimate.hpp"

#include <cmath>

#include "cubecorr/constants.hpp"
#include "cubecorr/gve.hpp"
#include "cubecorr/mean_osc.hpp"

namespace cubecorr {

Vec6 element_error(const MeanElements& estimate, const MeanElements& planned) noexcept {
  Vec6 e;
  e << estimate.a - planned.a, estimate.ex - planned.ex, estimate.ey - planned.ey,
      estimate.i - planned.i, wrap_pi(estimate.raan - planned.raan),
      wrap_pi(estimate.u - planned.u);
  return e;
}

Status estimate_achieved_dv(const Plan& plan, const int arc_index, const Vec6& err_before,
                            const Vec6& err_after, const Vec3& cmd_dv_rtn_mps,
                            Vec3* const achieved_dv_rtn_mps) noexcept {
  if (achieved_dv_rtn_mps == nullptr || arc_index < 0 || arc_index >= plan.n_arcs) {
    return Status::kFswBadArgument;
  }
  const BurnArc& arc = plan.arcs[static_cast<std::size_t>(arc_index)];
  MeanElements m{};
  Status s = propagate_plan(plan, arc.t_center_s, &m);
  if (!ok(s)) return s;
  QnsElements osc{};
  s = mean_to_osculating(m, &osc);
  if (!ok(s)) return s;
  Mat63 b{};
  s = gve_control_matrix(osc, &b);
  if (!ok(s)) return s;
  Eigen::Matrix<double, 5, 3> g = b.topRows<5>();
  Eigen::Matrix<double, 5, 1> w;
  w << 1.0, osc.a, osc.a, osc.a, osc.a * std::sin(osc.i);
  g = w.asDiagonal() * g;
  const Eigen::Matrix<double, 5, 1> de = w.asDiagonal() * (err_after - err_before).head<5>();
  const double v = std::sqrt(kMuEarth / osc.a);
  const double lambda = std::pow(kArcEstimateDamping * osc.a / v, 2);
  const Mat3 n = g.transpose() * g + lambda * Mat3::Identity();
  const Vec3 dv_err = n.ldlt().solve(g.transpose() * de);
  if (!dv_err.allFinite()) return Status::kNonFinite;
  *achieved_dv_rtn_mps = cmd_dv_rtn_mps + dv_err;
  return Status::kOk;
}

}  // namespace cubecorr
