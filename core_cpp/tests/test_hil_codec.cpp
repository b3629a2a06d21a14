// Tests of the HIL packet codec (crc16.hpp, space_packet.hpp, hil_packets.hpp) against the
// shared vectors tests/data/ccsds_vectors.json, which tests/test_hil_packets.py checks against
// the Python codec (spacepackets + fastcrc): the two sides agree byte for byte.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "cubecorr/crc16.hpp"
#include "cubecorr/hil_packets.hpp"
#include "cubecorr/space_packet.hpp"

using namespace cubecorr;
using nlohmann::json;

namespace {

json load_vectors() {
  std::ifstream in(std::string(CUBECORR_SOURCE_DIR) + "/tests/data/ccsds_vectors.json");
  REQUIRE(in.good());
  return json::parse(in);
}

std::vector<std::uint8_t> unhex(const std::string& h) {
  std::vector<std::uint8_t> out;
  for (std::size_t k = 0; k + 1 < h.size(); k += 2) {
    out.push_back(static_cast<std::uint8_t>(std::stoi(h.substr(k, 2), nullptr, 16)));
  }
  return out;
}

// Fills a payload from the vector's named fields (x0 and p0 are JSON lists, taken in order).
struct JsonFill {
  const json& j;
  std::map<std::string, std::size_t> idx{};
  template <class T>
  void get(const char* n, T& x) {
    const json& v = j.at(n);
    x = v.is_array() ? v.at(idx[n]++).get<T>() : v.get<T>();
  }
  void u8(const char* n, std::uint8_t& x) { get(n, x); }
  void u16(const char* n, std::uint16_t& x) { get(n, x); }
  void u32(const char* n, std::uint32_t& x) { get(n, x); }
  void i32(const char* n, std::int32_t& x) { get(n, x); }
  void i64(const char* n, std::int64_t& x) { get(n, x); }
  void f64(const char* n, double& x) { get(n, x); }
};

template <class P>
void check_vector(const json& v) {
  const std::vector<std::uint8_t> want = unhex(v.at("hex").get<std::string>());
  const std::vector<std::uint8_t> extra = unhex(v.at("extra_hex").get<std::string>());
  P p{};
  JsonFill fill{v.at("fields")};
  visit(fill, p, static_cast<P*>(nullptr));
  // Encode from the named fields: the same bytes as the Python codec.
  std::uint8_t payload[kSpMaxPayload];
  std::size_t n = 0;
  REQUIRE(encode_payload(p, payload, sizeof payload, &n) == Status::kOk);
  REQUIRE(n + extra.size() <= sizeof payload);
  if (!extra.empty()) std::memcpy(payload + n, extra.data(), extra.size());
  SpacePacketHeader h;
  h.type = v.at("telecommand").get<bool>() ? PacketType::kTelecommand : PacketType::kTelemetry;
  h.apid = v.at("apid").get<std::uint16_t>();
  h.seq_flags = static_cast<SeqFlags>(v.at("seq_flags").get<int>());
  h.seq_count = v.at("seq_count").get<std::uint16_t>();
  std::uint8_t out[kSpMaxPacketSize];
  std::size_t written = 0;
  REQUIRE(sp_encode(h, payload, n + extra.size(), out, sizeof out, &written) == Status::kOk);
  REQUIRE(written == want.size());
  CHECK(std::memcmp(out, want.data(), written) == 0);
  // Decode the Python bytes: header fields, payload, and re-encoding gives them back.
  SpacePacketView view;
  REQUIRE(sp_decode(want.data(), want.size(), &view) == Status::kOk);
  CHECK(view.header.apid == h.apid);
  CHECK(view.header.type == h.type);
  CHECK(view.header.seq_flags == h.seq_flags);
  CHECK(view.header.seq_count == h.seq_count);
  P back{};
  REQUIRE(decode_payload(view.payload, view.payload_len - extra.size(), &back) == Status::kOk);
  std::uint8_t again[kSpMaxPayload];
  std::size_t m = 0;
  REQUIRE(encode_payload(back, again, sizeof again, &m) == Status::kOk);
  CHECK(m == n);
  CHECK(std::memcmp(again, payload, n) == 0);
  // One octet more or less is refused by the exact-length layout.
  if (extra.empty()) {
    P tmp{};
    CHECK(decode_payload(view.payload, view.payload_len + 1, &tmp) ==
          Status::kPktBadPayloadLength);
    if (n > 0) {
      CHECK(decode_payload(view.payload, view.payload_len - 1, &tmp) ==
            Status::kPktBadPayloadLength);
    }
  }
}

Status status_named(const std::string& s) {
  if (s == "pkt_bad_crc") return Status::kPktBadCrc;
  if (s == "pkt_bad_length") return Status::kPktBadLength;
  if (s == "pkt_truncated") return Status::kPktTruncated;
  if (s == "pkt_bad_header") return Status::kPktBadHeader;
  FAIL("unknown status name " << s);
  return Status::kOk;
}

}  // namespace

