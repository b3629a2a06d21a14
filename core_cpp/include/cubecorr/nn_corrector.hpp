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
// The direct (non-residual) learned correctors never request a re-plan.
//
// Residual policy (NnCorrectorConfig::residual; docs/learning.md "Residual on feedback"): the
// corrector owns a FeedbackCorrector and answers every decision with feedback's Adjustment
// (its re-plan requests, coast phase keeping and terminal trims unchanged), and at a decision
// before an arc adds the network's capped output to feedback's dv correction and timing
// shift. The network then only learns what feedback's linear re-targeting misses: residual
// policy learning (Silver et al. 2018, arXiv:1812.06298; Johannink et al. 2019, ICRA,
// arXiv:1812.03201). With a zero network output the corrector is feedback, bit for bit.
// Which form a model was trained for is recorded in its export.json ("policy"), from which
// the ground sets the flag (ground/learned.py).
//
// Flight discipline: the network and the feedback corrector live inside the object (no heap
// after init), no exceptions.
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
  // Largest |network correction| = cap_fraction |dv_arc| + cap_abs_mps (in the residual form
  // the cap applies to the network's part, feedback's own part is capped by FeedbackConfig).
  double cap_fraction{1.0};
  double cap_abs_mps{0.5};  // [m/s]
  // Residual on feedback (above): false = the network's output is the whole correction.
  bool residual{false};
  FeedbackConfig feedback{};  // the owned feedback corrector's settings (residual only)
};

class NnCorrector final : public Corrector {
 public:
  // Loads the blob (FixedRnn::load; its Status on failure) and checks that the network takes
  // kNnFeatures inputs and gives kNnOutputs outputs (kNnBadShape otherwise); in the residual
  // form also initialises the feedback corrector (FeedbackCorrector::init's Status).
  Status init(const std::uint8_t* blob, std::size_t n, const NnCorrectorConfig& cfg) noexcept;
  // Zero recurrent state, as at the start of an episode.
  Status reset() noexcept;
  Status decide(const DecisionInput& in, Adjustment* out) noexcept override;
  const char* name() const noexcept override;
  const nn::FixedRnn& network() const noexcept { return net_; }
  const NnCorrectorConfig& config() const noexcept { return cfg_; }
  bool residual() const noexcept { return ready_ && cfg_.residual; }

 private:
  nn::FixedRnn net_{};
  FeedbackCorrector feedback_{};
  NnCorrectorConfig cfg_{};
  bool ready_{false};
  double x_[kNnFeatures]{};
  double y_[kNnOutputs]{};
};

}  // namespace cubecorr
