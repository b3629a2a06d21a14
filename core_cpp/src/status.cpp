#include "cubecorr/status.hpp"

namespace cubecorr {

const char* status_message(Status s) {
  switch (s) {
    case Status::kOk: return "ok";
    case Status::kNonFinite: return "input is not finite: every value must be a finite number (no NaN or Inf)";
    case Status::kBadSemiMajorAxis: return "semi-major axis a must be > 0 m (a bound, elliptic orbit)";
    case Status::kBadEccentricity: return "eccentricity e must satisfy 0 <= e < 1";
    case Status::kBadInclination: return "inclination i must satisfy 0 <= i <= pi rad (0 to 180 deg)";
    case Status::kPerigeeBelowSurface: return "perigee radius a(1 - e) must be >= the Earth's radius 6378136.3 m (perigee altitude >= 0)";
    case Status::kEquatorial: return "inclination i must satisfy sin(i) >= 1e-10: the quasi-nonsingular elements are singular for an equatorial orbit (i = 0 or 180 deg)";
    case Status::kKeplerNoConvergence: return "Kepler's equation did not converge: eccentricity e must satisfy 0 <= e < 1";
    case Status::kBadDuration: return "duration must be finite and >= 0 s";
    case Status::kBadTolerance: return "integrator tolerances rtol and atol must be finite and > 0";
    case Status::kStepSizeUnderflow: return "integrator step size fell below its minimum (dynamics too stiff or state degenerate)";
    case Status::kMaxStepsExceeded: return "integrator step budget max_steps exhausted before the end time";
    case Status::kBadRadius: return "position r_eci must have a norm >= half the Earth's radius (3189068 m)";
    case Status::kMeanOscNoConvergence: return "osculating-to-mean iteration did not converge within kMeanOscMaxIter = 20 corrections: eccentricity e must be well below 1 (e < 0.99)";
    case Status::kPlanBadConfig: return "planner configuration: mass_kg, thrust_n and isp_s must be finite and > 0, max_arc_half_angle_rad in (0, pi/2), arc_half_angle_rad in (0, max_arc_half_angle_rad], start_delay_s, end_margin_s, min_arc_gap_s and min_perigee_altitude_m finite and >= 0, energy_degree in 2..6, oblique_arcs only with mode finite";
    case Status::kPlanBadWindow: return "window must be finite and > 0 s (and at most kPlanMaxWindowS = 1e9 s)";
    case Status::kPlanNoTransferInclination: return "no transfer inclination closes the RAAN gap within the window: the required node rate needs |cos i_t| > 1 (window too short for J2 drift)";
    case Status::kPlanPerigeeTooLow: return "transfer orbit perigee below the minimum altitude (min_perigee_altitude_m, default 300 km): the phase gap needs too low a transfer orbit for this window";
    case Status::kPlanWindowTooShort: return "window shorter than the burns: the initial and final burns (arcs at thrust/mass, at their arguments of latitude) do not fit in the window";
    case Status::kPlanTooManyArcs: return "a burn needs more than kPlanMaxArcsPerManeuver = 48 thrust arcs (dv too large for the thrust and window)";
    case Status::kPlanNoConvergence: return "planner Newton iteration on (a_t, i_t) did not converge within kPlanMaxNewtonIter = 20 steps";
    case Status::kBadForceModel: return "force model: mass_kg must be > 0, area_m2, cd, cr >= 0, all finite; a thrust arc needs thrust_n > 0, isp_s > 0, a unit dir_rtn and mass_start_kg > 0";
    case Status::kNnBlobTruncated: return "flight blob truncated: it must hold the 64-byte header, the payload its dimensions imply and the 4-byte CRC-32 (total_size bytes)";
    case Status::kNnBlobBadMagic: return "flight blob magic must be the 4 bytes \"CCNN\" (not a cubecorr network blob)";
    case Status::kNnBlobBadVersion: return "flight blob version must be 1 (this loader reads format version 1 only)";
    case Status::kNnBlobBadCrc: return "flight blob CRC-32 mismatch: the file is corrupted (CRC over all bytes before the trailer must equal the trailer)";
    case Status::kNnBlobBadKind: return "flight blob kind: cell must be 1 (LSTM) or 2 (GRU), weight type 1 (int8, fixed-point engine) or 3 (float32, float engine), only flag bits 0-1 set, reserved bytes zero";
    case Status::kNnBlobBadDims: return "flight blob dimensions: layers must be in 1..3, input_size 1..32, hidden_size 1..128, output_size 1..8, LSTM cell fraction bits 0..15 (0 otherwise)";
    case Status::kNnBlobBadSize: return "flight blob size: total_size must equal the buffer length and 64 + payload(dimensions) + 4 bytes";
    case Status::kNnBlobBadValue: return "flight blob values: scales must be finite and > 0, offsets and float weights finite, multipliers in [0, 2^31), shifts in 16..62 (int16 blobs: 24..62), |head bias| <= 2^30, int16 weights within +-32639";
    case Status::kNnNotLoaded: return "network not loaded: load() a valid flight blob before reset() or step()";
    case Status::kNnBadShape: return "network input must have input_size values and the output buffer output_size values (see the blob header)";
    case Status::kFswBadConfig: return "flight-software configuration: decision_lead_s, max_timing_shift_s, min_replan_window_s, min_replan_interval_s and impulse_pointing_var_rad2 must be finite and >= 0, coast_decision_interval_s finite and > 0; feedback replan_threshold_m > 0, damping_fraction, cap_fraction, cap_abs_mps, deadband_m >= 0; arc_execution_sigma_rad >= 0, gate_reset_count > 0, averaging_interval_s > 0; external_rates (a_dot_mps, i_dot_rad_s, raan_dot_rad_s, u_dot_rad_s) finite; plus the EKF and planner configuration rules";
    case Status::kFswBadArgument: return "flight-software call: output pointers must not be null and a corrector must be given";
    case Status::kFswNotStarted: return "flight-software tick before a successful start() (plan and EKF reset)";
    case Status::kFswBadTime: return "flight-software tick time must be >= the filter's time (ticks in non-decreasing int64 ns)";
    case Status::kFswGapTooLong: return "flight-software tick gap too long: at most kFswMaxPredictChunks = 64 EKF predicts of kEkfMaxSubsteps * h_max_s between two ticks";
    case Status::kPktTruncated: return "packet truncated: a CCSDS space packet needs the 6-octet primary header and the 2-octet CRC-16 (8 octets at least)";
    case Status::kPktBadHeader: return "packet header: version must be 0, the secondary header flag 0, the type TC for packets to the FSW, and the sequence flags unsegmented (3) except for blob segments";
    case Status::kPktBadLength: return "packet length: the data length field + 7 must equal the datagram length, at most kSpMaxPacketSize = 2048 octets";
    case Status::kPktBadCrc: return "packet CRC-16/CCITT mismatch: the packet error control field must equal the CRC over the header and payload (corrupted packet)";
    case Status::kPktUnknownApid: return "unknown APID: the FSW accepts 0x100-0x102 (simulator) and 0x300-0x305 (telecommands), docs/packets.md";
    case Status::kPktBadPayloadLength: return "packet payload length differs from the APID's layout (docs/packets.md)";
    case Status::kPktBufferTooSmall: return "packet encoder: output buffer too small (at most kSpMaxPacketSize = 2048 octets)";
    case Status::kTcBadValue: return "telecommand value out of range: doubles must be finite (NaN never; +inf only for the NIS gate), window_s > 0, t0_ns >= 0, flags 0 or 1, corrector 0..1, mode 0..2, the shutdown key must match";
    case Status::kTcModeRefused: return "telecommand refused in this mode: loads only in SAFE (target after a configuration), STANDBY and MANEUVER need a valid plan, MANEUVER only from STANDBY, ticks not in SAFE";
    case Status::kTcBadSegment: return "blob segment: total_size 1..524288 octets, segments of at most 1024 octets in order (first at offset 0, each at the bytes received so far), the last completing total_size";
    case Status::kPlanBadAngle: return "plan request angles: |u| and |raan| of the initial and target mean elements must be <= kPlanMaxAngleRad = 1e6 rad, and hybrid_phase_hint_rad NaN (none) or within +-kPlanMaxSplitPhase = 80 deg";
    case Status::kCount: break;
  }
  return "unknown status";
}

}  // namespace cubecorr
