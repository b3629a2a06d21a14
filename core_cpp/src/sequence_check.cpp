// Sequence-count check (sequence_check.hpp).
#include "cubecorr/sequence_check.hpp"

#include "cubecorr/space_packet.hpp"

namespace cubecorr {

void SequenceChecker::reset() noexcept {
  for (int k = 0; k < kSeqSlots; ++k) {
    last_[k] = 0;
    seen_[k] = false;
  }
}

SeqVerdict SequenceChecker::check(const int slot, const std::uint16_t seq,
                                  bool* gap) const noexcept {
  *gap = false;
  if (slot < 0 || slot >= kSeqSlots) return SeqVerdict::kOutOfOrder;
  if (!seen_[slot]) return SeqVerdict::kNew;
  const unsigned d = (static_cast<unsigned>(seq) + kSpSeqModulo - last_[slot]) % kSpSeqModulo;
  if (d == 0) return SeqVerdict::kDuplicate;
  if (d >= kSpSeqModulo / 2) return SeqVerdict::kOutOfOrder;
  *gap = d > 1;
  return SeqVerdict::kNew;
}

void SequenceChecker::accept(const int slot, const std::uint16_t seq) noexcept {
  if (slot < 0 || slot >= kSeqSlots) return;
  last_[slot] = static_cast<std::uint16_t>(seq % kSpSeqModulo);
  seen_[slot] = true;
}

}  // namespace cubecorr
