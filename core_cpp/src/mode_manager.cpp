// Mode manager (mode_manager.hpp).
#include "cubecorr/mode_manager.hpp"

namespace cubecorr {

void ModeManager::reset() noexcept {
  mode_ = FswMode::kSafe;
  counters_ = ModeCounters{};
}

Status ModeManager::request(const FswMode to, const bool plan_valid) noexcept {
  if (to == mode_) return Status::kOk;
  bool allowed = false;
  switch (to) {
    case FswMode::kSafe: allowed = true; break;
    case FswMode::kStandby: allowed = plan_valid; break;
    case FswMode::kManeuver: allowed = plan_valid && mode_ == FswMode::kStandby; break;
  }
  if (!allowed) {
    ++counters_.refusals;
    return Status::kTcModeRefused;
  }
  mode_ = to;
  ++counters_.transitions;
  return Status::kOk;
}

void ModeManager::plan_lost() noexcept {
  if (mode_ != FswMode::kSafe) {
    mode_ = FswMode::kSafe;
    ++counters_.transitions;
  }
}

}  // namespace cubecorr
