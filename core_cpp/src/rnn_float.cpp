// Float32 LSTM/GRU reference forward pass (rnn_float.hpp).
#include "cubecorr/rnn_float.hpp"
#include "cubecorr/rnn_sequence.hpp"

#include <Eigen/Core>
#include <cmath>
#include <cstring>

namespace cubecorr::nn {

namespace {

using MatMap = Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic,
                                              Eigen::RowMajor>, Eigen::Unaligned>;
using VecMap = Eigen::Map<Eigen::VectorXf, Eigen::Unaligned>;
using CVecMap = Eigen::Map<const Eigen::VectorXf, Eigen::Unaligned>;

inline float sigmoid(const float v) { return 1.0f / (1.0f + std::exp(-v)); }

// out = W x for a rows x cols row-major W (Eigen's GEMV kernel, vectorised; no allocation:
// all operands are maps over contiguous storage and the product is written with noalias()).
void gemv(const float* w, const int rows, const int cols, const float* x, float* out) {
  VecMap(out, rows).noalias() = MatMap(w, rows, cols) * CVecMap(x, cols);
}

}  // namespace

Status FloatRnn::load(const std::uint8_t* blob, const std::size_t n) {
  loaded_ = false;
  BlobHeader h;
  const Status s = parse_blob_header(blob, n, &h);
  if (!ok(s)) return s;
  if (h.dtype != WeightType::kFloat32) return Status::kNnBlobBadKind;  // int8 blobs: FixedRnn
  hdr_ = h;
  const int hid = h.hidden_size;
  rows_ = h.gates() * hid;
  BlobReader rd(blob + kBlobHeaderSize, n - kBlobHeaderSize - kBlobCrcSize);
  bool good = true;
  std::size_t off = 0;
  for (int l = 0; l < h.layers; ++l) {
    Layer& L = layers_[l];
    L.n_in = h.layer_input(l);
    L.w_off = off;
    off += static_cast<std::size_t>(rows_) * static_cast<std::size_t>(L.n_in);
    L.r_off = off;
    off += static_cast<std::size_t>(rows_) * static_cast<std::size_t>(hid);
    for (std::size_t k = L.w_off; k < off; ++k) {
      arena_[k] = rd.f32();
      good = good && std::isfinite(arena_[k]);
    }
    for (int r = 0; r < rows_; ++r) {
      bias_x_[l][r] = rd.f32();
      good = good && std::isfinite(bias_x_[l][r]);
    }
    for (int r = 0; r < rows_; ++r) {
      bias_h_[l][r] = rd.f32();
      good = good && std::isfinite(bias_h_[l][r]);
    }
  }
  for (int k = 0; k < h.output_size * hid; ++k) {
    head_w_[k] = rd.f32();
    good = good && std::isfinite(head_w_[k]);
  }
  for (int o = 0; o < h.output_size; ++o) {
    head_b_[o] = rd.f32();
    good = good && std::isfinite(head_b_[o]);
  }
  if (!good) return Status::kNnBlobBadValue;
  loaded_ = true;
  return reset();
}

Status FloatRnn::reset() {
  if (!loaded_) return Status::kNnNotLoaded;
  std::memset(h_, 0, sizeof h_);
  std::memset(c_, 0, sizeof c_);
  return Status::kOk;
}

void FloatRnn::layer_lstm(const int l, const float* x) {
  const Layer& L = layers_[l];
  const int hid = hdr_.hidden_size;
  gemv(arena_ + L.w_off, rows_, L.n_in, x, tx_);
  gemv(arena_ + L.r_off, rows_, hid, h_[l], th_);
  for (int r = 0; r < rows_; ++r) tx_[r] = (tx_[r] + bias_x_[l][r]) + (th_[r] + bias_h_[l][r]);
  for (int k = 0; k < hid; ++k) {
    const float i = sigmoid(tx_[k]);
    const float f = sigmoid(tx_[hid + k]);
    const float g = std::tanh(tx_[2 * hid + k]);
    const float o = sigmoid(tx_[3 * hid + k]);
    c_[l][k] = f * c_[l][k] + i * g;
    h_[l][k] = o * std::tanh(c_[l][k]);
  }
}

void FloatRnn::layer_gru(const int l, const float* x) {
  const Layer& L = layers_[l];
  const int hid = hdr_.hidden_size;
  const bool lbr = hdr_.linear_before_reset;
  const float* r_mat = arena_ + L.r_off;
  const int n0 = 2 * hid;
  gemv(arena_ + L.w_off, rows_, L.n_in, x, tx_);
  gemv(r_mat, lbr ? rows_ : n0, hid, h_[l], th_);
  for (int r = 0; r < n0; ++r) {
    tx_[r] = sigmoid((tx_[r] + bias_x_[l][r]) + (th_[r] + bias_h_[l][r]));  // r, z
  }
  const float* rg = tx_;
  const float* zg = tx_ + hid;
  if (!lbr) {
    for (int k = 0; k < hid; ++k) rh_[k] = rg[k] * h_[l][k];
    gemv(r_mat + static_cast<std::size_t>(n0) * static_cast<std::size_t>(hid), hid, hid, rh_,
         th_ + n0);
  }
  for (int k = 0; k < hid; ++k) {
    const int r = n0 + k;
    const float pre = lbr ? (tx_[r] + bias_x_[l][r]) + rg[k] * (th_[r] + bias_h_[l][r])
                          : (tx_[r] + bias_x_[l][r]) + (th_[r] + bias_h_[l][r]);
    const float nk = std::tanh(pre);
    h_[l][k] = (1.0f - zg[k]) * nk + zg[k] * h_[l][k];
  }
}

Status FloatRnn::step(const double* x, const std::size_t nx, double* y, const std::size_t ny) {
  if (!loaded_) return Status::kNnNotLoaded;
  if (x == nullptr || y == nullptr || nx != static_cast<std::size_t>(hdr_.input_size) ||
      ny != static_cast<std::size_t>(hdr_.output_size)) {
    return Status::kNnBadShape;
  }
  for (std::size_t j = 0; j < nx; ++j) {
    if (!std::isfinite(x[j])) return Status::kNonFinite;
  }
  for (std::size_t j = 0; j < nx; ++j) x0_[j] = static_cast<float>(x[j]);
  const float* in = x0_;
  for (int l = 0; l < hdr_.layers; ++l) {
    if (hdr_.cell == CellType::kLstm) {
      layer_lstm(l, in);
    } else {
      layer_gru(l, in);
    }
    in = h_[l];
  }
  float out[kMaxOutput];
  gemv(head_w_, hdr_.output_size, hdr_.hidden_size, in, out);
  for (std::size_t o = 0; o < ny; ++o) {
    float v = out[o] + head_b_[o];
    if (hdr_.head_relu && v < 0.0f) v = 0.0f;
    y[o] = static_cast<double>(v);
  }
  return Status::kOk;
}

Status FloatRnn::run(const double* xs, const std::size_t steps, const std::size_t nx, double* ys,
                     const std::size_t ny) {
  return run_sequence(*this, xs, steps, nx, ys, ny);
}

}  // namespace cubecorr::nn
