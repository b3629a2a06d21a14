// CCSDS Space Packet codec (CCSDS 133.0-B-2, Space Packet Protocol) with a CRC-16/CCITT packet
// error control field (crc16.hpp) as the last two octets of the packet data field, as the ECSS
// PUS standard places it (ECSS-E-ST-70-41C §7.4.3.1). Layout and the HIL packet set:
// docs/packets.md. The Python side encodes the same bytes with spacepackets (ground/hil).
//
// Primary header (6 octets, big-endian): version (3 bits, 0), type (1 bit: 0 TM, 1 TC),
// secondary header flag (1 bit; always 0 here: the time tag is in the payload), APID (11 bits),
// sequence flags (2 bits), sequence count (14 bits), packet data length (16 bits) = number of
// octets in the data field minus 1. The data field is payload + CRC (2 octets), and the CRC
// covers the header and the payload.
//
// No heap, no exceptions; every malformed datagram is a Status (and counted by the caller).
#pragma once

#include <cstddef>
#include <cstdint>

#include "cubecorr/status.hpp"

namespace cubecorr {

inline constexpr std::size_t kSpHeaderSize = 6;
inline constexpr std::size_t kSpCrcSize = 2;
// Largest packet of the HIL packet set (docs/packets.md), far below the CCSDS limit of 65542
// octets, so that buffers are small and a UDP datagram is never fragmented on loopback.
inline constexpr std::size_t kSpMaxPacketSize = 2048;
inline constexpr std::size_t kSpMaxPayload = kSpMaxPacketSize - kSpHeaderSize - kSpCrcSize;
inline constexpr std::uint16_t kSpMaxApid = 0x7FF;
inline constexpr std::uint16_t kSpSeqModulo = 0x4000;  // 14-bit sequence count

enum class PacketType : std::uint8_t { kTelemetry = 0, kTelecommand = 1 };
// CCSDS 133.0-B-2 §4.1.3.4.2.2.
enum class SeqFlags : std::uint8_t {
  kContinuation = 0,
  kFirst = 1,
  kLast = 2,
  kUnsegmented = 3
};

struct SpacePacketHeader {
  PacketType type{PacketType::kTelemetry};
  std::uint16_t apid{0};
  SeqFlags seq_flags{SeqFlags::kUnsegmented};
  std::uint16_t seq_count{0};  // 0..16383
};

// A decoded packet: the header and a view of the payload (CRC stripped) inside the datagram.
struct SpacePacketView {
  SpacePacketHeader header{};
  const std::uint8_t* payload{nullptr};
  std::size_t payload_len{0};
  std::uint16_t crc{0};  // the packet's error control field (identifies a retransmission)
};

// Writes header + payload + CRC into out[0..cap). kTcBadValue for an APID above 0x7FF or a
// sequence count above 16383; kPktBufferTooSmall when the packet does not fit in cap or in
// kSpMaxPacketSize. *written is set on success only.
Status sp_encode(const SpacePacketHeader& h, const std::uint8_t* payload, std::size_t n,
                 std::uint8_t* out, std::size_t cap, std::size_t* written) noexcept;

// Checks, in this order: at least header + CRC octets (kPktTruncated), version 0 and no
// secondary header (kPktBadHeader), the data length field against the datagram's length, which
// must hold exactly one packet (kPktBadLength), and the CRC (kPktBadCrc). *out is written only
// on success; its payload points into buf.
Status sp_decode(const std::uint8_t* buf, std::size_t n, SpacePacketView* out) noexcept;

}  // namespace cubecorr
