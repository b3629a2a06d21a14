// Trampoline so that a ground-side Python class can implement Corrector.decide (the `oracle` and
// `lstm-float` correctors, ground/oracle.py and ground/onnx_corrector.py). Ground only: it takes
// the GIL and allocates; flight correctors are C++.
//
// A Python subclass calls Corrector.__init__(self, name) and defines decide(self, inp) returning
// an Adjustment (or None for no change). inp is a copy of the tick's DecisionInput (its `plan`
// points into the FlightSoftware, valid while that lives). An exception in decide() cannot cross
// the noexcept boundary: it is caught here, its text kept in python_error, and decide returns
// kFswBadArgument, so the tick flies the plan unchanged and counts a corrector failure; the
// simulation loop checks python_error after each tick and raises it.
#pragma once

#include <pybind11/pybind11.h>

#include <string>
#include <utility>

#include "cubecorr/corrector.hpp"

namespace cubecorr::bind {

class PyCorrector : public Corrector {
 public:
  explicit PyCorrector(std::string name) : name_(std::move(name)) {}

  Status decide(const DecisionInput& in, Adjustment* out) noexcept override {
    if (out == nullptr) return Status::kFswBadArgument;
    *out = Adjustment{};
    pybind11::gil_scoped_acquire gil;
    try {
      const pybind11::function f =
          pybind11::get_override(static_cast<const Corrector*>(this), "decide");
      if (!f) {
        error_ = "Corrector subclass does not define decide()";
        return Status::kFswBadArgument;
      }
      const pybind11::object r = f(in);
      if (!r.is_none()) *out = r.cast<Adjustment>();
      return Status::kOk;
    } catch (pybind11::error_already_set& e) {
      error_ = e.what();
    } catch (const std::exception& e) {
      error_ = e.what();
    }
    return Status::kFswBadArgument;
  }

  const char* name() const noexcept override { return name_.c_str(); }
  const std::string& error() const noexcept { return error_; }
  void clear_error() noexcept { error_.clear(); }

 private:
  std::string name_;
  std::string error_;
};

}  // namespace cubecorr::bind
