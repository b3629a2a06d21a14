// Tests of the HIL flight-software node (fsw_node.hpp), the mode manager (mode_manager.hpp) and
// the sequence check (sequence_check.hpp): modes, hostile telecommands, duplicates and
// reordering, and no heap while handling packets. The process-level tests (sockets, faults,
// shutdown, SIGTERM) are in tests/test_hil_*.py.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <vector>

#include "alloc_counter.hpp"
#include "cubecorr/constants.hpp"
#include "cubecorr/fsw_node.hpp"
#include "cubecorr/hil_packets.hpp"
#include "cubecorr/mean_osc.hpp"
#include "cubecorr/mode_manager.hpp"
#include "cubecorr/sequence_check.hpp"

using namespace cubecorr;

namespace {

constexpr double kDeg = kPi / 180.0;
constexpr std::int64_t kSec = 1000000000;

FswNode g_node;  // static storage: the node is ~0.6 MB

struct Wire {
  std::uint16_t seq[0x800]{};
  std::vector<std::uint8_t> last;
  template <class P>
  std::vector<std::uint8_t> packet(std::uint16_t a, const P& p,
                                   SeqFlags f = SeqFlags::kUnsegmented) {
    SpacePacketHeader h;
    h.type = PacketType::kTelecommand;
    h.apid = a;
    h.seq_flags = f;
    h.seq_count = seq[a]++;
    std::vector<std::uint8_t> out(kSpMaxPacketSize);
    std::size_t n = 0;
    REQUIRE(encode_packet(h, p, out.data(), out.size(), &n) == Status::kOk);
    out.resize(n);
    return out;
  }
};

struct Reply {
  std::size_t len{0};
  SpacePacketView view{};
  std::uint8_t buf[kSpMaxPacketSize]{};
  Status status() const { return static_cast<Status>(view.payload[4]); }  // after echo fields
};

Reply send(const std::vector<std::uint8_t>& pkt) {
  Reply r;
  g_node.handle(pkt.data(), pkt.size(), r.buf, sizeof r.buf, &r.len);
  if (r.len > 0) REQUIRE(sp_decode(r.buf, r.len, &r.view) == Status::kOk);
  return r;
}

HousekeepingPayload hk_of(const Reply& r) {
  REQUIRE(r.len > 0);
  REQUIRE(r.view.header.apid == apid::kHousekeeping);
  HousekeepingPayload hk;
  REQUIRE(decode_payload(r.view.payload, r.view.payload_len, &hk) == Status::kOk);
  return hk;
}

ThrustCommandPayload cmd_of(const Reply& r) {
  REQUIRE(r.len > 0);
  REQUIRE(r.view.header.apid == apid::kThrustCommand);
  ThrustCommandPayload c;
  REQUIRE(decode_payload(r.view.payload, r.view.payload_len, &c) == Status::kOk);
  return c;
}

LoadConfigPayload default_config() {
  const FswConfig c{};
  const FeedbackConfig fb{};
  LoadConfigPayload p;
  p.corrector = 1;
  p.fb_replan_threshold_m = fb.replan_threshold_m;
  p.fb_damping_fraction = fb.damping_fraction;
  p.fb_cap_fraction = fb.cap_fraction;
  p.fb_cap_abs_mps = fb.cap_abs_mps;
  p.fb_deadband_m = fb.deadband_m;
  p.ekf_mu = c.ekf.mu;
  p.ekf_j2 = c.ekf.j2;
  p.ekf_r_ref = c.ekf.r_ref;
  p.ekf_omega_earth = c.ekf.omega_earth;
  p.ekf_ballistic_m2kg = c.ekf.ballistic_m2kg;
  p.ekf_h_max_s = c.ekf.h_max_s;
  p.ekf_q_accel_m2s3 = c.ekf.q_accel_m2s3;
  p.ekf_q_bias_rad2s = c.ekf.q_bias_rad2s;
  p.ekf_q_drag_1s = c.ekf.q_drag_1s;
  p.ekf_sigma_pos_m = c.ekf.sigma_pos_m;
  p.ekf_sigma_vel_mps = c.ekf.sigma_vel_mps;
  p.ekf_gate_nis = c.ekf.gate_nis;
  p.pl_mass_kg = 12.0;
  p.pl_thrust_n = 0.05;
  p.pl_isp_s = 220.0;
  p.pl_mode = 0;
  p.pl_min_perigee_altitude_m = c.planner.min_perigee_altitude_m;
  p.pl_max_arc_half_angle_rad = c.planner.max_arc_half_angle_rad;
  p.pl_arc_half_angle_rad = c.planner.arc_half_angle_rad;
  p.pl_start_delay_s = c.planner.start_delay_s;
  p.pl_end_margin_s = c.planner.end_margin_s;
  p.pl_min_arc_gap_s = c.planner.min_arc_gap_s;
  p.pl_energy_degree = c.planner.energy_degree;
  p.decision_lead_s = c.decision_lead_s;
  p.max_timing_shift_s = c.max_timing_shift_s;
  p.coast_decision_interval_s = c.coast_decision_interval_s;
  p.min_replan_window_s = c.min_replan_window_s;
  p.min_replan_interval_s = c.min_replan_interval_s;
  p.compensate_bias = 1;
  p.second_order_reference = 0;
  p.impulse_pointing_var_rad2 = c.impulse_pointing_var_rad2;
  p.arc_execution_sigma_rad = c.arc_execution_sigma_rad;
  p.gate_reset_count = c.gate_reset_count;
  p.averaging_interval_s = c.averaging_interval_s;
  p.phase_fit_min_span_s = c.phase_fit_min_span_s;
  p.fb_trim_damping = fb.trim_damping;
  p.fb_trim_max_dv_mps = fb.trim_max_dv_mps;
  p.fb_trim_horizon_s = fb.trim_horizon_s;
  p.fb_retarget_raan = fb.retarget_raan ? 1 : 0;
  p.fb_retarget_e = fb.retarget_e ? 1 : 0;
  p.fb_coast_phase_keeping = fb.coast_phase_keeping ? 1 : 0;
  p.fb_coast_keep_min_time_s = fb.coast_keep_min_time_s;
  p.fb_coast_keep_min_dv_mps = fb.coast_keep_min_dv_mps;
  p.fb_spread_corrections = fb.spread_corrections ? 1 : 0;
  p.trim_reserve_s = c.trim_reserve_s;
  p.trim_interval_s = c.trim_interval_s;
  p.trim_end_margin_s = c.trim_end_margin_s;
  p.trim_min_dv_mps = c.trim_min_dv_mps;
  p.dry_mass_kg = c.dry_mass_kg;
  p.have_target_e_center = 0;
  return p;
}

// The default scenario (ground/data/default_scenario.toml) with the EKF started on the truth.
LoadTargetPayload default_target() {
  LoadTargetPayload t;
  const double init[6] = {kREarth + 747.0e3, 0.0, 0.001, 98.38 * kDeg, 30.0 * kDeg, 0.0};
  const double tgt[6] = {kREarth + 750.0e3, 0.0, 0.001, 98.40 * kDeg, 30.5 * kDeg, 60.0 * kDeg};
  std::memcpy(t.initial, init, sizeof init);
  std::memcpy(t.target, tgt, sizeof tgt);
  t.window_s = 30.0 * 86400.0;
  MeanElements m{init[0], init[1], init[2], init[3], init[4], init[5]};
  QnsElements osc;
  REQUIRE(mean_to_osculating(m, &osc) == Status::kOk);
  CartesianState s;
  REQUIRE(qns_to_cartesian(osc, kMuEarth, &s) == Status::kOk);
  for (int k = 0; k < 3; ++k) {
    t.x0[k] = s.r_eci(k);
    t.x0[3 + k] = s.v_eci(k);
  }
  t.x0[8] = 1.0;
  const double diag[9] = {25, 25, 25, 2.5e-3, 2.5e-3, 2.5e-3, 3e-4, 3e-4, 0.25};
  for (int k = 0; k < 9; ++k) t.p0[k * 9 + k] = diag[k];
  return t;
}

GnssPayload fix_at(const LoadTargetPayload& t, std::int64_t t_ns) {
  GnssPayload g;
  g.t_ns = t_ns;
  // The initial state as the fix: a few seconds of motion off, enough for an EKF update or a
  // gate (the node is under test, not the filter).
  for (int k = 0; k < 3; ++k) {
    g.r_eci_m[k] = t.x0[k] + t.x0[3 + k] * static_cast<double>(t_ns) / kSec;
    g.v_eci_mps[k] = t.x0[3 + k];
  }
  return g;
}

SetModePayload mode(FswMode m) { return SetModePayload{static_cast<std::uint8_t>(m)}; }

// Boot, configure, load the target and go to the given mode.
void bring_up(Wire* w, FswMode to) {
  g_node.reset();
  REQUIRE(send(w->packet(apid::kTcLoadConfig, default_config())).status() == Status::kOk);
  REQUIRE(send(w->packet(apid::kTcLoadTarget, default_target())).status() == Status::kOk);
  if (to == FswMode::kSafe) return;
  REQUIRE(send(w->packet(apid::kTcSetMode, mode(FswMode::kStandby))).status() == Status::kOk);
  if (to == FswMode::kManeuver) {
    REQUIRE(send(w->packet(apid::kTcSetMode, mode(FswMode::kManeuver))).status() ==
            Status::kOk);
  }
  REQUIRE(g_node.mode() == to);
}

}  // namespace

