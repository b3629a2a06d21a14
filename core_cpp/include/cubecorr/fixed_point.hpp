// Q-format integer helpers and the sigmoid/tanh lookup tables of the fixed-point recurrent
// network (lstm_fixed.hpp). Every operation here is defined exactly on integers, so that the
// NumPy reference (ground/fixed_point_ref.py) reproduces it bit for bit; docs/inference.md
// lists the formats and the rounding and saturation rules.
//
// Formats, after CMSIS-NN / TFLM's int16 LSTM (arm_nn_lstm_*_s16, TFLM lstm_eval "integer
// 8x8_16"): Q0.15 for h and gate outputs, Q3.12 for gate pre-activations, int16 cell with a
// power-of-two scale 2^-cell_frac, int8 weights with a per-row real scale folded into a Q31
// multiplier and a right shift (TFLM's QuantizeMultiplier convention), int32 accumulators.
//
// Rounding rule, used everywhere: round half up, floor(v / 2^s + 1/2) = (v + 2^(s-1)) >> s with an
// arithmetic right shift. (gemmlowp's RoundingDivideByPOT rounds half away from zero instead;
// the two differ only at exact ties of negative values.) Saturation: clamp to the int16 range
// [-32768, 32767].
#pragma once

#include <cstdint>

namespace cubecorr::nn {

// An arithmetic right shift of negative values is what GCC, Clang and armcc document for
// signed integers (and C++20 mandates); every rounding shift below depends on it.
static_assert((-3 >> 1) == -2, "arithmetic right shift required");
static_assert((std::int64_t{-3} >> 1) == -2, "arithmetic right shift required");

inline constexpr int kQ15Frac = 15;   // h, gate outputs: Q0.15, value = q / 2^15
inline constexpr int kPreFrac = 12;   // gate pre-activations: Q3.12, value = q / 2^12, [-8, 8)
inline constexpr int kSumFrac = 20;   // rescaled matvec terms and biases: value = q / 2^20
inline constexpr int kSumToPre = kSumFrac - kPreFrac;  // 8 guard bits below Q3.12
inline constexpr int kMaxCellFrac = 15;                // cell scale 2^-f with f in [0, 15]

// Multiplier shifts accepted by rescale(): sh >= 16 bounds the rescaled term below 2^46 for any
// int32 accumulator (|acc| < 2^31, m < 2^31), so sums and the GRU's r * (R h) product
// (< 2^61) stay inside int64; sh <= 62 keeps the rounding constant 2^(sh-1) inside int64.
inline constexpr int kMinShift = 16;
inline constexpr int kMaxShift = 62;

inline constexpr std::int32_t kInt16Max = 32767;
inline constexpr std::int32_t kInt16Min = -32768;

// Clamp to the int16 range.
constexpr std::int16_t sat16(const std::int64_t v) {
  return static_cast<std::int16_t>(v > kInt16Max ? kInt16Max : (v < kInt16Min ? kInt16Min : v));
}

// floor(v / 2^s + 1/2) for s in [0, 62]; s = 0 is the identity.
constexpr std::int64_t round_shift(const std::int64_t v, const int s) {
  return s == 0 ? v : (v + (std::int64_t{1} << (s - 1))) >> s;
}

// acc * m / 2^sh rounded half up: the real multiplier m * 2^-sh (m in [0, 2^31), sh in
// [kMinShift, kMaxShift]) turns an int32 accumulator into units of 2^-kSumFrac.
constexpr std::int64_t rescale(const std::int32_t acc, const std::int32_t m, const int sh) {
  return round_shift(static_cast<std::int64_t>(acc) * m, sh);
}

// rescale() in 32-bit steps, for cores without a 64-bit shifter (Cortex-M). Equal to rescale()
// for every acc, m in [0, 2^31) and sh in [kMinShift, kMaxShift]: write p = acc m = H 2^32 + L
// (H = p >> 32, 0 <= L < 2^32). For sh >= 33 the rounding constant 2^(sh-1) only touches H, and
// floor((H 2^32 + L + 2^(sh-1)) / 2^sh) = (H + 2^(sh-33)) >> (sh-32), because L / 2^sh is below
// the 2^(32-sh) spacing of the quotient's fractional part and cannot carry into it. No int32
// overflow: |p| < 2^62 gives |H| <= 2^30, and 2^(sh-33) <= 2^29. Shorter shifts use rescale().
// tests: core_cpp/tests/test_lstm_fixed.cpp checks equality over all shifts and edge values.
constexpr std::int64_t rescale_split(const std::int32_t acc, const std::int32_t m, const int sh) {
  const std::int64_t p = static_cast<std::int64_t>(acc) * m;
  if (sh < 33) return round_shift(p, sh);
  const auto hi = static_cast<std::int32_t>(p >> 32);
  return (hi + (std::int32_t{1} << (sh - 33))) >> (sh - 32);
}

// s * m / 2^sh rounded half up, exact, for the int64 sum of an int16 matrix (|s| < 2^40,
// m in [0, 2^31), sh in [1, 62]): the one rounding that defines an int16 matrix's term
// (lstm_fixed.hpp). s m needs up to 71 bits, so it is formed from 32-bit pieces that every
// build has (no __int128, which 32-bit Arm lacks): s = S1 2^32 + S0 (S0 = s mod 2^32), so
// s m + 2^(sh-1) = B 2^32 + A' with B = S1 m (|B| < 2^39) and A' = S0 m + 2^(sh-1) < 2^64
// (unsigned). With Q = B + (A' >> 32) and L = A' mod 2^32, the value is Q 2^32 + L, and
// floor(./2^sh) = Q >> (sh - 32) for sh >= 32 (L / 2^32 < 1 cannot reach the next multiple of
// 2^(sh-32)), Q 2^(32-sh) + (L >> sh) below. tests: test_lstm_fixed.cpp against exact
// 128-bit products; ground/fixed_point_ref.py computes it with Python's unbounded integers.
constexpr std::int64_t rescale_wide(const std::int64_t s, const std::int32_t m, const int sh) {
  const auto s1 = static_cast<std::int32_t>(s >> 32);
  const auto s0 = static_cast<std::uint32_t>(static_cast<std::uint64_t>(s));
  const std::int64_t b = static_cast<std::int64_t>(s1) * m;
  const std::uint64_t a = static_cast<std::uint64_t>(s0) * static_cast<std::uint32_t>(m) +
                          (std::uint64_t{1} << (sh - 1));
  const std::int64_t q = b + static_cast<std::int64_t>(a >> 32);
  if (sh >= 32) return q >> (sh - 32);
  return q * (std::int64_t{1} << (32 - sh)) + static_cast<std::int64_t>((a & 0xFFFFFFFFu) >> sh);
}

// rescale_wide() for sh in [33, 62] where the result is known to fit int32 (the Cortex-M7's
// fused LSTM path, FixedRnn::load's bound), from the sum's two words s = s1 2^32 + s0 as the
// SMLALD kernel leaves them: for sh >= 33 the rounding constant 2^(sh-1) = 2^(sh-33) 2^32 adds
// to Q alone, so Q = s1 m + ((s0 m) >> 32) + 2^(sh-33) (UMULL, SMLAL) and the result is the low
// word of Q >> (sh - 32). Equal to rescale_wide() there (test_lstm_fixed.cpp).
constexpr std::int32_t rescale_wide_hi32(const std::uint32_t s0, const std::int32_t s1,
                                         const std::int32_t m, const int sh) {
  const auto a_hi = static_cast<std::uint32_t>(
      (static_cast<std::uint64_t>(s0) * static_cast<std::uint32_t>(m)) >> 32);
  const std::int64_t q = static_cast<std::int64_t>(s1) * m + a_hi + (std::int64_t{1} << (sh - 33));
  return static_cast<std::int32_t>(q >> (sh - 32));
}

// Q0.15 x Q0.15 -> Q0.15, rounded half up and saturated (only -1 * -1 saturates).
constexpr std::int16_t mul_q15(const std::int16_t a, const std::int16_t b) {
  return sat16(round_shift(static_cast<std::int32_t>(a) * b, kQ15Frac));
}

// Cell (int16, scale 2^-cell_frac) -> Q3.12 for the tanh table: a rounding right shift when
// cell_frac > 12, a saturating left shift when cell_frac < 12 (tanh is flat there anyway).
constexpr std::int16_t cell_to_q12(const std::int16_t c, const int cell_frac) {
  return cell_frac >= kPreFrac
             ? static_cast<std::int16_t>(round_shift(c, cell_frac - kPreFrac))
             : sat16(static_cast<std::int64_t>(c) * (std::int64_t{1} << (kPreFrac - cell_frac)));
}

// ---- sigmoid / tanh: 256-interval tables with linear interpolation ----------------------------
// Breakpoints x_k = -8 + k/16, k = 0..256 (257 values: 256 intervals over the whole Q3.12 range
// [-8, 8), 256 LSB of Q3.12 each), T[k] = clamp(floor(f(x_k) 2^15 + 1/2), -32767, 32767).
// Lookup of a Q3.12 input x: u = x + 32768 in [0, 65535], k = u >> 8, t = u & 255,
//   y = T[k] + ((T[k+1] - T[k]) t + 128) >> 8          (Q0.15).
// Same scheme as CMSIS-NN's s16 activations (arm_nn_activation_s16: 256-entry table, linear
// interpolation on the low 8 bits). The tables are literals, so no libm runs on board and the
// result cannot depend on a libm; tests regenerate them from the formula above.
// Stored as int32 (values within int16); the host SIMD kernel keeps int16 copies (T and the
// differences T[k+1] - T[k]) for its VPERMI2W lookups (lstm_fixed.cpp).
inline constexpr int kTableIntervals = 256;
extern const std::int32_t kSigmoidTable[kTableIntervals + 1];
extern const std::int32_t kTanhTable[kTableIntervals + 1];

// Lookup on an int32 holding a Q3.12 value (in [-32768, 32767]); the result stays within
// [T[k], T[k+1]], so it is a Q0.15 value.
inline std::int32_t table_lookup(const std::int32_t* table, const std::int32_t x_q12) {
  const std::int32_t u = x_q12 + 32768;  // [0, 65535]
  const std::int32_t k = u >> 8;         // [0, 255]
  const std::int32_t t = u & 255;
  const std::int32_t y0 = table[k];
  return y0 + (((table[k + 1] - y0) * t + 128) >> 8);  // |dy| < 2^16, |dy t| < 2^24
}

inline std::int16_t sigmoid_q15(const std::int16_t x_q12) {
  return static_cast<std::int16_t>(table_lookup(kSigmoidTable, x_q12));
}
inline std::int16_t tanh_q15(const std::int16_t x_q12) {
  return static_cast<std::int16_t>(table_lookup(kTanhTable, x_q12));
}

// ---- input quantisation -------------------------------------------------------------------------
// A float feature x becomes q = clamp(floor((x - offset) / scale + 1/2), -32768, 32767), computed
// in IEEE double (offset and scale are the blob's float32 values widened exactly); with FMA
// contraction off (-ffp-contract=off) this is one correctly rounded subtraction and division on
// every IEEE target, which NumPy reproduces. Returns true when the value had to be clamped.
bool quantize_input(double x, float offset, float scale, std::int16_t* q);

}  // namespace cubecorr::nn
