// Counts every call of the global operator new in the test binary (see main.cpp).
#pragma once

#include <atomic>

namespace cubecorr_test {

extern std::atomic<long> g_allocations;

// Number of heap allocations made while fn runs.
template <typename Fn>
long count_allocations(Fn&& fn) {
  const long before = g_allocations.load();
  fn();
  return g_allocations.load() - before;
}

}  // namespace cubecorr_test
