#include <doctest/doctest.h>

#include <vector>

#include "alloc_counter.hpp"

namespace {
volatile double g_sink = 0.0;  // keeps the optimiser from eliding the allocations
}

// The no-heap tests are only meaningful if the counter sees allocations: prove that it does.
TEST_CASE("alloc counter: observes each heap allocation") {
  const long n = cubecorr_test::count_allocations([] {
    for (int k = 0; k < 3; ++k) {
      std::vector<double> v(100 + static_cast<std::size_t>(g_sink));
      v[0] = 1.0;
      g_sink = g_sink + v[0] - 1.0;
    }
  });
  CHECK(n == 3);
}
