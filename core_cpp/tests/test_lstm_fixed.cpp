// Inference core: Q-format helpers, CRC-32, flight blob checks, FixedRnn / FloatRnn semantics and
// the no-heap-after-load rule. Bit-exactness against the NumPy reference is in
// tests/test_nn_fixed_bitexact.py (the reference is Python).
#include <doctest/doctest.h>

#include <cstdint>
#include <cstring>
#include <limits>
#include <memory>
#include <vector>

#include "alloc_counter.hpp"
#include "cubecorr/crc32.hpp"
#include "cubecorr/fixed_point.hpp"
#include "cubecorr/flight_blob.hpp"
#include "cubecorr/lstm_fixed.hpp"
#include "cubecorr/rnn_float.hpp"

using namespace cubecorr;
using namespace cubecorr::nn;

namespace {

// Deterministic pseudo-random stream (an LCG, Numerical Recipes constants) for test weights.
struct Lcg {
  std::uint32_t s;
  std::uint32_t next() { return s = s * 1664525u + 1013904223u; }
  int range(int lo, int hi) { return lo + static_cast<int>((next() >> 8) % (hi - lo + 1)); }
};

void put_u16(std::vector<std::uint8_t>& b, std::size_t at, std::uint16_t v) {
  b[at] = static_cast<std::uint8_t>(v & 0xFF);
  b[at + 1] = static_cast<std::uint8_t>(v >> 8);
}
void put_u32(std::vector<std::uint8_t>& b, std::size_t at, std::uint32_t v) {
  for (int k = 0; k < 4; ++k) b[at + k] = static_cast<std::uint8_t>((v >> (8 * k)) & 0xFF);
}
void push_u32(std::vector<std::uint8_t>& b, std::uint32_t v) {
  for (int k = 0; k < 4; ++k) b.push_back(static_cast<std::uint8_t>((v >> (8 * k)) & 0xFF));
}
void push_i32(std::vector<std::uint8_t>& b, std::int32_t v) {
  std::uint32_t u;
  std::memcpy(&u, &v, 4);
  push_u32(b, u);
}
void push_f32(std::vector<std::uint8_t>& b, float v) {
  std::uint32_t u;
  std::memcpy(&u, &v, 4);
  push_u32(b, u);
}

// Recompute the trailing CRC-32 after editing a blob.
void reseal(std::vector<std::uint8_t>& b) {
  put_u32(b, b.size() - 4, crc32(b.data(), b.size() - 4));
}

void push_i16(std::vector<std::uint8_t>& b, std::int32_t v) {
  const auto u = static_cast<std::uint16_t>(v);
  b.push_back(static_cast<std::uint8_t>(u & 0xFF));
  b.push_back(static_cast<std::uint8_t>(u >> 8));
}

// A valid blob with pseudo-random weights (the layout of docs/flight-blob.md). int16 blobs:
// weights over the whole +-kInt16WeightMax range, or with `widened` the int8 blob of the same
// seed written as int16: every weight x 256, shifts + 8, head bias x 256, head scale / 256, the
// same real network, so it must give the int8 blob's outputs bit for bit. An int8 blob with
// kFlagInt16InputWeights in `flags` has layer 0's W int16 in the same two ways (shift_x of
// layer 0 then 8 longer).
std::vector<std::uint8_t> make_blob(CellType cell, WeightType dtype, int layers, int in, int hid,
                                    int out, std::uint8_t flags, std::uint32_t seed,
                                    bool widened = false) {
  Lcg rng{seed};
  std::vector<std::uint8_t> b(kBlobHeaderSize, 0);
  std::memcpy(b.data(), kBlobMagic, 4);
  put_u16(b, 4, kBlobVersion);
  put_u16(b, 6, static_cast<std::uint16_t>(kBlobHeaderSize));
  b[12] = static_cast<std::uint8_t>(cell);
  b[13] = static_cast<std::uint8_t>(dtype);
  b[14] = static_cast<std::uint8_t>(layers);
  b[15] = flags;
  put_u16(b, 16, static_cast<std::uint16_t>(in));
  put_u16(b, 18, static_cast<std::uint16_t>(hid));
  put_u16(b, 20, static_cast<std::uint16_t>(out));
  const int g = cell == CellType::kLstm ? 4 : 3;
  const int rows = g * hid;
  const bool fixed = dtype != WeightType::kFloat32;
  const bool w16 = dtype == WeightType::kInt16;
  const bool random16 = w16 && !widened;
  const int wide = w16 && widened ? 256 : 1;  // int16 value of an int8 weight
  const int plane = w16 && widened ? kPlaneShift : 0;
  const bool wide0 = dtype == WeightType::kInt8 && (flags & kFlagInt16InputWeights) != 0;
  const auto push_w0 = [&](std::vector<std::uint8_t>& v) {  // layer 0's W of a wide0 blob
    if (widened) {
      push_i16(v, 256 * rng.range(-127, 127));
    } else {
      push_i16(v, rng.range(-kInt16WeightMax, kInt16WeightMax));
    }
  };
  const auto push_w = [&](std::vector<std::uint8_t>& v) {
    if (random16) {
      push_i16(v, rng.range(-kInt16WeightMax, kInt16WeightMax));
    } else if (w16) {
      push_i16(v, wide * rng.range(-127, 127));
    } else {
      v.push_back(static_cast<std::uint8_t>(rng.range(-127, 127)));
    }
  };
  if (fixed && cell == CellType::kLstm) {
    for (int l = 0; l < layers; ++l) b[24 + l] = 12;  // cell in Q3.12
  }
  if (fixed) {
    for (int j = 0; j < in; ++j) push_f32(b, 0.0f);            // offsets
    for (int j = 0; j < in; ++j) push_f32(b, 1.0f / 32767.0f); // scales: +-1 full range
  }
  for (int l = 0; l < layers; ++l) {
    const int nin = l == 0 ? in : hid;
    if (fixed) {
      const bool w0_16 = wide0 && l == 0;
      for (int k = 0; k < rows * nin; ++k) w0_16 ? push_w0(b) : push_w(b);
      for (int k = 0; k < rows * hid; ++k) push_w(b);
      // Multiplier 2^30 * 2^-shift: with shift 44 a full-scale accumulator (2^29) maps to ~0.5
      // (int16 weights: shift 52, 256 x the weights' scale).
      const auto shift = static_cast<std::uint8_t>(random16 ? 44 + kPlaneShift : 44 + plane);
      for (int part = 0; part < 2; ++part) {
        const auto sh = static_cast<std::uint8_t>(w0_16 && part == 0 ? 44 + kPlaneShift : shift);
        for (int r = 0; r < rows; ++r) push_i32(b, 1 << 30);
        for (int r = 0; r < rows; ++r) b.push_back(sh);
      }
      for (int r = 0; r < 2 * rows; ++r) push_i32(b, rng.range(-(1 << 19), 1 << 19));
    } else {
      for (int k = 0; k < rows * (nin + hid) + 2 * rows; ++k) {
        push_f32(b, static_cast<float>(rng.range(-1000, 1000)) * 1e-4f);
      }
    }
  }
  if (fixed) {
    for (int k = 0; k < out * hid; ++k) push_w(b);
    for (int o = 0; o < out; ++o) push_i32(b, wide * rng.range(-1000, 1000));
    for (int o = 0; o < out; ++o) push_f32(b, random16 ? 1e-6f / 256.0f : 1e-6f / static_cast<float>(wide));
  } else {
    for (int k = 0; k < out * hid + out; ++k) push_f32(b, static_cast<float>(rng.range(-1000, 1000)) * 1e-4f);
  }
  b.resize(b.size() + 4);
  put_u32(b, 8, static_cast<std::uint32_t>(b.size()));
  reseal(b);
  return b;
}

std::vector<double> inputs(int steps, int in, std::uint32_t seed) {
  Lcg rng{seed};
  std::vector<double> x(static_cast<std::size_t>(steps * in));
  for (double& v : x) v = static_cast<double>(rng.range(-10000, 10000)) * 1e-4;
  return x;
}

// The networks are large (FixedRnn ~ 855 KB on hosts); static storage, as onboard.
FixedRnn g_fixed;
FixedRnn g_fixed2;
FloatRnn g_float;

}  // namespace

