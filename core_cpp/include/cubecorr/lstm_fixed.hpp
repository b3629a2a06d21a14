// The onboard forward pass of the correction network in fixed point: a multi-layer LSTM or GRU
// with a linear output head (optional ReLU, paper Table 1 / ERRATA), run one decision epoch at
// a time. Arithmetic (fixed_point.hpp, docs/inference.md) is integer-only and defined exactly;
// ground/fixed_point_ref.py is the bit-for-bit NumPy definition and the tests hold the two equal.
//
// Internal gate order (rows of W, R and the biases, blocks of hidden_size rows each):
//   LSTM: i, f, g, o   (input, forget, cell candidate, output; PyTorch's and TFLM's order)
//   GRU:  r, z, n      (reset, update, candidate; PyTorch's order)
// ONNX orders LSTM gates i, o, f, c and GRU gates z, r, h. The blob writer
// (ground/flight_blob.py) converts ONNX -> internal explicitly; the blob holds the internal order.
//
// One step, per layer l with input x (layer 0: quantised features, int16 with a per-feature
// scale folded into W; layer l > 0: h of layer l-1, Q0.15) and state h (Q0.15), c (2^-cf):
//   ax[r] = sum_j W[r,j] x[j],  ah[r] = sum_k R[r,k] h[k]            (int32, exact)
//   tx = rescale(ax, mx, sx),   th = rescale(ah, mh, sh)              (int64, units 2^-20)
//   pre[r] = sat16(round_shift(tx + th + bx + bh, 8))                 (Q3.12)
// LSTM: i, f, o = sigmoid(pre), g = tanh(pre)                          (Q0.15)
//   c' = sat16(round_shift(f c, 15) + round_shift(i g, 30 - cf))
//   h' = sat16(round_shift(o tanh(cell_to_q12(c')), 15))
// GRU: r, z = sigmoid(pre); for the n rows
//   linear_before_reset = 1 (PyTorch): pre_n = sat16(round_shift(tx + bx + round_shift((th + bh)
//                                      r, 15), 8))
//   linear_before_reset = 0 (ONNX default): th from R_n (r .* h), r .* h = mul_q15(r, h),
//                                      pre_n = sat16(round_shift(tx + th + bx + bh, 8))
//   n = tanh(pre_n), h' = sat16(n + round_shift(z (h - n), 15))
// Head on the last layer's h: a[o] = sum_k Wo[o,k] h[k] + bo[o] (int64; int32 range for int8
//   weights), ReLU optional, y[o] = double(a[o]) * double(scale_o[o]).
//
// int16 weights (the option, WeightType::kInt16, and layer 0's W alone with
// kFlagInt16InputWeights): each such matrix's term is one rounding of its exact sum,
//   t = rescale_wide(S, m, sh),  S = sum_j W[r,j] x[j]  (int64, |S| < 2^37)
// Hosts hold the matrix as two int8 planes, W = 256 W_hi + W_lo with
// W_lo = ((W + 128) & 255) - 128, so that their int8 kernels give S exactly as
// 256 (W_hi x) + W_lo x; the Cortex-M7 holds it as int16 and sums it natively (SMLALD). Either
// way the matrix takes twice an int8 one's bytes: hosts reserve that arena (kArenaPlanes), the
// Cortex-M7 build reserves it for layer 0's W only, so there a full int16 blob loads only where
// it fits the int8 capacity (a 3 x 128 one does not: kNnBlobBadDims). The head sums int16
// weights in int64.
//
// Flight discipline: all storage is inside the object (no heap anywhere; ~399 KB on Armv7E-M,
// ~846 KB on hosts, whose arena has room for both int16 planes and whose SIMD kernels keep
// per-row constants and scratch, so place it in
// static storage or allocate it once at init), no exceptions, no recursion, every loop bounded
// by the kMax* capacities of flight_blob.hpp, which load() enforces.
#pragma once

#include <cstddef>
#include <cstdint>

#include "cubecorr/fixed_point.hpp"
#include "cubecorr/flight_blob.hpp"
#include "cubecorr/status.hpp"

