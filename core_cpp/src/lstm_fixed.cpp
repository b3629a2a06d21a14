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

// Largest head bias magnitude accepted: with |a| <= 127 * 32768 * kMaxHidden < 2^29 from the
// weights, |a + b| stays below 2^31 (int32 accumulator, no overflow).
constexpr std::int64_t kMaxHeadBias = std::int64_t{1} << 30;

bool finite_all(const double* x, const std::size_t n) {
  for (std::size_t k = 0; k < n; ++k) {
    if (!std::isfinite(x[k])) return false;
  }
  return true;
}

#ifndef CUBECORR_NN_ARM_DSP
// Portable kernel, blocked layout (lstm_fixed.hpp). Per row the int32 sum is exact:
// |sum| <= 127 * 32768 * kMaxHiddenPad < 2^29, so no overflow and any order gives the same value.
void matvec_portable(const std::int8_t* w, const int blocks, const int pairs,
                     const std::int16_t* x, const std::int32_t* m, const std::uint8_t* sh,
                     std::int64_t* out) {
  for (int b = 0; b < blocks; ++b) {
    std::int32_t acc[kRowBlock] = {};
    const std::int8_t* blk = w + static_cast<std::size_t>(b) * pairs * 2 * kRowBlock;
    for (int p = 0; p < pairs; ++p) {
      const std::int32_t x0 = x[2 * p];
      const std::int32_t x1 = x[2 * p + 1];
      const std::int8_t* wp = blk + static_cast<std::size_t>(p) * 2 * kRowBlock;
      for (int r = 0; r < kRowBlock; ++r) acc[r] += wp[2 * r] * x0 + wp[2 * r + 1] * x1;
    }
    for (int r = 0; r < kRowBlock; ++r) {
      const int row = b * kRowBlock + r;
      out[row] = rescale(acc[r], m[row], sh[row]);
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
inline void dot4x8_dsp(const std::int8_t*& wp, const std::int16_t* x, const std::int16_t* xe,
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
// Host-only AVX-512 VNNI kernel (Intel SDM vol. 2: VPDPWSSD multiplies int16 pairs and adds both
// products to an int32 lane, i.e. one SMLAD per lane). For column pair p and a group of four
// 16-row blocks: broadcast the pair (x[2p], x[2p+1]) as one int32 (a load-port broadcast), sign-
// extend each block's 32 int8 weights to int16 (VPMOVSXBW), VPDPWSSD into that block's 16 row
// accumulators. The four blocks' accumulators are independent chains, which hides VPDPWSSD's
// latency, and one broadcast serves four multiplies. The rescale runs on 8 int64 lanes: VPMULDQ
// (int32 x int32 -> int64, exact), + 2^(sh-1), VPSRAVQ by sh -- the integers of rescale().
#define CUBECORR_NN_VNNI_TARGET __attribute__((target("avx512f,avx512bw,avx512vnni")))

CUBECORR_NN_VNNI_TARGET inline void rescale_store_avx512(const __m512i acc, const std::int32_t* m,
                                                         const std::uint8_t* sh,
                                                         std::int64_t* out) {
  const __m512i one = _mm512_set1_epi64(1);
  const __m512i mult = _mm512_loadu_si512(m);
  for (int half = 0; half < 2; ++half) {
    const __m256i acc8 = half == 0 ? _mm512_castsi512_si256(acc) : _mm512_extracti64x4_epi64(acc, 1);
    const __m256i m8 = half == 0 ? _mm512_castsi512_si256(mult) : _mm512_extracti64x4_epi64(mult, 1);
    const __m512i prod = _mm512_mul_epi32(_mm512_cvtepi32_epi64(acc8), _mm512_cvtepi32_epi64(m8));
    const __m512i s = _mm512_cvtepu8_epi64(
        _mm_loadl_epi64(reinterpret_cast<const __m128i*>(sh + 8 * half)));
    const __m512i rnd = _mm512_sllv_epi64(one, _mm512_sub_epi64(s, one));
    _mm512_storeu_si512(out + 8 * half, _mm512_srav_epi64(_mm512_add_epi64(prod, rnd), s));
  }
}

CUBECORR_NN_VNNI_TARGET inline __m512i pair_broadcast(const std::int16_t* x) {
  std::int32_t v;
  std::memcpy(&v, x, sizeof v);  // (x[2p], x[2p+1]) as one int32, little-endian lanes
  return _mm512_set1_epi32(v);
}

CUBECORR_NN_VNNI_TARGET inline __m512i block_weights(const std::int8_t* p) {
  return _mm512_cvtepi8_epi16(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(p)));
}

CUBECORR_NN_VNNI_TARGET void matvec_avx512(const std::int8_t* w, const int blocks,
                                           const int pairs, const std::int16_t* x,
                                           const std::int32_t* m, const std::uint8_t* sh,
                                           std::int64_t* out) {
  const std::size_t bstride = static_cast<std::size_t>(pairs) * 2 * kRowBlock;  // bytes/block
  int b = 0;
  for (; b + 4 <= blocks; b += 4) {
    const std::int8_t* w0 = w + static_cast<std::size_t>(b) * bstride;
    __m512i a0 = _mm512_setzero_si512();
    __m512i a1 = _mm512_setzero_si512();
    __m512i a2 = _mm512_setzero_si512();
    __m512i a3 = _mm512_setzero_si512();
    for (int p = 0; p < pairs; ++p) {
      const __m512i xv = pair_broadcast(x + 2 * p);
      const std::int8_t* wp = w0 + static_cast<std::size_t>(p) * 2 * kRowBlock;
      a0 = _mm512_dpwssd_epi32(a0, block_weights(wp), xv);
      a1 = _mm512_dpwssd_epi32(a1, block_weights(wp + bstride), xv);
      a2 = _mm512_dpwssd_epi32(a2, block_weights(wp + 2 * bstride), xv);
      a3 = _mm512_dpwssd_epi32(a3, block_weights(wp + 3 * bstride), xv);
    }
    const int r0 = b * kRowBlock;
    rescale_store_avx512(a0, m + r0, sh + r0, out + r0);
    rescale_store_avx512(a1, m + r0 + 16, sh + r0 + 16, out + r0 + 16);
    rescale_store_avx512(a2, m + r0 + 32, sh + r0 + 32, out + r0 + 32);
    rescale_store_avx512(a3, m + r0 + 48, sh + r0 + 48, out + r0 + 48);
  }
  for (; b < blocks; ++b) {  // remaining blocks one at a time
    const std::int8_t* w0 = w + static_cast<std::size_t>(b) * bstride;
    __m512i a0 = _mm512_setzero_si512();
    __m512i a1 = _mm512_setzero_si512();
    for (int p = 0; p < pairs; p += 2) {  // pairs is even (kColAlign = 8)
      const std::int8_t* wp = w0 + static_cast<std::size_t>(p) * 2 * kRowBlock;
      a0 = _mm512_dpwssd_epi32(a0, block_weights(wp), pair_broadcast(x + 2 * p));
      a1 = _mm512_dpwssd_epi32(a1, block_weights(wp + 2 * kRowBlock), pair_broadcast(x + 2 * p + 2));
    }
    const int r0 = b * kRowBlock;
    rescale_store_avx512(_mm512_add_epi32(a0, a1), m + r0, sh + r0, out + r0);
  }
}

bool cpu_has_avx512_vnni() {
  return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
         __builtin_cpu_supports("avx512vnni");
}
#elif !defined(CUBECORR_NN_ARM_DSP)
bool cpu_has_avx512_vnni() { return false; }
#endif

// ---- element-wise gate arithmetic --------------------------------------------------------------
// Written as plain loops over int32/int64 arrays so that the host build can compile the same
// source a second time for AVX-512 (table lookups become VPGATHERDD); both instantiations give
// the same integers, which are those of fixed_point.hpp (the tests compare them with the scalar
// helpers through the NumPy reference).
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
#define CUBECORR_NN_AVX512_TARGET \
  __attribute__((target("avx512f,avx512bw,avx512vl,avx512dq,prefer-vector-width=512")))
CUBECORR_NN_AVX512_TARGET void lstm_cells_avx512(const std::int64_t* tx, const std::int64_t* th,
                                                 const std::int64_t* b, const int hid,
                                                 const int cf, std::int16_t* c,
                                                 std::int16_t* h) {
  lstm_cells_body(tx, th, b, hid, cf, c, h);
}
CUBECORR_NN_AVX512_TARGET void gru_rz_avx512(const std::int64_t* tx, const std::int64_t* th,
                                             const std::int64_t* b, const int rows,
                                             std::int32_t* g) {
  gru_rz_body(tx, th, b, rows, g);
}
CUBECORR_NN_AVX512_TARGET void gru_n_avx512(const std::int64_t* tx, const std::int64_t* th,
                                            const std::int32_t* bx, const std::int32_t* bh,
                                            const std::int32_t* rg, const std::int32_t* zg,
                                            const int hid, const bool lbr, std::int16_t* h) {
  gru_n_body(tx, th, bx, bh, rg, zg, hid, lbr, h);
}
#endif

}  // namespace

void FixedRnn::set_kernel(const NnKernel k) {
#ifdef CUBECORR_NN_ARM_DSP
  (void)k;
  kernel_ = NnKernel::kArmDsp;  // the arena holds the DSP layout: no other kernel can read it
#else
  kernel_ = (k == NnKernel::kAvx512Vnni && cpu_has_avx512_vnni()) ? k : NnKernel::kPortable;
#endif
}

bool FixedRnn::place(Mat* m, std::size_t* off, const int rows, const int cols) {
  m->off = *off;
  m->rows = rows;
  m->pairs = pad_to(cols, kColAlign) / 2;
  m->blocks = pad_to(rows, kRowBlock) / kRowBlock;
  *off += static_cast<std::size_t>(m->blocks) * kRowBlock * 2 * static_cast<std::size_t>(m->pairs);
  return *off <= kFixedArenaBytes;
}

std::size_t FixedRnn::arena_index(const int r, const int c, const int pairs) {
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
  return ((blk * pairs + static_cast<std::size_t>(c / 2)) * kRowBlock +
          static_cast<std::size_t>(r % kRowBlock)) *
             2 +
         static_cast<std::size_t>(c % 2);
#endif
}

void FixedRnn::read_matrix(BlobReader* rd, const Mat& m, const int cols) {
  // Row-major int8 in the blob -> blocked layout (lstm_fixed.hpp).
  for (int r = 0; r < m.rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      arena_[m.off + arena_index(r, c, m.pairs)] = rd->i8();
    }
  }
}

Status FixedRnn::load(const std::uint8_t* blob, const std::size_t n) {
  loaded_ = false;
  BlobHeader h;
  const Status s = parse_blob_header(blob, n, &h);
  if (!ok(s)) return s;
  if (h.dtype != WeightType::kInt8) return Status::kNnBlobBadKind;  // float blobs: FloatRnn

  hdr_ = h;
  const int hid = h.hidden_size;
  const bool gru = h.cell == CellType::kGru;
  rows_ = h.gates() * hid;
  std::size_t off = 0;
  bool fits = true;
  for (int l = 0; l < h.layers; ++l) {
    Layer& L = layers_[l];
    fits = fits && place(&L.w, &off, rows_, h.layer_input(l));
    fits = fits && place(&L.ra, &off, gru ? 2 * hid : rows_, hid);
    fits = fits && (!gru || place(&L.rb, &off, hid, hid));
  }
  if (!fits) return Status::kNnBlobBadDims;  // unreachable within the kMax* limits
  // Zero padding: padded weights, inputs and multipliers contribute nothing.
  std::memset(arena_, 0, sizeof arena_);
  std::memset(mult_x_, 0, sizeof mult_x_);
  std::memset(mult_h_, 0, sizeof mult_h_);
  // Padded rows: m = 0 with the largest shift, so every rescale form gives exactly 0 there.
  std::memset(shift_x_, kMaxShift, sizeof shift_x_);
  std::memset(shift_h_, kMaxShift, sizeof shift_h_);
  std::memset(x0_, 0, sizeof x0_);
  std::memset(rh_, 0, sizeof rh_);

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
    read_matrix(&rd, L.w, h.layer_input(l));
    read_matrix(&rd, L.ra, hid);  // R rows 0 .. ra.rows-1, then (GRU) the n rows
    if (gru) read_matrix(&rd, L.rb, hid);
    for (int r = 0; r < rows_; ++r) mult_x_[l][r] = rd.i32();
    for (int r = 0; r < rows_; ++r) shift_x_[l][r] = rd.u8();
    for (int r = 0; r < rows_; ++r) mult_h_[l][r] = rd.i32();
    for (int r = 0; r < rows_; ++r) shift_h_[l][r] = rd.u8();
    for (int r = 0; r < rows_; ++r) bias_x_[l][r] = rd.i32();
    for (int r = 0; r < rows_; ++r) bias_h_[l][r] = rd.i32();
    for (int r = 0; r < rows_; ++r) {
      bias_sum_[l][r] = static_cast<std::int64_t>(bias_x_[l][r]) + bias_h_[l][r];
    }
#ifdef CUBECORR_NN_ARM_DSP
    fast32_[l] = true;
    for (int r = 0; r < rows_; ++r) {
      fast32_[l] = fast32_[l] && shift_x_[l][r] >= 33 && shift_h_[l][r] >= 33;
      const std::int64_t b = bias_sum_[l][r];
      bias_sat_[l][r] = static_cast<std::int32_t>(
          b > INT32_MAX ? std::int64_t{INT32_MAX} : (b < INT32_MIN ? std::int64_t{INT32_MIN} : b));
    }
#endif
    for (int r = 0; r < rows_; ++r) {
      good = good && mult_x_[l][r] >= 0 && mult_h_[l][r] >= 0 && shift_x_[l][r] >= kMinShift &&
             shift_x_[l][r] <= kMaxShift && shift_h_[l][r] >= kMinShift &&
             shift_h_[l][r] <= kMaxShift;
    }
  }
  for (int o = 0; o < h.output_size; ++o) {
    for (int k = 0; k < hid; ++k) head_w_[o][k] = rd.i8();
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
  for (std::size_t j = 0; j < nx; ++j) {
    if (quantize_input(x[j], in_offset_[j], in_scale_[j], &x0_[j])) ++counters_.inputs_clamped;
  }
  std::int32_t yq[kMaxOutput];
  advance(x0_, yq);
  for (std::size_t o = 0; o < ny; ++o) {
    y[o] = static_cast<double>(yq[o]) * static_cast<double>(head_scale_[o]);
  }
  return Status::kOk;
}

Status FixedRnn::step_q(const std::int16_t* xq, const std::size_t nx, std::int32_t* yq,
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

void FixedRnn::matvec(const Mat& mat, const std::int16_t* x, const std::int32_t* m,
                      const std::uint8_t* sh, std::int64_t* out) const {
  const std::int8_t* w = arena_ + mat.off;
#ifdef CUBECORR_NN_ARM_DSP
  matvec_dsp(w, mat.blocks, mat.pairs, x, m, sh, out);
#else
#ifdef CUBECORR_NN_AVX512
  if (kernel_ == NnKernel::kAvx512Vnni) {
    matvec_avx512(w, mat.blocks, mat.pairs, x, m, sh, out);
    return;
  }
#endif
  matvec_portable(w, mat.blocks, mat.pairs, x, m, sh, out);
#endif
}

void FixedRnn::layer_lstm(const int l, const std::int16_t* x) {
  const Layer& L = layers_[l];
#ifdef CUBECORR_NN_ARM_DSP
  // The same integers, fused for the Cortex-M: the W pass stores tx + bx + bh, the R pass's
  // epilogue forms the Q3.12 pre-activation, so the cells only look up and combine.
  if (fast32_[l]) {
    // Every shift >= 33: |tx|, |th| < 2^29 (rescale_hi). With saturating int32 adds (QADD),
    // pre = SSAT16(QADD(QADD(QADD(tx, sat32(b)), th), 128) >> 8) equals sat16(round_shift(tx +
    // th + b, 8)): without saturation the sums are exact; once a partial sum saturates at
    // +-(2^31 - 1), the true sum is beyond +-2^30 in the same direction, and the terms still to
    // come (|th| + 128 < 2^30 - 2^23 - 2^8 short of crossing back) leave both the true and the
    // saturated value beyond the Q3.12 limit 2^23, so both give the same clamp.
    const std::int32_t* mx = mult_x_[l];
    const std::uint8_t* sx = shift_x_[l];
    const std::int32_t* mh = mult_h_[l];
    const std::uint8_t* shh = shift_h_[l];
    const std::int32_t* bias = bias_sat_[l];
    std::int32_t* pre = pre_;
    matvec_dsp_rows(arena_ + L.w.off, L.w.blocks, L.w.pairs, x,
                    [=](const int r, const std::int32_t a) {
                      pre[r] = __qadd(rescale_hi(a, mx[r], sx[r]), bias[r]);
                    });
    matvec_dsp_rows(arena_ + L.ra.off, L.ra.blocks, L.ra.pairs, h_[l],
                    [=](const int r, const std::int32_t a) {
                      const std::int32_t v = __qadd(__qadd(pre[r], rescale_hi(a, mh[r], shh[r])),
                                                    1 << (kSumToPre - 1));
                      pre[r] = __ssat(v >> kSumToPre, 16);
                    });
    lstm_cells_dsp(pre_, hdr_.hidden_size, hdr_.cell_frac[l], c_[l], h_[l]);
    return;
  }
  {
    const std::int32_t* mx = mult_x_[l];
    const std::uint8_t* sx = shift_x_[l];
    const std::int32_t* mh = mult_h_[l];
    const std::uint8_t* shh = shift_h_[l];
    const std::int64_t* bias = bias_sum_[l];
    std::int64_t* u = tx_;
    std::int32_t* pre = pre_;
    matvec_dsp_rows(arena_ + L.w.off, L.w.blocks, L.w.pairs, x,
                    [=](const int r, const std::int32_t a) {
                      u[r] = rescale_split(a, mx[r], sx[r]) + bias[r];
                    });
    matvec_dsp_rows(arena_ + L.ra.off, L.ra.blocks, L.ra.pairs, h_[l],
                    [=](const int r, const std::int32_t a) {
                      pre[r] = pre_q12_dsp(u[r] + rescale_split(a, mh[r], shh[r]));
                    });
    lstm_cells_dsp(pre_, hdr_.hidden_size, hdr_.cell_frac[l], c_[l], h_[l]);
    return;
  }
#endif
  matvec(L.w, x, mult_x_[l], shift_x_[l], tx_);
  matvec(L.ra, h_[l], mult_h_[l], shift_h_[l], th_);
  const int hid = hdr_.hidden_size;
  const int cf = hdr_.cell_frac[l];
#ifdef CUBECORR_NN_AVX512
  if (kernel_ == NnKernel::kAvx512Vnni) {
    lstm_cells_avx512(tx_, th_, bias_sum_[l], hid, cf, c_[l], h_[l]);
    return;
  }
#endif
  lstm_cells_portable(tx_, th_, bias_sum_[l], hid, cf, c_[l], h_[l]);
}

void FixedRnn::layer_gru(const int l, const std::int16_t* x) {
  const Layer& L = layers_[l];
  const int hid = hdr_.hidden_size;
  const bool lbr = hdr_.linear_before_reset;
  const int n0 = 2 * hid;  // first n row
  const bool simd = kernel_ == NnKernel::kAvx512Vnni;
  matvec(L.w, x, mult_x_[l], shift_x_[l], tx_);
  // r and z rows see h; the n rows see h (linear_before_reset) or r .* h (below). The n-row
  // matrix runs after the r/z one: its output overwrites the r/z block padding past row 2 hid.
  matvec(L.ra, h_[l], mult_h_[l], shift_h_[l], th_);
  if (lbr) matvec(L.rb, h_[l], mult_h_[l] + n0, shift_h_[l] + n0, th_ + n0);
#ifdef CUBECORR_NN_AVX512
  if (simd) {
    gru_rz_avx512(tx_, th_, bias_sum_[l], n0, gate_);
  } else {
    gru_rz_portable(tx_, th_, bias_sum_[l], n0, gate_);
  }
#else
  gru_rz_portable(tx_, th_, bias_sum_[l], n0, gate_);
#endif
  const std::int32_t* rg = gate_;        // r, Q0.15
  const std::int32_t* zg = gate_ + hid;  // z, Q0.15
  if (!lbr) {
    for (int k = 0; k < hid; ++k) {
      rh_[k] = mul_q15(static_cast<std::int16_t>(rg[k]), h_[l][k]);
    }
    matvec(L.rb, rh_, mult_h_[l] + n0, shift_h_[l] + n0, th_ + n0);
  }
#ifdef CUBECORR_NN_AVX512
  if (simd) {
    gru_n_avx512(tx_ + n0, th_ + n0, bias_x_[l] + n0, bias_h_[l] + n0, rg, zg, hid, lbr, h_[l]);
    return;
  }
#endif
  (void)simd;
  gru_n_portable(tx_ + n0, th_ + n0, bias_x_[l] + n0, bias_h_[l] + n0, rg, zg, hid, lbr, h_[l]);
}

void FixedRnn::advance(const std::int16_t* xq, std::int32_t* yq) {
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
    std::int32_t a = head_b_[o];  // |a| < 2^31: see kMaxHeadBias
    for (int k = 0; k < hdr_.hidden_size; ++k) a += head_w_[o][k] * hl[k];
    if (hdr_.head_relu && a < 0) a = 0;
    yq[o] = a;
  }
  ++counters_.steps;
}

}  // namespace cubecorr::nn