TEST_CASE("hil codec: CRC-16/CCITT check value (CRC catalogue, CRC-16/IBM-3740)") {
  const std::uint8_t msg[] = {'1', '2', '3', '4', '5', '6', '7', '8', '9'};
  CHECK(crc16_ccitt(msg, sizeof msg) == 0x29B1);
  const json j = load_vectors();
  CHECK(j.at("crc16_check").at("crc").get<int>() == 0x29B1);
  CHECK(crc16_ccitt(msg, 0) == kCrc16Init);
}

TEST_CASE("hil codec: every shared vector encodes and decodes to the Python bytes") {
  const json j = load_vectors();
  int checked = 0;
  for (const json& v : j.at("packets")) {
    CAPTURE(v.at("name").get<std::string>());
    switch (v.at("apid").get<int>()) {
      case apid::kTimeSync: check_vector<TimeSyncPayload>(v); break;
      case apid::kGnss: check_vector<GnssPayload>(v); break;
      case apid::kThrusterStatus: check_vector<ThrusterStatusPayload>(v); break;
      case apid::kThrustCommand: check_vector<ThrustCommandPayload>(v); break;
      case apid::kHousekeeping: check_vector<HousekeepingPayload>(v); break;
      case apid::kTcLoadConfig: check_vector<LoadConfigPayload>(v); break;
      case apid::kTcLoadTarget: check_vector<LoadTargetPayload>(v); break;
      case apid::kTcSetMode: check_vector<SetModePayload>(v); break;
      case apid::kTcBlobSegment: check_vector<BlobSegmentPayload>(v); break;
      case apid::kTcRequestTelemetry: check_vector<RequestTelemetryPayload>(v); break;
      case apid::kTcShutdown: check_vector<ShutdownPayload>(v); break;
      default: FAIL("vector with an APID outside the packet set"); break;
    }
    ++checked;
  }
  CHECK(checked == 11);  // every APID of the packet set once
}

TEST_CASE("hil codec: malformed vectors are refused with the named status") {
  const json j = load_vectors();
  for (const json& v : j.at("malformed")) {
    CAPTURE(v.at("name").get<std::string>());
    const std::vector<std::uint8_t> raw = unhex(v.at("hex").get<std::string>());
    SpacePacketView view;
    view.payload_len = 12345;
    CHECK(sp_decode(raw.data(), raw.size(), &view) == status_named(v.at("status")));
    CHECK(view.payload_len == 12345);  // untouched on failure
  }
}

TEST_CASE("hil codec: doubles travel as their IEEE-754 bits (sign of zero, NaN payload)") {
  GnssPayload g;
  g.r_eci_m[0] = -0.0;
  const std::uint64_t nan_bits = 0x7FF8000000C0FFEEULL;
  std::memcpy(&g.r_eci_m[1], &nan_bits, sizeof nan_bits);
  g.r_eci_m[2] = 5e-324;  // smallest subnormal
  std::uint8_t buf[64];
  std::size_t n = 0;
  REQUIRE(encode_payload(g, buf, sizeof buf, &n) == Status::kOk);
  CHECK(n == 56);
  GnssPayload back;
  REQUIRE(decode_payload(buf, n, &back) == Status::kOk);
  CHECK(std::signbit(back.r_eci_m[0]));
  std::uint64_t bits = 0;
  std::memcpy(&bits, &back.r_eci_m[1], sizeof bits);
  CHECK(bits == nan_bits);
  CHECK(back.r_eci_m[2] == 5e-324);
}

TEST_CASE("hil codec: encoder refuses out-of-range headers and small buffers") {
  std::uint8_t out[16];
  std::size_t w = 0;
  SpacePacketHeader h;
  h.apid = 0x800;
  CHECK(sp_encode(h, nullptr, 0, out, sizeof out, &w) == Status::kTcBadValue);
  h.apid = 0x100;
  h.seq_count = 16384;
  CHECK(sp_encode(h, nullptr, 0, out, sizeof out, &w) == Status::kTcBadValue);
  h.seq_count = 0;
  const std::uint8_t payload[12] = {};
  CHECK(sp_encode(h, payload, sizeof payload, out, sizeof out, &w) ==
        Status::kPktBufferTooSmall);
  CHECK(sp_encode(h, payload, 8, out, sizeof out, &w) == Status::kOk);
  CHECK(w == 16);
}
