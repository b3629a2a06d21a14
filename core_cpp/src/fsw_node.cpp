// The HIL flight-software node (fsw_node.hpp).
#include "cubecorr/fsw_node.hpp"

#include <cmath>
#include <cstring>
#include <limits>

#include "cubecorr/crc32.hpp"
#include "cubecorr/elements.hpp"
#include "cubecorr/flight_blob.hpp"

namespace cubecorr {

namespace {

constexpr std::int64_t kNever = std::numeric_limits<std::int64_t>::max();

// Visitor over a payload's doubles: all finite (or, with allow_inf, none NaN).
struct FiniteCheck {
  bool allow_inf{false};
  bool good{true};
  void u8(const char*, const std::uint8_t&) noexcept {}
  void u16(const char*, const std::uint16_t&) noexcept {}
  void u32(const char*, const std::uint32_t&) noexcept {}
  void i32(const char*, const std::int32_t&) noexcept {}
  void i64(const char*, const std::int64_t&) noexcept {}
  void f64(const char*, const double& x) noexcept {
    if (std::isnan(x) || (!allow_inf && !std::isfinite(x))) good = false;
  }
};

template <class P>
bool all_finite(const P& p, const bool allow_inf) {
  FiniteCheck c;
  c.allow_inf = allow_inf;
  visit(c, p, static_cast<P*>(nullptr));
  return c.good;
}

// Input APIDs and their sequence-check slots.
int slot_of(const std::uint16_t a) {
  switch (a) {
    case apid::kTimeSync: return 0;
    case apid::kGnss: return 1;
    case apid::kThrusterStatus: return 2;
    case apid::kTcLoadConfig: return 3;
    case apid::kTcLoadTarget: return 4;
    case apid::kTcSetMode: return 5;
    case apid::kTcBlobSegment: return 6;
    case apid::kTcRequestTelemetry: return 7;
    case apid::kTcShutdown: return 8;
    default: return -1;
  }
}

Vec3 vec3(const double* v) { return Vec3(v[0], v[1], v[2]); }

void put3(const Vec3& v, double* out) {
  out[0] = v.x();
  out[1] = v.y();
  out[2] = v.z();
}

}  // namespace

void FswNode::reset() noexcept {
  modes_.reset();
  seq_.reset();
  counters_ = HilCounters{};
  configured_ = false;
  shutdown_ = false;
  tm_seq_[0] = 0;
  tm_seq_[1] = 0;
  have_last_ = false;
  last_reply_len_ = 0;
  blob_total_ = 0;
  blob_received_ = 0;
  blob_in_progress_ = false;
  blob_loaded_ = false;
  blob_status_ = Status::kNnNotLoaded;
  blob_crc32_ = 0;
  // A configuration that init() refuses leaves the tick unconfigured (nothing started).
  fsw_.init(FswConfig{}, nullptr);
}

void FswNode::count_result(const std::uint16_t apid_value, const Status s) noexcept {
  if (ok(s)) {
    ++counters_.tc_accepted;
    return;
  }
  ++counters_.tc_rejected;
  counters_.last_reject_apid = apid_value;
  counters_.last_reject_status = s;
}

void FswNode::send(const std::uint16_t apid_value, const std::uint8_t* payload,
                   const std::size_t n, std::uint8_t* out, const std::size_t cap,
                   std::size_t* out_len) noexcept {
  const int k = apid_value == apid::kThrustCommand ? 0 : 1;
  SpacePacketHeader h;
  h.type = PacketType::kTelemetry;
  h.apid = apid_value;
  h.seq_flags = SeqFlags::kUnsegmented;
  h.seq_count = tm_seq_[k];
  std::size_t written = 0;
  if (ok(sp_encode(h, payload, n, out, cap, &written))) {
    tm_seq_[k] = static_cast<std::uint16_t>((tm_seq_[k] + 1U) % kSpSeqModulo);
    *out_len = written;
  }
}

HousekeepingPayload FswNode::housekeeping() const noexcept {
  HousekeepingPayload hk;
  hk.mode = static_cast<std::uint8_t>(modes_.mode());
  hk.configured = configured_ ? 1 : 0;
  hk.plan_valid = plan_valid() ? 1 : 0;
  hk.blob_loaded = blob_loaded_ ? 1 : 0;
  hk.blob_status = static_cast<std::uint8_t>(blob_status_);
  hk.blob_size = blob_loaded_ ? blob_total_ : 0U;
  hk.blob_crc32 = blob_crc32_;
  const Ekf& ekf = fsw_.ekf();
  hk.ekf_time_ns = ekf.time_ns();
  for (int k = 0; k < kHkStateDim; ++k) {
    hk.ekf_state[k] = ekf.state()(k);
    const double pkk = ekf.covariance()(k, k);
    hk.ekf_sigma[k] = pkk > 0.0 ? std::sqrt(pkk) : 0.0;
  }
  const bool started = plan_valid();
  hk.next_event_ns = started ? fsw_.next_event_ns() : kNever;
  hk.window_end_ns = started ? fsw_.window_end_ns() : 0;
  hk.next_arc = started ? fsw_.next_arc() : 0;
  hk.plan_arcs = started ? fsw_.plan().n_arcs : 0;
  hk.initial_plan_dv_mps = started ? fsw_.initial_plan().total_dv_mps : 0.0;
  hk.mass_kg = started ? fsw_.mass_kg() : 0.0;
  const FswCounters& c = fsw_.counters();
  hk.ticks = c.ticks;
  hk.ticks_rejected = c.ticks_rejected;
  hk.fixes_offered = c.fixes_offered;
  hk.fixes_accepted = c.fixes_accepted;
  hk.fixes_rejected = c.fixes_rejected;
  hk.decisions = c.decisions;
  hk.coast_decisions = c.coast_decisions;
  hk.corrector_failures = c.corrector_failures;
  hk.estimate_failures = c.estimate_failures;
  hk.commands = c.commands;
  hk.replans = c.replans;
  hk.replan_failures = c.replan_failures;
  hk.ekf_reseeds = c.ekf_reseeds;
  hk.dv_commanded_mps = c.dv_commanded_mps;
  hk.dv_corrections_mps = c.dv_corrections_mps;
  hk.last_predicted_miss_m = c.last_predicted_miss_m;
  hk.trim_decisions = c.trim_decisions;
  hk.trims = c.trims;
  hk.dv_trims_mps = c.dv_trims_mps;
  hk.burns_clipped = c.burns_clipped;
  hk.burns_refused = c.burns_refused;
  hk.ekf_reset_failures = c.ekf_reset_failures;
  hk.catchup_slices = c.catchup_slices;
  hk.fixes_dropped = c.fixes_dropped;
  const HilCounters& h = counters_;
  hk.rx_datagrams = h.rx_datagrams;
  hk.rx_accepted = h.rx_accepted;
  hk.rx_malformed = h.rx_malformed;
  hk.rx_crc_errors = h.rx_crc_errors;
  hk.rx_unknown_apid = h.rx_unknown_apid;
  hk.rx_bad_payload = h.rx_bad_payload;
  hk.seq_duplicates = h.seq_duplicates;
  hk.seq_out_of_order = h.seq_out_of_order;
  hk.seq_gaps = h.seq_gaps;
  hk.retransmits_answered = h.retransmits_answered;
  hk.tc_accepted = h.tc_accepted;
  hk.tc_rejected = h.tc_rejected;
  hk.ticks_refused_mode = h.ticks_refused_mode;
  hk.commands_inhibited = h.commands_inhibited;
  hk.thruster_reports = h.thruster_reports;
  hk.thruster_failures = h.thruster_failures;
  hk.blob_segments = h.blob_segments;
  hk.mode_transitions = modes_.counters().transitions;
  hk.mode_refusals = modes_.counters().refusals;
  hk.last_reject_apid = h.last_reject_apid;
  hk.last_reject_status = static_cast<std::uint8_t>(h.last_reject_status);
  return hk;
}

void FswNode::reply_housekeeping(const SpacePacketView& p, const Status s, std::uint8_t* out,
                                 const std::size_t cap, std::size_t* out_len) noexcept {
  HousekeepingPayload hk = housekeeping();
  hk.echo_apid = p.header.apid;
  hk.echo_seq = p.header.seq_count;
  hk.status = static_cast<std::uint8_t>(s);
  std::uint8_t payload[kSpMaxPayload];
  std::size_t n = 0;
  if (ok(encode_payload(hk, payload, sizeof payload, &n))) {
    send(apid::kHousekeeping, payload, n, out, cap, out_len);
  }
}

void FswNode::handle(const std::uint8_t* in, const std::size_t n, std::uint8_t* out,
                     const std::size_t cap, std::size_t* out_len) noexcept {
  *out_len = 0;
  ++counters_.rx_datagrams;
  if (out == nullptr || cap < kSpMaxPacketSize) return;
  SpacePacketView p;
  const Status ds = sp_decode(in, n, &p);
  if (!ok(ds)) {
    if (ds == Status::kPktBadCrc) {
      ++counters_.rx_crc_errors;
    } else {
      ++counters_.rx_malformed;
    }
    counters_.last_reject_status = ds;
    return;
  }
  if (p.header.type != PacketType::kTelecommand) {
    ++counters_.rx_malformed;
    counters_.last_reject_status = Status::kPktBadHeader;
    return;
  }
  const std::uint16_t a = p.header.apid;
  const int slot = slot_of(a);
  if (slot < 0) {
    ++counters_.rx_unknown_apid;
    count_result(a, Status::kPktUnknownApid);
    reply_housekeeping(p, Status::kPktUnknownApid, out, cap, out_len);
    return;
  }
  bool gap = false;
  const SeqVerdict verdict = seq_.check(slot, p.header.seq_count, &gap);
  if (verdict == SeqVerdict::kDuplicate) {
    ++counters_.seq_duplicates;
    if (have_last_ && last_apid_ == a && last_seq_ == p.header.seq_count && last_crc_ == p.crc) {
      ++counters_.retransmits_answered;
      std::memcpy(out, last_reply_, last_reply_len_);
      *out_len = last_reply_len_;
    }
    return;
  }
  if (verdict == SeqVerdict::kOutOfOrder) {
    ++counters_.seq_out_of_order;
    return;
  }
  if (gap) ++counters_.seq_gaps;
  seq_.accept(slot, p.header.seq_count);
  ++counters_.rx_accepted;

  Status s = Status::kOk;
  if (a != apid::kTcBlobSegment && p.header.seq_flags != SeqFlags::kUnsegmented) {
    s = Status::kPktBadHeader;
  }
  if (a == apid::kTimeSync || a == apid::kGnss) {
    ThrustCommandPayload tc;
    if (ok(s)) s = on_tick(a, p, &tc);
    tc.echo_apid = a;
    tc.echo_seq = p.header.seq_count;
    tc.status = static_cast<std::uint8_t>(s);
    tc.next_event_ns = plan_valid() ? fsw_.next_event_ns() : kNever;
    count_result(a, s);
    std::uint8_t payload[kSpMaxPayload];
    std::size_t m = 0;
    if (ok(encode_payload(tc, payload, sizeof payload, &m))) {
      send(apid::kThrustCommand, payload, m, out, cap, out_len);
    }
  } else {
    if (ok(s)) {
      switch (a) {
        case apid::kThrusterStatus: s = on_thruster_status(p); break;
        case apid::kTcLoadConfig: s = on_load_config(p); break;
        case apid::kTcLoadTarget: s = on_load_target(p); break;
        case apid::kTcSetMode: s = on_set_mode(p); break;
        case apid::kTcBlobSegment: s = on_blob_segment(p); break;
        case apid::kTcRequestTelemetry:
          s = p.payload_len == 0 ? Status::kOk : Status::kPktBadPayloadLength;
          break;
        case apid::kTcShutdown: s = on_shutdown(p); break;
        default: s = Status::kPktUnknownApid; break;
      }
    }
    if (s == Status::kPktBadPayloadLength) ++counters_.rx_bad_payload;
    count_result(a, s);
    reply_housekeeping(p, s, out, cap, out_len);
  }
  if (*out_len > 0 && *out_len <= sizeof last_reply_) {
    std::memcpy(last_reply_, out, *out_len);
    last_reply_len_ = *out_len;
    last_apid_ = a;
    last_seq_ = p.header.seq_count;
    last_crc_ = p.crc;
    have_last_ = true;
  }
}

Status FswNode::on_tick(const std::uint16_t a, const SpacePacketView& p,
                        ThrustCommandPayload* reply) noexcept {
  GnssPayload g;
  Status s = Status::kOk;
  if (a == apid::kGnss) {
    s = decode_payload(p.payload, p.payload_len, &g);
  } else {
    TimeSyncPayload t;
    s = decode_payload(p.payload, p.payload_len, &t);
    g.t_ns = t.t_ns;
  }
  if (!ok(s)) {
    ++counters_.rx_bad_payload;
    return s;
  }
  reply->t_ns = g.t_ns;
  if (!modes_.tick_allowed() || !plan_valid()) {
    ++counters_.ticks_refused_mode;
    return Status::kTcModeRefused;
  }
  ThrustCommand cmd;
  if (a == apid::kGnss) {
    const GnssMeasurement fix{g.t_ns, vec3(g.r_eci_m), vec3(g.v_eci_mps)};
    s = tick_complete(fsw_, g.t_ns, &fix, &cmd);
  } else {
    s = tick_complete(fsw_, g.t_ns, nullptr, &cmd);
  }
  if (cmd.fire && !modes_.thrust_allowed()) {
    ++counters_.commands_inhibited;
    cmd.fire = false;
  }
  reply->fire = cmd.fire ? 1 : 0;
  reply->impulsive = cmd.impulsive ? 1 : 0;
  reply->arc_index = cmd.arc_index;
  reply->maneuver = cmd.maneuver;
  reply->t_start_ns = cmd.t_start_ns;
  reply->duration_s = cmd.duration_s;
  reply->thrust_n = cmd.thrust_n;
  put3(cmd.dir_rtn, reply->dir_rtn);
  put3(cmd.dv_rtn_mps, reply->dv_rtn_mps);
  put3(cmd.dv_correction_rtn_mps, reply->dv_correction_rtn_mps);
  return s;
}

Status FswNode::on_thruster_status(const SpacePacketView& p) noexcept {
  ThrusterStatusPayload t;
  const Status s = decode_payload(p.payload, p.payload_len, &t);
  if (!ok(s)) return s;
  if (t.fired > 1 || !std::isfinite(t.duration_s) || t.duration_s < 0.0) {
    return Status::kTcBadValue;
  }
  ++counters_.thruster_reports;
  if (t.fired == 0) ++counters_.thruster_failures;
  return Status::kOk;
}

Status FswNode::on_load_config(const SpacePacketView& p) noexcept {
  if (!modes_.load_allowed()) return Status::kTcModeRefused;
  LoadConfigPayload c;
  Status s = decode_payload(p.payload, p.payload_len, &c);
  if (!ok(s)) return s;
  // +inf is meaningful for the NIS gate (no gating); NaN never is.
  if (!all_finite(c, true) || c.corrector > 2 || c.pl_mode > 1 || c.compensate_bias > 1 ||
      c.second_order_reference > 1 || c.have_target_e_center > 1 || c.nn_residual > 1 ||
      c.pl_oblique_arcs > 1 || c.have_external_drift > 1 || !std::isfinite(c.ext_a_dot_mps) ||
      !std::isfinite(c.ext_i_dot_rad_s) || !std::isfinite(c.ext_raan_dot_rad_s) ||
      !std::isfinite(c.ext_u_dot_rad_s)) {
    return Status::kTcBadValue;
  }
  // The learned corrector needs a validated blob first (the upload's own status otherwise).
  if (c.corrector == 2 && !blob_loaded_) return Status::kNnNotLoaded;
  // From here a refusal clears the previous configuration (as FlightSoftware::init's does):
  // the corrector inits below reset the objects the old configuration may still fly with.
  configured_ = false;
  FswConfig cfg;
  cfg.ekf.mu = c.ekf_mu;
  cfg.ekf.j2 = c.ekf_j2;
  cfg.ekf.r_ref = c.ekf_r_ref;
  cfg.ekf.omega_earth = c.ekf_omega_earth;
  cfg.ekf.ballistic_m2kg = c.ekf_ballistic_m2kg;
  cfg.ekf.h_max_s = c.ekf_h_max_s;
  cfg.ekf.q_accel_m2s3 = c.ekf_q_accel_m2s3;
  cfg.ekf.q_bias_rad2s = c.ekf_q_bias_rad2s;
  cfg.ekf.q_drag_1s = c.ekf_q_drag_1s;
  cfg.ekf.sigma_pos_m = c.ekf_sigma_pos_m;
  cfg.ekf.sigma_vel_mps = c.ekf_sigma_vel_mps;
  cfg.ekf.gate_nis = c.ekf_gate_nis;
  cfg.planner.mass_kg = c.pl_mass_kg;
  cfg.planner.thrust_n = c.pl_thrust_n;
  cfg.planner.isp_s = c.pl_isp_s;
  cfg.planner.mode = c.pl_mode == 0 ? ThrustMode::kFinite : ThrustMode::kImpulsive;
  cfg.planner.min_perigee_altitude_m = c.pl_min_perigee_altitude_m;
  cfg.planner.max_arc_half_angle_rad = c.pl_max_arc_half_angle_rad;
  cfg.planner.arc_half_angle_rad = c.pl_arc_half_angle_rad;
  cfg.planner.start_delay_s = c.pl_start_delay_s;
  cfg.planner.end_margin_s = c.pl_end_margin_s;
  cfg.planner.min_arc_gap_s = c.pl_min_arc_gap_s;
  cfg.planner.energy_degree = c.pl_energy_degree;
  cfg.planner.oblique_arcs = c.pl_oblique_arcs != 0;
  cfg.decision_lead_s = c.decision_lead_s;
  cfg.max_timing_shift_s = c.max_timing_shift_s;
  cfg.coast_decision_interval_s = c.coast_decision_interval_s;
  cfg.min_replan_window_s = c.min_replan_window_s;
  cfg.min_replan_interval_s = c.min_replan_interval_s;
  cfg.compensate_bias = c.compensate_bias != 0;
  cfg.second_order_reference = c.second_order_reference != 0;
  cfg.impulse_pointing_var_rad2 = c.impulse_pointing_var_rad2;
  cfg.arc_execution_sigma_rad = c.arc_execution_sigma_rad;
  cfg.gate_reset_count = c.gate_reset_count;
  cfg.averaging_interval_s = c.averaging_interval_s;
  cfg.phase_fit_min_span_s = c.phase_fit_min_span_s;
  cfg.trim_reserve_s = c.trim_reserve_s;
  cfg.trim_interval_s = c.trim_interval_s;
  cfg.trim_end_margin_s = c.trim_end_margin_s;
  cfg.trim_min_dv_mps = c.trim_min_dv_mps;
  cfg.dry_mass_kg = c.dry_mass_kg;
  cfg.have_target_e_center = c.have_target_e_center != 0;
  cfg.target_e_center_ex = c.target_e_center_ex;
  cfg.target_e_center_ey = c.target_e_center_ey;
  cfg.have_external_drift = c.have_external_drift != 0;
  cfg.external_rates.a_dot_mps = c.ext_a_dot_mps;
  cfg.external_rates.i_dot_rad_s = c.ext_i_dot_rad_s;
  cfg.external_rates.raan_dot_rad_s = c.ext_raan_dot_rad_s;
  cfg.external_rates.u_dot_rad_s = c.ext_u_dot_rad_s;
  Corrector* corrector = &open_loop_;
  if (c.corrector >= 1) {
    FeedbackConfig fb;
    fb.replan_threshold_m = c.fb_replan_threshold_m;
    fb.damping_fraction = c.fb_damping_fraction;
    fb.cap_fraction = c.fb_cap_fraction;
    fb.cap_abs_mps = c.fb_cap_abs_mps;
    fb.deadband_m = c.fb_deadband_m;
    fb.trim_damping = c.fb_trim_damping;
    fb.trim_max_dv_mps = c.fb_trim_max_dv_mps;
    fb.trim_horizon_s = c.fb_trim_horizon_s;
    fb.retarget_raan = c.fb_retarget_raan != 0;
    fb.retarget_e = c.fb_retarget_e != 0;
    fb.coast_phase_keeping = c.fb_coast_phase_keeping != 0;
    fb.coast_keep_min_time_s = c.fb_coast_keep_min_time_s;
    fb.coast_keep_min_dv_mps = c.fb_coast_keep_min_dv_mps;
    fb.spread_corrections = c.fb_spread_corrections != 0;
    if (c.corrector == 1) {
      s = feedback_.init(fb);
      if (!ok(s)) return s;
      corrector = &feedback_;
    } else {
      NnCorrectorConfig nc;
      nc.residual = c.nn_residual != 0;
      nc.cap_fraction = c.nn_cap_fraction;
      nc.cap_abs_mps = c.nn_cap_abs_mps;
      nc.feedback = fb;
      s = nn_.init(blob_, blob_total_, nc);  // the network from zero state, as a new episode
      if (!ok(s)) return s;
      corrector = &nn_;
    }
  }
  // init() clears the previous configuration and plan whatever its outcome (SAFE only, so no
  // plan in use is lost).
  s = fsw_.init(cfg, corrector);
  configured_ = ok(s);
  return s;
}

Status FswNode::on_load_target(const SpacePacketView& p) noexcept {
  if (!modes_.load_allowed() || !configured_) return Status::kTcModeRefused;
  LoadTargetPayload t;
  const Status s = decode_payload(p.payload, p.payload_len, &t);
  if (!ok(s)) return s;
  if (!all_finite(t, false) || !(t.window_s > 0.0) || t.t0_ns < 0) return Status::kTcBadValue;
  PlanRequest req;
  req.initial = qns_from_array<MeanElements>(t.initial);
  req.target = qns_from_array<MeanElements>(t.target);
  req.window_s = t.window_s;
  EkfVec x0;
  EkfMat p0;
  for (int r = 0; r < kHkStateDim; ++r) {
    x0(r) = t.x0[r];
    for (int c = 0; c < kHkStateDim; ++c) p0(r, c) = t.p0[r * kHkStateDim + c];
  }
  return fsw_.start(req, x0, p0, t.t0_ns);
}

Status FswNode::on_set_mode(const SpacePacketView& p) noexcept {
  SetModePayload m;
  const Status s = decode_payload(p.payload, p.payload_len, &m);
  if (!ok(s)) return s;
  if (m.mode >= kFswModeCount) return Status::kTcBadValue;
  return modes_.request(static_cast<FswMode>(m.mode), plan_valid());
}

Status FswNode::on_blob_segment(const SpacePacketView& p) noexcept {
  if (!modes_.load_allowed()) return Status::kTcModeRefused;
  constexpr std::size_t kFields = 10;  // total_size, offset, n
  BlobSegmentPayload b;
  if (p.payload_len < kFields) return Status::kPktBadPayloadLength;
  Status s = decode_payload(p.payload, kFields, &b);
  if (!ok(s)) return s;
  if (p.payload_len != kFields + b.n) return Status::kPktBadPayloadLength;
  ++counters_.blob_segments;
  const SeqFlags f = p.header.seq_flags;
  const bool first = f == SeqFlags::kFirst || f == SeqFlags::kUnsegmented;
  const bool last = f == SeqFlags::kLast || f == SeqFlags::kUnsegmented;
  const bool fits = b.total_size > 0 && b.total_size <= kHilMaxBlobBytes &&
                    b.n <= kBlobSegmentMax && b.offset <= b.total_size &&
                    b.n <= b.total_size - b.offset;
  const bool in_order = first ? b.offset == 0
                              : blob_in_progress_ && b.total_size == blob_total_ &&
                                    b.offset == blob_received_;
  if (!fits || !in_order) {
    blob_in_progress_ = false;
    return Status::kTcBadSegment;
  }
  if (first) {
    blob_loaded_ = false;
    blob_status_ = Status::kNnNotLoaded;
    blob_total_ = b.total_size;
    blob_received_ = 0;
    blob_in_progress_ = true;
  }
  if (b.n > 0) std::memcpy(blob_ + b.offset, p.payload + kFields, b.n);
  blob_received_ += b.n;
  if (!last) return Status::kOk;
  blob_in_progress_ = false;
  if (blob_received_ != blob_total_) return Status::kTcBadSegment;
  nn::BlobHeader h;
  blob_status_ = nn::parse_blob_header(blob_, blob_total_, &h);
  blob_loaded_ = ok(blob_status_);
  blob_crc32_ = blob_loaded_ ? crc32(blob_, blob_total_) : 0U;
  return blob_status_;
}

Status FswNode::on_shutdown(const SpacePacketView& p) noexcept {
  ShutdownPayload k;
  const Status s = decode_payload(p.payload, p.payload_len, &k);
  if (!ok(s)) return s;
  if (k.key != kShutdownKey) return Status::kTcBadValue;
  shutdown_ = true;
  return Status::kOk;
}

}  // namespace cubecorr