TEST_CASE("crc32: IEEE 802.3 check value") {
  const char* s = "123456789";
  CHECK(crc32(reinterpret_cast<const std::uint8_t*>(s), 9) == 0xCBF43926u);
  CHECK(crc32(nullptr, 0) == 0u);
}

TEST_CASE("fixed point: rounding, saturation, tables") {
  CHECK(round_shift(3, 1) == 2);    // 1.5 -> 2 (half up)
  CHECK(round_shift(-3, 1) == -1);  // -1.5 -> -1 (half up, not away from zero)
  CHECK(round_shift(-5, 2) == -1);  // -1.25 -> -1
  CHECK(round_shift(7, 0) == 7);
  CHECK(sat16(40000) == 32767);
  CHECK(sat16(-40000) == -32768);
  CHECK(rescale(1 << 20, 1 << 30, 30) == (1 << 20));  // multiplier 1.0
  CHECK(mul_q15(-32768, -32768) == 32767);             // the one saturating product
  CHECK(cell_to_q12(4096, 12) == 4096);
  CHECK(cell_to_q12(8192, 13) == 4096);
  CHECK(cell_to_q12(20000, 11) == 32767);  // saturating left shift
  CHECK(sigmoid_q15(0) == 16384);          // sigma(0) = 1/2
  CHECK(tanh_q15(0) == 0);
  // Breakpoints are returned exactly; the functions are monotone over all 65536 inputs.
  CHECK(sigmoid_q15(-32768) == kSigmoidTable[0]);
  CHECK(tanh_q15(static_cast<std::int16_t>(4096)) == kTanhTable[128 + 16]);  // x = 1.0
  int prev_s = -1;
  int prev_t = -32768;
  for (int x = -32768; x <= 32767; ++x) {
    const int s = sigmoid_q15(static_cast<std::int16_t>(x));
    const int t = tanh_q15(static_cast<std::int16_t>(x));
    REQUIRE(s >= prev_s);
    REQUIRE(t >= prev_t);
    prev_s = s;
    prev_t = t;
  }
  std::int16_t q = 0;
  CHECK_FALSE(quantize_input(0.5, 0.0f, 1.0f / 32767.0f, &q));
  CHECK(q == 16384);  // floor(0.5 * 32767 + 0.5) = 16384
  CHECK(quantize_input(2.0, 0.0f, 1.0f / 32767.0f, &q));
  CHECK(q == 32767);
}