namespace cubecorr::nn {

// Weight storage layout (built by load() from the blob's row-major matrices): rows in blocks of
// kRowBlock, columns padded to kColAlign with zeros and taken in quads. One quad of a block,
// the 4 x kRowBlock int8 values (row r, columns 4q .. 4q+3, row-major inside), is 64 bytes:
// the 16 int32 lanes of one VPDPBUSD on x86 (4 byte products per lane), so the matvec needs no
// horizontal reductions (the interleaving idea of CMSIS-NN's kernels, for quads). The blocks
// go in groups of kBlockGroup (the last group may be smaller), and inside a group the quads
// are interleaved: quad q of all the group's blocks, then quad q + 1, so the kernel reads one
// sequential stream with 8 blocks side by side. Element (r, c) of a matrix with `blocks`
// blocks and `quads` quads is at block_quad_offset(r / 16, c / 4) + (r % 16) * 4 + c % 4.
// Armv7E-M builds use their own layout (lstm_fixed.cpp, matvec_dsp).
inline constexpr int kRowBlock = 16;
inline constexpr int kColQuad = 4;
inline constexpr int kBlockGroup = 8;
inline constexpr std::size_t block_quad_offset(const int b, const int q, const int blocks,
                                               const int quads) {
  const int g0 = b / kBlockGroup * kBlockGroup;  // first block of b's group
  const int gsize = blocks - g0 < kBlockGroup ? blocks - g0 : kBlockGroup;
  return (static_cast<std::size_t>(g0) * quads + static_cast<std::size_t>(q) * gsize + (b - g0)) *
         (kColQuad * kRowBlock);
}
inline constexpr int kColAlign = 8;  // 2 quads (the DSP kernel: 8 columns per iteration)
constexpr int pad_to(const int n, const int a) { return (n + a - 1) / a * a; }

inline constexpr int kMaxInputPad = pad_to(kMaxInput, kColAlign);
inline constexpr int kMaxHiddenPad = pad_to(kMaxHidden, kColAlign);
inline constexpr int kMaxRowsPad = pad_to(kMaxGateRows, kRowBlock);
// Per-row arrays are longer than the rows by a block: a GRU's n-gate matrix starts at row
// 2 * hidden (not a block boundary) and its last block may run past the gate rows.
inline constexpr int kRowArray = kMaxRowsPad + kRowBlock;
// int8 weight capacity: layer 0 W (rows x padded input), deeper W (rows x padded hidden), R,
// each at most kMaxRowsPad rows: an LSTM's matrices have pad16(4 H) <= kMaxRowsPad rows, a
// GRU's W pad16(3 H) and its R_a + R_b pad16(2 H) + pad16(H) <= 3 H + 30 <= kMaxRowsPad (the
// per-row arrays need the extra block, the arena does not; 10,752 B less RAM on the M7,
// docs/pil.md "Footprint"). load() refuses what does not fit (place()); the capacity doctest
// loads both cells at every kMax* dimension.
// Cortex-M cores with the DSP extension (Armv7E-M: M4, M7, M33 with DSP) use the SMLAD kernel
// and its own weight layout (lstm_fixed.cpp, matvec_dsp); every other build uses the layout above.
#if defined(__ARM_FEATURE_DSP) && defined(__ARM_FEATURE_SIMD32) && defined(__thumb2__)
#define CUBECORR_NN_ARM_DSP 1
#endif

// int8 planes the arena holds at the kMax* dimensions: 2 on hosts (an int16 network of the
// largest size loads), 1 on the Cortex-M7, whose 512 KB of SRAM the int8 arena already nearly
// fills (docs/pil.md "Footprint"). Override with -DCUBECORR_NN_ARENA_PLANES=N (1 or 2).
#ifndef CUBECORR_NN_ARENA_PLANES
#ifdef CUBECORR_NN_ARM_DSP
#define CUBECORR_NN_ARENA_PLANES 1
#else
#define CUBECORR_NN_ARENA_PLANES 2
#endif
#endif
inline constexpr int kArenaPlanes = CUBECORR_NN_ARENA_PLANES;
static_assert(kArenaPlanes == 1 || kArenaPlanes == 2, "CUBECORR_NN_ARENA_PLANES must be 1 or 2");

// A one-plane arena also holds the second plane of layer 0's W, so that an int8 blob with
// int16 input weights (kFlagInt16InputWeights) loads at every kMax* dimension: 16 KB.
inline constexpr std::size_t kFixedArenaBytes =
    static_cast<std::size_t>(kArenaPlanes) * static_cast<std::size_t>(kMaxRowsPad) *
        (kMaxInputPad + (kMaxLayers - 1) * kMaxHiddenPad + kMaxLayers * kMaxHiddenPad) +
    (kArenaPlanes == 1 ? static_cast<std::size_t>(kMaxRowsPad) * kMaxInputPad : 0);

// Which matvec kernel runs. All give identical integers (exact integer sums, no overflow): the
// host build's AVX-512 VNNI path (chosen at load() when the CPU has it and the blob is int8),
// its AVX2 matvec (x86-64 hosts without VNNI, and int16 blobs there), the portable one (other
// hosts), and on Armv7E-M targets (the Cortex-M7 of the PIL) the SMLAD kernel, which is the
// only kernel there because the weight layout is chosen at compile time.
enum class NnKernel : std::uint8_t { kPortable = 0, kAvx512Vnni = 1, kArmDsp = 2, kAvx2 = 3 };

// Telemetry counters since load(). Input problems are counted, never asserted.
struct NnCounters {
  std::uint32_t steps{0};            // completed steps
  std::uint32_t inputs_clamped{0};   // features outside the int16 range of their scale (clamped)
  std::uint32_t steps_rejected{0};   // steps refused (non-finite input); state left unchanged
};

class FixedRnn {
 public:
  FixedRnn() = default;

