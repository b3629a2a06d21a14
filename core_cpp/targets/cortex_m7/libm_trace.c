/* libm call trace for the planner + tick image (docs/pil.md, "libm"): linked into a second
 * image of the same objects with -Wl,--wrap=<fn> for the libm functions the flight core calls
 * whose results IEEE 754 does not fix (sin ... pow; sqrt, fmod, remainder, floor, ceil and
 * round are exact and left out). While the runner has tracing on, every call prints its
 * arguments and newlib's result as IEEE bits; ground/pil_fsw.py evaluates glibc on the same
 * arguments and counts the calls whose bits differ. The timed image is linked without it. */
#include <stdint.h>
#include <stdio.h>
#include <string.h>

static int g_on;

void pil_trace_enable(int on);
void pil_trace_enable(int on) { g_on = on; }

static void hex(double v) {
  uint64_t b;
  memcpy(&b, &v, sizeof b);
  printf(" %08lx%08lx", (unsigned long)(uint32_t)(b >> 32), (unsigned long)(uint32_t)b);
}

static void line1(const char* fn, double a, double r) {
  printf("PIL libm %s", fn);
  hex(a);
  hex(r);
  printf("\n");
}

static void line2(const char* fn, double a, double b, double r) {
  printf("PIL libm %s", fn);
  hex(a);
  hex(b);
  hex(r);
  printf("\n");
}

#define WRAP1(fn)                      \
  double __real_##fn(double);          \
  double __wrap_##fn(double a);        \
  double __wrap_##fn(double a) {       \
    const double r = __real_##fn(a);   \
    if (g_on) line1(#fn, a, r);        \
    return r;                          \
  }
#define WRAP2(fn)                              \
  double __real_##fn(double, double);          \
  double __wrap_##fn(double a, double b);      \
  double __wrap_##fn(double a, double b) {     \
    const double r = __real_##fn(a, b);        \
    if (g_on) line2(#fn, a, b, r);             \
    return r;                                  \
  }

WRAP1(sin)
WRAP1(cos)
WRAP1(atan)
WRAP1(asin)
WRAP1(acos)
WRAP1(exp)
WRAP1(log)
WRAP2(atan2)
WRAP2(hypot)
WRAP2(pow)
