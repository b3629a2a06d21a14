// CCSDS Space Packet codec (space_packet.hpp).
#include "cubecorr/space_packet.hpp"

#include <cstring>

#include "cubecorr/crc16.hpp"

namespace cubecorr {

Status sp_encode(const SpacePacketHeader& h, const std::uint8_t* payload, const std::size_t n,
                 std::uint8_t* out, const std::size_t cap, std::size_t* written) noexcept {
  if (out == nullptr || written == nullptr || (n > 0 && payload == nullptr)) {
    return Status::kPktBufferTooSmall;
  }
  if (h.apid > kSpMaxApid || h.seq_count >= kSpSeqModulo) return Status::kTcBadValue;
  const std::size_t total = kSpHeaderSize + n + kSpCrcSize;
  if (n > kSpMaxPayload || total > cap) return Status::kPktBufferTooSmall;
  const auto type_bit = static_cast<unsigned>(h.type) & 1U;
  const auto flags = static_cast<unsigned>(h.seq_flags) & 3U;
  const auto data_len = static_cast<unsigned>(n + kSpCrcSize - 1);
  out[0] = static_cast<std::uint8_t>((type_bit << 4) | ((h.apid >> 8) & 0x07U));
  out[1] = static_cast<std::uint8_t>(h.apid & 0xFFU);
  out[2] = static_cast<std::uint8_t>((flags << 6) | ((h.seq_count >> 8) & 0x3FU));
  out[3] = static_cast<std::uint8_t>(h.seq_count & 0xFFU);
  out[4] = static_cast<std::uint8_t>((data_len >> 8) & 0xFFU);
  out[5] = static_cast<std::uint8_t>(data_len & 0xFFU);
  if (n > 0) std::memcpy(out + kSpHeaderSize, payload, n);
  const std::uint16_t crc = crc16_ccitt(out, kSpHeaderSize + n);
  out[kSpHeaderSize + n] = static_cast<std::uint8_t>(crc >> 8);
  out[kSpHeaderSize + n + 1] = static_cast<std::uint8_t>(crc & 0xFFU);
  *written = total;
  return Status::kOk;
}

Status sp_decode(const std::uint8_t* buf, const std::size_t n, SpacePacketView* out) noexcept {
  if (buf == nullptr || out == nullptr || n < kSpHeaderSize + kSpCrcSize) {
    return Status::kPktTruncated;
  }
  const unsigned version = (buf[0] >> 5) & 0x07U;
  const bool sec_flag = ((buf[0] >> 3) & 0x01U) != 0;
  if (version != 0 || sec_flag) return Status::kPktBadHeader;
  const std::size_t data_len = (static_cast<std::size_t>(buf[4]) << 8) | buf[5];
  if (data_len + 1 + kSpHeaderSize != n || n > kSpMaxPacketSize) return Status::kPktBadLength;
  const std::uint16_t crc_rx = static_cast<std::uint16_t>((buf[n - 2] << 8) | buf[n - 1]);
  if (crc16_ccitt(buf, n - kSpCrcSize) != crc_rx) return Status::kPktBadCrc;
  SpacePacketView v;
  v.header.type = ((buf[0] >> 4) & 0x01U) != 0 ? PacketType::kTelecommand : PacketType::kTelemetry;
  v.header.apid = static_cast<std::uint16_t>(((buf[0] & 0x07U) << 8) | buf[1]);
  v.header.seq_flags = static_cast<SeqFlags>((buf[2] >> 6) & 0x03U);
  v.header.seq_count = static_cast<std::uint16_t>(((buf[2] & 0x3FU) << 8) | buf[3]);
  v.payload = buf + kSpHeaderSize;
  v.payload_len = n - kSpHeaderSize - kSpCrcSize;
  v.crc = crc_rx;
  *out = v;
  return Status::kOk;
}

}  // namespace cubecorr
