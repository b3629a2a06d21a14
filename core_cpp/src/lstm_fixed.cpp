// Fixed-point LSTM/GRU forward pass (lstm_fixed.hpp; formats and rules in docs/inference.md).
#include "cubecorr/lstm_fixed.hpp"
#include "cubecorr/rnn_sequence.hpp"

#include <cmath>
#include <cstring>

#ifdef CUBECORR_NN_ARM_DSP
#include <arm_acle.h>
#endif

#if defined(__x86_64__) && defined(__GNUC__)
// GCC 12 reports -Wmaybe-uninitialized inside its own AVX-512 intrinsic headers (the
// _mm512_undefined_* idiom, GCC bug 105593); silenced for the header's lines only.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <immintrin.h>
#pragma GCC diagnostic pop
#endif

namespace cubecorr::nn {

namespace {

// Largest head bias magnitude accepted: with |a| <= 127 * 32768 * kMaxHidden < 2^29 from int8
// weights, |a + b| stays below 2^31, so an int8 head's accumulator holds int32 values (the PIL
// prints them as such); the int64 accumulator itself (int16 heads: |a| < 2^38) cannot overflow.
constexpr std::int64_t kMaxHeadBias = std::int64_t{1} << 30;

bool finite_all(const double* x, const std::size_t n) {
  for (std::size_t k = 0; k < n; ++k) {
    if (!std::isfinite(x[k])) return false;
  }
  return true;
}

#ifndef CUBECORR_NN_ARM_DSP
// Portable kernel, blocked layout (lstm_fixed.hpp): the exact int32 row sums of every block into
// acc. |sum| <= 128 * 32768 * kMaxHiddenPad < 2^30, so no overflow and any order gives the same
// value (an int16 matrix's planes too: |hi|, |lo| <= 128).
void dot_rows_portable(const std::int8_t* w, const int blocks, const int quads,
                       const std::int16_t* x, std::int32_t* acc) {
  for (int b = 0; b < blocks; ++b) {
    std::int32_t* a = acc + b * kRowBlock;
    for (int r = 0; r < kRowBlock; ++r) a[r] = 0;
    for (int q = 0; q < quads; ++q) {
      const std::int16_t* xq = x + kColQuad * q;
      const std::int8_t* wq = w + block_quad_offset(b, q, blocks, quads);
      for (int r = 0; r < kRowBlock; ++r) {
        const std::int8_t* wr = wq + kColQuad * r;
        a[r] += wr[0] * xq[0] + wr[1] * xq[1] + wr[2] * xq[2] + wr[3] * xq[3];
      }
    }
  }
}
#endif  // !CUBECORR_NN_ARM_DSP

#ifdef CUBECORR_NN_ARM_DSP
#define CUBECORR_DSP_INLINE inline __attribute__((always_inline))
// Cortex-M DSP kernel (Armv7E-M: SMLAD = two signed 16 x 16 products added to an int32
// accumulator, SXTB16 = sign-extend bytes 0 and 2 to two int16 lanes, optionally after a
// rotation by 8 bits; Arm ARMv7-M Architecture Reference Manual A7.7.131 / A7.7.186). The idea is
// CMSIS-NN's s8 kernels (weights widened in registers by SXTB16, inputs read as int16 pairs);
// the code and the layout are this project's.
//
// Layout (load() builds it, see arena_index()): each 16-row block is four 4-row sub-blocks; a
// sub-block holds, for every group of 8 columns, 8 bytes per row in the order
// w0 w2 w1 w3 w4 w6 w5 w7. One 32-bit word [w0 w2 w1 w3] then gives (w0, w1) through SXTB16
// and (w2, w3) through SXTB16 ROR #8, which pair with the input words (x0, x1) and (x2, x3)
// as they lie in memory, so the inputs are used as stored.
//
// Inner loop, per 8 columns and 4 rows (32 MACs): 2 LDRD for the inputs, 4 LDRD for the
// weights, 16 SXTB16, 16 SMLAD, CMP + BNE = 40 instructions, 1.25 per MAC. Four accumulators,
// eight input lanes and three temporaries use 14 registers (r0-r12, lr), all GCC has.
//
// Exactness: SMLAD wraps its int32 sum (setting only the sticky Q flag), and every partial sum
// of a row is bounded by sum |w| |x| <= 128 * 32768 * kMaxHiddenPad = 2^29 < 2^31 (|w| <= 128
// for any int8, |x| <= 32768, at most kMaxHiddenPad = 128 columns). So no partial sum
// overflows, and the int32 result equals the exact integer dot product, whatever the order of
// the additions: the same integers as matvec_portable and the AVX-512 kernel.
CUBECORR_DSP_INLINE void dot4x8_dsp(const std::int8_t*& wp, const std::int16_t* x, const std::int16_t* xe,
                       std::int32_t* acc) {
  std::int32_t a0 = 0, a1 = 0, a2 = 0, a3 = 0;
  const std::int16_t* xp = x;
  std::uint32_t x0, x1, x2, x3, t1, t2, s;
#define CUBECORR_DSP_ROW(A)                         \
  "ldrd   %[t1], %[t2], [%[wp]], #8\n\t"            \
  "sxtb16 %[s], %[t1]\n\t"                          \
  "smlad  %[" A "], %[s], %[x0], %[" A "]\n\t"      \
  "sxtb16 %[t1], %[t1], ror #8\n\t"                 \
  "smlad  %[" A "], %[t1], %[x1], %[" A "]\n\t"     \
  "sxtb16 %[s], %[t2]\n\t"                          \
  "smlad  %[" A "], %[s], %[x2], %[" A "]\n\t"      \
  "sxtb16 %[t2], %[t2], ror #8\n\t"                 \
  "smlad  %[" A "], %[t2], %[x3], %[" A "]\n\t"
  __asm__ volatile(
      "1:\n\t"
      "ldrd   %[x2], %[x3], [%[xp], #8]\n\t"
      "ldrd   %[x0], %[x1], [%[xp]], #16\n\t"
      CUBECORR_DSP_ROW("a0") CUBECORR_DSP_ROW("a1") CUBECORR_DSP_ROW("a2")
      CUBECORR_DSP_ROW("a3")
      "cmp    %[xp], %[xe]\n\t"
      "bne    1b\n\t"
      : [a0] "+r"(a0), [a1] "+r"(a1), [a2] "+r"(a2), [a3] "+r"(a3), [wp] "+r"(wp),
        [xp] "+r"(xp), [x0] "=&r"(x0), [x1] "=&r"(x1), [x2] "=&r"(x2), [x3] "=&r"(x3),
        [t1] "=&r"(t1), [t2] "=&r"(t2), [s] "=&r"(s)
      : [xe] "r"(xe)
      : "cc", "memory");
#undef CUBECORR_DSP_ROW
  acc[0] = a0;
  acc[1] = a1;
  acc[2] = a2;
  acc[3] = a3;
}

// The whole matrix: blocks x 16 rows, 2 * pairs columns (a multiple of 8, at least 8, so the
// do-while loop above runs at least once). Inputs and weights are 8-byte aligned (alignas(64)
// arrays, matrix and sub-block offsets multiples of 32 bytes), as LDRD requires. `epi(row, acc)`
// consumes each row's exact int32 dot product.
template <class Epilogue>
CUBECORR_DSP_INLINE void matvec_dsp_rows(const std::int8_t* w, const int blocks, const int pairs,
                                         const std::int16_t* x, Epilogue epi) {
  const std::int16_t* xe = x + 2 * pairs;
  const std::int8_t* wp = w;
  const int subs = blocks * (kRowBlock / 4);
  for (int sb = 0; sb < subs; ++sb) {
    std::int32_t acc[4];
    dot4x8_dsp(wp, x, xe, acc);
    const int r0 = 4 * sb;
    epi(r0, acc[0]);
    epi(r0 + 1, acc[1]);
    epi(r0 + 2, acc[2]);
    epi(r0 + 3, acc[3]);
  }
}

// int16 matrices (blob dtype 2, or layer 0's W with int16 input weights) are stored as int16 on
// this target and multiplied natively by SMLALD (two signed 16 x 16 products added to a 64-bit
// accumulator; Armv7-M ARM A7.7.140), so the exact int64 sum S of their single-rounding term
// (lstm_fixed.hpp) comes straight from the hardware. Layout (arena_index16): 2-row sub-blocks;
// per 8 columns, row a's 8 weights then row b's (32 bytes), so each weight word (w0, w1) pairs
// with the input word (x0, x1) as both lie in memory.
//
// Inner loop, per 8 columns and 2 rows (16 MACs): 2 LDRD for the inputs, 4 LDRD for the
// weights, 8 SMLALD, CMP + BNE = 16 instructions, 1.0 per MAC (the int8 kernel's 1.25 came from
// its SXTB16 widening, which int16 weights do not need). Two 64-bit accumulators, four input
// words, two temporaries and three pointers: 13 registers.
//
// Exactness: |S| <= 32639 * 32768 * kMaxHiddenPad < 2^37, far inside the 64-bit accumulator.
CUBECORR_DSP_INLINE void dot2x8_smlald(const std::int8_t*& wp, const std::int16_t* x, const std::int16_t* xe,
                          std::uint32_t* s0, std::int32_t* s1) {
  std::uint32_t a0 = 0, b0 = 0;
  std::int32_t a1 = 0, b1 = 0;
  const std::int16_t* xp = x;
  std::uint32_t x0, x1, x2, x3, t1, t2;
  __asm__ volatile(
      "1:\n\t"
      "ldrd   %[x2], %[x3], [%[xp], #8]\n\t"
      "ldrd   %[x0], %[x1], [%[xp]], #16\n\t"
      "ldrd   %[t1], %[t2], [%[wp]], #8\n\t"
      "smlald %[a0], %[a1], %[t1], %[x0]\n\t"
      "smlald %[a0], %[a1], %[t2], %[x1]\n\t"
      "ldrd   %[t1], %[t2], [%[wp]], #8\n\t"
      "smlald %[a0], %[a1], %[t1], %[x2]\n\t"
      "smlald %[a0], %[a1], %[t2], %[x3]\n\t"
      "ldrd   %[t1], %[t2], [%[wp]], #8\n\t"
      "smlald %[b0], %[b1], %[t1], %[x0]\n\t"
      "smlald %[b0], %[b1], %[t2], %[x1]\n\t"
      "ldrd   %[t1], %[t2], [%[wp]], #8\n\t"
      "smlald %[b0], %[b1], %[t1], %[x2]\n\t"
      "smlald %[b0], %[b1], %[t2], %[x3]\n\t"
      "cmp    %[xp], %[xe]\n\t"
      "bne    1b\n\t"
      : [a0] "+r"(a0), [a1] "+r"(a1), [b0] "+r"(b0), [b1] "+r"(b1), [wp] "+r"(wp),
        [xp] "+r"(xp), [x0] "=&r"(x0), [x1] "=&r"(x1), [x2] "=&r"(x2), [x3] "=&r"(x3),
        [t1] "=&r"(t1), [t2] "=&r"(t2)
      : [xe] "r"(xe)
      : "cc", "memory");
  s0[0] = a0;
  s1[0] = a1;
  s0[1] = b0;
  s1[1] = b1;
}

// An int16 matrix: blocks x 16 rows, 2 * pairs columns (a multiple of 8). `epi(row, s0, s1)`
// consumes each row's exact sum S = s1 2^32 + s0.
template <class Epilogue>
CUBECORR_DSP_INLINE void matvec16_dsp_rows(const std::int8_t* w, const int blocks,
                                           const int pairs, const std::int16_t* x, Epilogue epi) {
  const std::int16_t* xe = x + 2 * pairs;
  const std::int8_t* wp = w;
  const int subs = blocks * (kRowBlock / 2);
  for (int sb = 0; sb < subs; ++sb) {
    std::uint32_t s0[2];
    std::int32_t s1[2];
    dot2x8_smlald(wp, x, xe, s0, s1);
    epi(2 * sb, s0[0], s1[0]);
    epi(2 * sb + 1, s0[1], s1[1]);
  }
}

// The exact sum as int64.
CUBECORR_DSP_INLINE std::int64_t wide_sum(const std::uint32_t s0, const std::int32_t s1) {
  return static_cast<std::int64_t>((static_cast<std::uint64_t>(static_cast<std::uint32_t>(s1)) << 32) | s0);
}

// out[r] = rescale(W x, m, sh) for an int8 matrix (the unfused paths).
void matvec_dsp(const std::int8_t* w, const int blocks, const int pairs, const std::int16_t* x,
                const std::int32_t* m, const std::uint8_t* sh, std::int64_t* out) {
  matvec_dsp_rows(w, blocks, pairs, x, [=](const int r, const std::int32_t a) {
    out[r] = rescale_split(a, m[r], sh[r]);
  });
}

// rescale_split() for a shift known to be >= 33: (H + 2^(sh-33)) >> (sh-32), |result| < 2^29.
CUBECORR_DSP_INLINE std::int32_t rescale_hi(const std::int32_t acc, const std::int32_t m,
                                            const int sh) {
  const auto hi = static_cast<std::int32_t>((static_cast<std::int64_t>(acc) * m) >> 32);
  return (hi + (std::int32_t{1} << (sh - 33))) >> (sh - 32);
}

// rescale() for 16 <= sh <= 32 where the result is known to fit int32 (FixedRnn::load checks
// the bound per layer: |acc| <= 2^22 x columns, see fast32_): p = acc m + 2^(sh-1) by SMLAL,
// then the 64-bit shift from the two 32-bit halves, p >> sh = (L >> sh) | (H << (32 - sh)) for
// sh < 32 (the bits above 32 - sh of H are the sign, which the int32 result keeps), and H for
// sh = 32 (a shift by 32 would be undefined in C++).
CUBECORR_DSP_INLINE std::int32_t rescale_lo32(const std::int32_t acc, const std::int32_t m,
                                              const int sh) {
  const std::int64_t p = static_cast<std::int64_t>(acc) * m + (std::int64_t{1} << (sh - 1));
  const auto hi = static_cast<std::uint32_t>(static_cast<std::uint64_t>(p) >> 32);
  const auto lo = static_cast<std::uint32_t>(p);
  if (sh == 32) return static_cast<std::int32_t>(hi);
  return static_cast<std::int32_t>((lo >> sh) | (hi << (32 - sh)));
}

// rescale() of a W pass in the fused path: rescale_hi() where every shift of the layer is >= 33,
// else per row (kShort: shifts from the fast32_ bound up).
template <bool kShort>
CUBECORR_DSP_INLINE std::int32_t rescale_w32(const std::int32_t acc, const std::int32_t m,
                                             const int sh) {
  if (kShort && sh < 33) return rescale_lo32(acc, m, sh);
  return rescale_hi(acc, m, sh);
}

// sat16(round_shift(v, 8)) on an int64 in 32-bit steps: SSAT when the shifted value fits int32.
inline std::int32_t pre_q12_dsp(const std::int64_t v) {
  const std::int64_t q = (v + (std::int64_t{1} << (kSumToPre - 1))) >> kSumToPre;
  const auto q32 = static_cast<std::int32_t>(q);
  if (q32 == q) return __ssat(q32, 16);
  return q < 0 ? kInt16Min : kInt16Max;
}
#endif

#if defined(__x86_64__) && defined(__GNUC__)
#define CUBECORR_NN_AVX512 1
// Host-only AVX-512 VNNI kernel. VPDPBUSD (Intel SDM vol. 2) multiplies, in each int32 lane,
// four unsigned bytes of its first source with four signed bytes of its second and adds the
// four products to the lane, without saturation. The weights are signed bytes already; each
// int16 input is split exactly into two unsigned bytes,
//   x = 256 (xh - 128) + xl,  xl = x & 255,  xh = (x >> 8) + 128   (both in [0, 255]),
// so for a row with weights w:  sum w x = 256 (sum w xh - 128 sum w) + sum w xl.
// The hi accumulator starts at -128 sum w (per row, from load()), the lo one at 0, and the row
// sum is (hi << 8) + lo. Every partial sum is an exact integer far inside int32
// (|sum w xh| <= 128 * 255 * kMaxHiddenPad < 2^22), and (hi << 8) + lo is the exact dot
// product (|.| < 2^29), so the integers are those of matvec_portable.
// Why bytes: VPDPBUSD issues on two ports (p0, p5 on this Xeon; measured 2 per cycle) and needs
// no widening, where VPDPWSSD needs a VPMOVSXBW (port 5) per 32 weights: 0.5 instead of 1
// cycle per 32 multiply-accumulates. Eight 16-row blocks run side by side (16 accumulator
// chains for VPDPBUSD's 5-cycle latency), each quad of inputs broadcast once for all eight.
// The rescale runs on 8 int64 lanes: VPMULDQ (int32 x int32 -> int64, exact), + 2^(sh-1),
// VPSRAVQ by sh -- the integers of rescale().
#define CUBECORR_NN_VNNI_TARGET \
  __attribute__((target("avx512f,avx512bw,avx512dq,avx512vl,avx512vnni")))

CUBECORR_NN_VNNI_TARGET inline void rescale_store_avx512(const __m512i acc, const std::int32_t* m,
                                                         const std::int64_t* rnd,
                                                         const std::int64_t* sh,
                                                         std::int64_t* out) {
  const __m512i mult = _mm512_loadu_si512(m);
  // Even and odd int32 lanes: VPMULDQ reads the low half of each int64 lane.
  const __m512i pe = _mm512_mul_epi32(acc, mult);
  const __m512i po = _mm512_mul_epi32(_mm512_srli_epi64(acc, 32), _mm512_srli_epi64(mult, 32));
  // Rows 0..7 and 8..15 in order: interleave the even/odd products back.
  const __m512i lo_idx = _mm512_set_epi64(11, 3, 10, 2, 9, 1, 8, 0);
  const __m512i hi_idx = _mm512_set_epi64(15, 7, 14, 6, 13, 5, 12, 4);
  const __m512i p0 = _mm512_permutex2var_epi64(pe, lo_idx, po);
  const __m512i p1 = _mm512_permutex2var_epi64(pe, hi_idx, po);
  _mm512_storeu_si512(out, _mm512_srav_epi64(_mm512_add_epi64(p0, _mm512_loadu_si512(rnd)),
                                             _mm512_loadu_si512(sh)));
  _mm512_storeu_si512(out + 8, _mm512_srav_epi64(_mm512_add_epi64(p1, _mm512_loadu_si512(rnd + 8)),
                                                 _mm512_loadu_si512(sh + 8)));
}

// The input split into its low and high bytes (see above), one byte per column, padded
// columns included (x = 0 there: xl = 0, xh = 128, against zero weights).
CUBECORR_NN_VNNI_TARGET inline void split_bytes(const std::int16_t* x, const int cols,
                                                std::uint8_t* xl, std::uint8_t* xh) {
  for (int c = 0; c < cols; c += 32) {
    const __mmask32 k = cols - c >= 32 ? ~__mmask32{0} : (__mmask32{1} << (cols - c)) - 1;
    const __m512i v = _mm512_maskz_loadu_epi16(k, x + c);
    _mm256_mask_storeu_epi8(xl + c, k, _mm512_cvtepi16_epi8(v));
    // (x >> 8) + 128 as a byte is the high byte with its sign bit flipped.
    _mm256_mask_storeu_epi8(xh + c, k,
                            _mm256_xor_si256(_mm512_cvtepi16_epi8(_mm512_srli_epi16(v, 8)),
                                             _mm256_set1_epi8(static_cast<char>(0x80))));
  }
}

CUBECORR_NN_VNNI_TARGET inline __m512i quad_broadcast(const std::uint8_t* p) {
  std::int32_t v;
  std::memcpy(&v, p, sizeof v);  // four consecutive columns' bytes as one int32 lane
  return _mm512_set1_epi32(v);
}

// One full group: 8 blocks (128 rows), their quads interleaved (lstm_fixed.hpp), so quad q of
// block g is at w + (8 q + g) 64. Written in assembly because GCC 12 copies all sixteen
// accumulators between registers (and one to the stack) on every iteration of the intrinsic
// version, which halved its speed. Per quad: two broadcasts (low and high input bytes), eight
// 64-byte weight loads, sixteen VPDPBUSD into independent accumulators.
// One full group: 8 blocks (128 rows) whose quads are interleaved (lstm_fixed.hpp), quad q of
// block g at w + (8 q + g) 64. acc[16 g + r] = the exact dot product of row r of block g, from
// hi_init (see above). In assembly because GCC 12 copies all sixteen accumulators between
// registers (and one to the stack) on every iteration of the intrinsic version, which halved
// its speed. Per quad: two broadcasts (the inputs' low and high bytes), eight 64-byte weight
// loads, sixteen VPDPBUSD into independent accumulators (zmm16-23 low, zmm24-31 high). The
// prefetch runs 2 KiB (4 quads) ahead of the loads (measured ~5 % faster than the hardware
// prefetchers alone).
CUBECORR_NN_VNNI_TARGET inline void dot_group8(const std::int8_t* w, const int quads,
                                               const std::uint8_t* xl, const std::uint8_t* xh,
                                               const std::int32_t* hi_init, std::int32_t* acc) {
  long n = quads;
  const std::int8_t* wp = w;
  const std::uint8_t* pl = xl;
  const std::uint8_t* ph = xh;
  __asm__ volatile(
      "vpxord %%zmm16, %%zmm16, %%zmm16\n\t"
      "vmovdqu64 0(%[hi]), %%zmm24\n\t"
      "vpxord %%zmm17, %%zmm17, %%zmm17\n\t"
      "vmovdqu64 64(%[hi]), %%zmm25\n\t"
      "vpxord %%zmm18, %%zmm18, %%zmm18\n\t"
      "vmovdqu64 128(%[hi]), %%zmm26\n\t"
      "vpxord %%zmm19, %%zmm19, %%zmm19\n\t"
      "vmovdqu64 192(%[hi]), %%zmm27\n\t"
      "vpxord %%zmm20, %%zmm20, %%zmm20\n\t"
      "vmovdqu64 256(%[hi]), %%zmm28\n\t"
      "vpxord %%zmm21, %%zmm21, %%zmm21\n\t"
      "vmovdqu64 320(%[hi]), %%zmm29\n\t"
      "vpxord %%zmm22, %%zmm22, %%zmm22\n\t"
      "vmovdqu64 384(%[hi]), %%zmm30\n\t"
      "vpxord %%zmm23, %%zmm23, %%zmm23\n\t"
      "vmovdqu64 448(%[hi]), %%zmm31\n\t"
      "1:\n\t"
      "vpbroadcastd (%[pl]), %%zmm0\n\t"
      "vpbroadcastd (%[ph]), %%zmm1\n\t"
      "prefetcht0 2048(%[wp])\n\t"
      "vmovdqu64 0(%[wp]), %%zmm2\n\t"
      "vpdpbusd %%zmm2, %%zmm0, %%zmm16\n\t"
      "vpdpbusd %%zmm2, %%zmm1, %%zmm24\n\t"
      "prefetcht0 2112(%[wp])\n\t"
      "vmovdqu64 64(%[wp]), %%zmm3\n\t"
      "vpdpbusd %%zmm3, %%zmm0, %%zmm17\n\t"
      "vpdpbusd %%zmm3, %%zmm1, %%zmm25\n\t"
      "prefetcht0 2176(%[wp])\n\t"
      "vmovdqu64 128(%[wp]), %%zmm2\n\t"
      "vpdpbusd %%zmm2, %%zmm0, %%zmm18\n\t"
      "vpdpbusd %%zmm2, %%zmm1, %%zmm26\n\t"
      "prefetcht0 2240(%[wp])\n\t"
      "vmovdqu64 192(%[wp]), %%zmm3\n\t"
      "vpdpbusd %%zmm3, %%zmm0, %%zmm19\n\t"
      "vpdpbusd %%zmm3, %%zmm1, %%zmm27\n\t"
      "prefetcht0 2304(%[wp])\n\t"
      "vmovdqu64 256(%[wp]), %%zmm2\n\t"
      "vpdpbusd %%zmm2, %%zmm0, %%zmm20\n\t"
      "vpdpbusd %%zmm2, %%zmm1, %%zmm28\n\t"
      "prefetcht0 2368(%[wp])\n\t"
      "vmovdqu64 320(%[wp]), %%zmm3\n\t"
      "vpdpbusd %%zmm3, %%zmm0, %%zmm21\n\t"
      "vpdpbusd %%zmm3, %%zmm1, %%zmm29\n\t"
      "prefetcht0 2432(%[wp])\n\t"
      "vmovdqu64 384(%[wp]), %%zmm2\n\t"
      "vpdpbusd %%zmm2, %%zmm0, %%zmm22\n\t"
      "vpdpbusd %%zmm2, %%zmm1, %%zmm30\n\t"
      "prefetcht0 2496(%[wp])\n\t"
      "vmovdqu64 448(%[wp]), %%zmm3\n\t"
      "vpdpbusd %%zmm3, %%zmm0, %%zmm23\n\t"
      "vpdpbusd %%zmm3, %%zmm1, %%zmm31\n\t"
      "add $512, %[wp]\n\t"
      "add $4, %[pl]\n\t"
      "add $4, %[ph]\n\t"
      "dec %[n]\n\t"
      "jnz 1b\n\t"
      "vpslld $8, %%zmm24, %%zmm24\n\t"
      "vpaddd %%zmm16, %%zmm24, %%zmm24\n\t"
      "vmovdqu64 %%zmm24, 0(%[acc])\n\t"
      "vpslld $8, %%zmm25, %%zmm25\n\t"
      "vpaddd %%zmm17, %%zmm25, %%zmm25\n\t"
      "vmovdqu64 %%zmm25, 64(%[acc])\n\t"
      "vpslld $8, %%zmm26, %%zmm26\n\t"
      "vpaddd %%zmm18, %%zmm26, %%zmm26\n\t"
      "vmovdqu64 %%zmm26, 128(%[acc])\n\t"
      "vpslld $8, %%zmm27, %%zmm27\n\t"
      "vpaddd %%zmm19, %%zmm27, %%zmm27\n\t"
      "vmovdqu64 %%zmm27, 192(%[acc])\n\t"
      "vpslld $8, %%zmm28, %%zmm28\n\t"
      "vpaddd %%zmm20, %%zmm28, %%zmm28\n\t"
      "vmovdqu64 %%zmm28, 256(%[acc])\n\t"
      "vpslld $8, %%zmm29, %%zmm29\n\t"
      "vpaddd %%zmm21, %%zmm29, %%zmm29\n\t"
      "vmovdqu64 %%zmm29, 320(%[acc])\n\t"
      "vpslld $8, %%zmm30, %%zmm30\n\t"
      "vpaddd %%zmm22, %%zmm30, %%zmm30\n\t"
      "vmovdqu64 %%zmm30, 384(%[acc])\n\t"
      "vpslld $8, %%zmm31, %%zmm31\n\t"
      "vpaddd %%zmm23, %%zmm31, %%zmm31\n\t"
      "vmovdqu64 %%zmm31, 448(%[acc])\n\t"
      : [wp] "+r"(wp), [pl] "+r"(pl), [ph] "+r"(ph), [n] "+r"(n)
      : [hi] "r"(hi_init), [acc] "r"(acc)
      : "cc", "memory", "xmm0", "xmm1", "xmm2", "xmm3", "xmm16", "xmm17", "xmm18", "xmm19",
        "xmm20", "xmm21", "xmm22", "xmm23", "xmm24", "xmm25", "xmm26", "xmm27", "xmm28", "xmm29",
        "xmm30", "xmm31");
}

// acc[r] = sum_c W[r, c] x[c] for every row of the matrix's blocks (exact int32).
CUBECORR_NN_VNNI_TARGET void dot_rows_avx512(const std::int8_t* w, const int blocks,
                                             const int quads, const std::int16_t* x,
                                             const std::int32_t* hi_init, std::int32_t* acc) {
  alignas(64) std::uint8_t xl[kMaxInputPad > kMaxHiddenPad ? kMaxInputPad : kMaxHiddenPad];
  alignas(64) std::uint8_t xh[sizeof xl];
  split_bytes(x, kColQuad * quads, xl, xh);
  constexpr int kQuadBytes = kColQuad * kRowBlock;
  for (int g0 = 0; g0 < blocks; g0 += kBlockGroup) {
    const int gsize = blocks - g0 < kBlockGroup ? blocks - g0 : kBlockGroup;
    const std::int8_t* wg = w + block_quad_offset(g0, 0, blocks, quads);
    const int r0 = g0 * kRowBlock;
    if (gsize == kBlockGroup) {
      dot_group8(wg, quads, xl, xh, hi_init + r0, acc + r0);
      continue;
    }
    for (int g = 0; g < gsize; ++g) {  // the last, partial group: one block at a time
      __m512i lo = _mm512_setzero_si512();
      __m512i hi = _mm512_loadu_si512(hi_init + r0 + g * kRowBlock);
      for (int q = 0; q < quads; ++q) {
        const __m512i wv = _mm512_loadu_si512(wg + (q * gsize + g) * kQuadBytes);
        lo = _mm512_dpbusd_epi32(lo, quad_broadcast(xl + kColQuad * q), wv);
        hi = _mm512_dpbusd_epi32(hi, quad_broadcast(xh + kColQuad * q), wv);
      }
      _mm512_storeu_si512(acc + r0 + g * kRowBlock, _mm512_add_epi32(_mm512_slli_epi32(hi, 8), lo));
    }
  }
}

CUBECORR_NN_VNNI_TARGET void matvec_avx512(const std::int8_t* w, const int blocks,
                                           const int quads, const std::int16_t* x,
                                           const std::int32_t* hi_init, const std::int32_t* m,
                                           const std::int64_t* rnd, const std::int64_t* sh,
                                           std::int32_t* acc, std::int64_t* out) {
  dot_rows_avx512(w, blocks, quads, x, hi_init, acc);
  for (int r0 = 0; r0 < blocks * kRowBlock; r0 += kRowBlock) {
    rescale_store_avx512(_mm512_load_si512(acc + r0), m + r0, rnd + r0, sh + r0, out + r0);
  }
}

// The Q3.12 pre-activations of rows 0 .. rows-1 straight from the two matvecs' exact sums, for
// a layer whose shifts are all >= 33 (FixedRnn::simd32_), on 16 int32 lanes:
//   t = rescale_hi(a, m, sh) = ((a m >> 32) + 2^(sh-33)) >> (sh-32), equal to rescale() for
//   sh >= 33 (rescale_split in fixed_point.hpp), |t| <= 2^27 + 1 for |a| < 2^29, m < 2^31;
//   pre = sat16((tx + th + b' + 2^7) >> 8) with b' = b clamped to [-2^29, 2^29]: while
//   |b| <= 2^29 nothing changes; beyond, |tx + th| <= 2^28 + 2 leaves the true and the clamped
//   sum beyond +-(2^28 - 2) (2^20 - 1 > 32767 after the shift), so both saturate to the same
//   end. |sum| < 2^30 + 2^8: int32 throughout. VPMULDQ multiplies the even int32 lanes (and,
//   after a 32-bit shift, the odd ones) into int64; the high halves are put back in row order
//   by one blend, and VPSRAVD shifts each row by its own amount.
CUBECORR_NN_VNNI_TARGET inline __m512i rescale_hi16(const std::int32_t* acc, const std::int32_t* m,
                                                    const std::int32_t* rnd, const std::int32_t* sh) {
  const __m512i a = _mm512_loadu_si512(acc);
  const __m512i mv = _mm512_loadu_si512(m);
  const __m512i pe = _mm512_mul_epi32(a, mv);
  const __m512i po = _mm512_mul_epi32(_mm512_srli_epi64(a, 32), _mm512_srli_epi64(mv, 32));
  const __m512i hi = _mm512_mask_blend_epi32(0xAAAA, _mm512_srli_epi64(pe, 32), po);
  return _mm512_srav_epi32(_mm512_add_epi32(hi, _mm512_loadu_si512(rnd)), _mm512_loadu_si512(sh));
}

CUBECORR_NN_VNNI_TARGET void pre_fused_avx512(const std::int32_t* ax, const std::int32_t* ah,
                                              const std::int32_t* mx, const std::int32_t* rx,
                                              const std::int32_t* sx, const std::int32_t* mh,
                                              const std::int32_t* rh, const std::int32_t* shh,
                                              const std::int32_t* b, const int rows,
                                              std::int16_t* pre) {
  const __m512i half = _mm512_set1_epi32(1 << (kSumToPre - 1));
  for (int r = 0; r < rows; r += kRowBlock) {
    const __m512i v = _mm512_add_epi32(
        _mm512_add_epi32(rescale_hi16(ax + r, mx + r, rx + r, sx + r),
                         rescale_hi16(ah + r, mh + r, rh + r, shh + r)),
        _mm512_add_epi32(_mm512_loadu_si512(b + r), half));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(pre + r),
                        _mm512_cvtsepi32_epi16(_mm512_srai_epi32(v, kSumToPre)));
  }
}

// rescale() of rows 0 .. rows-1 of exact sums into int64 (the general path).
CUBECORR_NN_VNNI_TARGET void rescale_rows_avx512(const std::int32_t* acc, const int rows,
                                                 const std::int32_t* m, const std::int64_t* rnd,
                                                 const std::int64_t* sh, std::int64_t* out) {
  for (int r = 0; r < rows; r += kRowBlock) {
    rescale_store_avx512(_mm512_loadu_si512(acc + r), m + r, rnd + r, sh + r, out + r);
  }
}

bool cpu_has_avx512_vnni() {
  return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
         __builtin_cpu_supports("avx512vnni");
}

// Host AVX2 kernel (x86-64 without AVX-512 VNNI, e.g. AMD Zen 2/3), on the same blocked layout.
// VPMADDWD (Intel SDM vol. 2) multiplies int16 pairs and adds each pair into an int32 lane, so
// a quad of a block's 4 rows (16 weights, sign-extended by VPMOVSXBW) against the quad's 4
// inputs broadcast to every 64-bit lane gives 8 lanes: two partial sums per row. Every product
// is <= 128 * 32768 = 2^22 and every partial sum < 2^29 (matvec_portable), so the sums are
// exact and the integers are the portable kernel's. VPHADDD then adds each row's two partial
// sums.
#define CUBECORR_NN_AVX2_TARGET __attribute__((target("avx2")))

CUBECORR_NN_AVX2_TARGET inline __m256i madd_rows4(const std::int8_t* w, const __m256i xv) {
  const __m256i wv = _mm256_cvtepi8_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(w)));
  return _mm256_madd_epi16(wv, xv);
}

