// The HIL packet set (docs/packets.md): APIDs, payload layouts and their codecs. Every packet is
// a CCSDS Space Packet (space_packet.hpp) whose payload is a fixed list of big-endian fields
// (byte_codec.hpp). Each layout is written once, as a visit(v, payload) template with the field
// names of docs/packets.md and tests/data/ccsds_vectors.json; the same list encodes, decodes
// and (in the tests) fills a payload from the shared JSON vectors by name. The Python mirror is
// ground/hil/packets.py.
//
//   sim -> FSW (TC):  0x100 time sync, 0x101 GNSS measurement, 0x102 thruster status
//   FSW -> sim (TM):  0x200 thrust command (answers every time sync and GNSS packet: the
//                     lockstep reply), 0x201 housekeeping (answers every other packet)
//   ground -> FSW (TC): 0x300 load configuration, 0x301 load target (plan request and the EKF's
//                     initial state), 0x302 change mode, 0x303 model blob segment, 0x304 request
//                     telemetry, 0x305 shutdown
#pragma once

#include <cstddef>
#include <cstdint>

#include "cubecorr/byte_codec.hpp"
#include "cubecorr/space_packet.hpp"
#include "cubecorr/status.hpp"

namespace cubecorr {

namespace apid {
inline constexpr std::uint16_t kTimeSync = 0x100;
inline constexpr std::uint16_t kGnss = 0x101;
inline constexpr std::uint16_t kThrusterStatus = 0x102;
inline constexpr std::uint16_t kThrustCommand = 0x200;
inline constexpr std::uint16_t kHousekeeping = 0x201;
inline constexpr std::uint16_t kTcLoadConfig = 0x300;
inline constexpr std::uint16_t kTcLoadTarget = 0x301;
inline constexpr std::uint16_t kTcSetMode = 0x302;
inline constexpr std::uint16_t kTcBlobSegment = 0x303;
inline constexpr std::uint16_t kTcRequestTelemetry = 0x304;
inline constexpr std::uint16_t kTcShutdown = 0x305;
}  // namespace apid

// Shutdown needs this key in its payload: a critical command must not be one bit flip (or one
// fuzzed byte) away from any other packet.
inline constexpr std::uint32_t kShutdownKey = 0x5AFE0FFU;
// Largest blob data per segment [octets].
inline constexpr std::size_t kBlobSegmentMax = 1024;

struct TimeSyncPayload {
  std::int64_t t_ns{0};  // simulated time [ns since the scenario epoch]
};
template <class V, class P>
void visit(V& v, P& p, TimeSyncPayload*) {
  v.i64("t_ns", p.t_ns);
}

struct GnssPayload {
  std::int64_t t_ns{0};
  double r_eci_m[3]{0.0, 0.0, 0.0};
  double v_eci_mps[3]{0.0, 0.0, 0.0};
};
template <class V, class P>
void visit(V& v, P& p, GnssPayload*) {
  v.i64("t_ns", p.t_ns);
  v.f64("r_eci_x_m", p.r_eci_m[0]);
  v.f64("r_eci_y_m", p.r_eci_m[1]);
  v.f64("r_eci_z_m", p.r_eci_m[2]);
  v.f64("v_eci_x_mps", p.v_eci_mps[0]);
  v.f64("v_eci_y_mps", p.v_eci_mps[1]);
  v.f64("v_eci_z_mps", p.v_eci_mps[2]);
}

struct ThrusterStatusPayload {
  std::int32_t arc_index{-1};   // the commanded arc this reports on
  std::int64_t t_start_ns{0};   // its commanded start
  std::uint8_t fired{0};        // 1: fired as commanded, 0: failed to fire
  double duration_s{0.0};       // achieved burn duration [s] (0 when it failed)
};
template <class V, class P>
void visit(V& v, P& p, ThrusterStatusPayload*) {
  v.i32("arc_index", p.arc_index);
  v.i64("t_start_ns", p.t_start_ns);
  v.u8("fired", p.fired);
  v.f64("duration_s", p.duration_s);
}

struct ThrustCommandPayload {
  std::uint16_t echo_apid{0};       // the packet this answers
  std::uint16_t echo_seq{0};
  std::uint8_t status{0};           // Status of the tick (0 = ok)
  std::int64_t t_ns{0};             // the tick's time
  std::int64_t next_event_ns{0};    // FlightSoftware::next_event_ns after the tick
  std::uint8_t fire{0};
  std::uint8_t impulsive{0};
  std::int32_t arc_index{-1};
  std::int32_t maneuver{-1};
  std::int64_t t_start_ns{0};
  double duration_s{0.0};
  double thrust_n{0.0};
  double dir_rtn[3]{0.0, 0.0, 0.0};
  double dv_rtn_mps[3]{0.0, 0.0, 0.0};
  double dv_correction_rtn_mps[3]{0.0, 0.0, 0.0};
};
template <class V, class P>
void visit(V& v, P& p, ThrustCommandPayload*) {
  v.u16("echo_apid", p.echo_apid);
  v.u16("echo_seq", p.echo_seq);
  v.u8("status", p.status);
  v.i64("t_ns", p.t_ns);
  v.i64("next_event_ns", p.next_event_ns);
  v.u8("fire", p.fire);
  v.u8("impulsive", p.impulsive);
  v.i32("arc_index", p.arc_index);
  v.i32("maneuver", p.maneuver);
  v.i64("t_start_ns", p.t_start_ns);
  v.f64("duration_s", p.duration_s);
  v.f64("thrust_n", p.thrust_n);
  v.f64("dir_r", p.dir_rtn[0]);
  v.f64("dir_t", p.dir_rtn[1]);
  v.f64("dir_n", p.dir_rtn[2]);
  v.f64("dv_r_mps", p.dv_rtn_mps[0]);
  v.f64("dv_t_mps", p.dv_rtn_mps[1]);
  v.f64("dv_n_mps", p.dv_rtn_mps[2]);
  v.f64("dv_corr_r_mps", p.dv_correction_rtn_mps[0]);
  v.f64("dv_corr_t_mps", p.dv_correction_rtn_mps[1]);
  v.f64("dv_corr_n_mps", p.dv_correction_rtn_mps[2]);
}

inline constexpr int kHkStateDim = 9;  // the EKF state (ekf.hpp)

struct HousekeepingPayload {
  std::uint16_t echo_apid{0};
  std::uint16_t echo_seq{0};
  std::uint8_t status{0};            // Status of the packet answered (0 = accepted)
  std::uint8_t mode{0};              // FswMode (mode_manager.hpp)
  std::uint8_t configured{0};
  std::uint8_t plan_valid{0};        // FlightSoftware started with a valid plan and target
  std::uint8_t blob_loaded{0};
  std::uint8_t blob_status{0};       // Status of the last blob validation
  std::uint32_t blob_size{0};
  std::uint32_t blob_crc32{0};
  std::int64_t ekf_time_ns{0};
  double ekf_state[kHkStateDim]{};   // r [m], v [m/s], bias (2) [rad], drag scale [-]
  double ekf_sigma[kHkStateDim]{};   // sqrt of the covariance's diagonal, same units
  std::int64_t next_event_ns{0};
  std::int64_t window_end_ns{0};
  std::int32_t next_arc{0};
  std::int32_t plan_arcs{0};
  double initial_plan_dv_mps{0.0};
  double mass_kg{0.0};
  // FswCounters (fsw_tick.hpp)
  std::uint32_t ticks{0}, ticks_rejected{0}, fixes_offered{0}, fixes_accepted{0},
      fixes_rejected{0}, decisions{0}, coast_decisions{0}, corrector_failures{0},
      estimate_failures{0}, commands{0}, replans{0}, replan_failures{0}, ekf_reseeds{0};
  double dv_commanded_mps{0.0}, dv_corrections_mps{0.0}, last_predicted_miss_m{0.0};
  std::uint32_t trim_decisions{0}, trims{0};
  double dv_trims_mps{0.0};
  std::uint32_t burns_clipped{0}, burns_refused{0}, ekf_reset_failures{0};
  std::uint32_t catchup_slices{0}, fixes_dropped{0};
  // HilCounters (fsw_node.hpp)
  std::uint32_t rx_datagrams{0}, rx_accepted{0}, rx_malformed{0}, rx_crc_errors{0},
      rx_unknown_apid{0}, rx_bad_payload{0}, seq_duplicates{0}, seq_out_of_order{0},
      seq_gaps{0}, retransmits_answered{0}, tc_accepted{0}, tc_rejected{0},
      ticks_refused_mode{0}, commands_inhibited{0}, thruster_reports{0}, thruster_failures{0},
      blob_segments{0}, mode_transitions{0}, mode_refusals{0};
  std::uint16_t last_reject_apid{0};
  std::uint8_t last_reject_status{0};
};
template <class V, class P>
void visit(V& v, P& p, HousekeepingPayload*) {
  v.u16("echo_apid", p.echo_apid);
  v.u16("echo_seq", p.echo_seq);
  v.u8("status", p.status);
  v.u8("mode", p.mode);
  v.u8("configured", p.configured);
  v.u8("plan_valid", p.plan_valid);
  v.u8("blob_loaded", p.blob_loaded);
  v.u8("blob_status", p.blob_status);
  v.u32("blob_size", p.blob_size);
  v.u32("blob_crc32", p.blob_crc32);
  v.i64("ekf_time_ns", p.ekf_time_ns);
  static constexpr const char* kX[kHkStateDim] = {"x_rx_m", "x_ry_m", "x_rz_m",
                                                  "x_vx_mps", "x_vy_mps", "x_vz_mps",
                                                  "x_bias1_rad", "x_bias2_rad", "x_drag"};
  static constexpr const char* kS[kHkStateDim] = {"sig_rx_m", "sig_ry_m", "sig_rz_m",
                                                  "sig_vx_mps", "sig_vy_mps", "sig_vz_mps",
                                                  "sig_bias1_rad", "sig_bias2_rad", "sig_drag"};
  for (int k = 0; k < kHkStateDim; ++k) v.f64(kX[k], p.ekf_state[k]);
  for (int k = 0; k < kHkStateDim; ++k) v.f64(kS[k], p.ekf_sigma[k]);
  v.i64("next_event_ns", p.next_event_ns);
  v.i64("window_end_ns", p.window_end_ns);
  v.i32("next_arc", p.next_arc);
  v.i32("plan_arcs", p.plan_arcs);
  v.f64("initial_plan_dv_mps", p.initial_plan_dv_mps);
  v.f64("mass_kg", p.mass_kg);
  v.u32("ticks", p.ticks);
  v.u32("ticks_rejected", p.ticks_rejected);
  v.u32("fixes_offered", p.fixes_offered);
  v.u32("fixes_accepted", p.fixes_accepted);
  v.u32("fixes_rejected", p.fixes_rejected);
  v.u32("decisions", p.decisions);
  v.u32("coast_decisions", p.coast_decisions);
  v.u32("corrector_failures", p.corrector_failures);
  v.u32("estimate_failures", p.estimate_failures);
  v.u32("commands", p.commands);
  v.u32("replans", p.replans);
  v.u32("replan_failures", p.replan_failures);
  v.u32("ekf_reseeds", p.ekf_reseeds);
  v.f64("dv_commanded_mps", p.dv_commanded_mps);
  v.f64("dv_corrections_mps", p.dv_corrections_mps);
  v.f64("last_predicted_miss_m", p.last_predicted_miss_m);
  v.u32("trim_decisions", p.trim_decisions);
  v.u32("trims", p.trims);
  v.f64("dv_trims_mps", p.dv_trims_mps);
  v.u32("burns_clipped", p.burns_clipped);
  v.u32("burns_refused", p.burns_refused);
  v.u32("ekf_reset_failures", p.ekf_reset_failures);
  v.u32("catchup_slices", p.catchup_slices);
  v.u32("fixes_dropped", p.fixes_dropped);
  v.u32("rx_datagrams", p.rx_datagrams);
  v.u32("rx_accepted", p.rx_accepted);
  v.u32("rx_malformed", p.rx_malformed);
  v.u32("rx_crc_errors", p.rx_crc_errors);
  v.u32("rx_unknown_apid", p.rx_unknown_apid);
  v.u32("rx_bad_payload", p.rx_bad_payload);
  v.u32("seq_duplicates", p.seq_duplicates);
  v.u32("seq_out_of_order", p.seq_out_of_order);
  v.u32("seq_gaps", p.seq_gaps);
  v.u32("retransmits_answered", p.retransmits_answered);
  v.u32("tc_accepted", p.tc_accepted);
  v.u32("tc_rejected", p.tc_rejected);
  v.u32("ticks_refused_mode", p.ticks_refused_mode);
  v.u32("commands_inhibited", p.commands_inhibited);
  v.u32("thruster_reports", p.thruster_reports);
  v.u32("thruster_failures", p.thruster_failures);
  v.u32("blob_segments", p.blob_segments);
  v.u32("mode_transitions", p.mode_transitions);
  v.u32("mode_refusals", p.mode_refusals);
  v.u16("last_reject_apid", p.last_reject_apid);
  v.u8("last_reject_status", p.last_reject_status);
}

// Load configuration: FswConfig (fsw_tick.hpp) with its EkfConfig and PlannerConfig, and the
// corrector. Accepted in SAFE only.
struct LoadConfigPayload {
  // 0 open-loop, 1 feedback, 2 the learned network of the uploaded flight blob (nn_corrector.hpp)
  std::uint8_t corrector{0};
  double fb_replan_threshold_m{0.0}, fb_damping_fraction{0.0}, fb_cap_fraction{0.0},
      fb_cap_abs_mps{0.0}, fb_deadband_m{0.0};
  double ekf_mu{0.0}, ekf_j2{0.0}, ekf_r_ref{0.0}, ekf_omega_earth{0.0}, ekf_ballistic_m2kg{0.0},
      ekf_h_max_s{0.0}, ekf_q_accel_m2s3{0.0}, ekf_q_bias_rad2s{0.0}, ekf_q_drag_1s{0.0},
      ekf_sigma_pos_m{0.0}, ekf_sigma_vel_mps{0.0}, ekf_gate_nis{0.0};
  double pl_mass_kg{0.0}, pl_thrust_n{0.0}, pl_isp_s{0.0};
  std::uint8_t pl_mode{0};  // ThrustMode: 0 finite, 1 impulsive
  double pl_min_perigee_altitude_m{0.0}, pl_max_arc_half_angle_rad{0.0},
      pl_arc_half_angle_rad{0.0}, pl_start_delay_s{0.0},
      pl_end_margin_s{0.0}, pl_min_arc_gap_s{0.0};
  std::int32_t pl_energy_degree{0};
  double decision_lead_s{0.0}, max_timing_shift_s{0.0}, coast_decision_interval_s{0.0},
      min_replan_window_s{0.0}, min_replan_interval_s{0.0};
  std::uint8_t compensate_bias{0}, second_order_reference{0};
  double impulse_pointing_var_rad2{0.0}, arc_execution_sigma_rad{0.0};
  std::int32_t gate_reset_count{0};
  double averaging_interval_s{0.0}, phase_fit_min_span_s{0.0};
  // Terminal trim and propellant (fsw_tick.hpp, corrector.hpp).
  double fb_trim_damping{0.0}, fb_trim_max_dv_mps{0.0}, fb_trim_horizon_s{0.0};
  double trim_reserve_s{0.0}, trim_interval_s{0.0}, trim_end_margin_s{0.0},
      trim_min_dv_mps{0.0}, dry_mass_kg{0.0};
  std::uint8_t have_target_e_center{0};
  double target_e_center_ex{0.0}, target_e_center_ey{0.0};
  // Feedback's end-state re-targeting and coast phase keeping (corrector.hpp).
  std::uint8_t fb_retarget_raan{0}, fb_retarget_e{0}, fb_coast_phase_keeping{0};
  double fb_coast_keep_min_time_s{0.0}, fb_coast_keep_min_dv_mps{0.0};
  // Feedback's correction spreading over the manoeuvre's remaining arcs (corrector.hpp).
  std::uint8_t fb_spread_corrections{0};
  // The learned corrector (corrector 2; NnCorrectorConfig, nn_corrector.hpp): the residual form
  // on feedback (the fb_ fields above), and the cap on the network's correction.
  std::uint8_t nn_residual{0};
  double nn_cap_fraction{0.0}, nn_cap_abs_mps{0.0};
  // The planner's PlannerConfig::oblique_arcs (0 separate arcs, 1 oblique; finite mode only).
  std::uint8_t pl_oblique_arcs{0};
  // The spacecraft's external secular drift (FswConfig::have_external_drift, external_rates).
  std::uint8_t have_external_drift{0};
  double ext_a_dot_mps{0.0}, ext_i_dot_rad_s{0.0}, ext_raan_dot_rad_s{0.0},
      ext_u_dot_rad_s{0.0};
};
template <class V, class P>
void visit(V& v, P& p, LoadConfigPayload*) {
  v.u8("corrector", p.corrector);
  v.f64("fb_replan_threshold_m", p.fb_replan_threshold_m);
  v.f64("fb_damping_fraction", p.fb_damping_fraction);
  v.f64("fb_cap_fraction", p.fb_cap_fraction);
  v.f64("fb_cap_abs_mps", p.fb_cap_abs_mps);
  v.f64("fb_deadband_m", p.fb_deadband_m);
  v.f64("ekf_mu", p.ekf_mu);
  v.f64("ekf_j2", p.ekf_j2);
  v.f64("ekf_r_ref", p.ekf_r_ref);
  v.f64("ekf_omega_earth", p.ekf_omega_earth);
  v.f64("ekf_ballistic_m2kg", p.ekf_ballistic_m2kg);
  v.f64("ekf_h_max_s", p.ekf_h_max_s);
  v.f64("ekf_q_accel_m2s3", p.ekf_q_accel_m2s3);
  v.f64("ekf_q_bias_rad2s", p.ekf_q_bias_rad2s);
  v.f64("ekf_q_drag_1s", p.ekf_q_drag_1s);
  v.f64("ekf_sigma_pos_m", p.ekf_sigma_pos_m);
  v.f64("ekf_sigma_vel_mps", p.ekf_sigma_vel_mps);
  v.f64("ekf_gate_nis", p.ekf_gate_nis);
  v.f64("pl_mass_kg", p.pl_mass_kg);
  v.f64("pl_thrust_n", p.pl_thrust_n);
  v.f64("pl_isp_s", p.pl_isp_s);
  v.u8("pl_mode", p.pl_mode);
  v.f64("pl_min_perigee_altitude_m", p.pl_min_perigee_altitude_m);
  v.f64("pl_max_arc_half_angle_rad", p.pl_max_arc_half_angle_rad);
  v.f64("pl_arc_half_angle_rad", p.pl_arc_half_angle_rad);
  v.f64("pl_start_delay_s", p.pl_start_delay_s);
  v.f64("pl_end_margin_s", p.pl_end_margin_s);
  v.f64("pl_min_arc_gap_s", p.pl_min_arc_gap_s);
  v.i32("pl_energy_degree", p.pl_energy_degree);
  v.f64("decision_lead_s", p.decision_lead_s);
  v.f64("max_timing_shift_s", p.max_timing_shift_s);
  v.f64("coast_decision_interval_s", p.coast_decision_interval_s);
  v.f64("min_replan_window_s", p.min_replan_window_s);
  v.f64("min_replan_interval_s", p.min_replan_interval_s);
  v.u8("compensate_bias", p.compensate_bias);
  v.u8("second_order_reference", p.second_order_reference);
  v.f64("impulse_pointing_var_rad2", p.impulse_pointing_var_rad2);
  v.f64("arc_execution_sigma_rad", p.arc_execution_sigma_rad);
  v.i32("gate_reset_count", p.gate_reset_count);
  v.f64("averaging_interval_s", p.averaging_interval_s);
  v.f64("phase_fit_min_span_s", p.phase_fit_min_span_s);
  v.f64("fb_trim_damping", p.fb_trim_damping);
  v.f64("fb_trim_max_dv_mps", p.fb_trim_max_dv_mps);
  v.f64("fb_trim_horizon_s", p.fb_trim_horizon_s);
  v.f64("trim_reserve_s", p.trim_reserve_s);
  v.f64("trim_interval_s", p.trim_interval_s);
  v.f64("trim_end_margin_s", p.trim_end_margin_s);
  v.f64("trim_min_dv_mps", p.trim_min_dv_mps);
  v.f64("dry_mass_kg", p.dry_mass_kg);
  v.u8("have_target_e_center", p.have_target_e_center);
  v.f64("target_e_center_ex", p.target_e_center_ex);
  v.f64("target_e_center_ey", p.target_e_center_ey);
  v.u8("fb_retarget_raan", p.fb_retarget_raan);
  v.u8("fb_retarget_e", p.fb_retarget_e);
  v.u8("fb_coast_phase_keeping", p.fb_coast_phase_keeping);
  v.f64("fb_coast_keep_min_time_s", p.fb_coast_keep_min_time_s);
  v.f64("fb_coast_keep_min_dv_mps", p.fb_coast_keep_min_dv_mps);
  v.u8("fb_spread_corrections", p.fb_spread_corrections);
  v.u8("nn_residual", p.nn_residual);
  v.f64("nn_cap_fraction", p.nn_cap_fraction);
  v.f64("nn_cap_abs_mps", p.nn_cap_abs_mps);
  v.u8("pl_oblique_arcs", p.pl_oblique_arcs);
  v.u8("have_external_drift", p.have_external_drift);
  v.f64("ext_a_dot_mps", p.ext_a_dot_mps);
  v.f64("ext_i_dot_rad_s", p.ext_i_dot_rad_s);
  v.f64("ext_raan_dot_rad_s", p.ext_raan_dot_rad_s);
  v.f64("ext_u_dot_rad_s", p.ext_u_dot_rad_s);
}

// Load target: the plan request (mean elements of the spacecraft and of the target slot at the
// epoch, window) and the EKF's initial state; the FSW plans (FlightSoftware::start). SAFE only.
struct LoadTargetPayload {
  double initial[6]{};  // a [m], ex, ey, i [rad], raan [rad], u [rad]
  double target[6]{};
  double window_s{0.0};
  double x0[kHkStateDim]{};
  double p0[kHkStateDim * kHkStateDim]{};  // row-major
  std::int64_t t0_ns{0};
};
template <class V, class P>
void visit(V& v, P& p, LoadTargetPayload*) {
  static constexpr const char* kI[6] = {"init_a_m", "init_ex", "init_ey", "init_i_rad",
                                        "init_raan_rad", "init_u_rad"};
  static constexpr const char* kT[6] = {"tgt_a_m", "tgt_ex", "tgt_ey", "tgt_i_rad",
                                        "tgt_raan_rad", "tgt_u_rad"};
  for (int k = 0; k < 6; ++k) v.f64(kI[k], p.initial[k]);
  for (int k = 0; k < 6; ++k) v.f64(kT[k], p.target[k]);
  v.f64("window_s", p.window_s);
  for (int k = 0; k < kHkStateDim; ++k) v.f64("x0", p.x0[k]);
  for (int k = 0; k < kHkStateDim * kHkStateDim; ++k) v.f64("p0", p.p0[k]);
  v.i64("t0_ns", p.t0_ns);
}

struct SetModePayload {
  std::uint8_t mode{0};
};
template <class V, class P>
void visit(V& v, P& p, SetModePayload*) {
  v.u8("mode", p.mode);
}

// One blob segment; the data follow the fields (n octets). The CCSDS sequence flags of the
// packet say first / continuation / last / unsegmented.
struct BlobSegmentPayload {
  std::uint32_t total_size{0};
  std::uint32_t offset{0};
  std::uint16_t n{0};
};
template <class V, class P>
void visit(V& v, P& p, BlobSegmentPayload*) {
  v.u32("total_size", p.total_size);
  v.u32("offset", p.offset);
  v.u16("n", p.n);
}

struct RequestTelemetryPayload {};
template <class V, class P>
void visit(V&, P&, RequestTelemetryPayload*) {}

struct ShutdownPayload {
  std::uint32_t key{0};
};
template <class V, class P>
void visit(V& v, P& p, ShutdownPayload*) {
  v.u32("key", p.key);
}

// Payload codec: decode requires the exact layout length (kPktBadPayloadLength otherwise).
template <class P>
Status decode_payload(const std::uint8_t* data, const std::size_t n, P* out) noexcept {
  ByteReader r(data, n);
  P tmp{};
  visit(r, tmp, static_cast<P*>(nullptr));
  if (!r.ok() || r.remaining() != 0) return Status::kPktBadPayloadLength;
  *out = tmp;
  return Status::kOk;
}

template <class P>
Status encode_payload(const P& p, std::uint8_t* out, const std::size_t cap,
                      std::size_t* written) noexcept {
  ByteWriter w(out, cap);
  visit(w, p, static_cast<P*>(nullptr));
  if (!w.ok()) return Status::kPktBufferTooSmall;
  *written = w.size();
  return Status::kOk;
}

// Header + payload + CRC in one call.
template <class P>
Status encode_packet(const SpacePacketHeader& h, const P& p, std::uint8_t* out,
                     const std::size_t cap, std::size_t* written) noexcept {
  std::uint8_t payload[kSpMaxPayload];
  std::size_t n = 0;
  const Status s = encode_payload(p, payload, sizeof payload, &n);
  if (!ok(s)) return s;
  return sp_encode(h, payload, n, out, cap, written);
}

}  // namespace cubecorr