TEST_CASE("fixed point: rescale_split equals rescale for every shift") {
  // The Cortex-M kernel's 32-bit rescale must give rescale()'s integers: all shifts, the
  // accumulator and multiplier extremes, exact rounding ties, and a deterministic spread.
  const std::int32_t accs[] = {0, 1, -1, 2, -2, 12345, -12345, (1 << 29), -(1 << 29),
                               std::numeric_limits<std::int32_t>::max(),
                               std::numeric_limits<std::int32_t>::min()};
  const std::int32_t mults[] = {0, 1, (1 << 30), (1 << 30) + 1, 1518500250,
                                std::numeric_limits<std::int32_t>::max()};
  std::uint64_t lcg = 0x9E3779B97F4A7C15ull;
  long checked = 0;
  for (int sh = kMinShift; sh <= kMaxShift; ++sh) {
    for (const std::int32_t a : accs) {
      for (const std::int32_t m : mults) {
        REQUIRE(rescale_split(a, m, sh) == rescale(a, m, sh));
        ++checked;
      }
    }
    // Ties: acc m = (2k + 1) 2^(sh-1) exactly, for m = 2^(sh-1-j) and acc = odd 2^j.
    if (sh - 1 <= 30) {
      const std::int32_t m = std::int32_t{1} << (sh - 1);
      for (const std::int32_t a : {1, -1, 3, -3, 1001, -1001}) {
        REQUIRE(rescale_split(a, m, sh) == rescale(a, m, sh));
      }
    }
    for (int k = 0; k < 4000; ++k) {
      lcg = lcg * 6364136223846793005ull + 1442695040888963407ull;
      const auto a = static_cast<std::int32_t>(lcg >> 32);
      const auto m = static_cast<std::int32_t>((lcg >> 1) & 0x7FFFFFFFu);
      REQUIRE(rescale_split(a, m, sh) == rescale(a, m, sh));
      ++checked;
    }
  }
  CHECK(checked > 47 * 4000);
}

// floor(s m / 2^sh + 1/2) exactly, in 128 bits (GCC / Clang on 64-bit hosts): the independent
// reference for rescale_wide's 32-bit pieces.
__extension__ typedef __int128 Int128;
static std::int64_t rescale_wide_ref(const std::int64_t s, const std::int32_t m, const int sh) {
  const Int128 p = static_cast<Int128>(s) * m + (static_cast<Int128>(1) << (sh - 1));
  return static_cast<std::int64_t>(p >> sh);
}

TEST_CASE("fixed point: rescale_wide is the exact rounding of the int64 sum, every shift") {
  // An int16 matrix's sums reach |S| < 2^37 (32639 x 32768 x 128); tested to 2^40, with the
  // extremes, rounding ties and a deterministic spread, at every shift of the blob's range.
  const std::int64_t big = (std::int64_t{1} << 40) - 1;
  const std::int64_t sums[] = {0, 1, -1, 2, -2, 255, -256, (std::int64_t{1} << 32) - 1,
                               std::int64_t{1} << 32, -(std::int64_t{1} << 32),
                               -(std::int64_t{1} << 32) - 1, 32639LL * 32768 * 128,
                               -32639LL * 32768 * 128, big, -big};
  const std::int32_t mults[] = {0, 1, (1 << 30), (1 << 30) + 1, 1518500250,
                                std::numeric_limits<std::int32_t>::max()};
  std::uint64_t lcg = 0x2545F4914F6CDD1Dull;
  long checked = 0;
  for (int sh = 1; sh <= kMaxShift; ++sh) {
    for (const std::int64_t s : sums) {
      for (const std::int32_t m : mults) {
        REQUIRE(rescale_wide(s, m, sh) == rescale_wide_ref(s, m, sh));
        ++checked;
      }
    }
    if (sh - 1 <= 30) {  // ties: s m = (2k + 1) 2^(sh-1)
      const std::int32_t m = std::int32_t{1} << (sh - 1);
      for (const std::int64_t s : {1LL, -1LL, 3LL, -3LL, (1LL << 35) + 1, -(1LL << 35) - 1}) {
        REQUIRE(rescale_wide(s, m, sh) == rescale_wide_ref(s, m, sh));
      }
    }
    for (int k = 0; k < 4000; ++k) {
      lcg = lcg * 6364136223846793005ull + 1442695040888963407ull;
      const auto s = static_cast<std::int64_t>(lcg) >> 24;  // |s| < 2^39
      const auto m = static_cast<std::int32_t>((lcg >> 7) & 0x7FFFFFFFu);
      const std::int64_t want = rescale_wide_ref(s, m, sh);
      REQUIRE(rescale_wide(s, m, sh) == want);
      ++checked;
      // The Cortex-M7's fused form, wherever its precondition (sh >= 33, an int32 result) holds.
      if (sh >= 33 && want >= std::numeric_limits<std::int32_t>::min() &&
          want <= std::numeric_limits<std::int32_t>::max()) {
        const auto s0 = static_cast<std::uint32_t>(static_cast<std::uint64_t>(s));
        const auto s1 = static_cast<std::int32_t>(s >> 32);
        REQUIRE(rescale_wide_hi32(s0, s1, m, sh) == want);
      }
    }
  }
  CHECK(checked > 62 * 4000);
  // An int8-sized sum: the same value as rescale() (the int8 and int16 definitions agree there).
  for (int sh = kMinShift; sh <= kMaxShift; ++sh) {
    REQUIRE(rescale_wide(-123456789, 1518500250, sh) == rescale(-123456789, 1518500250, sh));
  }
}