// Rows 0..15 of one block from its 4 accumulators (rows 4k .. 4k+3 in acc[k], two partial sums
// per row), in row order.
CUBECORR_NN_AVX2_TARGET inline void store_rows16(const __m256i* acc, std::int32_t* rows) {
  // VPHADDD works per 128-bit lane: (r0 r1 r4 r5 | r2 r3 r6 r7); the qword permute restores
  // the order.
  const __m256i h01 = _mm256_permute4x64_epi64(_mm256_hadd_epi32(acc[0], acc[1]), 0xD8);
  const __m256i h23 = _mm256_permute4x64_epi64(_mm256_hadd_epi32(acc[2], acc[3]), 0xD8);
  _mm256_storeu_si256(reinterpret_cast<__m256i*>(rows), h01);
  _mm256_storeu_si256(reinterpret_cast<__m256i*>(rows + 8), h23);
}

// One block's exact int32 row sums (a group's odd block out, see dot_rows_avx2), quad q at
// wp + q stride, into rows[0 .. 15]. Two quads an iteration, prefetched 8 quads ahead (the
// hardware prefetchers alone leave the strided stream waiting on L2).
CUBECORR_NN_AVX2_TARGET void dot_block_avx2(const std::int8_t* wp, const std::size_t stride,
                                            const int quads, const std::int16_t* x,
                                            std::int32_t* rows) {
  __m256i a[4] = {_mm256_setzero_si256(), _mm256_setzero_si256(), _mm256_setzero_si256(),
                  _mm256_setzero_si256()};
  for (int q = 0; q + 2 <= quads; q += 2, wp += 2 * stride) {  // quads is even (kColAlign)
    // PREFETCHT0 never faults, so the lines ahead of the last quads (the next blocks' or past
    // the arena) need no guard; the address is formed as an integer.
    const std::uintptr_t ahead = reinterpret_cast<std::uintptr_t>(wp) + 8 * stride;
    _mm_prefetch(reinterpret_cast<const char*>(ahead), _MM_HINT_T0);
    _mm_prefetch(reinterpret_cast<const char*>(ahead + stride), _MM_HINT_T0);
    std::int64_t xq0, xq1;
    std::memcpy(&xq0, x + kColQuad * q, sizeof xq0);  // four int16 inputs each
    std::memcpy(&xq1, x + kColQuad * (q + 1), sizeof xq1);
    const __m256i xv0 = _mm256_set1_epi64x(xq0);
    const __m256i xv1 = _mm256_set1_epi64x(xq1);
    for (int k = 0; k < 4; ++k) {
      a[k] = _mm256_add_epi32(a[k], _mm256_add_epi32(madd_rows4(wp + 16 * k, xv0),
                                                    madd_rows4(wp + stride + 16 * k, xv1)));
    }
  }
  store_rows16(a, rows);
}

