// Flight-software modes of the HIL process (docs/hil.md "Modes").
//
//   SAFE      the boot mode. No thrust, no tick: configuration, target and model blob may be
//             loaded here, and only here.
//   STANDBY   navigation: the tick runs (EKF, decisions) but every thrust command is inhibited
//             and counted.
//   MANEUVER  the tick runs and its thrust commands go out.
//
// Transitions: to SAFE always; SAFE -> STANDBY and STANDBY -> MANEUVER only with a valid plan
// and target (FlightSoftware started); MANEUVER -> STANDBY always; SAFE -> MANEUVER is refused
// (through STANDBY, so a ground operator sees navigation converge before arming the thruster).
// A refused request leaves the mode as it was and is counted.
#pragma once

#include <cstdint>

#include "cubecorr/status.hpp"

namespace cubecorr {

enum class FswMode : std::uint8_t { kSafe = 0, kStandby = 1, kManeuver = 2 };
inline constexpr std::uint8_t kFswModeCount = 3;

struct ModeCounters {
  std::uint32_t transitions{0};
  std::uint32_t refusals{0};
};

class ModeManager {
 public:
  void reset() noexcept;  // SAFE, counters zero
  // kOk (also for the mode already held), kTcModeRefused for a forbidden transition.
  Status request(FswMode to, bool plan_valid) noexcept;
  // A valid plan lost (e.g. a failed reload) forces SAFE.
  void plan_lost() noexcept;
  FswMode mode() const noexcept { return mode_; }
  bool tick_allowed() const noexcept { return mode_ != FswMode::kSafe; }
  bool thrust_allowed() const noexcept { return mode_ == FswMode::kManeuver; }
  bool load_allowed() const noexcept { return mode_ == FswMode::kSafe; }
  const ModeCounters& counters() const noexcept { return counters_; }

 private:
  FswMode mode_{FswMode::kSafe};
  ModeCounters counters_{};
};

}  // namespace cubecorr