TEST_CASE("mode manager: SAFE at boot, transitions only with a valid plan, SAFE always") {
  ModeManager m;
  m.reset();
  CHECK(m.mode() == FswMode::kSafe);
  CHECK_FALSE(m.thrust_allowed());
  CHECK(m.request(FswMode::kStandby, false) == Status::kTcModeRefused);
  CHECK(m.request(FswMode::kManeuver, true) == Status::kTcModeRefused);  // not from SAFE
  CHECK(m.mode() == FswMode::kSafe);
  CHECK(m.request(FswMode::kStandby, true) == Status::kOk);
  CHECK_FALSE(m.thrust_allowed());
  CHECK(m.tick_allowed());
  CHECK(m.request(FswMode::kManeuver, true) == Status::kOk);
  CHECK(m.thrust_allowed());
  CHECK_FALSE(m.load_allowed());
  CHECK(m.request(FswMode::kSafe, false) == Status::kOk);
  CHECK(m.counters().transitions == 3);
  CHECK(m.counters().refusals == 2);
}

TEST_CASE("sequence check: new, gap, duplicate, behind, and the 14-bit wrap") {
  SequenceChecker s;
  s.reset();
  bool gap = true;
  CHECK(s.check(0, 16383, &gap) == SeqVerdict::kNew);
  CHECK_FALSE(gap);
  s.accept(0, 16383);
  CHECK(s.check(0, 0, &gap) == SeqVerdict::kNew);  // wraps
  CHECK_FALSE(gap);
  CHECK(s.check(0, 16383, &gap) == SeqVerdict::kDuplicate);
  CHECK(s.check(0, 16382, &gap) == SeqVerdict::kOutOfOrder);
  CHECK(s.check(0, 5, &gap) == SeqVerdict::kNew);
  CHECK(gap);
  CHECK(s.check(1, 9, &gap) == SeqVerdict::kNew);  // slots are independent
  CHECK(s.check(kSeqSlots, 0, &gap) == SeqVerdict::kOutOfOrder);
}