// Two adjacent blocks of a group (rows 32 g .. 32 g + 31 of it): their quads lie side by side,
// 128 contiguous bytes per quad q at wp + q stride. Per quad one broadcast of the four inputs
// serves both blocks: 8 x (VPMOVSXBW m128, VPMADDWD, VPADDD) into 8 accumulators. Those 12 vector
// ops per 64 weight bytes are the floor of this method on Zen 3's four FP pipes (Agner Fog,
// "The microarchitecture of Intel, AMD and VIA CPUs", Zen 3 chapter). Measured on the Zen 3
// host: VPMOVSXBW ymm, m128 and VPMADDWD each 2 per cycle alone and 4 per cycle mixed (disjoint
// pipes), VPADDD 4 per cycle, and the kernel's mix 3.1 cycles per 64 bytes in registers. So the
// rest of the loop has to stay out of the way: one broadcast per quad for both blocks (the
// one-block loop needs one per block), and assembly, because GCC 12 copies the accumulators
// between registers on every iteration of the intrinsic version (4 VMOVDQA per 2 quads, in the
// 6-wide dispatch the vector ops need). Two quads an iteration (quads is even: kColAlign), the
// strided stream (one 128-byte pair of lines per quad) prefetched kPrefetchQuads quads ahead.
// All dot products (3 x 128 LSTM step) 6.2 -> 5.6 us, ~3.2 cycles per 64 bytes, from L2.
constexpr int kPrefetchQuads = 8;

CUBECORR_NN_AVX2_TARGET inline void dot_pair_avx2(const std::int8_t* wp, const std::size_t stride,
                                                  const int quads, const std::int16_t* x,
                                                  std::int32_t* rows) {
  long n = quads / 2;
  const std::int8_t* p = wp;
  const std::int16_t* xp = x;
  // PREFETCHT0 never faults, so the lines ahead of the last quads (the next blocks' or past
  // the arena) need no guard; the address is formed as an integer.
  std::uintptr_t pf = reinterpret_cast<std::uintptr_t>(wp) + kPrefetchQuads * stride;
  const std::size_t st = stride;
#define CUBECORR_AVX2_MAC(OFF, XV, ACC) \
  "vpmovsxbw " OFF ", %%ymm10\n\t"      \
  "vpmaddwd %%ymm" XV ", %%ymm10, %%ymm10\n\t" \
  "vpaddd %%ymm10, %%ymm" ACC ", %%ymm" ACC "\n\t"
#define CUBECORR_AVX2_MAC2(OFF, XV, ACC) \
  "vpmovsxbw " OFF ", %%ymm11\n\t"      \
  "vpmaddwd %%ymm" XV ", %%ymm11, %%ymm11\n\t" \
  "vpaddd %%ymm11, %%ymm" ACC ", %%ymm" ACC "\n\t"
  __asm__ volatile(
      "vpxor %%xmm0, %%xmm0, %%xmm0\n\t"
      "vpxor %%xmm1, %%xmm1, %%xmm1\n\t"
      "vpxor %%xmm2, %%xmm2, %%xmm2\n\t"
      "vpxor %%xmm3, %%xmm3, %%xmm3\n\t"
      "vpxor %%xmm4, %%xmm4, %%xmm4\n\t"
      "vpxor %%xmm5, %%xmm5, %%xmm5\n\t"
      "vpxor %%xmm6, %%xmm6, %%xmm6\n\t"
      "vpxor %%xmm7, %%xmm7, %%xmm7\n\t"
      "test %[n], %[n]\n\t"  // no quads (not reached from load()): zero sums
      "jz 2f\n\t"
      // The loop on a 32-byte boundary (the fetch window), so that its speed does not move
      // with the code around it.
      ".p2align 5\n\t"
      "1:\n\t"
      "vpbroadcastq (%[xp]), %%ymm8\n\t"
      "vpbroadcastq 8(%[xp]), %%ymm9\n\t"
      "prefetcht0 (%[pf])\n\t"
      "prefetcht0 64(%[pf])\n\t"
      "prefetcht0 (%[pf],%[st])\n\t"
      "prefetcht0 64(%[pf],%[st])\n\t"
      CUBECORR_AVX2_MAC("0(%[p])", "8", "0")
      CUBECORR_AVX2_MAC2("16(%[p])", "8", "1")
      CUBECORR_AVX2_MAC("32(%[p])", "8", "2")
      CUBECORR_AVX2_MAC2("48(%[p])", "8", "3")
      CUBECORR_AVX2_MAC("64(%[p])", "8", "4")
      CUBECORR_AVX2_MAC2("80(%[p])", "8", "5")
      CUBECORR_AVX2_MAC("96(%[p])", "8", "6")
      CUBECORR_AVX2_MAC2("112(%[p])", "8", "7")
      CUBECORR_AVX2_MAC("0(%[p],%[st])", "9", "0")
      CUBECORR_AVX2_MAC2("16(%[p],%[st])", "9", "1")
      CUBECORR_AVX2_MAC("32(%[p],%[st])", "9", "2")
      CUBECORR_AVX2_MAC2("48(%[p],%[st])", "9", "3")
      CUBECORR_AVX2_MAC("64(%[p],%[st])", "9", "4")
      CUBECORR_AVX2_MAC2("80(%[p],%[st])", "9", "5")
      CUBECORR_AVX2_MAC("96(%[p],%[st])", "9", "6")
      CUBECORR_AVX2_MAC2("112(%[p],%[st])", "9", "7")
      "lea (%[p],%[st],2), %[p]\n\t"
      "lea (%[pf],%[st],2), %[pf]\n\t"
      "add $16, %[xp]\n\t"
      "dec %[n]\n\t"
      "jnz 1b\n\t"
      "2:\n\t"
      // Rows in order (store_rows16): VPHADDD per 128-bit lane, then the qword permute.
      "vphaddd %%ymm1, %%ymm0, %%ymm0\n\t"
      "vphaddd %%ymm3, %%ymm2, %%ymm2\n\t"
      "vphaddd %%ymm5, %%ymm4, %%ymm4\n\t"
      "vphaddd %%ymm7, %%ymm6, %%ymm6\n\t"
      "vpermq $0xD8, %%ymm0, %%ymm0\n\t"
      "vpermq $0xD8, %%ymm2, %%ymm2\n\t"
      "vpermq $0xD8, %%ymm4, %%ymm4\n\t"
      "vpermq $0xD8, %%ymm6, %%ymm6\n\t"
      "vmovdqu %%ymm0, 0(%[rows])\n\t"
      "vmovdqu %%ymm2, 32(%[rows])\n\t"
      "vmovdqu %%ymm4, 64(%[rows])\n\t"
      "vmovdqu %%ymm6, 96(%[rows])\n\t"
      : [p] "+r"(p), [pf] "+r"(pf), [xp] "+r"(xp), [n] "+r"(n)
      : [st] "r"(st), [rows] "r"(rows)
      : "cc", "memory", "xmm0", "xmm1", "xmm2", "xmm3", "xmm4", "xmm5", "xmm6", "xmm7", "xmm8",
        "xmm9", "xmm10", "xmm11");
#undef CUBECORR_AVX2_MAC
#undef CUBECORR_AVX2_MAC2
}

static_assert(kColAlign % (2 * kColQuad) == 0, "the AVX2 loops take two quads an iteration");

// Exact int32 row sums of every block into acc (16 rows a block, padded rows 0): the blocks of
// each group two at a time (dot_pair_avx2), an odd one out alone (dot_block_avx2).
CUBECORR_NN_AVX2_TARGET void dot_rows_avx2(const std::int8_t* w, const int blocks, const int quads,
                                           const std::int16_t* x, std::int32_t* acc) {
  constexpr std::size_t kQuadBytes = kColQuad * kRowBlock;
  for (int g0 = 0; g0 < blocks; g0 += kBlockGroup) {
    const int gsize = blocks - g0 < kBlockGroup ? blocks - g0 : kBlockGroup;
    const std::size_t stride = static_cast<std::size_t>(gsize) * kQuadBytes;  // quad q -> q + 1
    const std::int8_t* wg = w + block_quad_offset(g0, 0, blocks, quads);
    int g = 0;
    for (; g + 2 <= gsize; g += 2) {
      dot_pair_avx2(wg + g * kQuadBytes, stride, quads, x, acc + (g0 + g) * kRowBlock);
    }
    if (g < gsize) dot_block_avx2(wg + g * kQuadBytes, stride, quads, x, acc + (g0 + g) * kRowBlock);
  }
}

// pre_fused_avx512 on 8 lanes (the same integers; its comment gives the bounds): for a layer
// whose shifts are all >= 33, pre = sat16((rescale_hi(ax) + rescale_hi(ah) + b' + 2^7) >> 8)
// for rows 0 .. rows-1 (rounded up to 16), int32 throughout.
CUBECORR_NN_AVX2_TARGET inline __m256i rescale_hi8(const std::int32_t* acc, const std::int32_t* m,
                                                   const std::int32_t* rnd, const std::int32_t* sh) {
  const __m256i a = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(acc));
  const __m256i mv = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(m));
  const __m256i pe = _mm256_mul_epi32(a, mv);  // even lanes' products, int64
  const __m256i po = _mm256_mul_epi32(_mm256_srli_epi64(a, 32), _mm256_srli_epi64(mv, 32));
  const __m256i hi = _mm256_blend_epi32(_mm256_srli_epi64(pe, 32), po, 0xAA);
  return _mm256_srav_epi32(_mm256_add_epi32(hi, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(rnd))),
                           _mm256_loadu_si256(reinterpret_cast<const __m256i*>(sh)));
}

struct FusedRows {  // pre_fused_avx2's per-row constants (FixedRnn::load)
  const std::int32_t *ax, *ah, *mx, *rx, *sx, *mh, *rh, *shh, *b;
};

// Arithmetic right shift of int64 lanes (AVX2 has only the logical one): for v < 0,
// floor(v / 2^k) = ~floor(~v / 2^k), and ~v >= 0.
CUBECORR_NN_AVX2_TARGET inline __m256i srav64(const __m256i v, const __m256i k) {
  const __m256i neg = _mm256_cmpgt_epi64(_mm256_setzero_si256(), v);
  return _mm256_xor_si256(_mm256_srlv_epi64(_mm256_xor_si256(v, neg), k), neg);
}

CUBECORR_NN_AVX2_TARGET inline __m256i load4x32_64(const std::int32_t* p) {  // sign-extended
  return _mm256_cvtepi32_epi64(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p)));
}
CUBECORR_NN_AVX2_TARGET inline __m256i load4x64(const std::int64_t* p) {
  return _mm256_loadu_si256(reinterpret_cast<const __m256i*>(p));
}

