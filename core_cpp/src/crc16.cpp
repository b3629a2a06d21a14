// CRC-16/CCITT (crc16.hpp).
#include "cubecorr/crc16.hpp"

#include <array>

namespace cubecorr {

namespace {

constexpr std::uint16_t kPoly = 0x1021;

constexpr std::array<std::uint16_t, 256> make_table() {
  std::array<std::uint16_t, 256> t{};
  for (int b = 0; b < 256; ++b) {
    auto c = static_cast<std::uint16_t>(b << 8);
    for (int k = 0; k < 8; ++k) {
      c = static_cast<std::uint16_t>((c & 0x8000U) ? ((c << 1) ^ kPoly) : (c << 1));
    }
    t[static_cast<std::size_t>(b)] = c;
  }
  return t;
}

constexpr std::array<std::uint16_t, 256> kTable = make_table();

}  // namespace

std::uint16_t crc16_ccitt(const std::uint8_t* data, const std::size_t n) noexcept {
  std::uint16_t crc = kCrc16Init;
  for (std::size_t k = 0; k < n; ++k) {
    const auto idx = static_cast<std::size_t>(((crc >> 8) ^ data[k]) & 0xFFU);
    crc = static_cast<std::uint16_t>((crc << 8) ^ kTable[idx]);
  }
  return crc;
}

}  // namespace cubecorr
