// Feature vector of the correction network (nn_features.hpp).
#include "cubecorr/nn_features.hpp"

#include <cmath>

#include "cubecorr/arc_estimate.hpp"

namespace cubecorr {
namespace {

constexpr double kPerKm = 1e-3;      // m -> km
constexpr double kPerMrad = 1e3;     // rad -> mrad
constexpr double kPerE4 = 1e4;       // e-vector component -> units of 1e-4
constexpr double kPerKs = 1e-3;      // s -> ks
constexpr double kPerDay = 1.0 / 86400.0;  // s -> days

constexpr const char* kNames[kNnFeatures] = {
    "da_km", "dex_e4", "dey_e4", "di_mrad", "draan_mrad", "du_mrad",
    "wp_da_km", "wp_dex_e4", "wp_dey_e4", "wp_di_mrad", "wp_draan_mrad", "wp_du_mrad",
    "t_to_burn_ks",
    "bias_1_mrad", "bias_2_mrad", "bias_sigma_1_mrad", "bias_sigma_2_mrad",
    "dv_cmd_r_mps", "dv_cmd_t_mps", "dv_cmd_n_mps",
    "dv_ach_r_mps", "dv_ach_t_mps", "dv_ach_n_mps",
    "t_to_end_days",
    "dv_next_r_mps", "dv_next_t_mps", "dv_next_n_mps",
};

void put_elements(const Vec6& e, double* out) noexcept {
  out[0] = e(0) * kPerKm;
  out[1] = e(1) * kPerE4;
  out[2] = e(2) * kPerE4;
  out[3] = e(3) * kPerMrad;
  out[4] = e(4) * kPerMrad;
  out[5] = e(5) * kPerMrad;
}

}  // namespace

const char* nn_feature_name(const int k) noexcept {
  return (k >= 0 && k < kNnFeatures) ? kNames[k] : "";
}

Status nn_features(const DecisionInput& in, double* const out) noexcept {
  if (out == nullptr || in.plan == nullptr) return Status::kFswBadArgument;
  put_elements(element_error(in.estimate, in.planned), out);
  if (in.arc_index >= 0) {
    put_elements(element_error(in.next_waypoint, in.planned), out + 6);
  } else {
    for (int k = 6; k < 12; ++k) out[k] = 0.0;
  }
  out[12] = in.time_to_next_burn_s * kPerKs;
  for (int k = 0; k < 2; ++k) {
    out[13 + k] = in.bias_rad(k) * kPerMrad;
    out[15 + k] = in.bias_sigma_rad(k) * kPerMrad;
  }
  for (int k = 0; k < 3; ++k) {
    out[17 + k] = in.last_cmd_dv_rtn_mps(k);
    out[20 + k] = in.have_last_achieved ? in.last_achieved_dv_rtn_mps(k) : 0.0;
    out[24 + k] = in.arc_index >= 0 ? in.next_arc_dv_rtn_mps(k) : 0.0;
  }
  out[23] = in.time_to_window_end_s * kPerDay;
  for (int k = 0; k < kNnFeatures; ++k) {
    if (!std::isfinite(out[k])) return Status::kNonFinite;
  }
  return Status::kOk;
}

}  // namespace cubecorr