// pre_w16_avx2's W rows, 4 a call: c = clamp(rescale_wide(256 hi + lo, m, sh) + b, +-2^29).
// For sh >= 9, with A = hi m and B = lo m (exact int64 products, |A| < 2^60) and
// B = 256 floor(B / 256) + B', 0 <= B' < 256:
//   floor((256 A + B + 2^(sh-1)) / 2^sh) = floor((A + floor(B / 256) + 2^(sh-9)) / 2^(sh-8)),
// because B' / 256 < 1 cannot carry past the integer part; no product needs more than 61 bits.
CUBECORR_NN_AVX2_TARGET inline __m128i w16_term4(const std::int32_t* hi, const std::int32_t* lo,
                                                const std::int32_t* m, const std::int64_t* rnd,
                                                const std::int64_t* sh, const std::int64_t* b) {
  const __m256i mv = load4x32_64(m);
  const __m256i a = _mm256_mul_epi32(load4x32_64(hi), mv);
  const __m256i bq = srav64(_mm256_mul_epi32(load4x32_64(lo), mv), _mm256_set1_epi64x(8));
  const __m256i v = _mm256_add_epi64(_mm256_add_epi64(a, bq), _mm256_srli_epi64(load4x64(rnd), 8));
  const __m256i t = _mm256_add_epi64(
      srav64(v, _mm256_sub_epi64(load4x64(sh), _mm256_set1_epi64x(8))), load4x64(b));
  const __m256i hi_c = _mm256_set1_epi64x(std::int64_t{1} << 29);
  const __m256i lo_c = _mm256_set1_epi64x(-(std::int64_t{1} << 29));
  const __m256i c = _mm256_blendv_epi8(
      _mm256_blendv_epi8(t, hi_c, _mm256_cmpgt_epi64(t, hi_c)), lo_c, _mm256_cmpgt_epi64(lo_c, t));
  // The low words of the four lanes (each in int32 now), in order.
  return _mm256_castsi256_si128(
      _mm256_permutevar8x32_epi32(c, _mm256_setr_epi32(0, 2, 4, 6, 1, 3, 5, 7)));
}

// kW false: the W term is already in b (pre_w16_avx2), only R's sums are rescaled here.
template <bool kW>
CUBECORR_NN_AVX2_TARGET inline __m256i pre_eight_avx2(const FusedRows& f, const int r) {
  __m256i t = rescale_hi8(f.ah + r, f.mh + r, f.rh + r, f.shh + r);
  if (kW) t = _mm256_add_epi32(t, rescale_hi8(f.ax + r, f.mx + r, f.rx + r, f.sx + r));
  const __m256i v = _mm256_add_epi32(
      t, _mm256_add_epi32(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(f.b + r)),
                          _mm256_set1_epi32(1 << (kSumToPre - 1))));
  return _mm256_srai_epi32(v, kSumToPre);
}

template <bool kW = true>
CUBECORR_NN_AVX2_TARGET void pre_fused_avx2(const FusedRows& f, const int rows, std::int16_t* pre) {
  for (int r = 0; r < rows; r += kRowBlock) {
    // VPACKSSDW saturates to int16 per 128-bit lane; the qword permute restores row order.
    const __m256i p = _mm256_permute4x64_epi64(
        _mm256_packs_epi32(pre_eight_avx2<kW>(f, r), pre_eight_avx2<kW>(f, r + 8)), 0xD8);
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(pre + r), p);
  }
}

// table_lookup (fixed_point.hpp) on 8 int32 lanes of Q3.12 values, from the table packed as
// v[k] = (T[k+1] - T[k]) << 16 | T[k] (each half fits int16: |T| <= 32767, adjacent entries
// differ by at most 2048, tanh's slope x 2^15 / 16). The entries are fetched by eight scalar
// loads into VPINSRD rather than one VPGATHERDD: on the Zen 3 host the gather measured ~11-15
// cycles per 8 lanes, the loads ~9, and the LSTM cells 0.43 -> 0.35 us per 3 x 128 layer.
CUBECORR_NN_AVX2_TARGET inline __m256i gather8(const std::int32_t* packed, const __m256i k) {
  const __m128i kl = _mm256_castsi256_si128(k);
  const __m128i kh = _mm256_extracti128_si256(k, 1);
  const auto a = static_cast<std::uint64_t>(_mm_cvtsi128_si64(kl));  // indices in [0, 255]
  const auto b = static_cast<std::uint64_t>(_mm_extract_epi64(kl, 1));
  const auto c = static_cast<std::uint64_t>(_mm_cvtsi128_si64(kh));
  const auto d = static_cast<std::uint64_t>(_mm_extract_epi64(kh, 1));
  __m128i lo = _mm_cvtsi32_si128(packed[static_cast<std::uint32_t>(a)]);
  lo = _mm_insert_epi32(lo, packed[a >> 32], 1);
  lo = _mm_insert_epi32(lo, packed[static_cast<std::uint32_t>(b)], 2);
  lo = _mm_insert_epi32(lo, packed[b >> 32], 3);
  __m128i hi = _mm_cvtsi32_si128(packed[static_cast<std::uint32_t>(c)]);
  hi = _mm_insert_epi32(hi, packed[c >> 32], 1);
  hi = _mm_insert_epi32(hi, packed[static_cast<std::uint32_t>(d)], 2);
  hi = _mm_insert_epi32(hi, packed[d >> 32], 3);
  return _mm256_inserti128_si256(_mm256_castsi128_si256(lo), hi, 1);
}

// The interpolation in one VPMADDWD: the entry's int16 halves (T, D) times (256, t) give
// 256 T + D t exactly (< 2^23 + 2^19), and (256 T + D t + 128) >> 8 = T + ((D t + 128) >> 8)
// (256 T is a multiple of 256). t = u & 255 = x & 255 (u = x + 32768), placed as the high
// int16 of each lane.
CUBECORR_NN_AVX2_TARGET inline __m256i interp8(const __m256i v, const __m256i x) {
  const __m256i m = _mm256_or_si256(
      _mm256_and_si256(_mm256_slli_epi32(x, 16), _mm256_set1_epi32(0x00FF0000)),
      _mm256_set1_epi32(256));
  return _mm256_srai_epi32(_mm256_add_epi32(_mm256_madd_epi16(v, m), _mm256_set1_epi32(128)), 8);
}

CUBECORR_NN_AVX2_TARGET inline __m256i lookup8(const std::int32_t* packed, const __m256i x) {
  const __m256i k = _mm256_srli_epi32(_mm256_add_epi32(x, _mm256_set1_epi32(32768)), 8);
  return interp8(gather8(packed, k), x);
}

CUBECORR_NN_AVX2_TARGET inline __m256i clamp16x8(const __m256i v) {
  return _mm256_max_epi32(_mm256_min_epi32(v, _mm256_set1_epi32(kInt16Max)),
                          _mm256_set1_epi32(kInt16Min));
}

CUBECORR_NN_AVX2_TARGET inline __m256i load16x8(const std::int16_t* p) {
  return _mm256_cvtepi16_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p)));
}

// lookup8 of x = p[0 .. 7] in memory: for int16 x, k = (x + 32768) >> 8 = (x >> 8) + 128, so
// the entry is (packed + 128)[x >> 8] with x >> 8 the sign-extended high byte (one MOVSX load
// a lane), no index vector to extract lane by lane on the vector pipes.
CUBECORR_NN_AVX2_TARGET inline __m256i lookup8_mem(const std::int32_t* packed,
                                                   const std::int16_t* p) {
  const std::int32_t* centre = packed + kTableIntervals / 2;
  __m128i lo = _mm_cvtsi32_si128(centre[p[0] >> 8]);
  lo = _mm_insert_epi32(lo, centre[p[1] >> 8], 1);
  lo = _mm_insert_epi32(lo, centre[p[2] >> 8], 2);
  lo = _mm_insert_epi32(lo, centre[p[3] >> 8], 3);
  __m128i hi = _mm_cvtsi32_si128(centre[p[4] >> 8]);
  hi = _mm_insert_epi32(hi, centre[p[5] >> 8], 1);
  hi = _mm_insert_epi32(hi, centre[p[6] >> 8], 2);
  hi = _mm_insert_epi32(hi, centre[p[7] >> 8], 3);
  return interp8(_mm256_inserti128_si256(_mm256_castsi128_si256(lo), hi, 1), load16x8(p));
}


CUBECORR_NN_AVX2_TARGET inline void store16x8(std::int16_t* p, const __m256i v) {  // v in int16
  const __m256i packed = _mm256_permute4x64_epi64(_mm256_packs_epi32(v, v), 0x08);
  _mm_storeu_si128(reinterpret_cast<__m128i*>(p), _mm256_castsi256_si128(packed));
}

// lstm_cells_body from Q3.12 pre-activations, 8 units a step on int32 lanes (its integers: the
// same products, roundings and clamps; every product < 2^30), in two passes over the units:
// the cell states (i, f, g), then the outputs (o, tanh of the new cell). In one pass a group
// of 8 is one dependency chain with two lookups in series, ~70 cycles by its latencies and
// about the group's measured time on the Zen 3 host (~71 cycles): its ~180 uops leave the
// 256-entry reorder buffer little room to overlap the next group. Each pass has one lookup per
// chain and half the uops; perf on the 3 x 128 step: the cells' share 13.0 -> 11.5 %.
struct CellConsts {  // per layer, from the cell fraction cf
  __m128i sc, up, dn;  // shift counts: i g -> 2^-cf; cell -> Q3.12 (cell_to_q12)
  __m256i rc, rdn;     // their rounding constants
};

CUBECORR_NN_AVX2_TARGET inline void lstm_c8_avx2(const CellConsts& k, const std::int32_t* sig,
                                                 const std::int32_t* tnh, const std::int16_t* pi,
                                                 const std::int16_t* pf, const std::int16_t* pg,
                                                 std::int16_t* ck) {
  const __m256i half = _mm256_set1_epi32(1 << (kQ15Frac - 1));
  const __m256i i = lookup8_mem(sig, pi);
  const __m256i f = lookup8_mem(sig, pf);
  const __m256i g = lookup8_mem(tnh, pg);
  const __m256i fc = _mm256_srai_epi32(_mm256_add_epi32(_mm256_mullo_epi32(f, load16x8(ck)), half),
                                       kQ15Frac);
  const __m256i ig = _mm256_sra_epi32(_mm256_add_epi32(_mm256_mullo_epi32(i, g), k.rc), k.sc);
  store16x8(ck, clamp16x8(_mm256_add_epi32(fc, ig)));
}

CUBECORR_NN_AVX2_TARGET inline void lstm_h8_avx2(const CellConsts& k, const std::int32_t* sig,
                                                 const std::int32_t* tnh, const std::int16_t* po,
                                                 const std::int16_t* ck, std::int16_t* hk) {
  const __m256i half = _mm256_set1_epi32(1 << (kQ15Frac - 1));
  const __m256i o = lookup8_mem(sig, po);
  const __m256i cq = clamp16x8(
      _mm256_sra_epi32(_mm256_add_epi32(_mm256_sll_epi32(load16x8(ck), k.up), k.rdn), k.dn));
  const __m256i hv =
      _mm256_srai_epi32(_mm256_add_epi32(_mm256_mullo_epi32(o, lookup8(tnh, cq)), half), kQ15Frac);
  store16x8(hk, clamp16x8(hv));
}

// GRU r, z gates: sigmoid of rows 0 .. rows-1 (rounded up to 8) into int32 Q0.15.
CUBECORR_NN_AVX2_TARGET void sigmoid_rows_avx2(const std::int16_t* pre, const int rows,
                                               const std::int32_t* sig, std::int32_t* gate) {
  for (int r = 0; r < rows; r += 8) {
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(gate + r), lookup8(sig, load16x8(pre + r)));
  }
}

// The GRU's n rows and state update (gru_n_body's integers) on 8 int32 lanes, for a layer with
// every shift >= 33 and every n-row bias within +-2^29 (FixedRnn::gru32_). Then, from the exact
// sums ax (W x, n rows) and an (R_n h or R_n (r .* h)): tx, th = rescale_hi(.) <= 2^27 + 1;
// lbr: (th + bh) r <= (2^27 + 1 + 2^29) 2^15 < 2^45 exactly in VPMULDQ's int64, and its
// rounded shift by 15 (< 2^30) is the low half of a logical shift, the two's complement bits
// of the arithmetic one; sum = tx + bx + that < 2^27 + 2^29 + 2^30 + 1 (lbr) or tx + th + bx +
// bh < 2^28 + 2^30 + 2 (not): int32 throughout; z (h - n) <= 32767 x 65534 < 2^31 - 2^14.
struct GruNRows {  // per layer, offset to the first n row
  const std::int32_t *ax, *an, *mx, *rx, *sx, *mh, *rh, *shh, *bx, *bh, *r, *z;
};

CUBECORR_NN_AVX2_TARGET inline __m256i mul_r_round15(const __m256i a, const __m256i r) {
  const __m256i half = _mm256_set1_epi64x(std::int64_t{1} << (kQ15Frac - 1));
  const __m256i pe = _mm256_srli_epi64(_mm256_add_epi64(_mm256_mul_epi32(a, r), half), kQ15Frac);
  const __m256i po = _mm256_srli_epi64(
      _mm256_add_epi64(_mm256_mul_epi32(_mm256_srli_epi64(a, 32), _mm256_srli_epi64(r, 32)), half),
      kQ15Frac);
  return _mm256_blend_epi32(pe, _mm256_slli_epi64(po, 32), 0xAA);
}

CUBECORR_NN_AVX2_TARGET inline __m256i load32x8(const std::int32_t* p) {
  return _mm256_loadu_si256(reinterpret_cast<const __m256i*>(p));
}

CUBECORR_NN_AVX2_TARGET void gru_n_avx2(const GruNRows& g, const int hid, const bool lbr,
                                        const std::int32_t* tnh, std::int16_t* h) {
  const __m256i half = _mm256_set1_epi32(1 << (kQ15Frac - 1));
  const __m256i pre_half = _mm256_set1_epi32(1 << (kSumToPre - 1));
  for (int k = 0; k + 8 <= hid; k += 8) {
    const __m256i tx = rescale_hi8(g.ax + k, g.mx + k, g.rx + k, g.sx + k);
    const __m256i th = rescale_hi8(g.an + k, g.mh + k, g.rh + k, g.shh + k);
    const __m256i bx = load32x8(g.bx + k);
    const __m256i bh = load32x8(g.bh + k);
    const __m256i sum =
        lbr ? _mm256_add_epi32(_mm256_add_epi32(tx, bx),
                               mul_r_round15(_mm256_add_epi32(th, bh), load32x8(g.r + k)))
            : _mm256_add_epi32(_mm256_add_epi32(tx, th), _mm256_add_epi32(bx, bh));
    const __m256i pre = clamp16x8(_mm256_srai_epi32(_mm256_add_epi32(sum, pre_half), kSumToPre));
    const __m256i n = lookup8(tnh, pre);
    const __m256i hv = load16x8(h + k);
    const __m256i upd = _mm256_srai_epi32(
        _mm256_add_epi32(_mm256_mullo_epi32(load32x8(g.z + k), _mm256_sub_epi32(hv, n)), half),
        kQ15Frac);
    store16x8(h + k, clamp16x8(_mm256_add_epi32(n, upd)));
  }
}

// A tail of fewer than 8 units runs through zero-padded copies.
CUBECORR_NN_AVX2_TARGET void lstm_cells_avx2(const std::int16_t* pre, const int hid, const int cf,
                                             const std::int32_t* sig, const std::int32_t* tnh,
                                             std::int16_t* c, std::int16_t* h) {
  const int sc = 2 * kQ15Frac - cf;  // in [15, 30]
  const int up = cf < kPreFrac ? kPreFrac - cf : 0;
  const int dn = cf > kPreFrac ? cf - kPreFrac : 0;
  const CellConsts kc{_mm_cvtsi32_si128(sc), _mm_cvtsi32_si128(up), _mm_cvtsi32_si128(dn),
                      _mm256_set1_epi32(1 << (sc - 1)), _mm256_set1_epi32(dn > 0 ? 1 << (dn - 1) : 0)};
  const int k8 = hid / 8 * 8;
  for (int k = 0; k < k8; k += 8) lstm_c8_avx2(kc, sig, tnh, pre + k, pre + hid + k, pre + 2 * hid + k, c + k);
  for (int k = 0; k < k8; k += 8) lstm_h8_avx2(kc, sig, tnh, pre + 3 * hid + k, c + k, h + k);
  if (k8 < hid) {
    const int n = hid - k8;
    std::int16_t t[6][8] = {};
    for (int j = 0; j < n; ++j) {
      for (int gate = 0; gate < 4; ++gate) t[gate][j] = pre[gate * hid + k8 + j];
      t[4][j] = c[k8 + j];
    }
    lstm_c8_avx2(kc, sig, tnh, t[0], t[1], t[2], t[4]);
    lstm_h8_avx2(kc, sig, tnh, t[3], t[4], t[5]);
    for (int j = 0; j < n; ++j) {
      c[k8 + j] = t[4][j];
      h[k8 + j] = t[5][j];
    }
  }
}