TEST_CASE("flight blob: a valid blob loads; each corruption is rejected with its status") {
  const auto good = make_blob(CellType::kLstm, WeightType::kInt8, 2, 5, 8, 3, 0, 1);
  REQUIRE(g_fixed.load(good.data(), good.size()) == Status::kOk);
  CHECK(g_fixed.loaded());
  CHECK(g_fixed.header().hidden_size == 8);

  auto flipped = good;
  flipped[kBlobHeaderSize + 10] ^= 0x01;  // a weight byte
  CHECK(g_fixed.load(flipped.data(), flipped.size()) == Status::kNnBlobBadCrc);
  CHECK_FALSE(g_fixed.loaded());

  CHECK(g_fixed.load(good.data(), good.size() - 1) == Status::kNnBlobTruncated);
  CHECK(g_fixed.load(good.data(), 20) == Status::kNnBlobTruncated);
  CHECK(g_fixed.load(nullptr, 0) == Status::kNnBlobTruncated);

  auto magic = good;
  magic[0] = 'X';
  CHECK(g_fixed.load(magic.data(), magic.size()) == Status::kNnBlobBadMagic);

  auto version = good;
  put_u16(version, 4, 2);
  reseal(version);
  CHECK(g_fixed.load(version.data(), version.size()) == Status::kNnBlobBadVersion);

  auto absurd = good;
  put_u16(absurd, 18, 60000);  // hidden_size
  reseal(absurd);
  CHECK(g_fixed.load(absurd.data(), absurd.size()) == Status::kNnBlobBadDims);
  auto zero_layers = good;
  zero_layers[14] = 0;
  reseal(zero_layers);
  CHECK(g_fixed.load(zero_layers.data(), zero_layers.size()) == Status::kNnBlobBadDims);
  auto smaller = good;
  put_u16(smaller, 18, 7);  // plausible dimensions that do not match the payload
  reseal(smaller);
  CHECK(g_fixed.load(smaller.data(), smaller.size()) == Status::kNnBlobBadSize);

  auto kind = good;
  kind[12] = 9;  // no such cell type
  reseal(kind);
  CHECK(g_fixed.load(kind.data(), kind.size()) == Status::kNnBlobBadKind);
  auto int16 = good;
  int16[13] = static_cast<std::uint8_t>(WeightType::kInt16);  // an int8 payload: too short
  reseal(int16);
  CHECK(g_fixed.load(int16.data(), int16.size()) == Status::kNnBlobBadSize);

  auto shift = good;
  // First shift_x byte of layer 0: after offsets, scales, W, R and mult_x.
  const std::size_t rows = 4 * 8;
  const std::size_t at = kBlobHeaderSize + 2 * 4 * 5 + rows * (5 + 8) + 4 * rows;
  REQUIRE(shift[at] == 44);
  shift[at] = 3;
  reseal(shift);
  CHECK(g_fixed.load(shift.data(), shift.size()) == Status::kNnBlobBadValue);

  const auto flt = make_blob(CellType::kLstm, WeightType::kFloat32, 2, 5, 8, 3, 0, 1);
  CHECK(g_fixed.load(flt.data(), flt.size()) == Status::kNnBlobBadKind);
  CHECK(g_float.load(good.data(), good.size()) == Status::kNnBlobBadKind);
  CHECK(g_float.load(flt.data(), flt.size()) == Status::kOk);
}

TEST_CASE("FixedRnn: not loaded, shapes, non-finite input leaves the state unchanged") {
  FixedRnn* net = &g_fixed2;
  double x[5] = {0.1, 0.2, 0.3, 0.4, 0.5};
  double y[3] = {};
  auto empty = std::make_unique<FixedRnn>();
  CHECK(empty->step(x, 5, y, 3) == Status::kNnNotLoaded);
  CHECK(empty->reset() == Status::kNnNotLoaded);
  const auto blob = make_blob(CellType::kLstm, WeightType::kInt8, 2, 5, 8, 3, 0, 2);
  REQUIRE(net->load(blob.data(), blob.size()) == Status::kOk);
  CHECK(net->step(x, 4, y, 3) == Status::kNnBadShape);
  CHECK(net->step(x, 5, y, 2) == Status::kNnBadShape);
  REQUIRE(net->step(x, 5, y, 3) == Status::kOk);
  const std::int16_t h_before = net->h(1, 3);
  const std::int16_t c_before = net->c(0, 2);
  double bad[5] = {0.1, std::numeric_limits<double>::quiet_NaN(), 0.3, 0.4, 0.5};
  CHECK(net->step(bad, 5, y, 3) == Status::kNonFinite);
  CHECK(net->h(1, 3) == h_before);
  CHECK(net->c(0, 2) == c_before);
  CHECK(net->counters().steps == 1);
  CHECK(net->counters().steps_rejected == 1);
}

TEST_CASE("FixedRnn / FloatRnn: two resets give identical sequences") {
  for (const CellType cell : {CellType::kLstm, CellType::kGru}) {
    for (const std::uint8_t flags : {std::uint8_t{0}, kFlagHeadRelu}) {
      const std::uint8_t f = cell == CellType::kGru ? flags | kFlagLinearBeforeReset : flags;
      const auto blob = make_blob(cell, WeightType::kInt8, 3, 7, 24, 4, f, 3);
      const auto fblob = make_blob(cell, WeightType::kFloat32, 3, 7, 24, 4, f, 3);
      REQUIRE(g_fixed.load(blob.data(), blob.size()) == Status::kOk);
      REQUIRE(g_float.load(fblob.data(), fblob.size()) == Status::kOk);
      const auto x = inputs(200, 7, 11);
      std::vector<double> y1(200 * 4), y2(200 * 4), z1(200 * 4), z2(200 * 4);
      REQUIRE(g_fixed.run(x.data(), 200, 7, y1.data(), 4) == Status::kOk);
      REQUIRE(g_float.run(x.data(), 200, 7, z1.data(), 4) == Status::kOk);
      CHECK(g_fixed.h(2, 5) != 0);  // the state moved
      REQUIRE(g_fixed.reset() == Status::kOk);
      REQUIRE(g_float.reset() == Status::kOk);
      for (int l = 0; l < 3; ++l) {
        for (int k = 0; k < 24; ++k) {
          REQUIRE(g_fixed.h(l, k) == 0);
          REQUIRE(g_fixed.c(l, k) == 0);
          REQUIRE(g_float.h(l, k) == 0.0f);
        }
      }
      REQUIRE(g_fixed.run(x.data(), 200, 7, y2.data(), 4) == Status::kOk);
      REQUIRE(g_float.run(x.data(), 200, 7, z2.data(), 4) == Status::kOk);
      CHECK(y1 == y2);
      CHECK(z1 == z2);
      if (flags & kFlagHeadRelu) {
        for (const double v : y1) REQUIRE(v >= 0.0);
        for (const double v : z1) REQUIRE(v >= 0.0);
      }
    }
  }
}