TEST_CASE("fsw node: boots in SAFE and never thrusts before a plan, a target and MANEUVER") {
  Wire w;
  g_node.reset();
  const LoadTargetPayload tgt = default_target();
  // A tick in SAFE is refused and counted; nothing fires.
  Reply r = send(w.packet(apid::kGnss, fix_at(tgt, 10 * kSec)));
  ThrustCommandPayload c = cmd_of(r);
  CHECK(static_cast<Status>(c.status) == Status::kTcModeRefused);
  CHECK(c.fire == 0);
  CHECK(c.next_event_ns == std::numeric_limits<std::int64_t>::max());
  CHECK(g_node.counters().ticks_refused_mode == 1);
  // STANDBY without a plan, and a target before a configuration, are refused.
  CHECK(send(w.packet(apid::kTcSetMode, mode(FswMode::kStandby))).status() ==
        Status::kTcModeRefused);
  CHECK(send(w.packet(apid::kTcLoadTarget, tgt)).status() == Status::kTcModeRefused);
  CHECK(g_node.mode() == FswMode::kSafe);
  // Configured and planned, still SAFE; MANEUVER straight from SAFE is refused.
  CHECK(send(w.packet(apid::kTcLoadConfig, default_config())).status() == Status::kOk);
  r = send(w.packet(apid::kTcLoadTarget, tgt));
  HousekeepingPayload hk = hk_of(r);
  CHECK(static_cast<Status>(hk.status) == Status::kOk);
  CHECK(hk.plan_valid == 1);
  CHECK(hk.plan_arcs > 0);
  CHECK(hk.initial_plan_dv_mps > 30.0);  // docs/planner.md: 37.9 m/s for this scenario
  CHECK(hk.mode == static_cast<std::uint8_t>(FswMode::kSafe));
  CHECK(send(w.packet(apid::kTcSetMode, mode(FswMode::kManeuver))).status() ==
        Status::kTcModeRefused);
  // STANDBY: the tick runs, but the first arc's command is inhibited.
  REQUIRE(send(w.packet(apid::kTcSetMode, mode(FswMode::kStandby))).status() == Status::kOk);
  int fired = 0;
  for (int k = 0; k < 200 && g_node.counters().commands_inhibited == 0; ++k) {
    TimeSyncPayload ts{g_node.fsw().next_event_ns()};
    c = cmd_of(send(w.packet(apid::kTimeSync, ts)));
    REQUIRE(static_cast<Status>(c.status) == Status::kOk);
    fired += c.fire;
  }
  CHECK(fired == 0);
  CHECK(g_node.counters().commands_inhibited == 1);
  CHECK(g_node.fsw().counters().commands == 1);  // the tick did issue it
}