// The int8 head on 16 lanes: a[o] = b[o] + sum_k W[o,k] h[k] by VPMADDWD, exact in int32 (every
// partial sum of an int8 row is within 128 x 32768 x kMaxHidden = 2^29, kMaxHeadBias), then
// widened; units past the last multiple of 16 as in advance().
CUBECORR_NN_AVX2_TARGET std::int64_t head_dot_avx2(const std::int16_t* w, const std::int16_t* h,
                                                   const int hid) {
  __m256i acc = _mm256_setzero_si256();
  int k = 0;
  for (; k + 16 <= hid; k += 16) {
    acc = _mm256_add_epi32(
        acc, _mm256_madd_epi16(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(w + k)),
                               _mm256_loadu_si256(reinterpret_cast<const __m256i*>(h + k))));
  }
  __m128i s4 = _mm_add_epi32(_mm256_castsi256_si128(acc), _mm256_extracti128_si256(acc, 1));
  s4 = _mm_add_epi32(s4, _mm_shuffle_epi32(s4, 0x4E));
  s4 = _mm_add_epi32(s4, _mm_shuffle_epi32(s4, 0xB1));
  std::int64_t a = _mm_cvtsi128_si32(s4);
  for (; k < hid; ++k) a += w[k] * h[k];
  return a;
}

// quantize_input() on 4 lanes, the same IEEE double operations (VSUBPD, VDIVPD, VADDPD, and
// VROUNDPD toward -inf: each correctly rounded or exact, Intel SDM vol. 2), so the same q; the
// clamps are counted. Features past the last multiple of 4 go through quantize_input().
CUBECORR_NN_AVX2_TARGET std::uint32_t quantize_avx2(const double* x, const float* off,
                                                    const float* sc, const int n,
                                                    std::int16_t* q) {
  const __m256d hi = _mm256_set1_pd(static_cast<double>(kInt16Max));
  const __m256d lo = _mm256_set1_pd(static_cast<double>(kInt16Min));
  std::uint32_t clamped = 0;
  int j = 0;
  for (; j + 4 <= n; j += 4) {
    const __m256d o = _mm256_cvtps_pd(_mm_loadu_ps(off + j));  // float -> double: exact
    const __m256d s = _mm256_cvtps_pd(_mm_loadu_ps(sc + j));
    const __m256d v = _mm256_floor_pd(_mm256_add_pd(
        _mm256_div_pd(_mm256_sub_pd(_mm256_loadu_pd(x + j), o), s), _mm256_set1_pd(0.5)));
    const int over = _mm256_movemask_pd(_mm256_or_pd(_mm256_cmp_pd(v, hi, _CMP_GT_OQ),
                                                     _mm256_cmp_pd(v, lo, _CMP_LT_OQ)));
    clamped += static_cast<std::uint32_t>(__builtin_popcount(static_cast<unsigned>(over)));
    // Clamped, v is an integer in [-32768, 32767]: the truncating conversion is exact.
    const __m128i qi = _mm256_cvttpd_epi32(_mm256_max_pd(_mm256_min_pd(v, hi), lo));
    _mm_storel_epi64(reinterpret_cast<__m128i*>(q + j), _mm_packs_epi32(qi, qi));
  }
  for (; j < n; ++j) clamped += quantize_input(x[j], off[j], sc[j], q + j) ? 1u : 0u;
  return clamped;
}

bool cpu_has_avx2() { return __builtin_cpu_supports("avx2"); }

// lookup8's table entry k: (T[k+1] - T[k]) << 16 | T[k], both halves as int16 bit patterns.
std::int32_t packed_entry(const std::int32_t* t, const int k) {
  const auto lo = static_cast<std::uint32_t>(static_cast<std::uint16_t>(t[k]));
  const auto d = static_cast<std::uint32_t>(static_cast<std::uint16_t>(t[k + 1] - t[k]));
  const std::uint32_t u = (d << 16) | lo;
  std::int32_t v;
  std::memcpy(&v, &u, sizeof v);
  return v;
}
#elif !defined(CUBECORR_NN_ARM_DSP)
bool cpu_has_avx512_vnni() { return false; }
bool cpu_has_avx2() { return false; }
#endif

// ---- element-wise gate arithmetic --------------------------------------------------------------
// Plain loops over int32/int64 arrays: the portable path, and the definition the AVX-512 code
// below reproduces (LSTM cells, GRU r/z; the GRU candidate is this source compiled for AVX-512).
// The integers are those of fixed_point.hpp (the tests compare them with the NumPy reference).
#if defined(__GNUC__)
#define CUBECORR_NN_INLINE inline __attribute__((always_inline))
#else
#define CUBECORR_NN_INLINE inline
#endif

CUBECORR_NN_INLINE std::int32_t clamp16(const std::int64_t v) {
  return static_cast<std::int32_t>(v > kInt16Max ? kInt16Max : (v < kInt16Min ? kInt16Min : v));
}
// Rescaled sum (units 2^-20) -> saturated Q3.12: sat16(round_shift(v, 8)).
CUBECORR_NN_INLINE std::int32_t pre_q12(const std::int64_t v) {
  return clamp16((v + (std::int64_t{1} << (kSumToPre - 1))) >> kSumToPre);
}
constexpr std::int32_t kHalfQ15 = 1 << (kQ15Frac - 1);

// LSTM cells of one layer: gate rows i, f, g, o at offsets 0, hid, 2 hid, 3 hid.
CUBECORR_NN_INLINE void lstm_cells_body(const std::int64_t* __restrict tx,
                                        const std::int64_t* __restrict th,
                                        const std::int64_t* __restrict bias, const int hid,
                                        const int cf, std::int16_t* __restrict c,
                                        std::int16_t* __restrict h) {
  const int sc = 2 * kQ15Frac - cf;  // i g: Q0.30 -> 2^-cf, in [15, 30]
  const std::int32_t rc = 1 << (sc - 1);
  const int up = cf < kPreFrac ? kPreFrac - cf : 0;  // cell -> Q3.12 (cell_to_q12)
  const int dn = cf > kPreFrac ? cf - kPreFrac : 0;
  const std::int32_t rdn = dn > 0 ? 1 << (dn - 1) : 0;
  for (int k = 0; k < hid; ++k) {
    const std::int32_t i = table_lookup(kSigmoidTable, pre_q12(tx[k] + th[k] + bias[k]));
    const int kf = hid + k;
    const std::int32_t f = table_lookup(kSigmoidTable, pre_q12(tx[kf] + th[kf] + bias[kf]));
    const int kg = 2 * hid + k;
    const std::int32_t g = table_lookup(kTanhTable, pre_q12(tx[kg] + th[kg] + bias[kg]));
    const int ko = 3 * hid + k;
    const std::int32_t o = table_lookup(kSigmoidTable, pre_q12(tx[ko] + th[ko] + bias[ko]));
    // |f c|, |i g| < 2^30: int32 products; the sum of the two rounded terms fits int32.
    const std::int32_t cn = clamp16(((f * c[k] + kHalfQ15) >> kQ15Frac) + ((i * g + rc) >> sc));
    c[k] = static_cast<std::int16_t>(cn);
    const std::int32_t cq = clamp16((static_cast<std::int64_t>(cn) * (1 << up) + rdn) >> dn);
    h[k] = static_cast<std::int16_t>(
        clamp16((o * table_lookup(kTanhTable, cq) + kHalfQ15) >> kQ15Frac));
  }
}

// GRU r and z rows (0 .. 2 hid - 1) -> sigmoid outputs in g.
CUBECORR_NN_INLINE void gru_rz_body(const std::int64_t* __restrict tx,
                                    const std::int64_t* __restrict th,
                                    const std::int64_t* __restrict bias, const int rows,
                                    std::int32_t* __restrict g) {
  for (int r = 0; r < rows; ++r) g[r] = table_lookup(kSigmoidTable, pre_q12(tx[r] + th[r] + bias[r]));
}

// GRU candidate and state update for the n rows (arrays already offset to row 2 hid).
CUBECORR_NN_INLINE void gru_n_body(const std::int64_t* __restrict tx,
                                   const std::int64_t* __restrict th,
                                   const std::int32_t* __restrict bx,
                                   const std::int32_t* __restrict bh,
                                   const std::int32_t* __restrict rg,
                                   const std::int32_t* __restrict zg, const int hid,
                                   const bool lbr, std::int16_t* __restrict h) {
  if (lbr) {
    for (int k = 0; k < hid; ++k) {
      const std::int64_t sum = tx[k] + bx[k] + (((th[k] + bh[k]) * rg[k] + kHalfQ15) >> kQ15Frac);
      const std::int32_t nk = table_lookup(kTanhTable, pre_q12(sum));
      const std::int32_t hk = h[k];
      h[k] = static_cast<std::int16_t>(clamp16(nk + ((zg[k] * (hk - nk) + kHalfQ15) >> kQ15Frac)));
    }
  } else {
    for (int k = 0; k < hid; ++k) {
      const std::int64_t sum = tx[k] + th[k] + static_cast<std::int64_t>(bx[k]) + bh[k];
      const std::int32_t nk = table_lookup(kTanhTable, pre_q12(sum));
      const std::int32_t hk = h[k];
      h[k] = static_cast<std::int16_t>(clamp16(nk + ((zg[k] * (hk - nk) + kHalfQ15) >> kQ15Frac)));
    }
  }
}

void lstm_cells_portable(const std::int64_t* tx, const std::int64_t* th, const std::int64_t* b,
                         const int hid, const int cf, std::int16_t* c, std::int16_t* h) {
  lstm_cells_body(tx, th, b, hid, cf, c, h);
}
void gru_rz_portable(const std::int64_t* tx, const std::int64_t* th, const std::int64_t* b,
                     const int rows, std::int32_t* g) {
  gru_rz_body(tx, th, b, rows, g);
}
void gru_n_portable(const std::int64_t* tx, const std::int64_t* th, const std::int32_t* bx,
                    const std::int32_t* bh, const std::int32_t* rg, const std::int32_t* zg,
                    const int hid, const bool lbr, std::int16_t* h) {
  gru_n_body(tx, th, bx, bh, rg, zg, hid, lbr, h);
}

#ifdef CUBECORR_NN_ARM_DSP
// LSTM cells on the Cortex-M from ready Q3.12 pre-activations (gate rows i, f, g, o at 0, hid,
// 2 hid, 3 hid): the integers of lstm_cells_body, with 32-bit arithmetic where the ranges allow
// it and SSAT for the int16 clamps. |f c|, |i g| < 2^30 and each rounded term is at most 2^15,
// so the cell sum fits int32; cn 2^up <= 2^15 2^12; o tanh < 2^30.
void lstm_cells_dsp(const std::int32_t* __restrict pre, const int hid, const int cf,
                    std::int16_t* __restrict c, std::int16_t* __restrict h) {
  const int sc = 2 * kQ15Frac - cf;
  const std::int32_t rc = 1 << (sc - 1);
  const int up = cf < kPreFrac ? kPreFrac - cf : 0;
  const int dn = cf > kPreFrac ? cf - kPreFrac : 0;
  const std::int32_t rdn = dn > 0 ? 1 << (dn - 1) : 0;
  for (int k = 0; k < hid; ++k) {
    const std::int32_t i = table_lookup(kSigmoidTable, pre[k]);
    const std::int32_t f = table_lookup(kSigmoidTable, pre[hid + k]);
    const std::int32_t g = table_lookup(kTanhTable, pre[2 * hid + k]);
    const std::int32_t o = table_lookup(kSigmoidTable, pre[3 * hid + k]);
    const std::int32_t cn = __ssat(((f * c[k] + kHalfQ15) >> kQ15Frac) + ((i * g + rc) >> sc), 16);
    c[k] = static_cast<std::int16_t>(cn);
    const std::int32_t cq = __ssat((cn * (1 << up) + rdn) >> dn, 16);
    h[k] = static_cast<std::int16_t>(
        __ssat((o * table_lookup(kTanhTable, cq) + kHalfQ15) >> kQ15Frac, 16));
  }
}
#endif

#ifdef CUBECORR_NN_AVX512
// ---- element-wise gate arithmetic, AVX-512 ------------------------------------------------------
// The integers of lstm_cells_body / gru_*_body on 32 int16 lanes (Q3.12 pre-activations, Q0.15
// gates, int16 cell), each step an exact identity with the scalar rule:
// - table lookup: u = x + 32768 (the bits of x with bit 15 flipped), k = u >> 8, t = u & 255;
//   T[k] and D[k] = T[k+1] - T[k] come from 256-entry int16 tables held in 8 registers each,
//   picked by VPERMI2W (bits 0-5 of k) and two mask blends (bits 6, 7). The interpolation
//   ((D t + 128) >> 8) is VPMULHRSW(D, t << 7): VPMULHRSW gives ((a b >> 14) + 1) >> 1 =
//   (a b + 2^14) >> 15 (Intel SDM), and (D t 2^7 + 2^14) >> 15 = (D t + 2^7) >> 8 (t 2^7 <=
//   32640 fits int16).
// - round_shift(a b, 15) with a >= 0 is VPMULHRSW(a, b) (the one overflow, -32768 * -32768,
//   needs a < 0): f c, o tanh, and cell_to_q12's rounding right shift by d in 1..3 as
//   VPMULHRSW(c, 2^(15-d)).
// - round_shift(i g, s) for s in 16..30 from the exact product hi 2^16 + lo (VPMULHW, VPMULLW):
//   s = 16: hi + (lo >> 15, logical); s >= 17: (hi + 2^(s-17)) >> (s-16) (lo / 2^16 < 1 cannot
//   carry into the floor, the same argument as rescale_split).
// - clamp16 of a sum of two int16 values: VPADDSW; of an int64: VPMOVSQW.
#define CUBECORR_NN_AVX512_TARGET __attribute__((target("avx512f,avx512bw,avx512dq,avx512vl")))

// Rescaled sums (units 2^-20) -> saturated Q3.12, rows 0 .. rows-1: sat16(round_shift(tx + th +
// b, 8)) on 8 int64 lanes (|tx + th + b| < 2^48, no overflow).
CUBECORR_NN_AVX512_TARGET void pre_q12_avx512(const std::int64_t* tx, const std::int64_t* th,
                                              const std::int64_t* b, const int rows,
                                              std::int16_t* pre) {
  const __m512i half = _mm512_set1_epi64(std::int64_t{1} << (kSumToPre - 1));
  for (int r = 0; r < rows; r += 8) {
    const __mmask8 k = rows - r >= 8 ? __mmask8{0xff} : static_cast<__mmask8>((1u << (rows - r)) - 1);
    const __m512i v = _mm512_add_epi64(
        _mm512_add_epi64(_mm512_maskz_loadu_epi64(k, tx + r), _mm512_maskz_loadu_epi64(k, th + r)),
        _mm512_add_epi64(_mm512_maskz_loadu_epi64(k, b + r), half));
    _mm512_mask_cvtsepi64_storeu_epi16(pre + r, k, _mm512_srai_epi64(v, kSumToPre));
  }
}

CUBECORR_NN_AVX512_TARGET inline __m512i lut_pick(const std::int16_t* t, const __m512i k,
                                                  const __mmask32 b6, const __mmask32 b7) {
  const __m512i q0 = _mm512_permutex2var_epi16(_mm512_load_si512(t), k, _mm512_load_si512(t + 32));
  const __m512i q1 =
      _mm512_permutex2var_epi16(_mm512_load_si512(t + 64), k, _mm512_load_si512(t + 96));
  const __m512i q2 =
      _mm512_permutex2var_epi16(_mm512_load_si512(t + 128), k, _mm512_load_si512(t + 160));
  const __m512i q3 =
      _mm512_permutex2var_epi16(_mm512_load_si512(t + 192), k, _mm512_load_si512(t + 224));
  return _mm512_mask_blend_epi16(b7, _mm512_mask_blend_epi16(b6, q0, q1),
                                 _mm512_mask_blend_epi16(b6, q2, q3));
}

