// CRC-32 as in IEEE 802.3, zlib and PNG: reflected polynomial 0xEDB88320, initial value and
// final XOR 0xFFFFFFFF (check value of "123456789" = 0xCBF43926, Python's zlib.crc32). The
// flight blob (flight_blob.hpp) carries one over all of its bytes.
#pragma once

#include <cstddef>
#include <cstdint>

namespace cubecorr {

// CRC-32 of n bytes. Table-driven (a 1 KiB constexpr table in the .cpp), no recursion, one pass.
std::uint32_t crc32(const std::uint8_t* data, std::size_t n);

}  // namespace cubecorr
