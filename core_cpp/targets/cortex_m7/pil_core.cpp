// Processor-in-the-loop runner for the float flight core on a Cortex-M7 (QEMU mps2-an500),
// driven by ground/pil_core.py (docs/pil.md). The generated header pil_core_golden.h holds an
// EKF scenario made on the host (configuration, x0, P0, and per cycle the time, the commanded
// thrust and the GNSS fix). The runner does the same predict + update_gnss cycles as the host
// and prints every state and the final covariance as IEEE bit patterns, and the SysTick count
// of each cycle (instructions = ticks x 40, pil_timing.hpp). ground/pil_core.py compares them
// with the host module's run of the same cycles, bit for bit.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <new>

#include "cubecorr/ekf.hpp"
#include "cubecorr/status.hpp"
#include "pil_core_golden.h"
#include "pil_timing.hpp"

namespace {

using cubecorr::Ekf;

void print_bits(const char* what, int k, int i, double v) {
  std::uint64_t bits;
  std::memcpy(&bits, &v, sizeof bits);
  std::printf("PIL %s %d %d %08lx%08lx\n", what, k, i,
              static_cast<unsigned long>(static_cast<std::uint32_t>(bits >> 32)),
              static_cast<unsigned long>(static_cast<std::uint32_t>(bits)));
}

// Ekf has non-zero default member initialisers (the configuration), so it is constructed at
// start-up into .bss storage, as the FixedRnn of pil_main.cpp.
alignas(Ekf) std::uint8_t g_ekf_storage[sizeof(Ekf)];

int run_ekf() {
  Ekf& ekf = *new (g_ekf_storage) Ekf();
  cubecorr::Status s = ekf.init(pil_core::ekf_config());
  if (ok(s)) s = ekf.reset(pil_core::ekf_x0(), pil_core::ekf_p0(), 0);
  if (!ok(s)) {
    std::printf("PIL error ekf init/reset: %s\n", cubecorr::status_message(s));
    return 1;
  }
  pil::Timing t_cycle, t_predict, t_update;
  for (int k = 0; k < pil_core::kEkfCycles; ++k) {
    const double* u = pil_core::kEkfThrust + 3 * k;
    const double* z = pil_core::kEkfMeas + 6 * k;
    const cubecorr::GnssMeasurement m{pil_core::kEkfTns[k], cubecorr::Vec3(z[0], z[1], z[2]),
                                      cubecorr::Vec3(z[3], z[4], z[5])};
    const std::uint32_t t0 = pil::now();
    const cubecorr::Status sp =
        ekf.predict(pil_core::kEkfTns[k], cubecorr::Vec3(u[0], u[1], u[2]));
    const std::uint32_t t1 = pil::now();
    const cubecorr::Status su = ekf.update_gnss(m);
    const std::uint32_t t2 = pil::now();
    t_predict.add(pil::elapsed(t0, t1));
    t_update.add(pil::elapsed(t1, t2));
    t_cycle.add(pil::elapsed(t0, t2));
    if (!ok(sp) || !ok(su)) {
      std::printf("PIL error ekf cycle %d: %s / %s\n", k, cubecorr::status_message(sp),
                  cubecorr::status_message(su));
      return 1;
    }
    for (int i = 0; i < cubecorr::kEkfStateDim; ++i) print_bits("ekf_x", k, i, ekf.state()(i));
  }
  const auto& p = ekf.covariance();
  for (int i = 0; i < cubecorr::kEkfStateDim * cubecorr::kEkfStateDim; ++i) {
    print_bits("ekf_p", pil_core::kEkfCycles - 1, i,
               p(i / cubecorr::kEkfStateDim, i % cubecorr::kEkfStateDim));
  }
  t_cycle.print("ekf", "ekf_cycle");
  t_predict.print("ekf", "ekf_predict");
  t_update.print("ekf", "ekf_update");
  return 0;
}

// The libm functions the EKF calls, on the golden arguments: the host compares them with
// glibc's (Python's math module) to show where the float results can part.
void libm_probe() {
  for (int k = 0; k < pil_core::kProbeArgs; ++k) {
    const double a = pil_core::kProbe[k];
    print_bits("libm_sin", k, 0, std::sin(a));
    print_bits("libm_cos", k, 0, std::cos(a));
    print_bits("libm_exp", k, 0, std::exp(-std::fabs(a) * 8.0));
  }
}

}  // namespace

int main() {
  pil::paint_stack();
  pil::systick_start();
  const int rc = run_ekf();
  libm_probe();
  std::printf("PIL stack_bytes=%lu\n", static_cast<unsigned long>(pil::stack_used()));
  std::printf("PIL done rc=%d\n", rc);
  return rc;
}