// table_lookup() on 32 Q3.12 lanes; lut = T[0..255] then D[0..255] (FixedRnn::load).
CUBECORR_NN_AVX512_TARGET inline __m512i lookup32(const std::int16_t* lut, const __m512i x) {
  const __m512i u = _mm512_xor_si512(x, _mm512_set1_epi16(static_cast<short>(0x8000)));
  const __m512i k = _mm512_srli_epi16(u, 8);
  const __m512i t7 = _mm512_and_si512(_mm512_slli_epi16(u, 7), _mm512_set1_epi16(0x7f80));
  const __mmask32 b7 = _mm512_movepi16_mask(u);
  const __mmask32 b6 = _mm512_movepi16_mask(_mm512_slli_epi16(u, 1));
  const __m512i y0 = lut_pick(lut, k, b6, b7);
  const __m512i dy = lut_pick(lut + kTableIntervals, k, b6, b7);
  return _mm512_add_epi16(y0, _mm512_mulhrs_epi16(dy, t7));
}

// LSTM cells from the Q3.12 pre-activations (rows i, f, g, o at 0, hid, 2 hid, 3 hid).
CUBECORR_NN_AVX512_TARGET void lstm_cells_avx512(const std::int16_t* pre, const int hid,
                                                 const int cf, const std::int16_t* sig_lut,
                                                 const std::int16_t* tanh_lut, std::int16_t* c,
                                                 std::int16_t* h) {
  const int sc = 2 * kQ15Frac - cf;  // i g: Q0.30 -> 2^-cf, in [15, 30]
  const __m512i ig_half = _mm512_set1_epi16(sc >= 17 ? static_cast<short>(1 << (sc - 17)) : 0);
  const __m128i ig_shift = _mm_cvtsi32_si128(sc >= 17 ? sc - 16 : 0);
  const int up = cf < kPreFrac ? kPreFrac - cf : 0;  // cell -> Q3.12 (cell_to_q12)
  const int dn = cf > kPreFrac ? cf - kPreFrac : 0;
  const __m512i dn_mul = _mm512_set1_epi16(static_cast<short>(1 << (15 - (dn > 0 ? dn : 1))));
  const __m512i up_hi = _mm512_set1_epi16(static_cast<short>(kInt16Max >> up));
  const __m512i up_lo = _mm512_set1_epi16(static_cast<short>(kInt16Min >> up));
  const __m128i up_shift = _mm_cvtsi32_si128(up);
  for (int k = 0; k < hid; k += 32) {
    const __mmask32 m = hid - k >= 32 ? ~__mmask32{0} : (__mmask32{1} << (hid - k)) - 1;
    const __m512i i = lookup32(sig_lut, _mm512_maskz_loadu_epi16(m, pre + k));
    const __m512i f = lookup32(sig_lut, _mm512_maskz_loadu_epi16(m, pre + hid + k));
    const __m512i g = lookup32(tanh_lut, _mm512_maskz_loadu_epi16(m, pre + 2 * hid + k));
    const __m512i o = lookup32(sig_lut, _mm512_maskz_loadu_epi16(m, pre + 3 * hid + k));
    const __m512i fc = _mm512_mulhrs_epi16(f, _mm512_maskz_loadu_epi16(m, c + k));
    __m512i ig;
    if (sc == 15) {
      ig = _mm512_mulhrs_epi16(i, g);
    } else if (sc == 16) {
      ig = _mm512_add_epi16(_mm512_mulhi_epi16(i, g), _mm512_srli_epi16(_mm512_mullo_epi16(i, g), 15));
    } else {
      ig = _mm512_sra_epi16(_mm512_add_epi16(_mm512_mulhi_epi16(i, g), ig_half), ig_shift);
    }
    const __m512i cn = _mm512_adds_epi16(fc, ig);
    _mm512_mask_storeu_epi16(c + k, m, cn);
    __m512i cq = cn;
    if (dn > 0) {
      cq = _mm512_mulhrs_epi16(cn, dn_mul);
    } else if (up > 0) {
      cq = _mm512_sll_epi16(cn, up_shift);
      cq = _mm512_mask_mov_epi16(cq, _mm512_cmpgt_epi16_mask(cn, up_hi), _mm512_set1_epi16(kInt16Max));
      cq = _mm512_mask_mov_epi16(cq, _mm512_cmplt_epi16_mask(cn, up_lo),
                                 _mm512_set1_epi16(static_cast<short>(kInt16Min)));
    }
    _mm512_mask_storeu_epi16(h + k, m, _mm512_mulhrs_epi16(o, lookup32(tanh_lut, cq)));
  }
}

// sigmoid of rows 0 .. rows-1 of Q3.12 pre-activations -> int32 gates (GRU r, z).
CUBECORR_NN_AVX512_TARGET void sigmoid_rows_avx512(const std::int16_t* pre, const int rows,
                                                   const std::int16_t* sig_lut, std::int32_t* g) {
  for (int r = 0; r < rows; r += 32) {
    const __mmask32 m = rows - r >= 32 ? ~__mmask32{0} : (__mmask32{1} << (rows - r)) - 1;
    const __m512i y = lookup32(sig_lut, _mm512_maskz_loadu_epi16(m, pre + r));
    _mm512_mask_storeu_epi32(g + r, static_cast<__mmask16>(m), _mm512_cvtepi16_epi32(_mm512_castsi512_si256(y)));
    _mm512_mask_storeu_epi32(g + r + 16, static_cast<__mmask16>(m >> 16),
                             _mm512_cvtepi16_epi32(_mm512_extracti64x4_epi64(y, 1)));
  }
}

// GRU candidate pre-activation with linear_before_reset = 1 (arrays offset to the n rows):
// sat16(round_shift(tx + bx + round_shift((th + bh) r, 15), 8)) on 8 int64 lanes; the product
// (< 2^61) is exact in VPMULLQ's low 64 bits.
CUBECORR_NN_AVX512_TARGET void gru_pre_n_avx512(const std::int64_t* tx, const std::int64_t* th,
                                                const std::int32_t* bx, const std::int32_t* bh,
                                                const std::int32_t* rg, const int hid,
                                                std::int16_t* pre) {
  const __m512i half15 = _mm512_set1_epi64(kHalfQ15);
  const __m512i half8 = _mm512_set1_epi64(std::int64_t{1} << (kSumToPre - 1));
  for (int k = 0; k < hid; k += 8) {
    const __mmask8 m = hid - k >= 8 ? __mmask8{0xff} : static_cast<__mmask8>((1u << (hid - k)) - 1);
    const auto wide = [m](const std::int32_t* p) CUBECORR_NN_AVX512_TARGET {
      return _mm512_cvtepi32_epi64(_mm256_maskz_loadu_epi32(m, p));
    };
    const __m512i hb = _mm512_add_epi64(_mm512_maskz_loadu_epi64(m, th + k), wide(bh + k));
    const __m512i rh = _mm512_srai_epi64(_mm512_add_epi64(_mm512_mullo_epi64(hb, wide(rg + k)), half15),
                                         kQ15Frac);
    const __m512i sum = _mm512_add_epi64(_mm512_add_epi64(_mm512_maskz_loadu_epi64(m, tx + k), wide(bx + k)),
                                         _mm512_add_epi64(rh, half8));
    _mm512_mask_cvtsepi64_storeu_epi16(pre + k, m, _mm512_srai_epi64(sum, kSumToPre));
  }
}

// GRU state update from the candidate pre-activations: n = tanh(pre), h' = sat16(n +
// round_shift(z (h - n), 15)) on int32 lanes (|z (h - n)| + 2^14 <= 32767 * 65535 + 2^14 < 2^31).
CUBECORR_NN_AVX512_TARGET void gru_update_avx512(const std::int16_t* pre, const std::int32_t* zg,
                                                 const int hid, const std::int16_t* tanh_lut,
                                                 std::int16_t* h) {
  const __m512i half15 = _mm512_set1_epi32(kHalfQ15);
  for (int k = 0; k < hid; k += 32) {
    const __mmask32 m = hid - k >= 32 ? ~__mmask32{0} : (__mmask32{1} << (hid - k)) - 1;
    const __m512i n16 = lookup32(tanh_lut, _mm512_maskz_loadu_epi16(m, pre + k));
    for (int part = 0; part < 2; ++part) {
      const auto mp = static_cast<__mmask16>(m >> (16 * part));
      const int k0 = k + 16 * part;
      const __m512i n = _mm512_cvtepi16_epi32(part == 0 ? _mm512_castsi512_si256(n16)
                                                        : _mm512_extracti64x4_epi64(n16, 1));
      const __m512i hv = _mm512_cvtepi16_epi32(_mm256_maskz_loadu_epi16(mp, h + k0));
      const __m512i z = _mm512_maskz_loadu_epi32(mp, zg + k0);
      const __m512i v = _mm512_add_epi32(
          n, _mm512_srai_epi32(_mm512_add_epi32(_mm512_mullo_epi32(z, _mm512_sub_epi32(hv, n)), half15),
                               kQ15Frac));
      _mm256_mask_storeu_epi16(h + k0, mp, _mm512_cvtsepi32_epi16(v));
    }
  }
}
#endif

}  // namespace

void FixedRnn::set_kernel(const NnKernel k) {
#ifdef CUBECORR_NN_ARM_DSP
  (void)k;
  kernel_ = NnKernel::kArmDsp;  // the arena holds the DSP layout: no other kernel can read it
#else
  // The VNNI path's fused pre-activations assume one plane per matrix: blobs with int16
  // matrices asking for it get the AVX2 kernels (two planes per int16 matrix) where the CPU
  // has them.
  if (k == NnKernel::kAvx512Vnni && cpu_has_avx512_vnni() && !any_planes2_) {
    kernel_ = k;
  } else if ((k == NnKernel::kAvx2 || k == NnKernel::kAvx512Vnni) && cpu_has_avx2()) {
    kernel_ = NnKernel::kAvx2;
  } else {
    kernel_ = NnKernel::kPortable;
  }
#endif
}

bool FixedRnn::place(Mat* m, std::size_t* off, const int rows, const int cols,
                     const bool planes2) {
  m->off = *off;
  m->id = n_mats_++;
  m->rows = rows;
  m->pairs = pad_to(cols, kColAlign) / 2;
  m->blocks = pad_to(rows, kRowBlock) / kRowBlock;
  const std::size_t plane =
      static_cast<std::size_t>(m->blocks) * kRowBlock * 2 * static_cast<std::size_t>(m->pairs);
  *off += plane;
  m->off_lo = *off;
  m->planes2 = planes2;
  if (planes2) *off += plane;
  return *off <= kFixedArenaBytes;
}

#ifdef CUBECORR_NN_ARM_DSP
std::size_t FixedRnn::arena_index16(const int r, const int c, const int pairs) {
  // 2-row sub-blocks; per 8 columns row a's 8 int16 then row b's (matvec16_dsp_rows). Two int8
  // planes' bytes: the matrix takes the room place() gives it.
  const auto cols = static_cast<std::size_t>(2 * pairs);
  return 2 * (static_cast<std::size_t>(r / 2) * 2 * cols + static_cast<std::size_t>(c / 8) * 16 +
              static_cast<std::size_t>(r % 2) * 8 + static_cast<std::size_t>(c % 8));
}
#endif

std::size_t FixedRnn::arena_index(const int r, const int c, const int pairs, const int blocks) {
  const auto blk = static_cast<std::size_t>(r / kRowBlock);
  const auto cols = static_cast<std::size_t>(2 * pairs);
#ifdef CUBECORR_NN_ARM_DSP
  // 4-row sub-blocks; per 8 columns, 8 bytes per row in the order w0 w2 w1 w3 w4 w6 w5 w7
  // (matvec_dsp). The block is the same size as in the generic layout.
  const int rb = r % kRowBlock;
  const int cc = c % 8;
  const int pos = (cc & 4) | ((cc & 1) << 1) | ((cc >> 1) & 1);
  return blk * kRowBlock * cols + static_cast<std::size_t>(rb / 4) * 4 * cols +
         static_cast<std::size_t>(c / 8) * 32 + static_cast<std::size_t>(rb % 4) * 8 +
         static_cast<std::size_t>(pos);
#else
  (void)cols;
  return block_quad_offset(static_cast<int>(blk), c / kColQuad, blocks, pairs / 2) +
         static_cast<std::size_t>(r % kRowBlock) * kColQuad + static_cast<std::size_t>(c % kColQuad);
#endif
}

bool FixedRnn::read_matrix(BlobReader* rd, const Mat& m, const int cols) {
  // Row-major int8 / int16 in the blob -> blocked layout (lstm_fixed.hpp): int16 as two int8
  // planes on hosts, as int16 in the SMLALD layout on Armv7E-M.
  bool good = true;
  for (int r = 0; r < m.rows; ++r) {
    std::int32_t sum = 0;
    std::int32_t abs_sum = 0;  // int16: sum |w| <= 32639 x kMaxInput < 2^20 (load()'s fused bound)
    for (int c = 0; c < cols; ++c) {
      if (!m.planes2) {
        const std::int8_t v = rd->i8();
        arena_[m.off + arena_index(r, c, m.pairs, m.blocks)] = v;
        sum += v;
        continue;
      }
      const std::int32_t w = rd->i16();
      good = good && w <= kInt16WeightMax && w >= -kInt16WeightMax;
#ifdef CUBECORR_NN_ARM_DSP
      abs_sum += w < 0 ? -w : w;
      const std::size_t at = m.off + arena_index16(r, c, m.pairs);
      const auto u = static_cast<std::uint16_t>(w);  // little-endian, as SMLALD reads it
      arena_[at] = static_cast<std::int8_t>(u & 0xFF);
      arena_[at + 1] = static_cast<std::int8_t>(u >> 8);
#else
      const std::size_t at = arena_index(r, c, m.pairs, m.blocks);
      const std::int32_t lo = ((w + 128) & 255) - 128;  // exact: w - lo is a multiple of 256
      arena_[m.off + at] = static_cast<std::int8_t>((w - lo) / 256);  // |hi| <= 127 when in range
      arena_[m.off_lo + at] = static_cast<std::int8_t>(lo);
#endif
    }
#ifndef CUBECORR_NN_ARM_DSP
    if (!m.planes2) wsum_[m.id][r] = -128 * sum;  // |.| <= 128 * 128 * kMaxHiddenPad (matvec_avx512)
#else
    (void)sum;
    // Load-time scratch: an int8 blob's int16 layer-0 W leaves its row sums of |w| in pre_ for
    // load()'s fused-path bound (pre_ is rewritten before any step reads it).
    if (m.planes2 && !int16_) pre_[r] = abs_sum;
#endif
    (void)abs_sum;
  }
  return good;
}