  // Validates the blob (parse_blob_header, then every payload value) and copies it into the
  // object's storage in the layout the kernels use. On failure the object is left unloaded.
  // On success the state is reset and the counters zeroed. The blob buffer is not kept.
  Status load(const std::uint8_t* blob, std::size_t n);
  bool loaded() const { return loaded_; }
  const BlobHeader& header() const { return hdr_; }

  // Zero state h = c = 0 in every layer (ONNX's default initial_h / initial_c); identical to
  // the state right after load(). Counters are kept.
  Status reset();

  // One decision epoch: quantise x (nx = input_size values), advance the state, write the
  // dequantised head output to y (ny = output_size). A non-finite x is rejected with
  // kNonFinite and leaves the state unchanged.
  Status step(const double* x, std::size_t nx, double* y, std::size_t ny);
  // The same on already quantised input; yq is the head accumulator a[o] (after ReLU), so that
  // y[o] = yq[o] * output_scale(o).
  Status step_q(const std::int16_t* xq, std::size_t nx, std::int64_t* yq, std::size_t ny);
  // A sequence: steps rows of x (row-major, steps x nx) -> rows of y (steps x ny), step by step
  // from the current state. Stops at the first failing step and returns its status.
  Status run(const double* xs, std::size_t steps, std::size_t nx, double* ys, std::size_t ny);

  // Quantises one feature vector exactly as step() does (for tests and telemetry).
  Status quantize(const double* x, std::size_t nx, std::int16_t* xq) const;

  // Kernel selection (tests run each and compare). A request the CPU cannot serve falls back:
  // kAvx512Vnni (also for int16 blobs) -> kAvx2 -> kPortable. load() picks the fastest.
  void set_kernel(NnKernel k);
  NnKernel kernel() const { return kernel_; }

  // State, for tests and telemetry: h in Q0.15, c in units 2^-cell_frac(layer) (LSTM only).
  std::int16_t h(int layer, int k) const { return h_[layer][k]; }
  std::int16_t c(int layer, int k) const { return c_[layer][k]; }
  double output_scale(int o) const { return static_cast<double>(head_scale_[o]); }
  const NnCounters& counters() const { return counters_; }

 private:
  // One weight matrix in arena_ (layout above).
  struct Mat {
    std::size_t off{0};     // byte offset in arena_ (int16 on hosts: the hi plane)
    std::size_t off_lo{0};  // int16 on hosts: the lo plane
    int rows{0};         // logical rows
    int pairs{0};        // padded columns / 2
    int blocks{0};       // ceil(rows / kRowBlock)
    int id{0};           // index of its per-row weight sums (wsum_)
    bool planes2{false};  // int16 weights: two int8 planes' bytes (hosts: off, off_lo)
  };
  struct Layer {
    Mat w;   // all gate rows x layer input
    Mat ra;  // LSTM: all 4 gates; GRU: r and z rows (2 hidden)
    Mat rb;  // GRU only: n rows (hidden), fed h or r .* h
  };