TEST_CASE("FixedRnn: the portable and the SIMD kernels give identical integers") {
  // Each kernel this CPU has (a request it cannot serve falls back to one it has, so on a host
  // without AVX-512 VNNI two of the runs use the AVX2 kernel), int8 and int16 blobs, and int8
  // blobs with int16 input weights.
  for (const WeightType dt : {WeightType::kInt8, WeightType::kInt16}) {
    for (const CellType cell : {CellType::kLstm, CellType::kGru}) {
      for (const std::uint8_t f0 : {std::uint8_t{0}, kFlagLinearBeforeReset,
                                    kFlagInt16InputWeights,
                                    static_cast<std::uint8_t>(kFlagLinearBeforeReset |
                                                              kFlagInt16InputWeights)}) {
        const std::uint8_t f = dt == WeightType::kInt8 ? f0 : f0 & ~kFlagInt16InputWeights;
        if (dt != WeightType::kInt8 && f != f0) continue;
        if (cell == CellType::kLstm && (f & kFlagLinearBeforeReset)) continue;
        // hidden 40: partial 16-row blocks and 8-block groups, and a GRU n-matrix that does not
        // start on a block; 3 blocks per group tail exercise the AVX2 kernel's single block.
        // hidden 13: the AVX2 cells' 5-unit tail.
        for (const int hid : {40, 13}) {
          const auto blob = make_blob(cell, dt, 3, 23, hid, 4, f, 5);
          REQUIRE(g_fixed.load(blob.data(), blob.size()) == Status::kOk);
          const auto x = inputs(300, 23, 13);
          std::vector<double> port(300 * 4);
          g_fixed.set_kernel(NnKernel::kPortable);
          CHECK(g_fixed.kernel() == NnKernel::kPortable);
          REQUIRE(g_fixed.run(x.data(), 300, 23, port.data(), 4) == Status::kOk);
          for (const NnKernel k : {NnKernel::kAvx2, NnKernel::kAvx512Vnni}) {
            std::vector<double> simd(300 * 4);
            g_fixed.set_kernel(k);
            CAPTURE(static_cast<int>(g_fixed.kernel()));
            CAPTURE(hid);
            REQUIRE(g_fixed.reset() == Status::kOk);
            REQUIRE(g_fixed.run(x.data(), 300, 23, simd.data(), 4) == Status::kOk);
            CHECK(simd == port);
          }
        }
      }
    }
  }
}

TEST_CASE("FixedRnn / FloatRnn: no heap allocation after load") {
  const auto blob = make_blob(CellType::kLstm, WeightType::kInt8, 3, 23, 128, 4, 0, 7);
  const auto gblob = make_blob(CellType::kGru, WeightType::kInt8, 3, 23, 128, 4,
                               kFlagLinearBeforeReset, 7);
  const auto fblob = make_blob(CellType::kLstm, WeightType::kFloat32, 3, 23, 128, 4, 0, 7);
  const auto x = inputs(500, 23, 17);
  std::vector<double> y(500 * 4);
  REQUIRE(g_fixed.load(blob.data(), blob.size()) == Status::kOk);
  REQUIRE(g_fixed2.load(gblob.data(), gblob.size()) == Status::kOk);
  REQUIRE(g_float.load(fblob.data(), fblob.size()) == Status::kOk);
  const long n = cubecorr_test::count_allocations([&] {
    for (int rep = 0; rep < 2; ++rep) {
      REQUIRE(g_fixed.reset() == Status::kOk);
      REQUIRE(g_fixed.run(x.data(), 500, 23, y.data(), 4) == Status::kOk);
      REQUIRE(g_fixed2.reset() == Status::kOk);
      REQUIRE(g_fixed2.run(x.data(), 500, 23, y.data(), 4) == Status::kOk);
      REQUIRE(g_float.reset() == Status::kOk);
      REQUIRE(g_float.run(x.data(), 500, 23, y.data(), 4) == Status::kOk);
    }
  });
  CHECK(n == 0);
  // Loading does not allocate either: all storage is inside the object.
  CHECK(cubecorr_test::count_allocations([&] {
          REQUIRE(g_fixed.load(blob.data(), blob.size()) == Status::kOk);
        }) == 0);
}

