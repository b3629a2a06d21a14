// Per-APID CCSDS sequence-count check of the HIL link (docs/packets.md "Sequence counts").
//
// The 14-bit count (CCSDS 133.0-B-2 §4.1.3.4.3) of each source APID must advance. With d the
// forward distance (seq - last) mod 16384:
//   d == 0          duplicate of the last accepted packet (a retransmission or a replay);
//   1 <= d < 8192   new (d > 1: d - 1 packets were lost, counted as a gap);
//   d >= 8192       behind the last accepted: out of order or replayed, dropped.
// The first packet on an APID is always new.
#pragma once

#include <cstdint>

namespace cubecorr {

enum class SeqVerdict : std::uint8_t { kNew = 0, kDuplicate = 1, kOutOfOrder = 2 };

inline constexpr int kSeqSlots = 16;  // APIDs tracked (fsw_node.hpp maps each to a slot)

class SequenceChecker {
 public:
  void reset() noexcept;
  // The verdict for seq on slot (0..kSeqSlots-1); *gap = true when packets were skipped.
  SeqVerdict check(int slot, std::uint16_t seq, bool* gap) const noexcept;
  void accept(int slot, std::uint16_t seq) noexcept;

 private:
  std::uint16_t last_[kSeqSlots]{};
  bool seen_[kSeqSlots]{};
};

}  // namespace cubecorr
