// Processor-in-the-loop runner for the flight core on a Cortex-M7 (QEMU mps2-an500), driven by
// tools/pil.py (docs/pil.md). For every case of the generated header pil_golden.h (a flight
// blob and an input sequence produced on the host), it loads the blob into a statically placed
// FixedRnn and runs the sequence twice from the zero state:
//   pass 1: step()              (double features in, double outputs out; the flight call)
//   pass 2: quantize() + step_q() (int16 steps in, head accumulators out)
// It prints every output (the doubles as their IEEE bit patterns), CRC-32s of the final h and c
// state, and SysTick counts per function, then returns 0 (the startup exits via semihosting).
//
// Counting and stack painting: pil_timing.hpp, shared with the float-core runner pil_core.cpp.
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <new>

#include "cubecorr/crc32.hpp"
#include "cubecorr/lstm_fixed.hpp"
#include "cubecorr/status.hpp"
#include "pil_golden.h"
#include "pil_timing.hpp"

namespace {

using cubecorr::nn::FixedRnn;
using pil::elapsed;
using pil::now;
using pil::paint_stack;
using pil::stack_used;
using pil::systick_start;
using pil::Timing;

// Every network lives in the same statically placed object (~0.4 MB: weights in the kernels'
// layout plus state). A plain `static FixedRnn` would land in .data, with a 0.4 MB initialiser
// image in flash, because some members have non-zero default initialisers (BlobHeader's cell and
// dtype); constructing it at start-up into .bss storage costs one 0.4 MB clear instead.
alignas(FixedRnn) std::uint8_t g_net_storage[sizeof(FixedRnn)];
FixedRnn* g_net_ptr = nullptr;
double g_y[pil::kMaxOutput];
std::int64_t g_yq[pil::kMaxOutput];
std::int16_t g_xq[pil::kMaxInput];
std::int16_t g_state[cubecorr::nn::kMaxLayers * cubecorr::nn::kMaxHidden];

// Decimal int64 without printf's %lld (not every newlib printf has long long support; int16
// blobs' head accumulators exceed 32 bits). buf holds at least 21 characters.
const char* format_i64(const std::int64_t v, char* buf) {
  char tmp[21];
  int n = 0;
  // Magnitude as unsigned: well defined for INT64_MIN too.
  std::uint64_t u = v < 0 ? 0u - static_cast<std::uint64_t>(v) : static_cast<std::uint64_t>(v);
  do {
    tmp[n++] = static_cast<char>('0' + u % 10u);
    u /= 10u;
  } while (u != 0u && n < 20);
  int k = 0;
  if (v < 0) buf[k++] = '-';
  while (n > 0) buf[k++] = tmp[--n];
  buf[k] = '\0';
  return buf;
}

std::uint32_t state_crc(const FixedRnn& n, bool cell) {
  const auto& h = n.header();
  int k = 0;
  for (int l = 0; l < h.layers; ++l) {
    for (int j = 0; j < h.hidden_size; ++j) g_state[k++] = cell ? n.c(l, j) : n.h(l, j);
  }
  return cubecorr::crc32(reinterpret_cast<const std::uint8_t*>(g_state),
                         static_cast<std::size_t>(k) * sizeof(std::int16_t));
}

void print_state(const char* cs, const char* pass, const FixedRnn& n) {
  std::printf("PIL state %s %s h_crc=%08lx c_crc=%08lx\n", cs, pass,
              static_cast<unsigned long>(state_crc(n, false)),
              static_cast<unsigned long>(state_crc(n, true)));
}

int run_case(const pil::Case& cs) {
  FixedRnn& g_net = *g_net_ptr;
  std::printf("PIL case %s steps=%d nx=%d ny=%d blob_bytes=%lu\n", cs.name, cs.steps, cs.nx, cs.ny,
              static_cast<unsigned long>(cs.blob_size));
  Timing t_load, t_reset, t_step, t_quant, t_step_q, t_empty;
  std::uint32_t t0 = now();
  const cubecorr::Status s = g_net.load(cs.blob, cs.blob_size);
  t_load.add(elapsed(t0, now()));
  if (!cubecorr::ok(s)) {
    std::printf("PIL error %s load: %s\n", cs.name, cubecorr::status_message(s));
    return 1;
  }
  for (int r = 0; r < 16; ++r) {  // the cost of a timed region that holds nothing
    t0 = now();
    t_empty.add(elapsed(t0, now()));
  }
  const auto nx = static_cast<std::size_t>(cs.nx);
  const auto ny = static_cast<std::size_t>(cs.ny);

  // Pass 1: step() on double features.
  t0 = now();
  g_net.reset();
  t_reset.add(elapsed(t0, now()));
  for (int k = 0; k < cs.steps; ++k) {
    t0 = now();
    const cubecorr::Status st = g_net.step(cs.xs + k * cs.nx, nx, g_y, ny);
    t_step.add(elapsed(t0, now()));
    if (!cubecorr::ok(st)) {
      std::printf("PIL error %s step %d: %s\n", cs.name, k, cubecorr::status_message(st));
      return 1;
    }
    for (int o = 0; o < cs.ny; ++o) {
      std::uint64_t bits;
      std::memcpy(&bits, &g_y[o], sizeof bits);
      std::printf("PIL y %s %d %d %08lx%08lx\n", cs.name, k, o,
                  static_cast<unsigned long>(bits >> 32), static_cast<unsigned long>(bits));
    }
  }
  print_state(cs.name, "step", g_net);

  // Pass 2: quantize() + step_q() on int16 steps.
  g_net.reset();
  for (int k = 0; k < cs.steps; ++k) {
    t0 = now();
    cubecorr::Status st = g_net.quantize(cs.xs + k * cs.nx, nx, g_xq);
    t_quant.add(elapsed(t0, now()));
    t0 = now();
    if (cubecorr::ok(st)) st = g_net.step_q(g_xq, nx, g_yq, ny);
    t_step_q.add(elapsed(t0, now()));
    if (!cubecorr::ok(st)) {
      std::printf("PIL error %s step_q %d: %s\n", cs.name, k, cubecorr::status_message(st));
      return 1;
    }
    for (int o = 0; o < cs.ny; ++o) {
      char digits[24];
      std::printf("PIL acc %s %d %d %s\n", cs.name, k, o, format_i64(g_yq[o], digits));
    }
  }
  print_state(cs.name, "step_q", g_net);

  t_load.print(cs.name, "load");
  t_reset.print(cs.name, "reset");
  t_step.print(cs.name, cs.step_name);
  t_quant.print(cs.name, "quantize");
  t_step_q.print(cs.name, "lstm_step_q");
  t_empty.print(cs.name, "empty");
  return 0;
}

}  // namespace

int main() {
  paint_stack();
  systick_start();
  std::uint32_t t0 = now();
  g_net_ptr = new (g_net_storage) FixedRnn();
  const std::uint32_t t_ctor = elapsed(t0, now());
  std::printf("PIL time all construct reps=1 ticks_total=%lu ticks_min=%lu ticks_max=%lu\n",
              static_cast<unsigned long>(t_ctor), static_cast<unsigned long>(t_ctor),
              static_cast<unsigned long>(t_ctor));
  std::printf("PIL sizeof_fixed_rnn=%lu\n", static_cast<unsigned long>(sizeof(FixedRnn)));
  std::printf("PIL start cases=%d\n", pil::kNumCases);
  int rc = 0;
  for (int c = 0; c < pil::kNumCases && rc == 0; ++c) rc = run_case(pil::kCases[c]);
  std::printf("PIL stack_bytes=%lu\n", static_cast<unsigned long>(stack_used()));
  std::printf("PIL done rc=%d\n", rc);
  return rc;
}