  bool place(Mat* m, std::size_t* off, int rows, int cols, bool planes2);
  // Reads one row-major matrix; false when an int16 weight is outside +-kInt16WeightMax.
  bool read_matrix(BlobReader* rd, const Mat& m, int cols);
  // Byte offset of element (r, c) inside a matrix with `pairs` column pairs (the layout above,
  // or the DSP one on Armv7E-M).
  static std::size_t arena_index(int r, int c, int pairs, int blocks);
#ifdef CUBECORR_NN_ARM_DSP
  // Byte offset of int16 element (r, c) in the SMLALD layout (lstm_fixed.cpp).
  static std::size_t arena_index16(int r, int c, int pairs);
#endif
  void advance(const std::int16_t* xq, std::int64_t* yq);  // one step on validated input
  void layer_lstm(int l, const std::int16_t* x);
  // Cortex-M fused LSTM path: layer l's W pass into pre_ (kShort: some shift below 33; kTwo:
  // an int16 W, the SMLALD kernel).
  template <bool kShort, bool kTwo>
  void w_pass_dsp(int l, const std::int16_t* x);
  void r_pass_dsp(int l);  // its R pass
  void layer_gru(int l, const std::int16_t* x);
  // out[r] = rescale(sum_c W[r,c] x[c], m[r], sh[r]) for every row of the matrix's blocks
  // (int16 matrices: rescale_wide of the exact sum); hpart: the multipliers of R (else W);
  // row0: the matrix's first gate row.
  void matvec(const Mat& mat, const std::int16_t* x, int l, bool hpart, int row0,
              std::int64_t* out) const;
  // An int8 matrix's terms.
  void matvec_plane(const Mat& mat, const std::int16_t* x, const std::int32_t* m,
                    const std::uint8_t* sh, int l, bool hpart, int row0, std::int64_t* out) const;
#ifndef CUBECORR_NN_ARM_DSP
  // Exact int32 row sums of the int8 plane at byte offset off (AVX2 or portable kernel).
  void dot_plane(std::size_t off, const Mat& mat, const std::int16_t* x, std::int32_t* acc) const;
#endif
  // Host SIMD: the Q3.12 pre-activations of gate rows 0 .. rows-1 of layer l into pre16_
  // (W x and R_a h; W x is left in accw_).
  void pre_simd(int l, const std::int16_t* x, int rows);
  // The same with the AVX2 kernel, for a layer whose shifts are all >= 33 (int8 blobs).
  void pre_avx2(int l, const std::int16_t* x, int rows);
  // The same for an LSTM layer with an int16 W and an int8 R whose shifts are all >= 33.
  void pre_w16_avx2(int l, const std::int16_t* x);

  bool loaded_{false};
  bool int16_{false};  // dtype 2: every matrix two planes, the head int16 (top of this file)
  bool any_planes2_{false};            // some matrix has two planes (no VNNI kernel)
  bool planes2_[kMaxLayers]{};         // layer l has a two-plane matrix (the unfused paths)
  NnKernel kernel_{NnKernel::kPortable};
  BlobHeader hdr_{};
  int rows_{0};  // gates x hidden
  int n_mats_{0};  // matrices placed so far (Mat::id)
  Layer layers_[kMaxLayers]{};

  alignas(64) std::int8_t arena_[kFixedArenaBytes]{};
  alignas(64) std::int32_t mult_x_[kMaxLayers][kRowArray]{};
  alignas(64) std::int32_t mult_h_[kMaxLayers][kRowArray]{};
  alignas(64) std::uint8_t shift_x_[kMaxLayers][kRowArray]{};
  alignas(64) std::uint8_t shift_h_[kMaxLayers][kRowArray]{};
  std::int64_t bias_sum_[kMaxLayers][kMaxGateRows]{};  // bias_x + bias_h
  // A GRU's n rows (gate rows 2 H ..): bias_x and bias_h apart. Only these rows need them, so
  // the other rows keep the sum alone (9 KB less RAM than both arrays for every row).
  std::int32_t bias_nx_[kMaxLayers][kMaxHidden]{};
  std::int32_t bias_nh_[kMaxLayers][kMaxHidden]{};
  float in_offset_[kMaxInput]{};
  float in_scale_[kMaxInput]{};
  std::int16_t head_w_[kMaxOutput][kMaxHidden]{};
  std::int32_t head_b_[kMaxOutput]{};
  float head_scale_[kMaxOutput]{};

