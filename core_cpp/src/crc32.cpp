// CRC-32 (IEEE 802.3 / zlib), byte-at-a-time with a 256-entry table built at compile time.
#include "cubecorr/crc32.hpp"

#include <array>

namespace cubecorr {

namespace {

// Reflected form of the IEEE 802.3 polynomial 0x04C11DB7 (Sarwate's table algorithm, CACM 1988).
constexpr std::uint32_t kCrc32Poly = 0xEDB88320u;

constexpr std::array<std::uint32_t, 256> make_table() {
  std::array<std::uint32_t, 256> t{};
  for (std::uint32_t b = 0; b < 256u; ++b) {
    std::uint32_t c = b;
    for (int k = 0; k < 8; ++k) c = (c & 1u) ? (kCrc32Poly ^ (c >> 1)) : (c >> 1);
    t[b] = c;
  }
  return t;
}

constexpr std::array<std::uint32_t, 256> kTable = make_table();

}  // namespace

std::uint32_t crc32(const std::uint8_t* data, const std::size_t n) {
  std::uint32_t c = 0xFFFFFFFFu;
  for (std::size_t k = 0; k < n; ++k) c = kTable[(c ^ data[k]) & 0xFFu] ^ (c >> 8);
  return c ^ 0xFFFFFFFFu;
}

}  // namespace cubecorr
