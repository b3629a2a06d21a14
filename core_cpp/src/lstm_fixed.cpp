// Fixed-point LSTM/GRU forward pass (lstm_fixed.hpp; formats and rules in docs/inference.md).
#include "cubecorr/lstm_fixed.hpp"
#include "cubecorr/rnn_sequence.hpp"

#include <cmath>
#include <cstring>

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
#else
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
  kernel_ = (k == NnKernel::kAvx512Vnni && cpu_has_avx512_vnni()) ? k : NnKernel::kPortable;
}

bool FixedRnn::place(Mat* m, std::size_t* off, const int rows, const int cols) {
  m->off = *off;
  m->rows = rows;
  m->pairs = pad_to(cols, kColAlign) / 2;
  m->blocks = pad_to(rows, kRowBlock) / kRowBlock;
  *off += static_cast<std::size_t>(m->blocks) * kRowBlock * 2 * static_cast<std::size_t>(m->pairs);
  return *off <= kFixedArenaBytes;
}

void FixedRnn::read_matrix(BlobReader* rd, const Mat& m, const int cols) {
  // Row-major int8 in the blob -> blocked layout (lstm_fixed.hpp).
  for (int r = 0; r < m.rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      const std::size_t idx =
          ((static_cast<std::size_t>(r / kRowBlock) * m.pairs + static_cast<std::size_t>(c / 2)) *
               kRowBlock +
           static_cast<std::size_t>(r % kRowBlock)) *
              2 +
          static_cast<std::size_t>(c % 2);
      arena_[m.off + idx] = rd->i8();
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
  std::memset(shift_x_, 0, sizeof shift_x_);
  std::memset(shift_h_, 0, sizeof shift_h_);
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
#ifdef CUBECORR_NN_AVX512
  if (kernel_ == NnKernel::kAvx512Vnni) {
    matvec_avx512(w, mat.blocks, mat.pairs, x, m, sh, out);
    return;
  }
#endif
  matvec_portable(w, mat.blocks, mat.pairs, x, m, sh, out);
}

void FixedRnn::layer_lstm(const int l, const std::int16_t* x) {
  const Layer& L = layers_[l];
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
