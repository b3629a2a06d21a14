// One processor-in-the-loop case: a flight blob and a feature sequence generated on the host by
// tools/pil.py, which writes pil_golden.h (arrays of these) into its build directory.
#pragma once

#include <cstddef>
#include <cstdint>

namespace pil {

struct Case {
  const char* name;
  const std::uint8_t* blob;  // flight blob bytes (in flash)
  std::size_t blob_size;
  int steps;                 // rows of xs
  int nx;                    // features per row
  int ny;                    // outputs per step
  const double* xs;          // steps x nx, row-major
  const char* step_name;     // timing key of step(): lstm_step_fixed or gru_step_fixed
};

}  // namespace pil