Status FixedRnn::load(const std::uint8_t* blob, const std::size_t n) {
  loaded_ = false;
  BlobHeader h;
  const Status s = parse_blob_header(blob, n, &h);
  if (!ok(s)) return s;
  if (h.dtype != WeightType::kInt8 && h.dtype != WeightType::kInt16) {
    return Status::kNnBlobBadKind;  // float blobs: FloatRnn
  }

  hdr_ = h;
  int16_ = h.dtype == WeightType::kInt16;
  any_planes2_ = int16_ || h.int16_input_weights;
  const int hid = h.hidden_size;
  const bool gru = h.cell == CellType::kGru;
  rows_ = h.gates() * hid;
  std::size_t off = 0;
  n_mats_ = 0;
  bool fits = true;
  for (int l = 0; l < h.layers; ++l) {
    Layer& L = layers_[l];
    planes2_[l] = h.w_bytes(l) == 2 || int16_;  // W, or (dtype 2) every matrix
    fits = fits && place(&L.w, &off, rows_, h.layer_input(l), h.w_bytes(l) == 2);
    fits = fits && place(&L.ra, &off, gru ? 2 * hid : rows_, hid, int16_);
    fits = fits && (!gru || place(&L.rb, &off, hid, hid, int16_));
  }
  // Unreachable for int8 within the kMax* limits; int16 blobs beyond the planes this build
  // reserves (kArenaPlanes) end here.
  if (!fits) return Status::kNnBlobBadDims;
  // Zero padding: padded weights, inputs and multipliers contribute nothing.
  std::memset(arena_, 0, sizeof arena_);
  std::memset(mult_x_, 0, sizeof mult_x_);
  std::memset(mult_h_, 0, sizeof mult_h_);
  // Padded rows: m = 0 with the largest shift, so every rescale form gives exactly 0 there.
  std::memset(shift_x_, kMaxShift, sizeof shift_x_);
  std::memset(shift_h_, kMaxShift, sizeof shift_h_);
  std::memset(x0_, 0, sizeof x0_);
  std::memset(rh_, 0, sizeof rh_);
#ifndef CUBECORR_NN_ARM_DSP
  std::memset(wsum_, 0, sizeof wsum_);
  for (int k = 0; k < kTableIntervals; ++k) {
    sig_lut_[k] = static_cast<std::int16_t>(kSigmoidTable[k]);
    sig_lut_[kTableIntervals + k] = static_cast<std::int16_t>(kSigmoidTable[k + 1] - kSigmoidTable[k]);
    tanh_lut_[k] = static_cast<std::int16_t>(kTanhTable[k]);
    tanh_lut_[kTableIntervals + k] = static_cast<std::int16_t>(kTanhTable[k + 1] - kTanhTable[k]);
    sig_lut32_[k] = packed_entry(kSigmoidTable, k);
    tanh_lut32_[k] = packed_entry(kTanhTable, k);
  }
#endif

  BlobReader rd(blob + kBlobHeaderSize, n - kBlobHeaderSize - kBlobCrcSize);
  bool good = true;
  for (int j = 0; j < h.input_size; ++j) {
    in_offset_[j] = rd.f32();
    good = good && std::isfinite(in_offset_[j]);
  }
  for (int j = 0; j < h.input_size; ++j) {
    in_scale_[j] = rd.f32();
    good = good && std::isfinite(in_scale_[j]) && in_scale_[j] > 0.0f;
  }
  for (int l = 0; l < h.layers; ++l) {
    const Layer& L = layers_[l];
    good = read_matrix(&rd, L.w, h.layer_input(l)) && good;
    good = read_matrix(&rd, L.ra, hid) && good;  // R rows 0 .. ra.rows-1, then (GRU) the n rows
    if (gru) good = read_matrix(&rd, L.rb, hid) && good;
    for (int r = 0; r < rows_; ++r) mult_x_[l][r] = rd.i32();
    for (int r = 0; r < rows_; ++r) shift_x_[l][r] = rd.u8();
    for (int r = 0; r < rows_; ++r) mult_h_[l][r] = rd.i32();
    for (int r = 0; r < rows_; ++r) shift_h_[l][r] = rd.u8();
    // Both biases are summed everywhere except in a GRU's n rows (r .* (R h + b_h) with
    // linear_before_reset), which alone keep them apart: bias_nx_, bias_nh_.
    const int n0 = gru ? 2 * hid : rows_;
    for (int r = 0; r < rows_; ++r) {
      const std::int32_t b = rd.i32();
      bias_sum_[l][r] = b;
      if (r >= n0) bias_nx_[l][r - n0] = b;
    }
    for (int r = 0; r < rows_; ++r) {
      const std::int32_t b = rd.i32();
      bias_sum_[l][r] += b;
      if (r >= n0) bias_nh_[l][r - n0] = b;
    }
#ifndef CUBECORR_NN_ARM_DSP
    for (int r = 0; r < kRowArray; ++r) {  // padded rows too: m = 0, sh = kMaxShift -> 0
      // Clamped only so that the shifts below are defined; an out-of-range shift fails the
      // validation that follows.
      const auto valid = [](const int v) { return v < kMinShift ? kMinShift : (v > kMaxShift ? kMaxShift : v); };
      const int sx = valid(shift_x_[l][r]);
      const int shh = valid(shift_h_[l][r]);
      sh64_x_[l][r] = sx;
      rnd_x_[l][r] = std::int64_t{1} << (sx - 1);
      sh64_h_[l][r] = shh;
      rnd_h_[l][r] = std::int64_t{1} << (shh - 1);
      // The 32-bit form (pre_fused_avx512), used when every shift of the layer is >= 33.
      sh32_x_[l][r] = sx >= 33 ? sx - 32 : 1;
      rnd32_x_[l][r] = sx >= 33 ? std::int32_t{1} << (sx - 33) : 0;
      sh32_h_[l][r] = shh >= 33 ? shh - 32 : 1;
      rnd32_h_[l][r] = shh >= 33 ? std::int32_t{1} << (shh - 33) : 0;
    }
    simd32_[l] = true;
    constexpr std::int64_t kClamp = std::int64_t{1} << 29;
    for (int r = 0; r < rows_; ++r) {
      simd32_[l] = simd32_[l] && shift_x_[l][r] >= 33 && shift_h_[l][r] >= 33;
      const std::int64_t bs = bias_sum_[l][r];
      bias_clamp_[l][r] =
          static_cast<std::int32_t>(bs > kClamp ? kClamp : (bs < -kClamp ? -kClamp : bs));
    }
    // An LSTM layer whose W alone is int16 (int16 input weights): R's fused rescale with the
    // W term formed apart (pre_w16_avx2) when every R shift is >= 33.
    w16fused_[l] = !gru && L.w.planes2 && !L.ra.planes2;
    for (int r = 0; r < rows_; ++r) w16fused_[l] = w16fused_[l] && shift_h_[l][r] >= 33;
    // The AVX2 GRU n rows' int32 bounds (gru_n_avx2) need |bias| <= 2^29 there as well.
    gru32_[l] = gru && simd32_[l];
    for (int k = 0; gru && k < hid; ++k) {
      gru32_[l] = gru32_[l] && bias_nx_[l][k] <= kClamp && bias_nx_[l][k] >= -kClamp &&
                  bias_nh_[l][k] <= kClamp && bias_nh_[l][k] >= -kClamp;
    }
#endif
#ifdef CUBECORR_NN_ARM_DSP
    // The fused int32 path (layer_lstm): R shifts >= 33 (|th| < 2^27 for <= 128 columns), and
    // every W term within 2^30 + 1, which the saturation argument there allows. int8 W:
    // |acc| <= 128 x 32768 x cols = 2^22 cols and m < 2^31, so shifts down to 23 + log2(padded
    // columns) (below 33 rescale_lo32 forms them). int16 W (int16 input weights), per row:
    // |S| <= 32768 sum_c |W[r,c]|, so |t| <= 2^30 when 32768 sum|W| m < 2^(sh+30), i.e.
    // sum|W| m < 2^(sh+15) (sum|W| from read_matrix, in pre_), with sh >= 33 for
    // rescale_wide_hi32. The row's own weights rather than the worst case 32639 per column: the
    // worst-case bound, sh >= 31 + log2(padded columns), sits at the shipped LSTM's shortest
    // shift (36), and a row one shift shorter would have taken the unfused path, ~16,000
    // instructions a step more (over the budget).
    const int cols = 2 * L.w.pairs;
    int min_fast_x = 23;
    while ((1 << (min_fast_x - 23)) < cols) ++min_fast_x;
    const bool w16 = L.w.planes2;
    fast32_[l] = !L.ra.planes2;
    short_x_[l] = false;
    for (int r = 0; r < rows_; ++r) {
      const int sxr = shift_x_[l][r];
      const bool w_ok =
          w16 ? sxr >= 33 && (sxr + 15 >= 63 || static_cast<std::int64_t>(pre_[r]) * mult_x_[l][r] <
                                                    (std::int64_t{1} << (sxr + 15)))
              : sxr >= min_fast_x;
      fast32_[l] = fast32_[l] && w_ok && shift_h_[l][r] >= 33;
      short_x_[l] = short_x_[l] || sxr < 33;
      const std::int64_t b = bias_sum_[l][r];
      bias_sat_[l][r] = static_cast<std::int32_t>(
          b > INT32_MAX ? std::int64_t{INT32_MAX} : (b < INT32_MIN ? std::int64_t{INT32_MIN} : b));
    }
#endif
    // int16 matrices: shifts >= kMinShift + 8 bound their terms by |S m| / 2^24 < 2^44, as
    // kMinShift bounds an int8 term (< 2^46), so the same int64 sums hold.
    const int min_sx = L.w.planes2 ? kMinShift + kPlaneShift : kMinShift;
    const int min_sh = int16_ ? kMinShift + kPlaneShift : kMinShift;
    for (int r = 0; r < rows_; ++r) {
      good = good && mult_x_[l][r] >= 0 && mult_h_[l][r] >= 0 && shift_x_[l][r] >= min_sx &&
             shift_x_[l][r] <= kMaxShift && shift_h_[l][r] >= min_sh &&
             shift_h_[l][r] <= kMaxShift;
    }
  }
  for (int o = 0; o < h.output_size; ++o) {
    for (int k = 0; k < hid; ++k) {
      head_w_[o][k] = int16_ ? rd.i16() : rd.i8();
      good = good && head_w_[o][k] <= kInt16WeightMax && head_w_[o][k] >= -kInt16WeightMax;
    }
  }
  for (int o = 0; o < h.output_size; ++o) {
    head_b_[o] = rd.i32();
    good = good && head_b_[o] <= kMaxHeadBias && head_b_[o] >= -kMaxHeadBias;
  }
  for (int o = 0; o < h.output_size; ++o) {
    head_scale_[o] = rd.f32();
    good = good && std::isfinite(head_scale_[o]) && head_scale_[o] > 0.0f;
  }
  if (!good) return Status::kNnBlobBadValue;
  loaded_ = true;
  counters_ = NnCounters{};
  set_kernel(NnKernel::kAvx512Vnni);
  return reset();
}

Status FixedRnn::reset() {
  if (!loaded_) return Status::kNnNotLoaded;
  std::memset(h_, 0, sizeof h_);
  std::memset(c_, 0, sizeof c_);
  return Status::kOk;
}

Status FixedRnn::quantize(const double* x, const std::size_t nx, std::int16_t* xq) const {
  if (!loaded_) return Status::kNnNotLoaded;
  if (x == nullptr || xq == nullptr || nx != static_cast<std::size_t>(hdr_.input_size)) {
    return Status::kNnBadShape;
  }
  if (!finite_all(x, nx)) return Status::kNonFinite;
  for (std::size_t j = 0; j < nx; ++j) {
    (void)quantize_input(x[j], in_offset_[j], in_scale_[j], &xq[j]);
  }
  return Status::kOk;
}

Status FixedRnn::step(const double* x, const std::size_t nx, double* y, const std::size_t ny) {
  if (!loaded_) return Status::kNnNotLoaded;
  if (x == nullptr || y == nullptr || nx != static_cast<std::size_t>(hdr_.input_size) ||
      ny != static_cast<std::size_t>(hdr_.output_size)) {
    return Status::kNnBadShape;
  }
  if (!finite_all(x, nx)) {
    ++counters_.steps_rejected;
    return Status::kNonFinite;
  }
#ifdef CUBECORR_NN_AVX512
  if (kernel_ == NnKernel::kAvx2 || kernel_ == NnKernel::kAvx512Vnni) {  // both: AVX2 present
    counters_.inputs_clamped +=
        quantize_avx2(x, in_offset_, in_scale_, static_cast<int>(nx), x0_);
  } else
#endif
  {
    for (std::size_t j = 0; j < nx; ++j) {
      if (quantize_input(x[j], in_offset_[j], in_scale_[j], &x0_[j])) ++counters_.inputs_clamped;
    }
  }
  std::int64_t yq[kMaxOutput];
  advance(x0_, yq);
  for (std::size_t o = 0; o < ny; ++o) {
    y[o] = static_cast<double>(yq[o]) * static_cast<double>(head_scale_[o]);
  }
  return Status::kOk;
}

Status FixedRnn::step_q(const std::int16_t* xq, const std::size_t nx, std::int64_t* yq,
                        const std::size_t ny) {
  if (!loaded_) return Status::kNnNotLoaded;
  if (xq == nullptr || yq == nullptr || nx != static_cast<std::size_t>(hdr_.input_size) ||
      ny != static_cast<std::size_t>(hdr_.output_size)) {
    return Status::kNnBadShape;
  }
  std::memcpy(x0_, xq, nx * sizeof(std::int16_t));
  advance(x0_, yq);
  return Status::kOk;
}

Status FixedRnn::run(const double* xs, const std::size_t steps, const std::size_t nx, double* ys,
                     const std::size_t ny) {
  return run_sequence(*this, xs, steps, nx, ys, ny);
}

void FixedRnn::matvec(const Mat& mat, const std::int16_t* x, const int l, const bool hpart,
                      const int row0, std::int64_t* out) const {
  const std::int32_t* m = (hpart ? mult_h_[l] : mult_x_[l]) + row0;
  const std::uint8_t* sh = (hpart ? shift_h_[l] : shift_x_[l]) + row0;
  if (!mat.planes2) {
    matvec_plane(mat, x, m, sh, l, hpart, row0, out);
    return;
  }
  // int16: t = rescale_wide(S, m, sh), one rounding of the exact sum S = W x (lstm_fixed.hpp).
#ifdef CUBECORR_NN_ARM_DSP
  matvec16_dsp_rows(arena_ + mat.off, mat.blocks, mat.pairs, x,
                    [=](const int r, const std::uint32_t s0, const std::int32_t s1) {
                      out[r] = rescale_wide(wide_sum(s0, s1), m[r], sh[r]);
                    });
#else
  // Hosts keep the two int8 planes, W = 256 W_hi + W_lo, for the int8 kernels: S is exactly
  // 256 (W_hi x) + W_lo x, each plane's sum an exact int32.
  dot_plane(mat.off, mat, x, acc_);
  dot_plane(mat.off_lo, mat, x, acc2_);
  for (int r = 0; r < mat.blocks * kRowBlock; ++r) {
    out[r] = rescale_wide(std::int64_t{acc_[r]} * 256 + acc2_[r], m[r], sh[r]);
  }
#endif
}

#ifndef CUBECORR_NN_ARM_DSP
void FixedRnn::dot_plane(const std::size_t off, const Mat& mat, const std::int16_t* x,
                         std::int32_t* acc) const {
#ifdef CUBECORR_NN_AVX512
  if (kernel_ == NnKernel::kAvx2) {
    dot_rows_avx2(arena_ + off, mat.blocks, mat.pairs / 2, x, acc);
    return;
  }
#endif
  dot_rows_portable(arena_ + off, mat.blocks, mat.pairs / 2, x, acc);
}
#endif

void FixedRnn::matvec_plane(const Mat& mat, const std::int16_t* x, const std::int32_t* m,
                            const std::uint8_t* sh, const int l, const bool hpart, const int row0,
                            std::int64_t* out) const {
  const std::int8_t* w = arena_ + mat.off;
  (void)l;  // l, hpart and row0 pick the VNNI kernel's per-row constants
  (void)hpart;
  (void)row0;
#ifdef CUBECORR_NN_ARM_DSP
  matvec_dsp(w, mat.blocks, mat.pairs, x, m, sh, out);
#else
#ifdef CUBECORR_NN_AVX512
  // The VNNI kernel serves one-plane blobs only (set_kernel).
  if (kernel_ == NnKernel::kAvx512Vnni) {
    matvec_avx512(w, mat.blocks, mat.pairs / 2, x, wsum_[mat.id], m,
                  (hpart ? rnd_h_[l] : rnd_x_[l]) + row0, (hpart ? sh64_h_[l] : sh64_x_[l]) + row0,
                  acc_, out);
    return;
  }
#endif
  dot_plane(mat.off, mat, x, acc_);
  for (int r = 0; r < mat.blocks * kRowBlock; ++r) out[r] = rescale(acc_[r], m[r], sh[r]);
#endif
}

