// Processor-in-the-loop runner for the planner and the full flight-software tick on a Cortex-M7
// (QEMU mps2-an500), driven by ground/pil_fsw.py (docs/pil.md). The generated header
// pil_fsw_golden.h holds the default scenario's plan request and planner configuration, the
// tick configuration of `cubecorr simulate --controller lstm`, the shipped LSTM flight blob,
// the EKF's x0 / P0 and a closed-loop tick stream recorded on the host (times and GNSS fixes).
//
//   1. plan_solve: Planner::plan, kPlanReps solves, every double of the plan printed as IEEE
//      bits (the field list comes from the header, so host and target print the same fields).
//   2. fsw_tick: NnCorrector + FlightSoftware, start(), then every tick of the stream: its
//      catch-up slices (FlightSoftware::tick calls, fsw_tick.hpp) back to back, each timed on
//      its own; after each tick the EKF state, and the command when an arc starts.
//      At the end the counters and the covariance.
//
// The Planner + Plan of step 1 and the NnCorrector of step 2 share one statically placed arena
// (step 1 is over before step 2 starts), so the image's RAM is the flight configuration's:
// the FlightSoftware (EKF, planner, plan buffers) and the corrector (its FixedRnn).
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <new>

#include "cubecorr/fsw_tick.hpp"
#include "cubecorr/nn_corrector.hpp"
#include "cubecorr/planner.hpp"
#include "cubecorr/status.hpp"
#include "pil_fsw_golden.h"
#include "pil_timing.hpp"

// libm_trace.c, linked only into the trace image (pil_fsw_trace.elf): null in the timed one.
extern "C" void pil_trace_enable(int on) __attribute__((weak));

