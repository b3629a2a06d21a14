// Status codes returned by the flight core. The flight path never throws: every function that
// can meet bad input returns a Status, and the caller counts it in telemetry (F Prime style).
#pragma once

#include <cstdint>

namespace cubecorr {

enum class Status : std::uint8_t {
  kOk = 0,
  kNonFinite,            // an input is NaN or Inf
  kBadSemiMajorAxis,     // a <= 0 (or hyperbolic energy)
  kBadEccentricity,      // e outside [0, 1)
  kBadInclination,       // i outside [0, pi]
  kPerigeeBelowSurface,  // a (1 - e) < R_earth
  kEquatorial,           // sin i too small for the quasi-nonsingular GVE (1/sin i)
  kKeplerNoConvergence,  // Kepler solver did not reach tolerance in its fixed iteration budget
  kBadDuration,          // negative or non-finite propagation interval
  kBadTolerance,         // integrator tolerances not strictly positive
  kStepSizeUnderflow,    // integrator step fell below its minimum
  kMaxStepsExceeded,     // integrator step budget exhausted
  kBadRadius,            // position vector of zero length or inside the Earth
  kMeanOscNoConvergence, // osculating -> mean fixed point exceeded its iteration budget
  kBadForceModel,        // truth force model parameters out of range
  // Planner (planner.hpp)
  kPlanBadConfig,              // mass, thrust, Isp, arc angle, margins, energy degree or oblique arcs invalid
  kPlanBadWindow,              // window tau not finite or not > 0
  kPlanNoTransferInclination,  // |cos i_t| > 1: no inclination gives the needed RAAN rate
  kPlanPerigeeTooLow,          // every transfer candidate has its perigee below the minimum
  kPlanWindowTooShort,         // the burns do not fit in the window
  kPlanTooManyArcs,            // a burn needs more than kPlanMaxArcsPerManeuver arcs
  kPlanNoConvergence,          // Newton on (a_t, i_t) exhausted its iteration budget
  // Inference core (flight_blob.hpp, lstm_fixed.hpp, rnn_float.hpp)
  kNnBlobTruncated,   // blob shorter than its header + CRC or than its declared total size
  kNnBlobBadMagic,    // first 4 bytes are not "CCNN"
  kNnBlobBadVersion,  // format version is not the one this loader reads
  kNnBlobBadCrc,      // CRC-32 over the blob does not match its trailer
  kNnBlobBadKind,     // unknown cell type, weight type, flag bits or non-zero reserved bytes
  kNnBlobBadDims,     // layers/input/hidden/output outside 1..kMax*, cell fraction outside 0..15
  kNnBlobBadSize,     // declared size differs from the buffer or from the dimensions' payload
  kNnBlobBadValue,    // non-finite or non-positive scale, shift outside 16..62, bias out of range
  kNnNotLoaded,       // reset()/step() before a successful load()
  kNnBadShape,        // input or output length differs from the loaded network's dimensions
  // Flight-software tick and correctors (fsw_tick.hpp, corrector.hpp)
  kFswBadConfig,      // tick or corrector configuration field non-finite or out of range
  kFswBadArgument,    // null output pointer or no corrector
  kFswNotStarted,     // tick() before a successful start()
  kFswBadTime,        // tick time earlier than the filter's time
  kFswGapTooLong,     // more than kFswMaxPredictChunks EKF chunks between two ticks
  // HIL link and telecommands (space_packet.hpp, hil_packets.hpp, fsw_node.hpp)
  kPktTruncated,         // datagram shorter than the 6-octet header + 2-octet CRC
  kPktBadHeader,         // version != 0, secondary header flag set, wrong type or sequence flags
  kPktBadLength,         // data length field + 7 != datagram length, or above kSpMaxPacketSize
  kPktBadCrc,            // CRC-16/CCITT packet error control mismatch
  kPktUnknownApid,       // APID not in the HIL packet set
  kPktBadPayloadLength,  // payload length differs from the APID's layout
  kPktBufferTooSmall,    // encoder output buffer too small (programming error)
  kTcBadValue,           // telecommand field non-finite or out of range
  kTcModeRefused,        // not allowed in the current mode, or before the needed load
  kTcBadSegment,         // blob segment out of order, too large or inconsistent
  kPlanBadAngle,         // plan request |u| or |raan| above kPlanMaxAngleRad, or bad phase hint
  kCount
};

// A static, human-readable message naming the field and its allowed range.
const char* status_message(Status s);

inline constexpr bool ok(Status s) { return s == Status::kOk; }

}  // namespace cubecorr
