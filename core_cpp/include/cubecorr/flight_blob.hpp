// The flight blob: the file that carries a trained LSTM/GRU correction network to the
// spacecraft. Versioned little-endian header, dimensions, per-row scales, int8 (the default),
// int16 (the option) or float32 (reference) weights, CRC-32 over everything. Byte layout in docs/flight-blob.md; the writer is
// ground/flight_blob.py, the loaders are FixedRnn::load (lstm_fixed.hpp) and FloatRnn::load
// (rnn_float.hpp). Everything here is read byte by byte (no casts of the buffer), so the blob
// may sit at any alignment and the loader is independent of the host's byte order.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>

#include "cubecorr/status.hpp"

namespace cubecorr::nn {

// ---- compile-time capacity of the flight build --------------------------------------------------
// The paper's network (Table 1) is 3 layers x 128 units; DESIGN.md's feature vector has 23
// entries and the output 4 (dV_rtn, timing shift). Static storage is sized from these bounds,
// and the loader rejects any blob beyond them (kNnBlobBadDims).
inline constexpr int kMaxLayers = 3;
inline constexpr int kMaxHidden = 128;
inline constexpr int kMaxInput = 32;
inline constexpr int kMaxOutput = 8;
inline constexpr int kMaxGates = 4;  // LSTM 4, GRU 3
inline constexpr int kMaxGateRows = kMaxGates * kMaxHidden;

// ---- format constants ---------------------------------------------------------------------------
inline constexpr std::uint8_t kBlobMagic[4] = {'C', 'C', 'N', 'N'};  // "CubeCorr Neural Net"
inline constexpr std::uint16_t kBlobVersion = 1;
inline constexpr std::size_t kBlobHeaderSize = 64;  // bytes, fixed in version 1
inline constexpr std::size_t kBlobCrcSize = 4;      // trailing CRC-32 (crc32.hpp)

enum class CellType : std::uint8_t { kLstm = 1, kGru = 2 };
// Weight storage of a blob. kInt16 is the int16-weight option: the same sections as kInt8 with
// two-byte weights (docs/flight-blob.md). Loaders before session 6 reject it (kNnBlobBadKind).
enum class WeightType : std::uint8_t { kInt8 = 1, kInt16 = 2, kFloat32 = 3 };

// Hosts run int16 weights as two int8 planes, w = 256 hi + lo (lstm_fixed.hpp), so |w| is held
// to 127 * 256 + 127, where hi stays in int8; an int16 matrix's shifts must be >= kMinShift + 8,
// which bounds its terms by 2^44 as kMinShift bounds an int8 one's by 2^46 (fixed_point.hpp).
inline constexpr std::int32_t kInt16WeightMax = 32639;
inline constexpr int kPlaneShift = 8;

inline constexpr std::uint8_t kFlagHeadRelu = 0x01;           // ReLU after the linear head
inline constexpr std::uint8_t kFlagLinearBeforeReset = 0x02;  // GRU: ONNX linear_before_reset=1
// int8 blobs: layer 0's W stored as int16 (under the dtype-2 rules), every other
// matrix int8. That one matrix (gate rows x input) holds almost all of the int8 rounding error
// of the trained networks (docs/inference.md, "the floor is one matrix"), for 4 % of the weights.
inline constexpr std::uint8_t kFlagInt16InputWeights = 0x04;
inline constexpr std::uint8_t kKnownFlags =
    kFlagHeadRelu | kFlagLinearBeforeReset | kFlagInt16InputWeights;

// The decoded header (field offsets in docs/flight-blob.md).
struct BlobHeader {
  std::uint16_t version{0};
  std::uint32_t total_size{0};  // bytes, header + payload + CRC
  CellType cell{CellType::kLstm};
  WeightType dtype{WeightType::kInt8};
  int layers{0};
  int input_size{0};
  int hidden_size{0};
  int output_size{0};
  bool head_relu{false};
  bool linear_before_reset{false};  // GRU only
  bool int16_input_weights{false};  // int8 blobs: layer 0's W is int16 (kFlagInt16InputWeights)
  std::uint8_t cell_frac[kMaxLayers]{};  // fixed-point LSTM: cell scale 2^-cell_frac per layer

  int gates() const { return cell == CellType::kLstm ? 4 : 3; }
  int layer_input(int l) const { return l == 0 ? input_size : hidden_size; }
  // Bytes per stored fixed-point weight (int8 / int16 blobs).
  std::size_t weight_bytes() const { return dtype == WeightType::kInt16 ? 2 : 1; }
  // Bytes per stored weight of layer l's W (layer 0 of an int16-input-weight blob: 2).
  std::size_t w_bytes(const int l) const {
    return l == 0 && int16_input_weights ? 2 : weight_bytes();
  }
};

// Payload bytes implied by the header's dimensions and dtype (section list in the .md).
std::size_t blob_payload_size(const BlobHeader& h);

// Checks, in this order: length >= header + CRC (kNnBlobTruncated), magic (kNnBlobBadMagic),
// version (kNnBlobBadVersion), header size field and declared total size against n
// (kNnBlobTruncated when shorter, kNnBlobBadSize otherwise), CRC-32 (kNnBlobBadCrc), cell type,
// dtype, flags and reserved bytes (kNnBlobBadKind), dimensions within 1..kMax* and cell
// fractions within 0..15 (kNnBlobBadDims), and the payload size implied by the dimensions
// (kNnBlobBadSize). Values inside the payload are checked by the loaders (kNnBlobBadValue).
// *out is written only on success.
Status parse_blob_header(const std::uint8_t* data, std::size_t n, BlobHeader* out);

// Little-endian cursor over the payload; the caller has already checked the total size, so a
// read past the end is a programming error and returns zeros rather than reading out of bounds.
class BlobReader {
 public:
  BlobReader(const std::uint8_t* data, std::size_t n) : p_(data), left_(n) {}

  std::uint8_t u8() { return take(1) ? p_[-1] : std::uint8_t{0}; }
  std::int8_t i8() { return static_cast<std::int8_t>(u8()); }
  std::int16_t i16() {
    if (!take(2)) return 0;
    const auto u = static_cast<std::uint16_t>(p_[-2] | (p_[-1] << 8));
    std::int16_t v;
    std::memcpy(&v, &u, sizeof v);
    return v;
  }
  std::uint32_t u32() {
    if (!take(4)) return 0;
    const std::uint8_t* b = p_ - 4;
    return static_cast<std::uint32_t>(b[0]) | (static_cast<std::uint32_t>(b[1]) << 8) |
           (static_cast<std::uint32_t>(b[2]) << 16) | (static_cast<std::uint32_t>(b[3]) << 24);
  }
  // Two's complement reinterpretation through memcpy (well defined, no implementation-defined
  // conversion of out-of-range unsigned values).
  std::int32_t i32() {
    const std::uint32_t u = u32();
    std::int32_t v;
    std::memcpy(&v, &u, sizeof v);
    return v;
  }
  float f32() {  // IEEE 754 binary32, little-endian
    const std::uint32_t u = u32();
    float v;
    std::memcpy(&v, &u, sizeof v);
    return v;
  }
  std::size_t left() const { return left_; }

 private:
  bool take(std::size_t k) {
    if (k > left_) return false;
    p_ += k;
    left_ -= k;
    return true;
  }
  const std::uint8_t* p_;
  std::size_t left_;
};

}  // namespace cubecorr::nn