#ifdef CUBECORR_NN_AVX512
void FixedRnn::pre_simd(const int l, const std::int16_t* x, const int rows) {
  const Layer& L = layers_[l];
  // W x into accw_ (all gate rows, kept: the GRU's n rows use it), R h into acc_.
  dot_rows_avx512(arena_ + L.w.off, L.w.blocks, L.w.pairs / 2, x, wsum_[L.w.id], accw_);
  dot_rows_avx512(arena_ + L.ra.off, L.ra.blocks, L.ra.pairs / 2, h_[l], wsum_[L.ra.id], acc_);
  if (simd32_[l]) {
    pre_fused_avx512(accw_, acc_, mult_x_[l], rnd32_x_[l], sh32_x_[l], mult_h_[l], rnd32_h_[l],
                     sh32_h_[l], bias_clamp_[l], rows, pre16_);
    return;
  }
  rescale_rows_avx512(accw_, rows, mult_x_[l], rnd_x_[l], sh64_x_[l], tx_);
  rescale_rows_avx512(acc_, rows, mult_h_[l], rnd_h_[l], sh64_h_[l], th_);
  pre_q12_avx512(tx_, th_, bias_sum_[l], rows, pre16_);
}

void FixedRnn::pre_w16_avx2(const int l, const std::int16_t* x) {
  const Layer& L = layers_[l];
  // An int16 W (int16 input weights): its exact terms tx = rescale_wide(S, m, sh) from the two
  // planes' sums, each row's c = clamp(tx + b, +-2^29) in int32 (w16_term4), then R's fused
  // rescale. Exact: every R shift >= 33 bounds |th| by 2^27 + 1, so c + th + 2^7 fits int32,
  // and where the clamp acts (|tx + b| > 2^29) both c + th and tx + b + th lie beyond
  // 2^29 - 2^27 - 1 > 2^23 on the same side, where the Q3.12 saturation gives the same value.
  // Rows past rows_ (up to the block) are padding whose pre-activations no cell reads.
  dot_rows_avx2(arena_ + L.w.off, L.w.blocks, L.w.pairs / 2, x, accw_);
  dot_rows_avx2(arena_ + L.w.off_lo, L.w.blocks, L.w.pairs / 2, x, acc2_);
  const int rows = pad_to(rows_, kRowBlock);
  for (int r = 0; r < rows; r += 4) {
    _mm_storeu_si128(reinterpret_cast<__m128i*>(wb_ + r),
                     w16_term4(accw_ + r, acc2_ + r, mult_x_[l] + r, rnd_x_[l] + r,
                               sh64_x_[l] + r, bias_sum_[l] + r));
  }
  dot_rows_avx2(arena_ + L.ra.off, L.ra.blocks, L.ra.pairs / 2, h_[l], acc_);
  pre_fused_avx2<false>({nullptr, acc_, nullptr, nullptr, nullptr, mult_h_[l], rnd32_h_[l],
                         sh32_h_[l], wb_},
                        rows, pre16_);
}

void FixedRnn::pre_avx2(const int l, const std::int16_t* x, const int rows) {
  const Layer& L = layers_[l];
  // W x into accw_ (all gate rows, kept: the GRU's n rows use it), R_a h into acc_.
  dot_rows_avx2(arena_ + L.w.off, L.w.blocks, L.w.pairs / 2, x, accw_);
  dot_rows_avx2(arena_ + L.ra.off, L.ra.blocks, L.ra.pairs / 2, h_[l], acc_);
  pre_fused_avx2({accw_, acc_, mult_x_[l], rnd32_x_[l], sh32_x_[l], mult_h_[l], rnd32_h_[l],
                  sh32_h_[l], bias_clamp_[l]},
                 rows, pre16_);
}
#endif

#ifdef CUBECORR_NN_ARM_DSP
// The fused path's W pass (layer_lstm): pre = QADD(t + sat32(b)); kTwo: an int16 W (the
// SMLALD kernel and the single rounding, |t| <= 2^30 + 1 by load()'s shift bound). Templates,
// so that the int8 path's epilogue is the one it had before the options (no per-row branch).
template <bool kShort, bool kTwo>
__attribute__((noinline)) void FixedRnn::w_pass_dsp(const int l, const std::int16_t* x) {
  const Layer& L = layers_[l];
  const std::int32_t* mx = mult_x_[l];
  const std::uint8_t* sx = shift_x_[l];
  const std::int32_t* bias = bias_sat_[l];
  std::int32_t* pre = pre_;
  if (kTwo) {
    matvec16_dsp_rows(arena_ + L.w.off, L.w.blocks, L.w.pairs, x,
                      [=](const int r, const std::uint32_t s0, const std::int32_t s1) {
                        pre[r] = __qadd(rescale_wide_hi32(s0, s1, mx[r], sx[r]), bias[r]);
                      });
    return;
  }
  matvec_dsp_rows(arena_ + L.w.off, L.w.blocks, L.w.pairs, x,
                  [=](const int r, const std::int32_t a) {
                    pre[r] = __qadd(rescale_w32<kShort>(a, mx[r], sx[r]), bias[r]);
                  });
}

// The fused path's R pass (layer_lstm): pre = SSAT16(QADD(QADD(pre, th), 128) >> 8).
__attribute__((noinline)) void FixedRnn::r_pass_dsp(const int l) {
  const Layer& L = layers_[l];
  const std::int32_t* mh = mult_h_[l];
  const std::uint8_t* shh = shift_h_[l];
  std::int32_t* pre = pre_;
  matvec_dsp_rows(arena_ + L.ra.off, L.ra.blocks, L.ra.pairs, h_[l],
                  [=](const int r, const std::int32_t a) {
                    const std::int32_t v = __qadd(__qadd(pre[r], rescale_hi(a, mh[r], shh[r])),
                                                  1 << (kSumToPre - 1));
                    pre[r] = __ssat(v >> kSumToPre, 16);
                  });
}
#endif

void FixedRnn::layer_lstm(const int l, const std::int16_t* x) {
  const Layer& L = layers_[l];
#ifdef CUBECORR_NN_ARM_DSP
  // The same integers, fused for the Cortex-M: the W pass stores tx + bx + bh, the R pass's
  // epilogue forms the Q3.12 pre-activation, so the cells only look up and combine. int16
  // blobs (two-plane R) take the unfused path at the end.
  if (fast32_[l]) {
    // Every R shift >= 33 (|th| < 2^27) and every W term within 2^30 + 1 (fast32_ in load(),
    // for an int16 W as for an int8 one). With saturating int32 adds (QADD),
    // pre = SSAT16(QADD(QADD(QADD(tx, sat32(b)), th), 128) >> 8) equals
    // sat16(round_shift(tx + th + b, 8)): without
    // saturation the sums are exact; once a partial sum saturates at +-(2^31 - 1), the true
    // sum is beyond it in the same direction, and the terms still to come (at most 2^23 + 2^27
    // + 128, far short of the 2^31 - 2^23 that crossing back needs) leave both the true and
    // the saturated value beyond the Q3.12 limit 2^23, so both give the same clamp.
    if (L.w.planes2) {
      w_pass_dsp<false, true>(l, x);
    } else if (short_x_[l]) {
      w_pass_dsp<true, false>(l, x);
    } else {
      w_pass_dsp<false, false>(l, x);
    }
    r_pass_dsp(l);
    lstm_cells_dsp(pre_, hdr_.hidden_size, hdr_.cell_frac[l], c_[l], h_[l]);
    return;
  }
  if (!L.ra.planes2) {
    const std::int32_t* mx = mult_x_[l];
    const std::uint8_t* sx = shift_x_[l];
    const std::int32_t* mh = mult_h_[l];
    const std::uint8_t* shh = shift_h_[l];
    const std::int64_t* bias = bias_sum_[l];
    std::int64_t* u = tx_;
    std::int32_t* pre = pre_;
    if (L.w.planes2) {
      // int16 input weights (layer 0 of an int8 blob) whose shifts are too short for the
      // fused bound: the SMLALD sums, rescaled in int64; the R pass below stays fused.
      matvec16_dsp_rows(arena_ + L.w.off, L.w.blocks, L.w.pairs, x,
                        [=](const int r, const std::uint32_t s0, const std::int32_t s1) {
                          u[r] = rescale_wide(wide_sum(s0, s1), mx[r], sx[r]) + bias[r];
                        });
    } else {
      matvec_dsp_rows(arena_ + L.w.off, L.w.blocks, L.w.pairs, x,
                      [=](const int r, const std::int32_t a) {
                        u[r] = rescale_split(a, mx[r], sx[r]) + bias[r];
                      });
    }
    matvec_dsp_rows(arena_ + L.ra.off, L.ra.blocks, L.ra.pairs, h_[l],
                    [=](const int r, const std::int32_t a) {
                      pre[r] = pre_q12_dsp(u[r] + rescale_split(a, mh[r], shh[r]));
                    });
    lstm_cells_dsp(pre_, hdr_.hidden_size, hdr_.cell_frac[l], c_[l], h_[l]);
    return;
  }
#endif
  const int hid = hdr_.hidden_size;
  const int cf = hdr_.cell_frac[l];
#ifdef CUBECORR_NN_AVX512
  if (kernel_ == NnKernel::kAvx512Vnni) {
    pre_simd(l, x, rows_);
    lstm_cells_avx512(pre16_, hid, cf, sig_lut_, tanh_lut_, c_[l], h_[l]);
    return;
  }
  if (kernel_ == NnKernel::kAvx2) {
    if (simd32_[l] && !planes2_[l]) {
      pre_avx2(l, x, rows_);
    } else if (w16fused_[l]) {
      pre_w16_avx2(l, x);
    } else {  // a shift < 33 or two planes: the int64 terms, then the same Q3.12 rounding
      matvec(L.w, x, l, false, 0, tx_);
      matvec(L.ra, h_[l], l, true, 0, th_);
      for (int r = 0; r < rows_; ++r) {
        pre16_[r] = static_cast<std::int16_t>(pre_q12(tx_[r] + th_[r] + bias_sum_[l][r]));
      }
    }
    lstm_cells_avx2(pre16_, hid, cf, sig_lut32_, tanh_lut32_, c_[l], h_[l]);
    return;
  }
#endif
  matvec(L.w, x, l, false, 0, tx_);
  matvec(L.ra, h_[l], l, true, 0, th_);
  lstm_cells_portable(tx_, th_, bias_sum_[l], hid, cf, c_[l], h_[l]);
}

void FixedRnn::layer_gru(const int l, const std::int16_t* x) {
  const Layer& L = layers_[l];
  const int hid = hdr_.hidden_size;
  const bool lbr = hdr_.linear_before_reset;
  const int n0 = 2 * hid;  // first n row
  const bool simd = kernel_ == NnKernel::kAvx512Vnni;
  // r and z rows see h; the n rows see h (linear_before_reset) or r .* h (below). The n-row
  // matrix runs after the r/z one: its output overwrites the r/z block padding past row 2 hid.
#ifdef CUBECORR_NN_AVX512
  if (simd) {
    // r, z rows: Q3.12 straight from the sums; the n rows' W terms as int64 (tx_).
    pre_simd(l, x, n0);
    sigmoid_rows_avx512(pre16_, n0, sig_lut_, gate_);
    rescale_rows_avx512(accw_ + n0, hid, mult_x_[l] + n0, rnd_x_[l] + n0, sh64_x_[l] + n0,
                        tx_ + n0);
    if (lbr) matvec(L.rb, h_[l], l, true, n0, th_ + n0);
  } else if (kernel_ == NnKernel::kAvx2 && simd32_[l] && !planes2_[l]) {
    // The same with the AVX2 pieces: fused Q3.12 for the r, z rows (every shift >= 33), their
    // sigmoids by gather, the n rows' W terms rescaled from the kept sums (pre16_ past row
    // 2 hid is scratch here: the n rows' pre-activations are formed in gru_n_portable).
    pre_avx2(l, x, n0);
    sigmoid_rows_avx2(pre16_, n0, sig_lut32_, gate_);
    if (gru32_[l]) {
      // n rows on 8 lanes too (gru_n_avx2), units beyond the last multiple of 8 below.
      const std::int32_t* rg = gate_;
      if (!lbr) {
        for (int k = 0; k < hid; ++k) rh_[k] = mul_q15(static_cast<std::int16_t>(rg[k]), h_[l][k]);
      }
      dot_rows_avx2(arena_ + L.rb.off, L.rb.blocks, L.rb.pairs / 2, lbr ? h_[l] : rh_, acc_);
      gru_n_avx2({accw_ + n0, acc_, mult_x_[l] + n0, rnd32_x_[l] + n0, sh32_x_[l] + n0,
                  mult_h_[l] + n0, rnd32_h_[l] + n0, sh32_h_[l] + n0, bias_nx_[l],
                  bias_nh_[l], rg, gate_ + hid},
                 hid, lbr, tanh_lut32_, h_[l]);
      const int k0 = hid / 8 * 8;
      for (int r = n0 + k0; r < rows_; ++r) {
        tx_[r] = rescale(accw_[r], mult_x_[l][r], shift_x_[l][r]);
        th_[r] = rescale(acc_[r - n0], mult_h_[l][r], shift_h_[l][r]);
      }
      gru_n_portable(tx_ + n0 + k0, th_ + n0 + k0, bias_nx_[l] + k0, bias_nh_[l] + k0,
                     rg + k0, gate_ + hid + k0, hid - k0, lbr, h_[l] + k0);
      return;
    }
    for (int r = n0; r < rows_; ++r) tx_[r] = rescale(accw_[r], mult_x_[l][r], shift_x_[l][r]);
    if (lbr) matvec(L.rb, h_[l], l, true, n0, th_ + n0);
  } else {
    matvec(L.w, x, l, false, 0, tx_);
    matvec(L.ra, h_[l], l, true, 0, th_);
    if (lbr) matvec(L.rb, h_[l], l, true, n0, th_ + n0);
    gru_rz_portable(tx_, th_, bias_sum_[l], n0, gate_);
  }
#else
  matvec(L.w, x, l, false, 0, tx_);
  matvec(L.ra, h_[l], l, true, 0, th_);
  if (lbr) matvec(L.rb, h_[l], l, true, n0, th_ + n0);
  gru_rz_portable(tx_, th_, bias_sum_[l], n0, gate_);
#endif
  const std::int32_t* rg = gate_;        // r, Q0.15
  const std::int32_t* zg = gate_ + hid;  // z, Q0.15
  if (!lbr) {
    for (int k = 0; k < hid; ++k) {
      rh_[k] = mul_q15(static_cast<std::int16_t>(rg[k]), h_[l][k]);
    }
    matvec(L.rb, rh_, l, true, n0, th_ + n0);
  }
#ifdef CUBECORR_NN_AVX512
  if (simd) {
    if (lbr) {
      gru_pre_n_avx512(tx_ + n0, th_ + n0, bias_nx_[l], bias_nh_[l], rg, hid, pre16_ + n0);
    } else {
      pre_q12_avx512(tx_ + n0, th_ + n0, bias_sum_[l] + n0, hid, pre16_ + n0);
    }
    gru_update_avx512(pre16_ + n0, zg, hid, tanh_lut_, h_[l]);
    return;
  }
#endif
  (void)simd;
  gru_n_portable(tx_ + n0, th_ + n0, bias_nx_[l], bias_nh_[l], rg, zg, hid, lbr, h_[l]);
}

void FixedRnn::advance(const std::int16_t* xq, std::int64_t* yq) {
  const std::int16_t* x = xq;
  for (int l = 0; l < hdr_.layers; ++l) {
    if (hdr_.cell == CellType::kLstm) {
      layer_lstm(l, x);
    } else {
      layer_gru(l, x);
    }
    x = h_[l];
  }
  const std::int16_t* hl = h_[hdr_.layers - 1];
  for (int o = 0; o < hdr_.output_size; ++o) {
    // |a| < 2^31 for int8 weights (kMaxHeadBias), < 2^38 for int16 ones.
    std::int64_t a = head_b_[o];
#ifdef CUBECORR_NN_AVX512
    if ((kernel_ == NnKernel::kAvx2 || kernel_ == NnKernel::kAvx512Vnni) && !int16_) {
      a += head_dot_avx2(head_w_[o], hl, hdr_.hidden_size);
    } else
#endif
    {
      for (int k = 0; k < hdr_.hidden_size; ++k) a += head_w_[o][k] * hl[k];
    }
    if (hdr_.head_relu && a < 0) a = 0;
    yq[o] = a;
  }
  ++counters_.steps;
}

}  // namespace cubecorr::nn
