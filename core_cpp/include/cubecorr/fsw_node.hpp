// The HIL flight-software node: one received datagram in, at most one reply out (docs/hil.md,
// docs/packets.md). It owns the flight-software tick (fsw_tick.hpp), the correctors, the mode
// manager and the link state, and is what the cubecorr-fsw process (core_cpp/apps/) and the
// packet fuzzer (core_cpp/fuzz/) drive; the sockets stay in the app.
//
// For each datagram:
//   1. sp_decode (length, version, CRC-16): a failure is counted (rx_crc_errors or
//      rx_malformed) and dropped silently: its header cannot be trusted enough to answer.
//   2. Telemetry-type packets are not for the FSW (rx_malformed). An unknown APID is counted and
//      answered with housekeeping that names the rejection.
//   3. The per-APID sequence count (sequence_check.hpp). A duplicate of the packet the last
//      reply answered (same APID, count and CRC) is a retransmission after a lost reply: the
//      cached reply is sent again and nothing runs twice. Any other duplicate and every packet
//      behind the last accepted one (reordered, replayed) is counted and dropped.
//   4. The handler of the APID. Time sync and GNSS run one tick (in STANDBY and MANEUVER; a
//      thrust command is sent only in MANEUVER) and are answered with a thrust-command packet;
//      every other packet is answered with housekeeping. A rejected telecommand (bad length,
//      non-finite or out-of-range field, not allowed in this mode) changes nothing but the
//      counters and leaves the mode as it was.
//
// No heap, no exceptions, fixed loop bounds. The object is large (the tick's planner and plan
// buffers plus a kHilMaxBlobBytes blob buffer): give it static storage.
#pragma once

#include <cstddef>
#include <cstdint>

#include "cubecorr/corrector.hpp"
#include "cubecorr/fsw_tick.hpp"
#include "cubecorr/hil_packets.hpp"
#include "cubecorr/mode_manager.hpp"
#include "cubecorr/nn_corrector.hpp"
#include "cubecorr/sequence_check.hpp"
#include "cubecorr/space_packet.hpp"
#include "cubecorr/status.hpp"

namespace cubecorr {

// Largest model blob the node accepts [octets]: the 3 x 128 int8 LSTM of the paper's Table 1
// (flight_blob.hpp limits) is about 350 kB.
inline constexpr std::size_t kHilMaxBlobBytes = 512U * 1024U;

// Link and telecommand counters since boot (reported in housekeeping, docs/packets.md).
struct HilCounters {
  std::uint32_t rx_datagrams{0};
  std::uint32_t rx_accepted{0};         // passed CRC, header and sequence checks
  std::uint32_t rx_malformed{0};        // truncated, bad header, bad length, TM type
  std::uint32_t rx_crc_errors{0};
  std::uint32_t rx_unknown_apid{0};
  std::uint32_t rx_bad_payload{0};      // payload length wrong for the APID
  std::uint32_t seq_duplicates{0};      // same count as the last accepted on its APID
  std::uint32_t seq_out_of_order{0};    // behind the last accepted: reordered or replayed
  std::uint32_t seq_gaps{0};            // count jumped forward (packets lost upstream)
  std::uint32_t retransmits_answered{0};  // duplicates answered from the reply cache
  std::uint32_t tc_accepted{0};
  std::uint32_t tc_rejected{0};
  std::uint32_t ticks_refused_mode{0};  // time sync / GNSS in SAFE or without a plan
  std::uint32_t commands_inhibited{0};  // thrust commands held back in STANDBY
  std::uint32_t thruster_reports{0};
  std::uint32_t thruster_failures{0};   // reports of an arc that did not fire
  std::uint32_t blob_segments{0};
  std::uint16_t last_reject_apid{0};
  Status last_reject_status{Status::kOk};
};

class FswNode {
 public:
  // Boot state: SAFE, nothing configured, counters zero, no shutdown requested.
  void reset() noexcept;
  // One datagram. out must hold kSpMaxPacketSize octets; *out_len = 0 when nothing is sent.
  void handle(const std::uint8_t* in, std::size_t n, std::uint8_t* out, std::size_t cap,
              std::size_t* out_len) noexcept;
  bool shutdown_requested() const noexcept { return shutdown_; }
  FswMode mode() const noexcept { return modes_.mode(); }
  bool configured() const noexcept { return configured_; }
  bool plan_valid() const noexcept { return configured_ && fsw_.started(); }
  bool blob_loaded() const noexcept { return blob_loaded_; }
  const HilCounters& counters() const noexcept { return counters_; }
  const FlightSoftware& fsw() const noexcept { return fsw_; }
  // The housekeeping payload as it would be sent now (echo fields zero).
  HousekeepingPayload housekeeping() const noexcept;

 private:
  Status on_tick(std::uint16_t apid, const SpacePacketView& p, ThrustCommandPayload* reply) noexcept;
  Status on_thruster_status(const SpacePacketView& p) noexcept;
  Status on_load_config(const SpacePacketView& p) noexcept;
  Status on_load_target(const SpacePacketView& p) noexcept;
  Status on_set_mode(const SpacePacketView& p) noexcept;
  Status on_blob_segment(const SpacePacketView& p) noexcept;
  Status on_shutdown(const SpacePacketView& p) noexcept;
  void reply_housekeeping(const SpacePacketView& p, Status s, std::uint8_t* out,
                          std::size_t cap, std::size_t* out_len) noexcept;
  void send(std::uint16_t apid, const std::uint8_t* payload, std::size_t n, std::uint8_t* out,
            std::size_t cap, std::size_t* out_len) noexcept;
  void count_result(std::uint16_t apid, Status s) noexcept;

  FlightSoftware fsw_{};
  OpenLoopCorrector open_loop_{};
  FeedbackCorrector feedback_{};
  // The learned corrector, loaded from blob_ by a load configuration with corrector 2: it holds
  // its own copy of the network, so a later upload changes nothing until the next one.
  NnCorrector nn_{};
  ModeManager modes_{};
  SequenceChecker seq_{};
  HilCounters counters_{};
  bool configured_{false};
  bool shutdown_{false};
  std::uint16_t tm_seq_[2]{0, 0};  // thrust command, housekeeping
  // Reply cache: the packet the last reply answered and that reply.
  bool have_last_{false};
  std::uint16_t last_apid_{0};
  std::uint16_t last_seq_{0};
  std::uint16_t last_crc_{0};
  std::size_t last_reply_len_{0};
  std::uint8_t last_reply_[kSpMaxPacketSize]{};
  // Blob upload.
  std::uint8_t blob_[kHilMaxBlobBytes]{};
  std::uint32_t blob_total_{0};
  std::uint32_t blob_received_{0};
  bool blob_in_progress_{false};
  bool blob_loaded_{false};
  Status blob_status_{Status::kNnNotLoaded};
  std::uint32_t blob_crc32_{0};
};

}  // namespace cubecorr
