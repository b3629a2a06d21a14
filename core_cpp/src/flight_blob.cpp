// Flight blob header parsing and validation (flight_blob.hpp, docs/flight-blob.md).
#include "cubecorr/flight_blob.hpp"

#include <limits>

#include "cubecorr/crc32.hpp"
#include "cubecorr/fixed_point.hpp"

namespace cubecorr::nn {

static_assert(std::numeric_limits<float>::is_iec559, "the blob stores IEEE 754 binary32");

namespace {

// Header field offsets [bytes] (docs/flight-blob.md, "Header").
constexpr std::size_t kOffVersion = 4;
constexpr std::size_t kOffHeaderSize = 6;
constexpr std::size_t kOffTotalSize = 8;
constexpr std::size_t kOffCell = 12;
constexpr std::size_t kOffDtype = 13;
constexpr std::size_t kOffLayers = 14;
constexpr std::size_t kOffFlags = 15;
constexpr std::size_t kOffInput = 16;
constexpr std::size_t kOffHidden = 18;
constexpr std::size_t kOffOutput = 20;
constexpr std::size_t kOffReserved0 = 22;  // u16, must be 0
constexpr std::size_t kOffCellFrac = 24;   // u8[4]: layers 0..2, slot 3 must be 0
constexpr std::size_t kCellFracSlots = 4;
constexpr std::size_t kOffReserved = 28;   // u8[36] up to the 64-byte header end, must be 0

std::uint16_t le16(const std::uint8_t* p) {
  return static_cast<std::uint16_t>(p[0] | (p[1] << 8));
}
std::uint32_t le32(const std::uint8_t* p) {
  return static_cast<std::uint32_t>(p[0]) | (static_cast<std::uint32_t>(p[1]) << 8) |
         (static_cast<std::uint32_t>(p[2]) << 16) | (static_cast<std::uint32_t>(p[3]) << 24);
}

}  // namespace

std::size_t blob_payload_size(const BlobHeader& h) {
  const std::size_t hid = static_cast<std::size_t>(h.hidden_size);
  const std::size_t out = static_cast<std::size_t>(h.output_size);
  const std::size_t in0 = static_cast<std::size_t>(h.input_size);
  const std::size_t rows = static_cast<std::size_t>(h.gates()) * hid;
  std::size_t n = 0;
  if (h.dtype == WeightType::kFloat32) {
    for (int l = 0; l < h.layers; ++l) {
      const std::size_t nin = static_cast<std::size_t>(h.layer_input(l));
      n += 4 * (rows * nin + rows * hid + 2 * rows);  // W, R, bias_x, bias_h (float32)
    }
    n += 4 * (out * hid + out);  // head W, bias (float32)
    return n;
  }
  const std::size_t wb = h.weight_bytes();
  n += 2 * 4 * in0;  // input offset, scale (float32)
  for (int l = 0; l < h.layers; ++l) {
    const std::size_t nin = static_cast<std::size_t>(h.layer_input(l));
    n += h.w_bytes(l) * rows * nin + wb * rows * hid;  // W, R (int8 / int16)
    n += 2 * (4 + 1) * rows;       // mult_x (i32), shift_x (u8), mult_h, shift_h
    n += 2 * 4 * rows;             // bias_x, bias_h (i32)
  }
  n += wb * out * hid + 4 * out + 4 * out;  // head W (int8 / int16), bias (i32), scale (f32)
  return n;
}

Status parse_blob_header(const std::uint8_t* data, const std::size_t n, BlobHeader* out) {
  if (data == nullptr || n < kBlobHeaderSize + kBlobCrcSize) return Status::kNnBlobTruncated;
  for (std::size_t k = 0; k < 4; ++k) {
    if (data[k] != kBlobMagic[k]) return Status::kNnBlobBadMagic;
  }
  BlobHeader h;
  h.version = le16(data + kOffVersion);
  if (h.version != kBlobVersion) return Status::kNnBlobBadVersion;
  if (le16(data + kOffHeaderSize) != kBlobHeaderSize) return Status::kNnBlobBadSize;
  h.total_size = le32(data + kOffTotalSize);
  if (n < h.total_size) return Status::kNnBlobTruncated;
  if (n != h.total_size) return Status::kNnBlobBadSize;
  const std::size_t body = n - kBlobCrcSize;
  if (crc32(data, body) != le32(data + body)) return Status::kNnBlobBadCrc;

  const std::uint8_t cell = data[kOffCell];
  const std::uint8_t dtype = data[kOffDtype];
  const std::uint8_t flags = data[kOffFlags];
  if (cell != static_cast<std::uint8_t>(CellType::kLstm) &&
      cell != static_cast<std::uint8_t>(CellType::kGru)) {
    return Status::kNnBlobBadKind;
  }
  if (dtype != static_cast<std::uint8_t>(WeightType::kInt8) &&
      dtype != static_cast<std::uint8_t>(WeightType::kInt16) &&
      dtype != static_cast<std::uint8_t>(WeightType::kFloat32)) {
    return Status::kNnBlobBadKind;
  }
  if ((flags & ~kKnownFlags) != 0 || le16(data + kOffReserved0) != 0) {
    return Status::kNnBlobBadKind;
  }
  for (std::size_t k = kOffReserved; k < kBlobHeaderSize; ++k) {
    if (data[k] != 0) return Status::kNnBlobBadKind;
  }
  h.cell = static_cast<CellType>(cell);
  h.dtype = static_cast<WeightType>(dtype);
  h.head_relu = (flags & kFlagHeadRelu) != 0;
  h.linear_before_reset = (flags & kFlagLinearBeforeReset) != 0;
  if (h.linear_before_reset && h.cell != CellType::kGru) return Status::kNnBlobBadKind;
  h.int16_input_weights = (flags & kFlagInt16InputWeights) != 0;
  if (h.int16_input_weights && h.dtype != WeightType::kInt8) return Status::kNnBlobBadKind;

  h.layers = data[kOffLayers];
  h.input_size = le16(data + kOffInput);
  h.hidden_size = le16(data + kOffHidden);
  h.output_size = le16(data + kOffOutput);
  if (h.layers < 1 || h.layers > kMaxLayers || h.input_size < 1 || h.input_size > kMaxInput ||
      h.hidden_size < 1 || h.hidden_size > kMaxHidden || h.output_size < 1 ||
      h.output_size > kMaxOutput) {
    return Status::kNnBlobBadDims;
  }
  // Cell fractions exist only for a fixed-point LSTM's layers; every other slot must be 0.
  const bool has_cell = h.cell == CellType::kLstm && h.dtype != WeightType::kFloat32;
  for (std::size_t k = 0; k < kCellFracSlots; ++k) {
    const std::uint8_t f = data[kOffCellFrac + k];
    const bool used = has_cell && static_cast<int>(k) < h.layers;
    if ((used && f > kMaxCellFrac) || (!used && f != 0)) return Status::kNnBlobBadDims;
    if (used && k < static_cast<std::size_t>(kMaxLayers)) h.cell_frac[k] = f;
  }
  if (kBlobHeaderSize + blob_payload_size(h) + kBlobCrcSize != n) return Status::kNnBlobBadSize;
  *out = h;
  return Status::kOk;
}

}  // namespace cubecorr::nn