namespace {

void trace(bool on) {
  if (pil_trace_enable != nullptr) pil_trace_enable(on ? 1 : 0);
}

using cubecorr::FlightSoftware;
using cubecorr::NnCorrector;
using cubecorr::Plan;
using cubecorr::Planner;

std::uint64_t bits_of(double v) {
  std::uint64_t b;
  std::memcpy(&b, &v, sizeof b);
  return b;
}

void print_hex(double v) {
  const std::uint64_t b = bits_of(v);
  std::printf(" %08lx%08lx", static_cast<unsigned long>(static_cast<std::uint32_t>(b >> 32)),
              static_cast<unsigned long>(static_cast<std::uint32_t>(b)));
}

struct PlanStage {
  Planner planner;
  Plan plan;
};
constexpr std::size_t kArena =
    sizeof(NnCorrector) > sizeof(PlanStage) ? sizeof(NnCorrector) : sizeof(PlanStage);
constexpr std::size_t kArenaAlign =
    alignof(NnCorrector) > alignof(PlanStage) ? alignof(NnCorrector) : alignof(PlanStage);
alignas(kArenaAlign) std::uint8_t g_arena[kArena];
alignas(FlightSoftware) std::uint8_t g_fsw_storage[sizeof(FlightSoftware)];

int run_plan() {
  PlanStage& st = *new (g_arena) PlanStage();
  cubecorr::Status s = st.planner.init(pil_fsw::planner_config());
  if (!ok(s)) {
    std::printf("PIL error planner init: %s\n", cubecorr::status_message(s));
    return 1;
  }
  const cubecorr::PlanRequest req = pil_fsw::plan_request();
  pil::Timing t_plan;
  for (int r = 0; r < pil_fsw::kPlanReps; ++r) {
    trace(r == 0);
    const std::uint32_t t0 = pil::now();
    s = st.planner.plan(req, &st.plan);
    t_plan.add(pil::elapsed(t0, pil::now()));
    trace(false);
    if (!ok(s)) {
      std::printf("PIL error plan: %s\n", cubecorr::status_message(s));
      return 1;
    }
  }
  pil_fsw::emit_plan(st.plan, [](int k, double v) {
    std::printf("PIL plan %d", k);
    print_hex(v);
    std::printf("\n");
  });
  pil_fsw::emit_plan_ints(st.plan, [](const char* f, long v) {
    std::printf("PIL plan_int %s %ld\n", f, v);
  });
  t_plan.print("fsw", "plan_solve");
  st.~PlanStage();
  return 0;
}

int run_ticks() {
  NnCorrector& nn = *new (g_arena) NnCorrector();
  FlightSoftware& fsw = *new (g_fsw_storage) FlightSoftware();
  pil::Timing t_init, t_start, t_tick;
  std::uint32_t t0 = pil::now();
  cubecorr::Status s = nn.init(pil_fsw::kBlob, pil_fsw::kBlobSize, pil_fsw::nn_config());
  if (ok(s)) s = fsw.init(pil_fsw::fsw_config(), &nn);
  t_init.add(pil::elapsed(t0, pil::now()));
  if (!ok(s)) {
    std::printf("PIL error fsw init: %s\n", cubecorr::status_message(s));
    return 1;
  }
  t0 = pil::now();
  s = fsw.start(pil_fsw::plan_request(), pil_fsw::ekf_x0(), pil_fsw::ekf_p0(), 0);
  t_start.add(pil::elapsed(t0, pil::now()));
  if (!ok(s)) {
    std::printf("PIL error fsw start: %s\n", cubecorr::status_message(s));
    return 1;
  }
  for (int k = 0; k < pil_fsw::kTicks; ++k) {
    const double* z = pil_fsw::kFix + 6 * k;
    const cubecorr::GnssMeasurement fix{pil_fsw::kTns[k], cubecorr::Vec3(z[0], z[1], z[2]),
                                        cubecorr::Vec3(z[3], z[4], z[5])};
    cubecorr::ThrustCommand cmd{};
    trace(pil_fsw::kTraced[k] != 0);
    if (pil_fsw::kTraced[k] != 0) std::printf("PIL trace_tick %d\n", k);
    // One golden tick = its catch-up slices back to back at the same time (tick_complete),
    // each timed on its own: the budget is per call.
    int slices = 0;
    for (; slices < cubecorr::kFswMaxSlices; ++slices) {
      t0 = pil::now();
      s = fsw.tick(pil_fsw::kTns[k], slices == 0 && pil_fsw::kHasFix[k] ? &fix : nullptr, &cmd);
      const std::uint32_t dt = pil::elapsed(t0, pil::now());
      t_tick.add(dt);
      std::printf("PIL tt %d %d %lu\n", k, slices, static_cast<unsigned long>(dt));
      if (!ok(s) || !fsw.catching_up()) break;
    }
    trace(false);
    // The golden stream holds ticks the host refused (a gap over kFswMaxPredictChunks): the
    // target must refuse exactly those, with the same status, and nothing else.
    const bool refused = s == cubecorr::Status::kFswGapTooLong;
    if ((!ok(s) && !refused) || refused != (pil_fsw::kRefused[k] != 0)) {
      std::printf("PIL error tick %d: %s\n", k, cubecorr::status_message(s));
      return 1;
    }
    std::printf("PIL x %d", k);
    for (int i = 0; i < cubecorr::kEkfStateDim; ++i) print_hex(fsw.ekf().state()(i));
    std::printf("\n");
    if (cmd.fire) {
      // newlib-nano's printf has no %lld: the int64 as 16 hex digits (two's complement).
      const auto t = static_cast<std::uint64_t>(cmd.t_start_ns);
      std::printf("PIL cmd %d %08lx%08lx", k, static_cast<unsigned long>(t >> 32),
                  static_cast<unsigned long>(t & 0xFFFFFFFFu));
      pil_fsw::emit_cmd(cmd, [](int, double v) { print_hex(v); });
      std::printf("\n");
    }
  }
  pil_fsw::emit_counters(fsw.counters(), [](const char* f, unsigned long v) {
    std::printf("PIL counter %s %lu\n", f, v);
  });
  const auto& p = fsw.ekf().covariance();
  for (int i = 0; i < cubecorr::kEkfStateDim * cubecorr::kEkfStateDim; ++i) {
    std::printf("PIL p %d", i);
    print_hex(p(i / cubecorr::kEkfStateDim, i % cubecorr::kEkfStateDim));
    std::printf("\n");
  }
  t_init.print("fsw", "fsw_init");
  t_start.print("fsw", "fsw_start");
  t_tick.print("fsw", "fsw_tick_all");
  return 0;
}

}  // namespace

int main() {
  pil::paint_stack();
  pil::systick_start();
  std::printf("PIL sizeof flight_software=%lu\n",
              static_cast<unsigned long>(sizeof(FlightSoftware)));
  std::printf("PIL sizeof nn_corrector=%lu\n", static_cast<unsigned long>(sizeof(NnCorrector)));
  std::printf("PIL sizeof planner=%lu\n", static_cast<unsigned long>(sizeof(Planner)));
  std::printf("PIL sizeof plan=%lu\n", static_cast<unsigned long>(sizeof(Plan)));
  int rc = run_plan();
  if (rc == 0) rc = run_ticks();
  std::printf("PIL stack_bytes=%lu\n", static_cast<unsigned long>(pil::stack_used()));
  std::printf("PIL done rc=%d\n", rc);
  return rc;
}
