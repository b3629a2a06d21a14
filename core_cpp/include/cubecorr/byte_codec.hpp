// Big-endian field codec for the HIL packets (hil_packets.hpp, docs/packets.md): CCSDS fields are
// transmitted most significant octet first (CCSDS 133.0-B-2 §1.6). Doubles travel as their
// IEEE-754 binary64 bit pattern, so a value decoded on the other side is the same double and the
// flight arithmetic is identical to the in-process run.
//
// ByteWriter and ByteReader have the same method names and take references, so that one field
// list per packet (a visit(v, payload) template in hil_packets.hpp) drives both directions. A
// read or write past the end does nothing and latches ok() = false: the caller checks once.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>

namespace cubecorr {

class ByteWriter {
 public:
  ByteWriter(std::uint8_t* buf, std::size_t cap) noexcept : buf_(buf), cap_(cap) {}
  void u8(const char*, const std::uint8_t& x) noexcept { put(x, 1); }
  void u16(const char*, const std::uint16_t& x) noexcept { put(x, 2); }
  void u32(const char*, const std::uint32_t& x) noexcept { put(x, 4); }
  void i32(const char*, const std::int32_t& x) noexcept {
    put(static_cast<std::uint32_t>(x), 4);
  }
  void i64(const char*, const std::int64_t& x) noexcept {
    put(static_cast<std::uint64_t>(x), 8);
  }
  void f64(const char*, const double& x) noexcept {
    std::uint64_t bits = 0;
    std::memcpy(&bits, &x, sizeof bits);
    put(bits, 8);
  }
  void bytes(const std::uint8_t* p, std::size_t n) noexcept {
    if (!ok_ || n > cap_ - len_) {
      ok_ = false;
      return;
    }
    if (n > 0) std::memcpy(buf_ + len_, p, n);
    len_ += n;
  }
  bool ok() const noexcept { return ok_; }
  std::size_t size() const noexcept { return len_; }

 private:
  void put(const std::uint64_t x, const std::size_t n) noexcept {
    if (!ok_ || n > cap_ - len_) {
      ok_ = false;
      return;
    }
    for (std::size_t k = 0; k < n; ++k) {
      buf_[len_ + k] = static_cast<std::uint8_t>(x >> (8U * (n - 1U - k)));
    }
    len_ += n;
  }
  std::uint8_t* buf_;
  std::size_t cap_;
  std::size_t len_{0};
  bool ok_{true};
};

class ByteReader {
 public:
  ByteReader(const std::uint8_t* buf, std::size_t n) noexcept : buf_(buf), n_(n) {}
  void u8(const char*, std::uint8_t& x) noexcept { x = static_cast<std::uint8_t>(get(1)); }
  void u16(const char*, std::uint16_t& x) noexcept { x = static_cast<std::uint16_t>(get(2)); }
  void u32(const char*, std::uint32_t& x) noexcept { x = static_cast<std::uint32_t>(get(4)); }
  void i32(const char*, std::int32_t& x) noexcept {
    x = static_cast<std::int32_t>(static_cast<std::uint32_t>(get(4)));
  }
  void i64(const char*, std::int64_t& x) noexcept { x = static_cast<std::int64_t>(get(8)); }
  void f64(const char*, double& x) noexcept {
    const std::uint64_t bits = get(8);
    std::memcpy(&x, &bits, sizeof x);
  }
  // A view of the next n bytes (nullptr and ok() = false if fewer remain).
  const std::uint8_t* bytes(std::size_t n) noexcept {
    if (!ok_ || n > n_ - pos_) {
      ok_ = false;
      return nullptr;
    }
    const std::uint8_t* p = buf_ + pos_;
    pos_ += n;
    return p;
  }
  bool ok() const noexcept { return ok_; }
  std::size_t remaining() const noexcept { return n_ - pos_; }

 private:
  std::uint64_t get(const std::size_t n) noexcept {
    if (!ok_ || n > n_ - pos_) {
      ok_ = false;
      return 0;
    }
    std::uint64_t x = 0;
    for (std::size_t k = 0; k < n; ++k) x = (x << 8U) | buf_[pos_ + k];
    pos_ += n;
    return x;
  }
  const std::uint8_t* buf_;
  std::size_t n_;
  std::size_t pos_{0};
  bool ok_{true};
};

}  // namespace cubecorr
