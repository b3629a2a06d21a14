// The float32 reference forward pass of the correction network: the same LSTM/GRU + linear head
// as lstm_fixed.hpp, in IEEE single precision on Eigen, from a float32 flight blob
// (dtype = 3). It is the onboard fallback ("lstm-float" would fly this, not ONNX Runtime) and the
// yardstick of the fixed-point path; tests hold it to ONNX Runtime within 1e-5.
//
// Internal gate order as lstm_fixed.hpp: LSTM i, f, g, o; GRU r, z, n (converted from ONNX's
// i, o, f, c and z, r, h by the blob writer). Equations (ONNX operator spec, default
// activations, no peepholes, forward direction):
//   LSTM: i, f, o = sigma(W x + bx + R h + bh), g = tanh(...), c' = f c + i g, h' = o tanh(c')
//   GRU:  r, z = sigma(W x + bx + R h + bh)
//         n = tanh(W_n x + bx_n + r .* (R_n h + bh_n))      linear_before_reset = 1 (PyTorch)
//         n = tanh(W_n x + bx_n + R_n (r .* h) + bh_n)      linear_before_reset = 0 (ONNX default)
//         h' = (1 - z) .* n + z .* h
//   head: y = Wo h + bo, then ReLU when the blob's head_relu flag is set.
//
// Flight discipline as lstm_fixed.hpp: storage inside the object (~1.4 MB at the kMax*
// capacities), Eigen maps over it (no Eigen temporaries on the heap), no exceptions, bounded loops.
#pragma once

#include <cstddef>
#include <cstdint>

#include "cubecorr/flight_blob.hpp"
#include "cubecorr/status.hpp"

namespace cubecorr::nn {

inline constexpr std::size_t kFloatArenaFloats =
    static_cast<std::size_t>(kMaxGateRows) *
    (kMaxInput + (kMaxLayers - 1) * kMaxHidden + kMaxLayers * kMaxHidden);

class FloatRnn {
 public:
  FloatRnn() = default;

  // Validates a float32 blob (parse_blob_header, finite values) and copies it in. On failure the
  // object is left unloaded; on success the state is reset.
  Status load(const std::uint8_t* blob, std::size_t n);
  bool loaded() const { return loaded_; }
  const BlobHeader& header() const { return hdr_; }

  // h = c = 0 in every layer (ONNX's default initial state), as right after load().
  Status reset();
  // One step: x (nx = input_size) -> y (ny = output_size). Non-finite x: kNonFinite, state kept.
  Status step(const double* x, std::size_t nx, double* y, std::size_t ny);
  // A sequence, row-major (steps x nx) -> (steps x ny), built on step().
  Status run(const double* xs, std::size_t steps, std::size_t nx, double* ys, std::size_t ny);

  float h(int layer, int k) const { return h_[layer][k]; }
  float c(int layer, int k) const { return c_[layer][k]; }

 private:
  struct Layer {
    int n_in{0};
    std::size_t w_off{0};  // W: rows x n_in, row-major
    std::size_t r_off{0};  // R: rows x hidden, row-major
  };
  void layer_lstm(int l, const float* x);
  void layer_gru(int l, const float* x);

  bool loaded_{false};
  BlobHeader hdr_{};
  int rows_{0};
  Layer layers_[kMaxLayers]{};
  alignas(64) float arena_[kFloatArenaFloats]{};
  float bias_x_[kMaxLayers][kMaxGateRows]{};
  float bias_h_[kMaxLayers][kMaxGateRows]{};
  alignas(64) float head_w_[kMaxOutput * kMaxHidden]{};
  float head_b_[kMaxOutput]{};

  alignas(64) float h_[kMaxLayers][kMaxHidden]{};
  float c_[kMaxLayers][kMaxHidden]{};
  alignas(64) float x0_[kMaxInput]{};
  alignas(64) float rh_[kMaxHidden]{};
  alignas(64) float tx_[kMaxGateRows]{};
  alignas(64) float th_[kMaxGateRows]{};
};

}  // namespace cubecorr::nn