TEST_CASE("fsw node: MANEUVER sends the tick's thrust commands") {
  Wire w;
  bring_up(&w, FswMode::kManeuver);
  int fired = 0;
  ThrustCommandPayload c;
  for (int k = 0; k < 200 && fired == 0; ++k) {
    TimeSyncPayload ts{g_node.fsw().next_event_ns()};
    c = cmd_of(send(w.packet(apid::kTimeSync, ts)));
    REQUIRE(static_cast<Status>(c.status) == Status::kOk);
    fired += c.fire;
  }
  REQUIRE(fired == 1);
  CHECK(c.arc_index == 0);
  CHECK(c.duration_s > 0.0);
  CHECK(c.thrust_n == doctest::Approx(0.05));
  CHECK(std::hypot(c.dir_rtn[0], c.dir_rtn[1], c.dir_rtn[2]) == doctest::Approx(1.0));
  CHECK(c.t_start_ns == c.t_ns);
  ThrusterStatusPayload ts{c.arc_index, c.t_start_ns, 0, 0.0};
  CHECK(send(w.packet(apid::kThrusterStatus, ts)).status() == Status::kOk);
  CHECK(g_node.counters().thruster_failures == 1);
}

TEST_CASE("fsw node: hostile telecommands are rejected, counted, reported; the mode stays") {
  Wire w;
  bring_up(&w, FswMode::kStandby);
  const std::uint32_t rejected0 = g_node.counters().tc_rejected;
  // Unknown APID.
  Reply r = send(w.packet(0x3FF, SetModePayload{0}));
  HousekeepingPayload hk = hk_of(r);
  CHECK(static_cast<Status>(hk.status) == Status::kPktUnknownApid);
  CHECK(hk.rx_unknown_apid == 1);
  CHECK(hk.last_reject_apid == 0x3FF);
  // Bad length: a mode payload of two octets.
  SpacePacketHeader h;
  h.type = PacketType::kTelecommand;
  h.apid = apid::kTcSetMode;
  h.seq_count = w.seq[apid::kTcSetMode]++;
  const std::uint8_t two[2] = {0, 0};
  std::uint8_t buf[64];
  std::size_t n = 0;
  REQUIRE(sp_encode(h, two, 2, buf, sizeof buf, &n) == Status::kOk);
  r = send(std::vector<std::uint8_t>(buf, buf + n));
  CHECK(r.status() == Status::kPktBadPayloadLength);
  CHECK(hk_of(r).rx_bad_payload == 1);
  // Out-of-range mode.
  CHECK(send(w.packet(apid::kTcSetMode, SetModePayload{7})).status() == Status::kTcBadValue);
  // Loads outside SAFE are refused (a plan in use is never replaced in flight).
  CHECK(send(w.packet(apid::kTcLoadTarget, default_target())).status() ==
        Status::kTcModeRefused);
  CHECK(send(w.packet(apid::kTcLoadConfig, default_config())).status() ==
        Status::kTcModeRefused);
  // Wrong shutdown key.
  CHECK(send(w.packet(apid::kTcShutdown, ShutdownPayload{1234})).status() ==
        Status::kTcBadValue);
  CHECK_FALSE(g_node.shutdown_requested());
  CHECK(g_node.mode() == FswMode::kStandby);
  // In SAFE: NaN target elements and a negative window are refused and the plan is kept.
  REQUIRE(send(w.packet(apid::kTcSetMode, mode(FswMode::kSafe))).status() == Status::kOk);
  LoadTargetPayload bad = default_target();
  bad.target[0] = std::nan("");
  CHECK(send(w.packet(apid::kTcLoadTarget, bad)).status() == Status::kTcBadValue);
  bad = default_target();
  bad.window_s = -86400.0;
  CHECK(send(w.packet(apid::kTcLoadTarget, bad)).status() == Status::kTcBadValue);
  bad = default_target();
  bad.x0[3] = std::numeric_limits<double>::infinity();
  CHECK(send(w.packet(apid::kTcLoadTarget, bad)).status() == Status::kTcBadValue);
  LoadConfigPayload badc = default_config();
  badc.ekf_q_accel_m2s3 = std::nan("");
  CHECK(send(w.packet(apid::kTcLoadConfig, badc)).status() == Status::kTcBadValue);
  CHECK(g_node.plan_valid());
  CHECK(g_node.mode() == FswMode::kSafe);
  hk = g_node.housekeeping();
  CHECK(hk.tc_rejected == rejected0 + 10);
  CHECK(static_cast<Status>(hk.last_reject_status) == Status::kTcBadValue);
  // A target the planner itself refuses (here a finite but absurd u, a fuzzer finding) does
  // reach FlightSoftware::start, which drops the old plan: still SAFE, and STANDBY is refused.
  bad = default_target();
  bad.target[5] = 1e90;
  CHECK(send(w.packet(apid::kTcLoadTarget, bad)).status() == Status::kPlanBadAngle);
  bad = default_target();
  bad.window_s = 1e180;  // another finding: the window's revolution count overflowed an int
  CHECK(send(w.packet(apid::kTcLoadTarget, bad)).status() == Status::kPlanBadWindow);
  CHECK_FALSE(g_node.plan_valid());
  CHECK(send(w.packet(apid::kTcSetMode, mode(FswMode::kStandby))).status() ==
        Status::kTcModeRefused);
  CHECK(g_node.mode() == FswMode::kSafe);
  // A finite but absurd duration (a fuzzer finding: int64 ns overflow in the event arithmetic)
  // is refused by FlightSoftware::init, which leaves the node unconfigured.
  badc = default_config();
  badc.decision_lead_s = 1e300;
  CHECK(send(w.packet(apid::kTcLoadConfig, badc)).status() == Status::kFswBadConfig);
  badc = default_config();
  badc.ekf_h_max_s = 1e-15;  // another finding: a zero EKF chunk, a division by zero
  CHECK(send(w.packet(apid::kTcLoadConfig, badc)).status() == Status::kFswBadConfig);
  CHECK_FALSE(g_node.configured());
  CHECK(send(w.packet(apid::kTcLoadTarget, default_target())).status() ==
        Status::kTcModeRefused);
}

