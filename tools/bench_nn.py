"""Benchmark: one step at batch 1 of the paper-sized network (3 x 128, 23 features, 4 outputs).

Four figures in one run, same weights, same inputs (smooth synthetic features), measured in
interleaved rounds (each round times a block of every engine and the floor's probes back to
back; ratios are medians of the per-round ratios, so a slow phase of the shared host slows
every peer of a round alike):

- ``C++ fixed``: FixedRnn (int8 weights, Q0.15 state), ``time_steps(n)`` runs n steps in one
  native loop (steady_clock inside the call, no Python between steps); the median over blocks
  of ``--block`` steps (a few hundred microseconds each, so that, like ONNX Runtime's per-call
  median below, a block the scheduler interrupts on the shared machine is an outlier and not
  part of every figure);
- ``C++ float``: FloatRnn (float32, Eigen), the same way;
- ``C++ fixed, Python call``: one ``FixedRnn.step(x)`` per Python call, timed around the
  call with ``perf_counter_ns`` (the binding's NumPy in and out included);
- ``ONNX Runtime``: the exported one-step ONNX (explicit state in/out), 1 intra-op thread,
  sequential execution, one ``run`` per step with the state fed back; median per call;
- ``ONNX Runtime, IO binding``: the same session through ``ground.ort_bound`` (buffers bound
  once, state double-buffered), ORT's leanest call from Python; ``sess.run`` spends ~13-17 us
  a call converting NumPy to ``OrtValue`` and back, which is the binding's cost, not the
  engine's. The 10x target is judged on this against ``C++ fixed, Python call``: one
  Python-to-native call on each side (docs/inference.md, "Session 9: a fair call");
- ``PyTorch eager``: the same nn.LSTM + Linear, 1 thread, inference mode, one call per step.

Then the floor of a fixed-point step on this CPU:

- compute: MACs per step / (int16 MACs per instruction x instructions per cycle x clock), for
  the host kernel's instruction: with ``avx512_vnni`` VPDPBUSD, 16 int32 lanes x 4 byte
  products; an int16 x int8 MAC takes two byte products (the input's low and high byte), so 32
  MACs per instruction, and 2 per cycle (it issues on ports 0 and 5 of the Xeon: measured 0.5
  cycles each with independent accumulators, 5 cycles latency); with ``avx2`` (x86-64 without
  VNNI, e.g. AMD Zen 3) VPMADDWD, 8 int32 lanes x 2 int16 products = 16 MACs per instruction,
  taken at 2 per cycle (two vector multiply pipes; the lower of the plausible floors, so the
  printed ratio to it errs against us); the portable kernel: 1 MAC per instruction;
- memory: weight bytes streamed per step / the measured read bandwidth of a buffer that size
  (it lives in L2); the floor is the larger of the two.

``--input-weight-bits 16`` benchmarks the blob with layer 0's W in int16 (what the shipped LSTM
flies since session 8): hosts run that matrix as two int8 planes, so 512 x 23 more byte
products than the network's MACs (the compute floor counts the network's MACs alone, so the
second plane is overhead against it; the memory floor counts its bytes), and VNNI hosts use
the AVX2 kernel for such blobs (set_kernel).

Usage: python tools/bench_nn.py [--cell lstm|gru] [--steps N] [--block B]
[--input-weight-bits 8|16] [--json]
"""

from __future__ import annotations

import argparse
import io
import json
import os
import statistics
import time
import warnings

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # idle BLAS threads would steal a core

import numpy as np
import onnxruntime as ort
import torch

from flight import _core
from flight.inference import FixedNetwork, FloatNetwork
from ground.flight_blob import weights_from_onnx, write_fixed_blob, write_float_blob
from ground.nn_synthetic import N_FEATURES, N_OUTPUTS, feature_sequences
from ground.ort_bound import BoundOnnxStepper
from ground.quantize import QuantConfig, quantize