TEST_CASE("FixedRnn: networks at every capacity limit load into the arena and step") {
  // The arena is sized for kMaxRowsPad rows per matrix (lstm_fixed.hpp): the largest LSTM and
  // GRU, and a GRU whose n-gate rows start off a block boundary (2 H = 2 x 124 = 248), fit.
  struct Net { CellType cell; int hid; std::uint8_t flags; };
  const Net nets[] = {{CellType::kLstm, kMaxHidden, 0},
                      {CellType::kGru, kMaxHidden, kFlagLinearBeforeReset},
                      {CellType::kGru, 124, 0},
                      {CellType::kLstm, 124, 0}};
  for (const Net& n : nets) {
    const auto blob = make_blob(n.cell, WeightType::kInt8, kMaxLayers, kMaxInput, n.hid,
                                kMaxOutput, n.flags, 11);
    CAPTURE(n.hid);
    REQUIRE(g_fixed.load(blob.data(), blob.size()) == Status::kOk);
    const auto x = inputs(3, kMaxInput, 5);
    std::vector<double> y(3 * kMaxOutput);
    CHECK(g_fixed.run(x.data(), 3, kMaxInput, y.data(), kMaxOutput) == Status::kOk);
  }
  // One input more than the capacity is refused, not overrun.
  const auto big = make_blob(CellType::kLstm, WeightType::kInt8, kMaxLayers, kMaxInput + 1,
                             kMaxHidden, kMaxOutput, 0, 11);
  CHECK(g_fixed.load(big.data(), big.size()) != Status::kOk);
}

TEST_CASE("FixedRnn int16: the widened int8 network gives the int8 outputs bit for bit") {
  // 256 x w splits into hi = w, lo = 0, and the hi plane's shift (sh + 8) - 8 is the int8 one,
  // so every integer of the step is the int8 blob's: this pins the plane split and its shifts.
  for (const CellType cell : {CellType::kLstm, CellType::kGru}) {
    for (const std::uint8_t f : {std::uint8_t{0}, kFlagLinearBeforeReset, kFlagHeadRelu}) {
      if (cell == CellType::kLstm && (f & kFlagLinearBeforeReset)) continue;
      const auto b8 = make_blob(cell, WeightType::kInt8, 3, 23, 40, 4, f, 21);
      const auto b16 = make_blob(cell, WeightType::kInt16, 3, 23, 40, 4, f, 21, true);
      REQUIRE(b16.size() > b8.size());
      REQUIRE(g_fixed.load(b8.data(), b8.size()) == Status::kOk);
      REQUIRE(g_fixed2.load(b16.data(), b16.size()) == Status::kOk);
      CHECK(g_fixed2.header().dtype == WeightType::kInt16);
      const auto x = inputs(300, 23, 29);
      std::vector<double> y8(300 * 4), y16(300 * 4);
      REQUIRE(g_fixed.run(x.data(), 300, 23, y8.data(), 4) == Status::kOk);
      REQUIRE(g_fixed2.run(x.data(), 300, 23, y16.data(), 4) == Status::kOk);
      CHECK(y8 == y16);
      for (int l = 0; l < 3; ++l) {
        for (int k = 0; k < 40; ++k) REQUIRE(g_fixed.h(l, k) == g_fixed2.h(l, k));
      }
    }
  }
}

TEST_CASE("FixedRnn int16: loads, steps, resets and rejects out-of-range values") {
  const auto blob = make_blob(CellType::kLstm, WeightType::kInt16, 2, 5, 8, 3, 0, 1);
  REQUIRE(g_fixed.load(blob.data(), blob.size()) == Status::kOk);
  g_fixed.set_kernel(NnKernel::kAvx512Vnni);
  CHECK(g_fixed.kernel() != NnKernel::kAvx512Vnni);  // the VNNI path is int8-only
  const auto x = inputs(100, 5, 3);
  std::vector<double> y1(100 * 3), y2(100 * 3);
  REQUIRE(g_fixed.run(x.data(), 100, 5, y1.data(), 3) == Status::kOk);
  REQUIRE(g_fixed.reset() == Status::kOk);
  REQUIRE(g_fixed.run(x.data(), 100, 5, y2.data(), 3) == Status::kOk);
  CHECK(y1 == y2);
  bool moved = false;
  for (const double v : y1) moved = moved || v != y1[0];
  CHECK(moved);

  // First weight of layer 0 W: after the header and 5 offsets and 5 scales.
  const std::size_t w0 = kBlobHeaderSize + 2 * 4 * 5;
  auto big = blob;
  put_u16(big, w0, static_cast<std::uint16_t>(kInt16WeightMax + 1));
  reseal(big);
  CHECK(g_fixed.load(big.data(), big.size()) == Status::kNnBlobBadValue);
  auto neg = blob;
  put_u16(neg, w0, static_cast<std::uint16_t>(-kInt16WeightMax - 1));
  reseal(neg);
  CHECK(g_fixed.load(neg.data(), neg.size()) == Status::kNnBlobBadValue);
  auto edge = blob;
  put_u16(edge, w0, static_cast<std::uint16_t>(-kInt16WeightMax));
  reseal(edge);
  CHECK(g_fixed.load(edge.data(), edge.size()) == Status::kOk);
  // A shift the hi plane cannot take (kMinShift + 7): after W, R (2 bytes each) and mult_x.
  const std::size_t rows = 4 * 8;
  const std::size_t at = w0 + 2 * rows * (5 + 8) + 4 * rows;
  auto shift = blob;
  REQUIRE(shift[at] == 44 + kPlaneShift);
  shift[at] = static_cast<std::uint8_t>(kMinShift + kPlaneShift - 1);
  reseal(shift);
  CHECK(g_fixed.load(shift.data(), shift.size()) == Status::kNnBlobBadValue);
  shift[at] = static_cast<std::uint8_t>(kMinShift + kPlaneShift);
  reseal(shift);
  CHECK(g_fixed.load(shift.data(), shift.size()) == Status::kOk);
  // A head weight out of range (the last weight before the head biases and scales).
  auto head = blob;
  put_u16(head, blob.size() - 4 - 3 * 4 - 3 * 4 - 2, 0x8000);  // -32768
  reseal(head);
  CHECK(g_fixed.load(head.data(), head.size()) == Status::kNnBlobBadValue);
  CHECK_FALSE(g_fixed.loaded());
  CHECK(g_float.load(blob.data(), blob.size()) == Status::kNnBlobBadKind);
}

