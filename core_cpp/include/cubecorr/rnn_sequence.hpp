// A sequence call built on steps, shared by the fixed-point and the float engines.
#pragma once

#include <cstddef>

#include "cubecorr/status.hpp"

namespace cubecorr::nn {

// Runs net.step over `steps` rows of xs (row stride nx) into ys (row stride ny); stops at the
// first non-ok step and returns its status. The loop is bounded by `steps`.
template <typename Net>
Status run_sequence(Net& net, const double* xs, const std::size_t steps, const std::size_t nx,
                    double* ys, const std::size_t ny) {
  if (!net.loaded()) return Status::kNnNotLoaded;
  if (steps > 0 && (xs == nullptr || ys == nullptr)) return Status::kNnBadShape;
  for (std::size_t t = 0; t < steps; ++t) {
    const Status s = net.step(xs + t * nx, nx, ys + t * ny, ny);
    if (!ok(s)) return s;
  }
  return Status::kOk;
}

}  // namespace cubecorr::nn
