// CRC-16/CCITT as the CCSDS Space Packet's packet error control field uses it (ECSS-E-ST-70-41C
// §B.1, the same CRC as the CCSDS TC frame error control field, CCSDS 232.0-B §4.1.4.2):
// polynomial x^16 + x^12 + x^5 + 1 (0x1021), initial value 0xFFFF, not reflected, no final XOR.
// Catalogue name CRC-16/IBM-3740 ("CCITT-FALSE"); check value of "123456789" = 0x29B1. The
// Python side computes it with fastcrc.crc16.ibm_3740 (ground/hil/packets.py).
#pragma once

#include <cstddef>
#include <cstdint>

namespace cubecorr {

inline constexpr std::uint16_t kCrc16Init = 0xFFFF;

// CRC of n bytes, table-driven (a 512-byte constexpr table in the .cpp), one pass.
std::uint16_t crc16_ccitt(const std::uint8_t* data, std::size_t n) noexcept;

}  // namespace cubecorr