  // State and scratch. Rows of h_ and the inputs are zero-padded to the column alignment.
  alignas(64) std::int16_t h_[kMaxLayers][kMaxHiddenPad]{};
  std::int16_t c_[kMaxLayers][kMaxHidden]{};
  alignas(64) std::int16_t x0_[kMaxInputPad]{};   // quantised input
  alignas(64) std::int16_t rh_[kMaxHiddenPad]{};  // GRU (linear_before_reset = 0): r .* h
  alignas(64) std::int64_t tx_[kRowArray]{};
  alignas(64) std::int64_t th_[kRowArray]{};
  std::int32_t gate_[kMaxGateRows]{};  // GRU r, z (Q0.15)
#ifndef CUBECORR_NN_ARM_DSP
  // Host SIMD kernel (lstm_fixed.cpp, matvec_avx512): per matrix row -128 x (sum of its int8
  // weights), the start of the high-byte accumulator; per gate row the rescale's rounding
  // constant 2^(sh-1) and shift as int64 lanes; Q3.12 pre-activations; the sigmoid and tanh
  // tables as int16 T[0..255] then D[k] = T[k+1] - T[k] (VPERMI2W lookups).
  static constexpr int kMats = 3 * kMaxLayers;
  alignas(64) std::int32_t wsum_[kMats][kRowArray]{};
  alignas(64) std::int64_t rnd_x_[kMaxLayers][kRowArray]{};
  alignas(64) std::int64_t rnd_h_[kMaxLayers][kRowArray]{};
  alignas(64) std::int64_t sh64_x_[kMaxLayers][kRowArray]{};
  alignas(64) std::int64_t sh64_h_[kMaxLayers][kRowArray]{};
  alignas(64) std::int16_t pre16_[kRowArray]{};
  alignas(64) mutable std::int32_t acc_[kRowArray]{};  // matvec scratch: exact row sums
  alignas(64) std::int32_t accw_[kRowArray]{};         // the same for W x (pre_simd)
  alignas(64) mutable std::int32_t acc2_[kRowArray]{};  // an int16 matrix's lo-plane sums
  // pre_fused_avx512's 32-bit rescale (every shift of the layer >= 33: simd32_), and the
  // summed biases clamped to +-2^29 (exact there, see lstm_fixed.cpp).
  bool simd32_[kMaxLayers]{};
  bool gru32_[kMaxLayers]{};  // AVX2 GRU n rows in int32 (simd32_ and n-row |bias| <= 2^29)
  bool w16fused_[kMaxLayers]{};  // pre_w16_avx2 applies (int16 W, int8 R, R shifts >= 33)
  alignas(64) std::int32_t wb_[kRowArray]{};  // its clamp(tx + b, +-2^29)
  alignas(64) std::int32_t rnd32_x_[kMaxLayers][kRowArray]{};
  alignas(64) std::int32_t sh32_x_[kMaxLayers][kRowArray]{};
  alignas(64) std::int32_t rnd32_h_[kMaxLayers][kRowArray]{};
  alignas(64) std::int32_t sh32_h_[kMaxLayers][kRowArray]{};
  alignas(64) std::int32_t bias_clamp_[kMaxLayers][kRowArray]{};
  alignas(64) std::int16_t sig_lut_[2 * kTableIntervals]{};
  alignas(64) std::int16_t tanh_lut_[2 * kTableIntervals]{};
  // The AVX2 kernel's tables: (T[k+1] - T[k]) << 16 | T[k] as int32 (VPGATHERDD lookups).
  alignas(64) std::int32_t sig_lut32_[kTableIntervals]{};
  alignas(64) std::int32_t tanh_lut32_[kTableIntervals]{};
#endif
#ifdef CUBECORR_NN_ARM_DSP
  std::int32_t pre_[kRowArray]{};  // LSTM: Q3.12 pre-activations (fused epilogue)
  // Per layer: every multiplier shift >= 33, so each rescaled term fits 30 bits and the LSTM
  // pre-activation can be formed with saturating 32-bit adds (lstm_fixed.cpp, layer_lstm).
  bool fast32_[kMaxLayers]{};
  bool short_x_[kMaxLayers]{};  // fast32_ with some W shift below 33 (rescale_lo32)
  std::int32_t bias_sat_[kMaxLayers][kMaxGateRows]{};  // bias_x + bias_h saturated to int32
#endif
  NnCounters counters_{};
};

}  // namespace cubecorr::nn