namespace {
// An LSTM and a GRU at every kMax* dimension load, step 200 times and reload without one heap
// allocation.
void check_largest_networks_without_heap(const WeightType dt, const std::uint8_t lstm_flags,
                                         const std::uint8_t gru_flags) {
  const auto blob = make_blob(CellType::kLstm, dt, kMaxLayers, kMaxInput, kMaxHidden,
                              kMaxOutput, lstm_flags, 13);
  const auto gblob = make_blob(CellType::kGru, dt, kMaxLayers, kMaxInput, kMaxHidden,
                               kMaxOutput, gru_flags, 13);
  REQUIRE(g_fixed.load(blob.data(), blob.size()) == Status::kOk);
  REQUIRE(g_fixed2.load(gblob.data(), gblob.size()) == Status::kOk);
  const auto x = inputs(200, kMaxInput, 5);
  std::vector<double> y(200 * kMaxOutput);
  const long n = cubecorr_test::count_allocations([&] {
    REQUIRE(g_fixed.run(x.data(), 200, kMaxInput, y.data(), kMaxOutput) == Status::kOk);
    REQUIRE(g_fixed2.run(x.data(), 200, kMaxInput, y.data(), kMaxOutput) == Status::kOk);
    REQUIRE(g_fixed.load(blob.data(), blob.size()) == Status::kOk);
  });
  CHECK(n == 0);
}
}  // namespace

TEST_CASE("FixedRnn int16: the largest networks load on hosts and do not allocate") {
  static_assert(kArenaPlanes == 2, "the host build reserves both int16 planes");
  check_largest_networks_without_heap(WeightType::kInt16, 0, 0);
}

TEST_CASE("FixedRnn GRU: an n-row bias beyond 2^29 leaves the AVX2 int32 path, same integers") {
  // The AVX2 kernel forms the GRU's n rows in int32 only while every n-row bias is within
  // +-2^29 (lstm_fixed.cpp, gru_n_avx2); past that the int64 path must take over.
  for (const std::uint8_t f : {std::uint8_t{0}, kFlagLinearBeforeReset}) {
    const int in = 23, hid = 40, rows = 3 * hid;
    auto blob = make_blob(CellType::kGru, WeightType::kInt8, 2, in, hid, 4, f, 17);
    // Layer 0's bias_x: after offsets, scales, W, R, mult_x, shift_x, mult_h, shift_h.
    const std::size_t bx = kBlobHeaderSize + 2 * 4 * in + rows * (in + hid) + 2 * (4 + 1) * rows;
    put_u32(blob, bx + 4 * (2 * hid + 3), static_cast<std::uint32_t>(1 << 30));  // n row 3
    reseal(blob);
    REQUIRE(g_fixed.load(blob.data(), blob.size()) == Status::kOk);
    const auto x = inputs(200, in, 7);
    std::vector<double> port(200 * 4), simd(200 * 4);
    g_fixed.set_kernel(NnKernel::kPortable);
    REQUIRE(g_fixed.run(x.data(), 200, in, port.data(), 4) == Status::kOk);
    g_fixed.set_kernel(NnKernel::kAvx2);
    REQUIRE(g_fixed.reset() == Status::kOk);
    REQUIRE(g_fixed.run(x.data(), 200, in, simd.data(), 4) == Status::kOk);
    CHECK(simd == port);
  }
}

TEST_CASE("FixedRnn: kernels agree with cell fractions below and above 12 and short shifts") {
  // The cells' cf < 12 branch (a saturating left shift into Q3.12) and the unfused int8 paths
  // (a shift < 33 on layer 0) with a hidden size that leaves vector tails.
  for (const WeightType dt : {WeightType::kInt8, WeightType::kInt16}) {
    for (const CellType cell : {CellType::kLstm, CellType::kGru}) {
      for (const int hid : {13, 40}) {
        const int in = 23, layers = 3, rows = (cell == CellType::kLstm ? 4 : 3) * hid;
        const std::size_t wb = dt == WeightType::kInt16 ? 2 : 1;
        auto blob = make_blob(cell, dt, layers, in, hid, 4, 0, 23);
        if (cell == CellType::kLstm) {
          blob[24] = 9;   // layer 0: cf 9 (cf < 12)
          blob[25] = 15;  // layer 1: cf 15
        }
        // Layer 0 shift_x: after offsets, scales, W, R and mult_x; every third row short.
        const std::size_t sx = kBlobHeaderSize + 2 * 4 * in + wb * rows * (in + hid) + 4 * rows;
        const std::uint8_t short_shift = dt == WeightType::kInt16 ? 28 : 20;
        for (int r = 0; r < rows; r += 3) blob[sx + r] = short_shift;
        reseal(blob);
        REQUIRE(g_fixed.load(blob.data(), blob.size()) == Status::kOk);
        const auto x = inputs(150, in, 31);
        std::vector<double> port(150 * 4), simd(150 * 4);
        g_fixed.set_kernel(NnKernel::kPortable);
        REQUIRE(g_fixed.run(x.data(), 150, in, port.data(), 4) == Status::kOk);
        for (const NnKernel k : {NnKernel::kAvx2, NnKernel::kAvx512Vnni}) {
          g_fixed.set_kernel(k);
          CAPTURE(static_cast<int>(g_fixed.kernel()));
          CAPTURE(hid);
          REQUIRE(g_fixed.reset() == Status::kOk);
          REQUIRE(g_fixed.run(x.data(), 150, in, simd.data(), 4) == Status::kOk);
          CHECK(simd == port);
        }
      }
    }
  }
}

