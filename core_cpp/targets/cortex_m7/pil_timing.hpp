// SysTick instruction counting and stack painting shared by the PIL runners (docs/pil.md).
// SysTick on the processor clock (CSR = 5) is a 24-bit down counter; with QEMU's -icount
// shift=0 one guest instruction is 1 ns of virtual time and the board's 25 MHz SysTick ticks
// once per 40 instructions (../../../../shared/DESIGN.md). Every timed region is far below
// 2^24 ticks, so one wrap is resolved by the modulo.
//
// Compiled for the host (a runner's outputs checked off the target), the timing and stack
// functions are stubs that read 0.
#pragma once

#include <cstdint>
#include <cstdio>

#if defined(__arm__)
extern "C" std::uint32_t _sstack, _estack;
#endif

namespace pil {

#if defined(__arm__)
inline volatile std::uint32_t* const kSystCsr = reinterpret_cast<volatile std::uint32_t*>(0xE000E010u);
inline volatile std::uint32_t* const kSystRvr = reinterpret_cast<volatile std::uint32_t*>(0xE000E014u);
inline volatile std::uint32_t* const kSystCvr = reinterpret_cast<volatile std::uint32_t*>(0xE000E018u);
inline constexpr std::uint32_t kStackPaint = 0xA5C3A5C3u;

inline void systick_start() {
  *kSystRvr = 0x00FFFFFFu;
  *kSystCvr = 0u;
  *kSystCsr = 5u;  // ENABLE | CLKSOURCE = processor clock, no interrupt
}
inline std::uint32_t now() { return *kSystCvr; }
inline std::uint32_t elapsed(std::uint32_t t0, std::uint32_t t1) {
  return (t0 - t1) & 0x00FFFFFFu;  // down counter
}

inline void paint_stack() {
  std::uint32_t here;
  const auto limit = reinterpret_cast<std::uintptr_t>(&here) - 256;  // below the live frame
  for (std::uint32_t* p = &_sstack; reinterpret_cast<std::uintptr_t>(p) < limit; ++p) {
    *p = kStackPaint;
  }
}

inline std::uint32_t stack_used() {
  const std::uint32_t* p = &_sstack;
  while (p < &_estack && *p == kStackPaint) ++p;
  return static_cast<std::uint32_t>(reinterpret_cast<std::uintptr_t>(&_estack) -
                                    reinterpret_cast<std::uintptr_t>(p));
}
#else
inline void systick_start() {}
inline std::uint32_t now() { return 0u; }
inline std::uint32_t elapsed(std::uint32_t, std::uint32_t) { return 0u; }
inline void paint_stack() {}
inline std::uint32_t stack_used() { return 0u; }
#endif

struct Timing {
  std::uint32_t reps{0};
  std::uint64_t total{0};
  std::uint32_t min{0xFFFFFFFFu};
  std::uint32_t max{0};
  void add(std::uint32_t t) {
    ++reps;
    total += t;
    if (t < min) min = t;
    if (t > max) max = t;
  }
  void print(const char* cs, const char* fn) const {
    std::printf("PIL time %s %s reps=%lu ticks_total=%lu ticks_min=%lu ticks_max=%lu\n", cs, fn,
                static_cast<unsigned long>(reps), static_cast<unsigned long>(total),
                static_cast<unsigned long>(min), static_cast<unsigned long>(max));
  }
};

}  // namespace pil