HIDDEN, LAYERS = 128, 3  # paper Table 1
ENGINES = ("cpp_fixed", "cpp_fixed_pycall", "cpp_float", "onnxruntime", "onnxruntime_iobinding",
           "torch_eager")
#: int16 x int8 MACs per multiply instruction of each kernel: a 512-bit VPDPBUSD (64 byte
#: products = 32 MACs), a 256-bit VPMADDWD (16), scalar.
MACS_PER_INSTR = {"avx512_vnni": 32, "avx2": 16, "portable": 1}
MAC_INSTR_PER_CYCLE = 2.0  # VPDPBUSD on ports 0 and 5; VPMADDWD on two pipes (see above)


class _Net(torch.nn.Module):
    def __init__(self, cell: str) -> None:
        super().__init__()
        rnn = torch.nn.LSTM if cell == "lstm" else torch.nn.GRU
        self.cell = cell
        self.rnn = rnn(N_FEATURES, HIDDEN, num_layers=LAYERS)
        self.head = torch.nn.Linear(HIDDEN, N_OUTPUTS)

    def forward(self, x, h, c=None):
        if self.cell == "lstm":
            y, (h1, c1) = self.rnn(x, (h, c))
            return self.head(y), h1, c1
        y, h1 = self.rnn(x, h)
        return self.head(y), h1


