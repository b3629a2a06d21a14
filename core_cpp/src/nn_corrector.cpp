// Learned correctors lstm / gru (nn_corrector.hpp).
#include "cubecorr/nn_corrector.hpp"

#include <cmath>

namespace cubecorr {
namespace {
constexpr double kSecondsPerKs = 1000.0;  // the network's timing output is in ks
}  // namespace

Status NnCorrector::init(const std::uint8_t* const blob, const std::size_t n,
                         const NnCorrectorConfig& cfg) noexcept {
  ready_ = false;
  if (!(std::isfinite(cfg.cap_fraction) && cfg.cap_fraction >= 0.0 &&
        std::isfinite(cfg.cap_abs_mps) && cfg.cap_abs_mps >= 0.0)) {
    return Status::kFswBadConfig;
  }
  Status s = net_.load(blob, n);
  if (!ok(s)) return s;
  if (cfg.residual) {
    s = feedback_.init(cfg.feedback);
    if (!ok(s)) return s;
  }
  if (net_.header().input_size != kNnFeatures || net_.header().output_size != kNnOutputs) {
    return Status::kNnBadShape;
  }
  cfg_ = cfg;
  ready_ = true;
  return Status::kOk;
}

Status NnCorrector::reset() noexcept { return ready_ ? net_.reset() : Status::kNnNotLoaded; }

const char* NnCorrector::name() const noexcept {
  return (ready_ && net_.header().cell == nn::CellType::kGru) ? "gru" : "lstm";
}

Status NnCorrector::decide(const DecisionInput& in, Adjustment* const out) noexcept {
  if (out == nullptr || in.plan == nullptr) return Status::kFswBadArgument;
  *out = Adjustment{};
  if (!ready_) return Status::kNnNotLoaded;
  Status s = Status::kOk;
  if (cfg_.residual) {
    // feedback's answer first: at coast and trim decisions it is the whole answer.
    s = feedback_.decide(in, out);
    if (!ok(s)) return s;
  }
  if (!in.before_arc || in.trim || in.arc_index < 0 || in.arc_index >= in.plan->n_arcs) {
    return Status::kOk;
  }
  s = nn_features(in, x_);
  if (!ok(s)) return s;
  s = net_.step(x_, kNnFeatures, y_, kNnOutputs);
  if (!ok(s)) return s;
  Vec3 dv(y_[0], y_[1], y_[2]);
  const double cap =
      cfg_.cap_fraction * in.plan->arcs[static_cast<std::size_t>(in.arc_index)].dv_rtn_mps.norm() +
      cfg_.cap_abs_mps;
  const double size = dv.norm();
  if (size > cap) dv *= cap / size;
  // Residual: feedback's correction plus the network's (out holds feedback's answer; zero in
  // the direct form), so a zero network output leaves feedback's answer bit for bit.
  out->dv_correction_rtn_mps += dv;
  out->timing_shift_s += y_[3] * kSecondsPerKs;
  return Status::kOk;
}

}  // namespace cubecorr