TEST_CASE("fsw node: CRC errors, duplicates, reordering and retransmissions") {
  Wire w;
  bring_up(&w, FswMode::kManeuver);
  const LoadTargetPayload tgt = default_target();
  const std::vector<std::uint8_t> p1 = w.packet(apid::kGnss, fix_at(tgt, 10 * kSec));
  const std::vector<std::uint8_t> p2 = w.packet(apid::kGnss, fix_at(tgt, 20 * kSec));
  std::vector<std::uint8_t> corrupt = p1;
  corrupt[20] ^= 0x10;
  CHECK(send(corrupt).len == 0);
  CHECK(g_node.counters().rx_crc_errors == 1);
  const Reply a = send(p1);
  REQUIRE(a.len > 0);
  const std::uint32_t offered = g_node.fsw().counters().fixes_offered;
  // A retransmission (reply lost) is answered from the cache, byte for byte, without a tick.
  const Reply again = send(p1);
  REQUIRE(again.len == a.len);
  CHECK(std::memcmp(again.buf, a.buf, a.len) == 0);
  CHECK(g_node.fsw().counters().fixes_offered == offered);
  CHECK(g_node.counters().retransmits_answered == 1);
  REQUIRE(send(p2).len > 0);
  // p1 again is now behind p2: out of order, dropped, no reply, no tick.
  CHECK(send(p1).len == 0);
  CHECK(g_node.counters().seq_out_of_order == 1);
  CHECK(g_node.fsw().counters().fixes_offered == offered + 1);
  // A gap (packets lost upstream) is counted, and the packet is accepted.
  w.seq[apid::kGnss] += 3;
  CHECK(send(w.packet(apid::kGnss, fix_at(tgt, 30 * kSec))).len > 0);
  CHECK(g_node.counters().seq_gaps == 1);
  // Telemetry packets and short datagrams are malformed for the FSW.
  const std::uint8_t tiny[3] = {0x18, 0x01, 0x00};
  std::size_t out_len = 1;
  std::uint8_t out[kSpMaxPacketSize];
  g_node.handle(tiny, sizeof tiny, out, sizeof out, &out_len);
  CHECK(out_len == 0);
  CHECK(g_node.counters().rx_malformed == 1);
}

