// libFuzzer target: the packet decoder alone (docs/hil.md "Fuzzing"). One input is a mode
// octet and one datagram; as in fuzz_packets.cpp, a mode octet with its low bit set repairs the
// datagram's CRC first, so that the fuzzer also reaches what lies behind the CRC check. It goes through the Space Packet decoder (space_packet.hpp), then through every
// payload codec of hil_packets.hpp whatever its APID, then through a freshly reset node
// (FswNode::handle) as the first packet of a session.
//
// fuzz_packets.cpp explores whole sessions, which reach the planner, the EKF and the tick and
// cost milliseconds an input under ASan; this target costs microseconds, so it covers the
// decoder's input space many times over. Properties checked besides the sanitizers:
// - a decoded view lies inside the datagram;
// - a header that decodes re-encodes (sp_encode) to a packet that decodes to the same header
//   and payload;
// - a payload that decodes re-encodes, and that encoding is a fixed point of decode + encode;
// - the node's reply, when it sends one, is a well-formed packet.
#include <cstddef>
#include <cstdint>
#include <cstring>

#include "cubecorr/crc16.hpp"
#include "cubecorr/fsw_node.hpp"
#include "cubecorr/hil_packets.hpp"
#include "cubecorr/space_packet.hpp"

namespace {

using namespace cubecorr;

FswNode g_node;

void require(const bool c) {
  if (!c) __builtin_trap();
}

template <class P>
void check_payload(const std::uint8_t* data, const std::size_t n) {
  P p{};
  if (!ok(decode_payload(data, n, &p))) return;
  std::uint8_t e1[kSpMaxPayload];
  std::uint8_t e2[kSpMaxPayload];
  std::size_t n1 = 0;
  std::size_t n2 = 0;
  require(ok(encode_payload(p, e1, sizeof e1, &n1)));
  require(n1 == n);
  P q{};
  require(ok(decode_payload(e1, n1, &q)));
  require(ok(encode_payload(q, e2, sizeof e2, &n2)));
  require(n2 == n1 && std::memcmp(e1, e2, n1) == 0);
}

void check_all_payloads(const std::uint8_t* data, const std::size_t n) {
  check_payload<TimeSyncPayload>(data, n);
  check_payload<GnssPayload>(data, n);
  check_payload<ThrusterStatusPayload>(data, n);
  check_payload<ThrustCommandPayload>(data, n);
  check_payload<HousekeepingPayload>(data, n);
  check_payload<LoadConfigPayload>(data, n);
  check_payload<LoadTargetPayload>(data, n);
  check_payload<SetModePayload>(data, n);
  check_payload<BlobSegmentPayload>(data, n);
  check_payload<RequestTelemetryPayload>(data, n);
  check_payload<ShutdownPayload>(data, n);
}

void check_packet(const std::uint8_t* buf, const std::size_t n) {
  SpacePacketView v;
  if (!ok(sp_decode(buf, n, &v))) return;
  require(v.payload >= buf && v.payload + v.payload_len <= buf + n);
  static std::uint8_t again[kSpMaxPacketSize];
  std::size_t m = 0;
  require(ok(sp_encode(v.header, v.payload, v.payload_len, again, sizeof again, &m)));
  require(m == n);
  SpacePacketView w;
  require(ok(sp_decode(again, m, &w)));
  require(w.header.type == v.header.type && w.header.apid == v.header.apid &&
          w.header.seq_flags == v.header.seq_flags && w.header.seq_count == v.header.seq_count);
  require(w.payload_len == v.payload_len &&
          std::memcmp(w.payload, v.payload, v.payload_len) == 0);
  check_all_payloads(v.payload, v.payload_len);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* input, std::size_t input_size) {
  if (input_size < 1 || input_size - 1 > kSpMaxPacketSize + 16) return 0;
  static std::uint8_t data[kSpMaxPacketSize + 16];
  const std::size_t size = input_size - 1;
  std::memcpy(data, input + 1, size);
  if ((input[0] & 1U) != 0 && size >= kSpHeaderSize + kSpCrcSize) {
    const std::uint16_t crc = crc16_ccitt(data, size - 2);
    data[size - 2] = static_cast<std::uint8_t>(crc >> 8);
    data[size - 1] = static_cast<std::uint8_t>(crc & 0xFFU);
  }
  check_packet(data, size);
  check_all_payloads(data, size);  // the codecs on raw octets too, header or not
  g_node.reset();
  static std::uint8_t out[kSpMaxPacketSize];
  std::size_t out_len = 0;
  g_node.handle(data, size, out, sizeof out, &out_len);
  if (out_len > 0) {
    SpacePacketView r;
    require(ok(sp_decode(out, out_len, &r)));
  }
  return 0;
}