def macs_per_step(cell: str) -> int:
    g = 4 if cell == "lstm" else 3
    rows = g * HIDDEN
    return rows * (N_FEATURES + HIDDEN) + (LAYERS - 1) * rows * 2 * HIDDEN + N_OUTPUTS * HIDDEN


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cell", choices=["lstm", "gru"], default="lstm")
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--block", type=int, default=50, help="steps per timed block (C++ engines)")
    ap.add_argument("--input-weight-bits", type=int, choices=[8, 16], default=8,
                    help="16: layer 0's W int16 (the shipped LSTM's blob, docs/inference.md)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    torch.manual_seed(12)
    torch.set_num_threads(1)
    net = _Net(args.cell).eval()
    lstm = args.cell == "lstm"
    x0 = torch.zeros(1, 1, N_FEATURES)
    h0 = torch.zeros(LAYERS, 1, HIDDEN)
    inputs = (x0, h0, torch.zeros_like(h0)) if lstm else (x0, h0)
    f = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(net, inputs, f, dynamo=False, opset_version=17,
                          input_names=["x", "h0", "c0"][: len(inputs)],
                          output_names=["y", "h1", "c1"][: len(inputs)])
    model = f.getvalue()
    weights = weights_from_onnx(model)
    rng = np.random.default_rng(13)
    xs = feature_sequences(rng, 1, 2000)[0]
    qcfg = QuantConfig(input_weight_bits=None if args.input_weight_bits == 8 else 16)
    fixed = FixedNetwork(write_fixed_blob(quantize(weights, feature_sequences(rng, 8, 500), qcfg)))
    flt = FloatNetwork(write_float_blob(weights))

    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    sess = ort.InferenceSession(model, so, providers=["CPUExecutionProvider"])
    x32 = xs.astype(np.float32)
    ort_state = {"h0": np.zeros((LAYERS, 1, HIDDEN), np.float32)}
    if lstm:
        ort_state["c0"] = np.zeros_like(ort_state["h0"])
    xt = torch.from_numpy(x32)
    torch_state = [torch.zeros(LAYERS, 1, HIDDEN), torch.zeros(LAYERS, 1, HIDDEN)]
    step_k = [0]

    def ort_call() -> float:
        k = step_k[0] = step_k[0] + 1
        feed = {"x": x32[k % len(x32)].reshape(1, 1, -1), **ort_state}
        t0 = time.perf_counter_ns()
        out = sess.run(None, feed)
        dt = time.perf_counter_ns() - t0
        ort_state["h0"] = out[1]
        if lstm:
            ort_state["c0"] = out[2]
        return dt * 1e-9

    # ORT's leanest call from Python: IO binding on buffers it shares with NumPy (no
    # conversion per call), the state double-buffered between two bindings, so a step is one
    # copy of the features into the bound input and one run_with_iobinding.
    iob = BoundOnnxStepper(sess)
    check = iob.max_diff_from_run(x32[:50])
    if check != 0.0:
        raise RuntimeError(f"ORT with IO binding disagrees with sess.run: {check:.2e}")

    def ort_bound_call() -> float:
        k = step_k[0] = step_k[0] + 1
        t0 = time.perf_counter_ns()
        iob.step(x32[k % len(x32)])
        return (time.perf_counter_ns() - t0) * 1e-9

    core = fixed._core
    rows64 = [np.ascontiguousarray(r) for r in xs]

    def fixed_pycall() -> float:
        k = step_k[0] = step_k[0] + 1
        xk = rows64[k % len(rows64)]
        t0 = time.perf_counter_ns()
        core.step(xk)
        return (time.perf_counter_ns() - t0) * 1e-9

    def torch_call() -> float:
        k = step_k[0] = step_k[0] + 1
        xk = xt[k % len(xt)].reshape(1, 1, -1)
        with torch.inference_mode():
            t0 = time.perf_counter_ns()
            out = net(xk, *torch_state) if lstm else net(xk, torch_state[0])
            dt = time.perf_counter_ns() - t0
        torch_state[0] = out[1]
        if lstm:
            torch_state[1] = out[2]
        return dt * 1e-9

    # Warm-up, then interleaved rounds: each round times a block of every engine back to back,
    # so a slow phase of the shared host (it swings by 1.5x over seconds) slows all four alike;
    # the ratios are the medians of the per-round ratios (paired), the step times the medians
    # of the per-round values. (Timing each engine in its own phase, as before session 7,
    # let a phase change between them move the ORT ratio between 8x and 14x.)
    for eng in (fixed, flt):
        eng.time_steps(2000, xs)
    for _ in range(300):
        ort_call()
        ort_bound_call()
        fixed_pycall()
    for _ in range(100):
        torch_call()
    macs = macs_per_step(args.cell)
    # One int8 weight per MAC, and layer 0's W a second byte when it is int16.
    w0 = (4 if args.cell == "lstm" else 3) * HIDDEN * N_FEATURES
    weight_bytes = macs + (w0 if args.input_weight_bits == 16 else 0)
    n_clock = 20_000
    rounds = max(args.steps // args.block, 1)
    per: dict[str, list[float]] = {k: [] for k in ENGINES}
    clock_hz_r: list[float] = []
    bandwidth_r: list[float] = []
    for _ in range(rounds):
        # The floor's probes in the same round (the ratio to the floor is paired too): a
        # 4-cycle dependent imul + add chain for the clock, a read of a buffer the size of the
        # weights for the bandwidth.
        clock_hz_r.append(4.0 * n_clock / _core._nn_bench_clock(n_clock)[0])
        bandwidth_r.append(weight_bytes / _core._nn_bench_stream(weight_bytes, 4)[0])
        per["cpp_fixed"].append(fixed.time_steps(args.block, xs) / args.block)
        per["cpp_float"].append(flt.time_steps(max(args.block // 8, 1), xs)
                                / max(args.block // 8, 1))
        per["cpp_fixed_pycall"].append(statistics.median(fixed_pycall() for _ in range(8)))
        per["onnxruntime"].append(statistics.median(ort_call() for _ in range(8)))
        per["onnxruntime_iobinding"].append(statistics.median(ort_bound_call() for _ in range(8)))
        per["torch_eager"].append(torch_call())
    res = {k: statistics.median(v) for k, v in per.items()}

    def paired(num: str, den: str) -> float:
        return statistics.median(a / b for a, b in zip(per[num], per[den], strict=True))

    kernel = fixed._core.kernel
    lanes = MACS_PER_INSTR[kernel]
    clock_hz = statistics.median(clock_hz_r)
    bandwidth = statistics.median(bandwidth_r)
    compute_floor = macs / (lanes * MAC_INSTR_PER_CYCLE * clock_hz)
    memory_floor = weight_bytes / bandwidth
    floor = max(compute_floor, memory_floor)
    # Per round: the step over that round's floor, and the MAC rate at that round's clock.
    over_floor = statistics.median(
        t / max(macs / (lanes * MAC_INSTR_PER_CYCLE * hz), weight_bytes / bw)
        for t, hz, bw in zip(per["cpp_fixed"], clock_hz_r, bandwidth_r, strict=True))
    achieved_macs_per_cycle = statistics.median(
        macs / (t * hz) for t, hz in zip(per["cpp_fixed"], clock_hz_r, strict=True))
    report = {
        "cell": args.cell, "layers": LAYERS, "hidden": HIDDEN, "features": N_FEATURES,
        "outputs": N_OUTPUTS, "macs_per_step": macs, "weight_bytes": weight_bytes,
        "fixed_kernel": kernel, "input_weight_bits": args.input_weight_bits,
        "median_step_us": {k: v * 1e6 for k, v in res.items()},
        "rounds": rounds,
        "ratios": {
            "onnxruntime_iobinding / cpp_fixed_pycall": paired("onnxruntime_iobinding",
                                                               "cpp_fixed_pycall"),
            "onnxruntime / cpp_fixed_pycall": paired("onnxruntime", "cpp_fixed_pycall"),
            "onnxruntime / cpp_fixed": paired("onnxruntime", "cpp_fixed"),
            "onnxruntime / cpp_float": paired("onnxruntime", "cpp_float"),
            "torch_eager / cpp_fixed": paired("torch_eager", "cpp_fixed"),
            "cpp_float / cpp_fixed": paired("cpp_float", "cpp_fixed"),
        },
        "clock_ghz_estimate": clock_hz * 1e-9,
        "read_bandwidth_gbs": bandwidth * 1e-9,
        "floor_us": {"compute": compute_floor * 1e6, "memory": memory_floor * 1e6,
                     "floor": floor * 1e6},
        "fixed_over_floor": over_floor,
        "share_of_peak_mac_rate": achieved_macs_per_cycle / (lanes * MAC_INSTR_PER_CYCLE),
        "targets": {"fixed >= 10x faster than ORT": paired("onnxruntime_iobinding",
                                                           "cpp_fixed_pycall") >= 10,
                    "fixed within 3x of floor": over_floor <= 3},
    }
    if args.json:
        print(json.dumps(report))
        return
    print(f"{args.cell.upper()} {LAYERS}x{HIDDEN}, {N_FEATURES} features -> {N_OUTPUTS}, batch 1, "
          f"{macs} MACs/step, fixed kernel {kernel}")
    for k, v in report["median_step_us"].items():
        print(f"  {k:21s} {v:9.2f} us/step (median)")
    for k, v in report["ratios"].items():
        print(f"  {k:40s} {v:7.1f}x  (median of {rounds} interleaved rounds' ratios)")
    fl = report["floor_us"]
    print(f"  clock ~{report['clock_ghz_estimate']:.2f} GHz, read bandwidth "
          f"{report['read_bandwidth_gbs']:.0f} GB/s for {weight_bytes / 1024:.0f} KiB")
    print(f"  floor: compute {fl['compute']:.2f} us, memory {fl['memory']:.2f} us -> "
          f"{fl['floor']:.2f} us; fixed = {report['fixed_over_floor']:.2f}x floor, "
          f"{100 * report['share_of_peak_mac_rate']:.0f} % of the peak MAC rate")
    for k, v in report["targets"].items():
        print(f"  target {k}: {'met' if v else 'MISSED'}")


if __name__ == "__main__":
    main()