TEST_CASE("fsw node: blob upload in segments, out-of-order segment and bad blob refused") {
  Wire w;
  g_node.reset();
  const std::uint8_t bytes[8] = {'C', 'C', 'N', 'N', 0, 1, 0, 0};
  struct Seg {
    BlobSegmentPayload hdr;
    std::uint8_t data[4];
  };
  auto seg = [&](std::uint32_t off, SeqFlags f) {
    SpacePacketHeader h;
    h.type = PacketType::kTelecommand;
    h.apid = apid::kTcBlobSegment;
    h.seq_flags = f;
    h.seq_count = w.seq[apid::kTcBlobSegment]++;
    std::uint8_t payload[14];
    std::size_t n = 0;
    BlobSegmentPayload b{8, off, 4};
    REQUIRE(encode_payload(b, payload, sizeof payload, &n) == Status::kOk);
    std::memcpy(payload + n, bytes + off, 4);
    std::vector<std::uint8_t> out(64);
    std::size_t m = 0;
    REQUIRE(sp_encode(h, payload, n + 4, out.data(), out.size(), &m) == Status::kOk);
    out.resize(m);
    return out;
  };
  CHECK(send(seg(4, SeqFlags::kLast)).status() == Status::kTcBadSegment);  // no first
  CHECK(send(seg(0, SeqFlags::kFirst)).status() == Status::kOk);
  const Reply r = send(seg(4, SeqFlags::kLast));
  // 8 octets are no valid blob: the loader's status is reported, nothing is loaded.
  CHECK(r.status() == Status::kNnBlobTruncated);
  CHECK_FALSE(g_node.blob_loaded());
  CHECK(g_node.counters().blob_segments == 3);
}

TEST_CASE("fsw node: no heap allocation while handling packets") {
  Wire w;
  const LoadTargetPayload tgt = default_target();
  std::vector<std::vector<std::uint8_t>> pkts;
  pkts.push_back(w.packet(apid::kTcLoadConfig, default_config()));
  pkts.push_back(w.packet(apid::kTcLoadTarget, tgt));
  pkts.push_back(w.packet(apid::kTcSetMode, mode(FswMode::kStandby)));
  pkts.push_back(w.packet(apid::kTcSetMode, mode(FswMode::kManeuver)));
  for (int k = 1; k <= 20; ++k) pkts.push_back(w.packet(apid::kGnss, fix_at(tgt, k * 10 * kSec)));
  pkts.push_back(w.packet(apid::kTcRequestTelemetry, RequestTelemetryPayload{}));
  pkts.push_back(w.packet(0x3FF, SetModePayload{1}));
  pkts.push_back(w.packet(apid::kTcShutdown, ShutdownPayload{kShutdownKey}));
  static std::uint8_t out[kSpMaxPacketSize];
  g_node.reset();
  std::size_t replies = 0;
  const long allocs = cubecorr_test::count_allocations([&] {
    for (const auto& p : pkts) {
      std::size_t n = 0;
      g_node.handle(p.data(), p.size(), out, sizeof out, &n);
      replies += n > 0 ? 1 : 0;
    }
  });
  CHECK(allocs == 0);
  CHECK(replies == pkts.size());
  CHECK(g_node.fsw().counters().fixes_offered == 20);
  CHECK(g_node.shutdown_requested());
}
