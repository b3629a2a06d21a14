// The learned correctors `lstm` and `gru`: the flight blob's fixed-point network (lstm_fixed.hpp)
// behind the tick's Corrector interface (corrector.hpp). docs/learning.md.
//
// At every decision before an arc the corrector builds the feature vector (nn_features.hpp),
// advances the network one step (its recurrent state carries the episode) and maps the four
// outputs to an Adjustment: dv correction in RTN [m/s] (outputs 0-2) and timing shift
// (output 3, in ks: all four outputs then have the same O(0.1) scale). The exported network already produces physical units (the dataset's label and
// feature normalisation are folded into its weights; docs/learning.md). Coast decisions leave
// the plan unchanged and do not step the network: the training sequences hold before-arc
// decisions only. The correction is capped like feedback's (cap_fraction |dv_arc| +
// cap_abs_mps), so that an input far outside the training data cannot command a large burn.
// The learned correctors never request a re-plan.
//
// Flight discipline: the network lives inside the object (no heap after init), no exceptions.
#pragma once

#include <cstddef>
#include <cstdint>

#include "cubecorr/corrector.hpp"
#include "cubecorr/lstm_fixed.hpp"
#include "cubecorr/nn_features.hpp"
#include "cubecorr/status.hpp"

namespace cubecorr {

inline constexpr int kNnOutputs = 4;  // dv_r, dv_t, dv_n [m/s], timing shift [s]

struct NnCorrectorConfig {
  double cap_fraction{1.0};  // largest |correction| = cap_fraction |dv_arc| + cap_abs_mps
  double cap_abs_mps{0.5};   // [m/s]
};

class NnCorrector final : public Corrector {
 public:
  // Loads the blob (FixedRnn::load; its Status on failure) and checks that the network takes
  // kNnFeatures inputs and gives kNnOutputs outputs (kNnBadShape otherwise).
  Status init(const std::uint8_t* blob, std::size_t n, const NnCorrectorConfig& cfg) noexcept;
  // Zero recurrent state, as at the start of an episode.
  Status reset() noexcept;
  Status decide(const DecisionInput& in, Adjustment* out) noexcept override;
  const char* name() const noexcept override;
  const nn::FixedRnn& network() const noexcept { return net_; }
  const NnCorrectorConfig& config() const noexcept { return cfg_; }

 private:
  nn::FixedRnn net_{};
  NnCorrectorConfig cfg_{};
  bool ready_{false};
  double x_[kNnFeatures]{};
  double y_[kNnOutputs]{};
};

}  // namespace cubecorr
