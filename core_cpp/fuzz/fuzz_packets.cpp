// libFuzzer target: the HIL packet decoder and telecommand handler (fsw_node.hpp) under
// hostile input (docs/hil.md "Fuzzing"). Build with clang -fsanitize=fuzzer,address,undefined
// (CMake option CUBECORR_BUILD_FUZZ).
//
// Input: a sequence of datagrams, each a 2-octet big-endian length then that many octets, fed
// to one node in order, so that sequence counts, modes and blob uploads are explored across
// packets. The first octet of the input is a mode byte: its low bit set means "repair the CRC
// of every datagram before delivery", so that the fuzzer reaches the handlers behind the CRC
// check instead of spending its time on random CRC failures.
#include <cstddef>
#include <cstdint>
#include <cstring>

#include "cubecorr/crc16.hpp"
#include "cubecorr/fsw_node.hpp"
#include "cubecorr/space_packet.hpp"

namespace {
cubecorr::FswNode g_node;
constexpr int kMaxDatagrams = 64;
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return 0;
  const bool fix_crc = (data[0] & 1U) != 0;
  std::size_t pos = 1;
  g_node.reset();
  static std::uint8_t pkt[cubecorr::kSpMaxPacketSize + 16];
  static std::uint8_t out[cubecorr::kSpMaxPacketSize];
  for (int k = 0; k < kMaxDatagrams && pos + 2 <= size; ++k) {
    std::size_t n = (static_cast<std::size_t>(data[pos]) << 8) | data[pos + 1];
    pos += 2;
    if (n > size - pos) n = size - pos;
    if (n > sizeof pkt) n = sizeof pkt;
    std::memcpy(pkt, data + pos, n);
    pos += n;
    if (fix_crc && n >= cubecorr::kSpHeaderSize + cubecorr::kSpCrcSize) {
      const std::uint16_t crc = cubecorr::crc16_ccitt(pkt, n - 2);
      pkt[n - 2] = static_cast<std::uint8_t>(crc >> 8);
      pkt[n - 1] = static_cast<std::uint8_t>(crc & 0xFFU);
    }
    std::size_t out_len = 0;
    g_node.handle(pkt, n, out, sizeof out, &out_len);
    // A reply must itself be a well-formed packet.
    if (out_len > 0) {
      cubecorr::SpacePacketView v;
      if (cubecorr::sp_decode(out, out_len, &v) != cubecorr::Status::kOk) __builtin_trap();
    }
    if (g_node.shutdown_requested()) break;
  }
  return 0;
}
