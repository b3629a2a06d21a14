// Inference core: FixedRnn (lstm_fixed.hpp), FloatRnn (rnn_float.hpp), the flight blob checks
// (flight_blob.hpp) and the Q-format tables (fixed_point.hpp). A non-ok Status from load/step
// raises InputError with the status message; the typed API over this is flight/inference.py.
//
// The networks are large objects (~350 KB fixed, ~1.4 MB float at the kMax* capacities), so each
// Python object owns one allocated once at construction; nothing is allocated per step.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>
#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>  // the bandwidth probe's AVX2 form
#endif

#include "bind_common.hpp"
#include "cubecorr/crc32.hpp"
#include "cubecorr/fixed_point.hpp"
#include "cubecorr/flight_blob.hpp"
#include "cubecorr/lstm_fixed.hpp"
#include "cubecorr/rnn_float.hpp"

namespace py = pybind11;

namespace cubecorr::bind {

namespace {

using nn::FixedRnn;
using nn::FloatRnn;
using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;
using I16Array = py::array_t<std::int16_t, py::array::c_style>;

const std::uint8_t* bytes_ptr(const std::string& s) {
  return reinterpret_cast<const std::uint8_t*>(s.data());
}

template <typename Net>
const nn::BlobHeader& loaded_header(const Net& net, const char* where) {
  if (!net.loaded()) raise_if_error(Status::kNnNotLoaded, where);
  return net.header();
}

template <typename Net>
py::array_t<double> step_py(Net& net, const Array& x, const char* where) {
  const nn::BlobHeader& h = loaded_header(net, where);
  if (x.ndim() != 1 || x.shape(0) != h.input_size) {
    throw InputError(std::string(where) + ": x must have shape (" +
                     std::to_string(h.input_size) + ",) (the blob's input_size)");
  }
  py::array_t<double> y(h.output_size);
  raise_if_error(net.step(x.data(), static_cast<std::size_t>(h.input_size), y.mutable_data(),
                          static_cast<std::size_t>(h.output_size)),
                 where);
  return y;
}

template <typename Net>
py::array_t<double> run_py(Net& net, const Array& xs, const char* where) {
  const nn::BlobHeader& h = loaded_header(net, where);
  if (xs.ndim() != 2 || xs.shape(1) != h.input_size) {
    throw InputError(std::string(where) + ": xs must have shape (T, " +
                     std::to_string(h.input_size) + ") (the blob's input_size)");
  }
  const py::ssize_t steps = xs.shape(0);
  py::array_t<double> ys({steps, static_cast<py::ssize_t>(h.output_size)});
  raise_if_error(net.run(xs.data(), static_cast<std::size_t>(steps),
                         static_cast<std::size_t>(h.input_size), ys.mutable_data(),
                         static_cast<std::size_t>(h.output_size)),
                 where);
  return ys;
}

// Benchmark: n steps in one native loop, cycling over the rows of xs; returns the loop's wall
// time [s] (steady_clock), so no Python overhead is inside the figure.
template <typename Net>
double time_steps_py(Net& net, const long n, const Array& xs, const char* where) {
  const nn::BlobHeader& h = loaded_header(net, where);
  if (n < 1 || xs.ndim() != 2 || xs.shape(0) < 1 || xs.shape(1) != h.input_size) {
    throw InputError(std::string(where) + ": need n >= 1 and xs of shape (T >= 1, " +
                     std::to_string(h.input_size) + ")");
  }
  const std::size_t rows = static_cast<std::size_t>(xs.shape(0));
  const std::size_t nx = static_cast<std::size_t>(h.input_size);
  const std::size_t ny = static_cast<std::size_t>(h.output_size);
  const double* x = xs.data();
  double y[nn::kMaxOutput] = {};
  Status worst = Status::kOk;
  double elapsed = 0.0;
  {
    py::gil_scoped_release release;
    const auto t0 = std::chrono::steady_clock::now();
    for (long k = 0; k < n; ++k) {
      const Status s = net.step(x + (static_cast<std::size_t>(k) % rows) * nx, nx, y, ny);
      if (!ok(s)) worst = s;
    }
    const auto t1 = std::chrono::steady_clock::now();
    elapsed = std::chrono::duration<double>(t1 - t0).count();
  }
  raise_if_error(worst, where);
  return elapsed;
}

template <typename Net, typename T>
py::array_t<T> state_py(const Net& net, const bool cell, const char* where) {
  const nn::BlobHeader& h = loaded_header(net, where);
  py::array_t<T> s({static_cast<py::ssize_t>(h.layers), static_cast<py::ssize_t>(h.hidden_size)});
  auto v = s.template mutable_unchecked<2>();
  for (int l = 0; l < h.layers; ++l) {
    for (int k = 0; k < h.hidden_size; ++k) v(l, k) = cell ? net.c(l, k) : net.h(l, k);
  }
  return s;
}

py::dict header_dict(const nn::BlobHeader& h) {
  py::dict d;
  d["version"] = h.version;
  d["total_size"] = h.total_size;
  d["cell"] = h.cell == nn::CellType::kLstm ? "lstm" : "gru";
  d["dtype"] = h.dtype == nn::WeightType::kInt8 ? "int8"
               : h.dtype == nn::WeightType::kInt16 ? "int16" : "float32";
  d["layers"] = h.layers;
  d["input_size"] = h.input_size;
  d["hidden_size"] = h.hidden_size;
  d["output_size"] = h.output_size;
  d["head_relu"] = h.head_relu;
  d["linear_before_reset"] = h.linear_before_reset;
  d["int16_input_weights"] = h.int16_input_weights;
  std::vector<int> cf;
  for (int l = 0; l < h.layers; ++l) cf.push_back(h.cell_frac[l]);
  d["cell_frac"] = cf;
  return d;
}

py::array_t<std::int16_t> table_py(const std::int32_t (&t)[nn::kTableIntervals + 1]) {
  py::array_t<std::int16_t> a(nn::kTableIntervals + 1);
  for (int k = 0; k <= nn::kTableIntervals; ++k) a.mutable_at(k) = static_cast<std::int16_t>(t[k]);
  return a;
}

// Sum of n words: the read-bandwidth probe of _nn_bench_stream (the memory floor of a step).
std::uint64_t stream_sum_plain(const std::uint64_t* p, const std::size_t n) {
  std::uint64_t a = 0;
  for (std::size_t k = 0; k < n; ++k) a += p[k];
  return a;
}
#if defined(__x86_64__) && defined(__GNUC__)
__attribute__((target("avx512f,prefer-vector-width=512"))) std::uint64_t stream_sum_avx512(
    const std::uint64_t* p, const std::size_t n) {
  std::uint64_t a = 0;
  for (std::size_t k = 0; k < n; ++k) a += p[k];
  return a;
}
// AVX2 hosts: four independent 256-bit accumulators, so that the probe is bound by the memory
// hierarchy and not by its own add chain (the baseline SSE2 loop above reads 16 bytes per
// dependent add: 48 GB/s on a 3.1 GHz Zen 3, half of what its L2 delivers).
__attribute__((target("avx2"))) std::uint64_t stream_sum_avx2(const std::uint64_t* p,
                                                               const std::size_t n) {
  __m256i a0 = _mm256_setzero_si256(), a1 = a0, a2 = a0, a3 = a0;
  std::size_t k = 0;
  for (; k + 16 <= n; k += 16) {
    a0 = _mm256_add_epi64(a0, _mm256_load_si256(reinterpret_cast<const __m256i*>(p + k)));
    a1 = _mm256_add_epi64(a1, _mm256_load_si256(reinterpret_cast<const __m256i*>(p + k + 4)));
    a2 = _mm256_add_epi64(a2, _mm256_load_si256(reinterpret_cast<const __m256i*>(p + k + 8)));
    a3 = _mm256_add_epi64(a3, _mm256_load_si256(reinterpret_cast<const __m256i*>(p + k + 12)));
  }
  alignas(32) std::uint64_t lanes[4];
  _mm256_store_si256(reinterpret_cast<__m256i*>(lanes),
                     _mm256_add_epi64(_mm256_add_epi64(a0, a1), _mm256_add_epi64(a2, a3)));
  std::uint64_t a = lanes[0] + lanes[1] + lanes[2] + lanes[3];
  for (; k < n; ++k) a += p[k];
  return a;
}
std::uint64_t stream_sum(const std::uint64_t* p, const std::size_t n) {
  if (__builtin_cpu_supports("avx512f")) return stream_sum_avx512(p, n);
  if (__builtin_cpu_supports("avx2")) return stream_sum_avx2(p, n);
  return stream_sum_plain(p, n);
}
#else
std::uint64_t stream_sum(const std::uint64_t* p, const std::size_t n) {
  return stream_sum_plain(p, n);
}
#endif

template <typename Net, typename Cls>
void bind_common_methods(Cls& cls, const char* load_where, const char* step_where,
                         const char* run_where, const char* time_where) {
  cls.def(py::init([]() { return std::make_unique<Net>(); }))
      .def(
          "load",
          [load_where](Net& net, const py::bytes& blob) {
            const std::string s = blob;
            raise_if_error(net.load(bytes_ptr(s), s.size()), load_where);
          },
          py::arg("blob"),
          "Validate and load a flight blob (magic, version, size, CRC-32, kind, dimensions, "
          "values); raises InputError naming the check that failed. Resets the state.")
      .def_property_readonly("loaded", &Net::loaded)
      .def_property_readonly("header",
                             [](const Net& net) { return header_dict(loaded_header(net, "header")); })
      .def(
          "reset", [](Net& net) { raise_if_error(net.reset(), "reset"); },
          "Zero state (h = c = 0), identical to the state right after load()")
      .def(
          "step", [step_where](Net& net, const Array& x) { return step_py(net, x, step_where); },
          py::arg("x"), "One step: features x (input_size,) -> head output (output_size,)")
      .def(
          "run", [run_where](Net& net, const Array& xs) { return run_py(net, xs, run_where); },
          py::arg("xs"), "A sequence (T, input_size) -> (T, output_size), step by step")
      .def(
          "time_steps",
          [time_where](Net& net, const long n, const Array& xs) {
            return time_steps_py(net, n, xs, time_where);
          },
          py::arg("n"), py::arg("xs"),
          "Benchmark: n steps in one native loop cycling over the rows of xs; returns the "
          "elapsed wall time [s] of the loop (steady_clock)");
}

}  // namespace

void bind_nn(py::module_& m) {
  m.attr("NN_MAX_LAYERS") = nn::kMaxLayers;
  m.attr("NN_MAX_HIDDEN") = nn::kMaxHidden;
  m.attr("NN_MAX_INPUT") = nn::kMaxInput;
  m.attr("NN_MAX_OUTPUT") = nn::kMaxOutput;
  m.attr("NN_BLOB_VERSION") = nn::kBlobVersion;
  m.attr("NN_BLOB_HEADER_SIZE") = nn::kBlobHeaderSize;

  m.def("nn_sigmoid_table", [] { return table_py(nn::kSigmoidTable); },
        "The 257 breakpoints (Q0.15) of the sigmoid table, x_k = -8 + k/16");
  m.def("nn_tanh_table", [] { return table_py(nn::kTanhTable); },
        "The 257 breakpoints (Q0.15) of the tanh table, x_k = -8 + k/16");
  m.def(
      "nn_activation_q15",
      [](const I16Array& x, const bool tanh) {
        py::array_t<std::int16_t> y(x.size());
        const std::int16_t* in = x.data();
        for (py::ssize_t k = 0; k < x.size(); ++k) {
          y.mutable_at(k) = tanh ? nn::tanh_q15(in[k]) : nn::sigmoid_q15(in[k]);
        }
        return y;
      },
      py::arg("x_q12"), py::arg("tanh") = false,
      "Table sigmoid (or tanh) of Q3.12 int16 inputs -> Q0.15, flattened");
  m.def(
      "nn_crc32",
      [](const py::bytes& b) {
        const std::string s = b;
        return crc32(bytes_ptr(s), s.size());
      },
      py::arg("data"), "CRC-32 (IEEE 802.3 / zlib) of the bytes");
  m.def(
      "nn_parse_header",
      [](const py::bytes& b) {
        const std::string s = b;
        nn::BlobHeader h;
        raise_if_error(nn::parse_blob_header(bytes_ptr(s), s.size(), &h), "flight blob");
        return header_dict(h);
      },
      py::arg("blob"), "Check a flight blob's header, size and CRC-32; returns the header");

  py::class_<nn::NnCounters>(m, "NnCounters", "Telemetry counters of the fixed-point network")
      .def_readonly("steps", &nn::NnCounters::steps)
      .def_readonly("inputs_clamped", &nn::NnCounters::inputs_clamped)
      .def_readonly("steps_rejected", &nn::NnCounters::steps_rejected);

  py::class_<FixedRnn, std::unique_ptr<FixedRnn>> fixed(
      m, "FixedRnn", "Fixed-point LSTM/GRU + head (int8 or int16 weights, Q0.15 state), flight core");
  bind_common_methods<FixedRnn>(fixed, "FixedRnn.load", "FixedRnn.step", "FixedRnn.run",
                                "FixedRnn.time_steps");
  fixed
      .def(
          "quantize",
          [](const FixedRnn& net, const Array& x) {
            const nn::BlobHeader& h = loaded_header(net, "FixedRnn.quantize");
            if (x.ndim() != 1 || x.shape(0) != h.input_size) {
              throw InputError("FixedRnn.quantize: x must have shape (input_size,)");
            }
            py::array_t<std::int16_t> q(h.input_size);
            raise_if_error(net.quantize(x.data(), static_cast<std::size_t>(h.input_size),
                                        q.mutable_data()),
                           "FixedRnn.quantize");
            return q;
          },
          py::arg("x"), "Input quantisation exactly as step() does it -> int16 (input_size,)")
      .def(
          "run_q",
          [](FixedRnn& net, const I16Array& xq) {
            const nn::BlobHeader& h = loaded_header(net, "FixedRnn.run_q");
            if (xq.ndim() != 2 || xq.shape(1) != h.input_size) {
              throw InputError("FixedRnn.run_q: xq must be int16 of shape (T, input_size)");
            }
            const py::ssize_t steps = xq.shape(0);
            py::array_t<std::int64_t> a({steps, static_cast<py::ssize_t>(h.output_size)});
            const std::size_t nx = static_cast<std::size_t>(h.input_size);
            const std::size_t ny = static_cast<std::size_t>(h.output_size);
            for (py::ssize_t t = 0; t < steps; ++t) {
              raise_if_error(net.step_q(xq.data() + static_cast<std::size_t>(t) * nx, nx,
                                        a.mutable_data() + static_cast<std::size_t>(t) * ny, ny),
                             "FixedRnn.run_q");
            }
            return a;
          },
          py::arg("xq"),
          "Quantised sequence: int16 (T, input_size) -> head accumulators int64 (T, output_size)")
      .def("h_state", [](const FixedRnn& n) { return state_py<FixedRnn, std::int16_t>(n, false, "h_state"); },
           "h of every layer, int16 Q0.15, shape (layers, hidden)")
      .def("c_state", [](const FixedRnn& n) { return state_py<FixedRnn, std::int16_t>(n, true, "c_state"); },
           "c of every layer, int16 in units 2^-cell_frac[layer], shape (layers, hidden); GRU: 0")
      .def_property_readonly(
          "output_scale",
          [](const FixedRnn& net) {
            const nn::BlobHeader& h = loaded_header(net, "output_scale");
            py::array_t<double> s(h.output_size);
            for (int o = 0; o < h.output_size; ++o) s.mutable_at(o) = net.output_scale(o);
            return s;
          },
          "y = accumulator * output_scale, per output")
      .def_property_readonly("counters", &FixedRnn::counters)
      .def_property(
          "kernel",
          [](const FixedRnn& net) {
            switch (net.kernel()) {
              case nn::NnKernel::kAvx512Vnni: return "avx512_vnni";
              case nn::NnKernel::kAvx2: return "avx2";
              case nn::NnKernel::kArmDsp: return "arm_dsp";
              default: return "portable";
            }
          },
          [](FixedRnn& net, const std::string& k) {
            if (k != "portable" && k != "avx512_vnni" && k != "avx2") {
              throw InputError("FixedRnn.kernel must be 'portable', 'avx2' or 'avx512_vnni'");
            }
            net.set_kernel(k == "portable" ? nn::NnKernel::kPortable
                           : k == "avx2"   ? nn::NnKernel::kAvx2
                                           : nn::NnKernel::kAvx512Vnni);
          },
          "Matvec kernel: 'avx512_vnni' (host SIMD, chosen at load when the CPU has it and the "
          "blob is int8), 'avx2' (x86-64 hosts without it), or 'portable' (every other target); "
          "a request the CPU cannot serve falls back in that order; all give identical integers");

  py::class_<FloatRnn, std::unique_ptr<FloatRnn>> flt(
      m, "FloatRnn", "Float32 LSTM/GRU + head, the reference path of the flight core");
  bind_common_methods<FloatRnn>(flt, "FloatRnn.load", "FloatRnn.step", "FloatRnn.run",
                                "FloatRnn.time_steps");
  flt.def("h_state", [](const FloatRnn& n) { return state_py<FloatRnn, float>(n, false, "h_state"); },
          "h of every layer, float32, shape (layers, hidden)")
      .def("c_state", [](const FloatRnn& n) { return state_py<FloatRnn, float>(n, true, "c_state"); },
           "c of every layer, float32, shape (layers, hidden); GRU: 0");

  // Benchmark helpers for tools/bench_nn.py (host only; the memory/compute floor of a step).
  m.def(
      "_nn_bench_stream",
      [](const long bytes, const long reps) {
        if (bytes < 64 || reps < 1) throw InputError("_nn_bench_stream: bytes >= 64, reps >= 1");
        // 64-byte aligned like the weight arena: a vector's 16-byte alignment makes every
        // 64-byte load straddle two cache lines (measured: half the bandwidth for some sizes).
        const std::size_t words = static_cast<std::size_t>(bytes) / 8;
        std::vector<std::uint64_t> store(words + 8, 1);
        void* p = store.data();
        std::size_t space = store.size() * sizeof(std::uint64_t);
        auto* buf = static_cast<std::uint64_t*>(std::align(64, words * 8, p, space));
        std::uint64_t sink = 0;
        double elapsed = 0.0;
        {
          py::gil_scoped_release release;
          const auto t0 = std::chrono::steady_clock::now();
          for (long r = 0; r < reps; ++r) {
            sink += stream_sum(buf, words);
            buf[static_cast<std::size_t>(r) % words] = sink & 1;  // keeps passes distinct
          }
          elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        }
        return py::make_tuple(elapsed / static_cast<double>(reps), sink);
      },
      py::arg("bytes"), py::arg("reps"),
      "Seconds per pass of a vectorised read of a buffer of this size (read bandwidth; AVX-512 "
      "loads where the CPU has them, as the fixed-point kernel)");
  m.def(
      "_nn_bench_clock",
      [](const long n) {
        // A dependent chain of 64-bit multiply + add (an LCG, Knuth MMIX constants): 3-cycle
        // imul + 1-cycle add latency on current x86 cores (Agner Fog's tables) = 4 cycles per
        // iteration, so the core clock ~ 4 n / t.
        std::uint64_t x = 1;
        double elapsed = 0.0;
        {
          py::gil_scoped_release release;
          const auto t0 = std::chrono::steady_clock::now();
          for (long k = 0; k < n; ++k) x = x * 6364136223846793005ull + 1442695040888963407ull;
          elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        }
        return py::make_tuple(elapsed, x);
      },
      py::arg("n"), "Wall time [s] of n dependent imul+add iterations (clock estimate)");
}

}  // namespace cubecorr::bind
