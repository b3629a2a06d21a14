// doctest entry point, plus the global allocation counter that the "no heap after init" tests
// read. Replacing the global operator new is the standard way to observe every heap allocation
// in the process (ISO C++17 [replacement.functions]).
#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <doctest/doctest.h>

#include <cstdlib>
#include <new>

#include "alloc_counter.hpp"

namespace cubecorr_test {
std::atomic<long> g_allocations{0};
}

void* operator new(std::size_t n) {
  cubecorr_test::g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) { return operator new(n); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