TEST_CASE("FixedRnn int16 input weights: the widened int8 network gives the int8 outputs") {
  // Layer 0's W x 256 with its shift_x 8 longer is the same network (hi = w, lo = 0): every
  // integer equal pins the per-matrix plane choice; the other matrices stay one int8 plane.
  for (const CellType cell : {CellType::kLstm, CellType::kGru}) {
    for (const std::uint8_t f : {std::uint8_t{0}, kFlagLinearBeforeReset}) {
      if (cell == CellType::kLstm && f != 0) continue;
      const auto b8 = make_blob(cell, WeightType::kInt8, 3, 23, 40, 4, f, 21);
      const auto bw = make_blob(cell, WeightType::kInt8, 3, 23, 40, 4,
                                static_cast<std::uint8_t>(f | kFlagInt16InputWeights), 21, true);
      const int rows = (cell == CellType::kLstm ? 4 : 3) * 40;
      CHECK(bw.size() == b8.size() + static_cast<std::size_t>(rows) * 23);  // W0 only is wider
      REQUIRE(g_fixed.load(b8.data(), b8.size()) == Status::kOk);
      REQUIRE(g_fixed2.load(bw.data(), bw.size()) == Status::kOk);
      CHECK(g_fixed2.header().int16_input_weights);
      CHECK(g_fixed2.header().dtype == WeightType::kInt8);
      const auto x = inputs(300, 23, 29);
      std::vector<double> y8(300 * 4), yw(300 * 4);
      REQUIRE(g_fixed.run(x.data(), 300, 23, y8.data(), 4) == Status::kOk);
      for (const NnKernel k : {NnKernel::kPortable, NnKernel::kAvx2, NnKernel::kAvx512Vnni}) {
        g_fixed2.set_kernel(k);
        CHECK(g_fixed2.kernel() != NnKernel::kAvx512Vnni);  // two planes: not the VNNI path
        REQUIRE(g_fixed2.reset() == Status::kOk);
        REQUIRE(g_fixed2.run(x.data(), 300, 23, yw.data(), 4) == Status::kOk);
        CHECK(y8 == yw);
      }
    }
  }
}

TEST_CASE("FixedRnn int16 input weights: value checks and kinds") {
  const std::uint8_t f = kFlagInt16InputWeights;
  const auto blob = make_blob(CellType::kLstm, WeightType::kInt8, 2, 5, 8, 3, f, 1);
  REQUIRE(g_fixed.load(blob.data(), blob.size()) == Status::kOk);
  const std::size_t w0 = kBlobHeaderSize + 2 * 4 * 5;  // layer 0's first W weight (int16)
  const std::size_t rows = 4 * 8;
  auto big = blob;
  put_u16(big, w0, static_cast<std::uint16_t>(kInt16WeightMax + 1));
  reseal(big);
  CHECK(g_fixed.load(big.data(), big.size()) == Status::kNnBlobBadValue);
  // Layer 0's shift_x (int16 W: >= kMinShift + 8) after W (2 bytes), R (1 byte) and mult_x;
  // its shift_h (int8 R) keeps kMinShift legal.
  const std::size_t sx = w0 + 2 * rows * 5 + rows * 8 + 4 * rows;
  const std::size_t shh = sx + rows + 4 * rows;
  auto s = blob;
  REQUIRE(s[sx] == 44 + kPlaneShift);
  REQUIRE(s[shh] == 44);
  s[sx] = static_cast<std::uint8_t>(kMinShift + kPlaneShift - 1);
  reseal(s);
  CHECK(g_fixed.load(s.data(), s.size()) == Status::kNnBlobBadValue);
  s = blob;
  s[shh] = static_cast<std::uint8_t>(kMinShift);
  reseal(s);
  CHECK(g_fixed.load(s.data(), s.size()) == Status::kOk);
  // The flag belongs to int8 blobs: on an int16 or a float blob it is a wrong kind.
  auto k16 = make_blob(CellType::kLstm, WeightType::kInt16, 2, 5, 8, 3, 0, 1);
  k16[15] = f;
  reseal(k16);
  CHECK(g_fixed.load(k16.data(), k16.size()) == Status::kNnBlobBadKind);
  auto kf = make_blob(CellType::kLstm, WeightType::kFloat32, 2, 5, 8, 3, 0, 1);
  kf[15] = f;
  reseal(kf);
  CHECK(g_float.load(kf.data(), kf.size()) == Status::kNnBlobBadKind);
  // An int8 payload under the flag is too short for its dimensions.
  auto short8 = make_blob(CellType::kLstm, WeightType::kInt8, 2, 5, 8, 3, 0, 1);
  short8[15] = f;
  reseal(short8);
  CHECK(g_fixed.load(short8.data(), short8.size()) == Status::kNnBlobBadSize);
}

TEST_CASE("FixedRnn int16 input weights: the largest networks load on every build, no heap") {
  // The arena keeps layer 0's second plane even where it reserves one plane (the Cortex-M7):
  // kFixedArenaBytes, lstm_fixed.hpp.
  check_largest_networks_without_heap(
      WeightType::kInt8, kFlagInt16InputWeights,
      static_cast<std::uint8_t>(kFlagInt16InputWeights | kFlagLinearBeforeReset));
}
