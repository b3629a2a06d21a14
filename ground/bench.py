"""Host latency benchmarks of the flight functions, their peers, and callgrind instruction counts.

What ``cubecorr bench`` measures (method and figures: docs/bench.md):

- **Functions** -- ``lstm_step_fixed``, ``lstm_step_float``, ``gru_step_fixed`` (the paper-sized
  3 x 128 nets, 23 features -> 4 outputs, from :mod:`ground.nn_synthetic`, quantised by
  :mod:`ground.quantize`, written by :mod:`ground.flight_blob`), ``ekf_cycle`` (predict 10 s +
  GNSS update), ``plan_solve`` (the default scenario) and ``fsw_tick`` (``FlightSoftware.tick``
  replaying a recorded closed-loop tick stream of the default scenario). Median and p99 over
  many single calls after a warm-up. Where a binding has a native timing loop
  (``time_steps``, ``time_cycles``, ``plan_bench``) every sample is one call of that loop with
  one iteration, so the figure is the C++ ``steady_clock`` time of one call with no Python
  inside it; ``fsw_tick`` has none and is timed around the Python call with
  ``time.perf_counter_ns`` (pybind11 overhead included). The samples of all functions and
  peers are taken interleaved, round-robin in chunks (:func:`interleaved`).
- **Peers**, same run, same work: ONNX Runtime (1 thread, sequential) and PyTorch eager
  (1 thread) for one LSTM step with the same weights, and filterpy's ExtendedKalmanFilter with
  the same process model written in NumPy for the EKF cycle. Ratios are peer median / ours.
- **Instructions**: ``valgrind --tool=callgrind`` on a child Python that runs each function in a
  native loop of N iterations; the count is the inclusive instruction count of the C++ entry
  point(s) over the loop divided by N (see :func:`callgrind_instructions`).

The measurement code comes from tools/bench_nn.py, tools/bench_ekf.py and
tools/bench_planner.py (those scripts still carry their own copy and run on their own).
"""

from __future__ import annotations

import io
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from flight import _core
from flight.errors import InputError

if TYPE_CHECKING:
    import torch

    from flight.ekf import EkfSettings
    from ground.flight_blob import RnnWeights

#: The flight functions, in report order.
FUNCTIONS: tuple[str, ...] = ("lstm_step_fixed", "lstm_step_float", "gru_step_fixed",
                              "ekf_cycle", "plan_solve", "fsw_tick")
#: The peers and the functions each one is compared with.
PEERS: dict[str, tuple[str, ...]] = {
    "ort_lstm_step": ("lstm_step_fixed", "lstm_step_float"),
    "torch_lstm_step": ("lstm_step_fixed", "lstm_step_float"),
    "filterpy_ekf_cycle": ("ekf_cycle",),
}
#: C++ entry points whose inclusive instruction count is one call of each function.
CALLGRIND_ENTRIES: dict[str, tuple[str, ...]] = {
    "lstm_step_fixed": ("cubecorr::nn::FixedRnn::step(",),
    "lstm_step_float": ("cubecorr::nn::FloatRnn::step(",),
    "gru_step_fixed": ("cubecorr::nn::FixedRnn::step(",),
    "ekf_cycle": ("cubecorr::Ekf::predict(", "cubecorr::Ekf::update_gnss("),
    "plan_solve": ("cubecorr::Planner::plan(",),
    "fsw_tick": ("cubecorr::FlightSoftware::tick(",),
}
#: Phase marker of the callgrind child: ``_core.nn_crc32`` -> ``cubecorr::crc32``, which the
#: measured functions never call (only blob loading does, and the child loads blobs first).
MARKER = "cubecorr::crc32("

HIDDEN, LAYERS = 128, 3  # paper Table 1
EKF_DT_S = 10.0
EKF_THRUST_EVERY = 10  # one cycle in 10 thrusts, so every 10 consecutive cycles see one mix
_NS = 1_000_000_000
_H = np.hstack([np.eye(6), np.zeros((6, 3))])


# ------------------------------------------------------------------------------------------
# Settings and results


@dataclass(frozen=True)
class BenchSettings:
    """How many calls each figure is taken over."""

    samples: int = 5000  #: timed single calls per function (after warm-up)
    warmup: int = 500  #: untimed calls before them
    plan_samples: int = 400  #: timed plan solves (one solve is ~100x an EKF cycle)
    ort_samples: int = 3000
    torch_samples: int = 1500
    filterpy_samples: int = 300
    callgrind_iterations: int = 50  #: N of the callgrind loops (fsw_tick: ticks replayed)
    rounds: int = 10  #: the samples are taken in this many round-robin chunks
    rewarm: int = 3  #: untimed calls before each chunk
    quick: bool = False

    @classmethod
    def quick_settings(cls) -> BenchSettings:
        return cls(samples=400, warmup=50, plan_samples=40, ort_samples=300, torch_samples=200,
                   filterpy_samples=30, callgrind_iterations=10, rounds=5, quick=True)

    def validate(self) -> None:
        for name in ("samples", "plan_samples", "ort_samples", "torch_samples",
                     "filterpy_samples", "callgrind_iterations"):
            if getattr(self, name) < 2:
                raise InputError(f"bench {name} must be >= 2 (got {getattr(self, name)})")
        for name in ("warmup", "rewarm"):
            if getattr(self, name) < 0:
                raise InputError(f"bench {name} must be >= 0 (got {getattr(self, name)})")
        if self.rounds < 1:
            raise InputError(f"bench rounds must be >= 1 (got {self.rounds})")


@dataclass(frozen=True)
class Latency:
    """Median and p99 of per-call times [us] and how they were taken."""

    median_us: float
    p99_us: float
    samples: int
    timer: str  #: "native" (steady_clock inside the binding) or "python" (perf_counter_ns)

    @classmethod
    def from_seconds(cls, seconds: Sequence[float] | np.ndarray, timer: str) -> Latency:
        us = np.asarray(seconds, dtype=np.float64) * 1e6
        return cls(float(np.median(us)), float(np.percentile(us, 99.0)), int(us.size), timer)

    def as_dict(self) -> dict:
        return {"median_us": self.median_us, "p99_us": self.p99_us, "samples": self.samples,
                "timer": self.timer}


@dataclass
class BenchResult:
    functions: dict[str, Latency]
    instructions: dict[str, int]
    peers: dict[str, Latency]
    settings: BenchSettings
    fixed_kernel: str  #: matvec kernel of the timed fixed-point nets
    callgrind_kernel: str  #: the one under valgrind (portable, set explicitly)
    notes: dict[str, str] = field(default_factory=dict)

    def ratios(self, peer: str) -> dict[str, float]:
        return {f: self.peers[peer].median_us / self.functions[f].median_us for f in PEERS[peer]}

    def as_dict(self) -> dict:
        return {
            "functions": {k: {"median_us": v.median_us, "p99_us": v.p99_us,
                              "instructions": self.instructions[k], "samples": v.samples,
                              "timer": v.timer} for k, v in self.functions.items()},
            "peers": {k: {**v.as_dict(), "ratios": self.ratios(k)}
                      for k, v in self.peers.items()},
            "fixed_kernel": self.fixed_kernel,
            "callgrind_kernel": self.callgrind_kernel,
            "callgrind_iterations": self.settings.callgrind_iterations,
            "quick": self.settings.quick,
        }


# ------------------------------------------------------------------------------------------
# Work: networks, EKF cycles, plan request, tick stream


@dataclass(frozen=True)
class Networks:
    """The paper-sized nets (same seeded weights for the flight engines and the peers)."""

    lstm_weights: RnnWeights
    lstm_fixed: bytes
    lstm_float: bytes
    gru_fixed: bytes
    xs: np.ndarray  #: (T, 23) smooth features


def paper_networks(seed: int = 12) -> Networks:
    from ground.flight_blob import write_fixed_blob, write_float_blob
    from ground.nn_synthetic import N_FEATURES, N_OUTPUTS, feature_sequences, random_weights
    from ground.quantize import quantize

    rng = np.random.default_rng(seed)
    lstm = random_weights(rng, "lstm", N_FEATURES, HIDDEN, N_OUTPUTS, LAYERS)
    gru = random_weights(rng, "gru", N_FEATURES, HIDDEN, N_OUTPUTS, LAYERS)
    calib = feature_sequences(rng, 4, 300)
    xs = feature_sequences(rng, 1, 2000)[0]
    return Networks(lstm, write_fixed_blob(quantize(lstm, calib)), write_float_blob(lstm),
                    write_fixed_blob(quantize(gru, calib)), xs)


@dataclass(frozen=True)
class EkfWork:
    """N cycles at 10 s of a 750 km orbit; measurements from the EKF's own process model."""

    settings: EkfSettings
    x0: np.ndarray
    p0: np.ndarray
    t_ns: np.ndarray  #: (N,) int64
    thrust: np.ndarray  #: (N, 3) commanded RTN acceleration [m/s^2]
    meas: np.ndarray  #: (N, 6)


def ekf_work(n: int) -> EkfWork:
    """The scenario of tools/bench_ekf.py, with thrust on every EKF_THRUST_EVERY-th cycle."""
    from flight.ekf import EkfSettings, ekf_process

    settings = EkfSettings(gate_nis=math.inf)  # filterpy has no gate: same work on both sides
    cfg = settings.to_core()
    rng = np.random.default_rng(7)
    el = _core.ClassicalElements(_core.R_EARTH + 750e3, 0.001, math.radians(98.4), 0.5, 1.5, 0.0)
    s = _core.classical_to_cartesian(el, _core.MU_EARTH)
    x = np.concatenate([s.r_eci, s.v_eci, [0.05, -0.03, 1.0]])
    u = np.zeros((n, 3))
    u[::EKF_THRUST_EVERY, 1] = 4.2e-3
    meas = np.zeros((n, 6))
    sig = np.array([5.0] * 3 + [0.05] * 3)
    for k in range(n):
        x = ekf_process(x, EKF_DT_S, u[k], cfg)
        meas[k] = x[:6] + sig * rng.standard_normal(6)
    x0 = np.concatenate([s.r_eci, s.v_eci, [0.0, 0.0, 1.0]])
    p0 = np.diag([100.0] * 3 + [0.01] * 3 + [math.radians(3.0) ** 2] * 2 + [0.25])
    t = np.arange(1, n + 1, dtype=np.int64) * round(EKF_DT_S * _NS)
    return EkfWork(settings, x0, p0, t, u, meas)


def plan_inputs() -> tuple[_core.PlanRequest, _core.PlannerConfig]:
    """The default scenario's plan request and planner configuration (as ``cubecorr plan``)."""
    from ground.planning import config_from_scenario
    from ground.scenario import load_scenario

    sc = load_scenario(None)
    req = _core.PlanRequest(sc.initial.elements, sc.target.elements, sc.window_s)
    return req, config_from_scenario(sc).to_core()


@dataclass(frozen=True)
class TickStream:
    """Ticks of the default scenario's closed loop (feedback), recorded once and replayed.

    Row k: ``t_ns[k]`` and the GNSS fix ``fixes[k]`` (r, v), all NaN for an event tick without
    a fix. Replaying the stream into a fresh, started FlightSoftware gives the same ticks
    (the tick is deterministic in its inputs).
    """

    t_ns: np.ndarray
    fixes: np.ndarray
    x0: np.ndarray
    p0: np.ndarray


def make_flight_software(x0: np.ndarray, p0: np.ndarray, controller: str = "feedback",
                         direct_nn: bool = False) -> _core.FlightSoftware:
    """FlightSoftware of the default scenario with ``controller``'s corrector (as
    ``cubecorr simulate`` builds it), started at t = 0. ``direct_nn``: an lstm / gru flies its
    blob in the direct form (NnCorrectorConfig defaults, the tick configured as for a
    corrector without feedback: no bias compensation, no trim reserve), whatever its
    export.json says (the PIL tick case, ground/pil_fsw.py)."""
    from ground.scenario import load_scenario
    from ground.simulation import SimulationSettings, fsw_config, make_corrector

    sc = load_scenario(None)
    st = SimulationSettings()
    if direct_nn and controller in ("lstm", "gru"):
        from ground.learned import model_arc_half_angle_rad, model_path

        corrector = _core.NnCorrector(model_path(controller).read_bytes())
        cfg = fsw_config(sc, st, "open-loop")  # the direct form's tick configuration
        cfg.planner.arc_half_angle_rad = model_arc_half_angle_rad(controller)  # its arcs
    else:
        corrector = make_corrector(controller, st)
        cfg = fsw_config(sc, st, controller)
    fsw = _core.FlightSoftware(cfg, corrector)
    fsw.start(_core.PlanRequest(sc.initial.elements, sc.target.elements, sc.window_s),
              x0, p0, 0)
    return fsw  # the binding keeps the corrector alive (keep_alive)


def tick_stream(n_ticks: int, seed: int = 1, controller: str = "feedback",
                direct_nn: bool = False) -> TickStream:
    """Drive the default scenario as ground/simulation.py does (truth with burns, noisy GNSS
    fixes every interval, event ticks at ``next_event_ns``) and record the first n ticks.
    Replay it into ``make_flight_software(..., controller)`` with the same controller."""
    from ground.scenario import load_scenario
    from ground.truth import TruthModel

    sc = load_scenario(None)
    gn = sc.gnss
    rng = np.random.default_rng(seed)
    truth = TruthModel(sc, np.random.default_rng(seed + 1))
    s0 = truth.state()
    x0 = np.zeros(9)
    x0[:3] = np.asarray(s0.r_eci) + gn.pos_sigma_m * rng.standard_normal(3)
    x0[3:6] = np.asarray(s0.v_eci) + gn.vel_sigma_mps * rng.standard_normal(3)
    x0[8] = 1.0
    sig_r, sig_v = max(gn.pos_sigma_m, 1e-3), max(gn.vel_sigma_mps, 1e-6)
    p0 = np.diag([sig_r**2] * 3 + [sig_v**2] * 3 + [math.radians(1.0) ** 2] * 2 + [0.25])
    fsw = make_flight_software(x0, p0, controller, direct_nn)
    interval_ns = round(gn.interval_s * _NS)
    ts: list[int] = []
    zs: list[np.ndarray] = []
    nan6 = np.full(6, np.nan)
    fix_ns = interval_ns
    while len(ts) < n_ticks:
        ev = int(fsw.next_event_ns())
        if ev < fix_ns:  # an event tick without a fix
            truth.coast_to(ev / _NS)
            cmd = fsw.tick(ev)
            ts.append(ev)
            zs.append(nan6)
            if cmd.fire:
                if cmd.impulsive:
                    truth.impulse(float(np.linalg.norm(cmd.dv_rtn_mps)) * np.asarray(cmd.dir_rtn))
                else:
                    truth.burn(cmd.duration_s, np.asarray(cmd.dir_rtn))
                while fix_ns < truth.t_s * _NS:  # no fixes during a burn
                    fix_ns += interval_ns
            continue
        s = truth.coast_to(fix_ns / _NS)
        z = np.concatenate([np.asarray(s.r_eci), np.asarray(s.v_eci)])
        z[:3] += gn.pos_sigma_m * rng.standard_normal(3)
        z[3:] += gn.vel_sigma_mps * rng.standard_normal(3)
        fsw.tick(fix_ns, z[:3], z[3:])
        ts.append(fix_ns)
        zs.append(z)
        fix_ns += interval_ns
    return TickStream(np.asarray(ts, dtype=np.int64), np.asarray(zs), x0, p0)


def replay_ticks(fsw: _core.FlightSoftware, stream: TickStream, start: int, stop: int,
                 times_ns: list[int] | None = None) -> None:
    """Tick rows start..stop-1 of the stream; with times_ns, append each call's perf_counter_ns."""
    clock = time.perf_counter_ns
    for k in range(start, stop):
        t = int(stream.t_ns[k])
        z = stream.fixes[k]
        if np.isnan(z[0]):
            t0 = clock()
            fsw.tick(t)
            t1 = clock()
        else:
            r, v = z[:3], z[3:]
            t0 = clock()
            fsw.tick(t, r, v)
            t1 = clock()
        if times_ns is not None:
            times_ns.append(t1 - t0)


# ------------------------------------------------------------------------------------------
# Host timing of the flight functions


@dataclass
class Sampler:
    """One benchmark: ``call()`` runs the next call of its work and returns its time [s]."""

    name: str
    call: Callable[[], float]
    samples: int
    warmup: int
    timer: str  #: "native" or "python"


def interleaved(samplers: Sequence[Sampler], rounds: int, rewarm: int,
                progress: Callable[[str], None] | None = None) -> dict[str, Latency]:
    """Warm every sampler up, then take its samples in ``rounds`` chunks, round-robin over the
    samplers, each chunk after ``rewarm`` untimed calls: a burst of load from another process
    then falls on every function and peer alike instead of on one of them."""
    for sm in samplers:
        for _ in range(sm.warmup):
            sm.call()
    times: dict[str, list[float]] = {sm.name: [] for sm in samplers}
    for r in range(rounds):
        if progress is not None:
            progress(f"round {r + 1}/{rounds}")
        for sm in samplers:
            for _ in range(rewarm):
                sm.call()
            n = sm.samples * (r + 1) // rounds - sm.samples * r // rounds
            times[sm.name].extend(sm.call() for _ in range(n))
    return {sm.name: Latency.from_seconds(times[sm.name], sm.timer) for sm in samplers}


def calls_needed(s: BenchSettings, samples: int, warmup: int) -> int:
    """Calls one sampler makes in :func:`interleaved`."""
    return warmup + samples + s.rounds * s.rewarm


def _counter() -> Callable[[], int]:
    k = -1

    def nxt() -> int:
        nonlocal k
        k += 1
        return k

    return nxt


def network_samplers(nets: Networks, s: BenchSettings) -> tuple[list[Sampler], str]:
    """``time_steps(1, row)`` per call: one native step, the rows cycling through nets.xs."""
    from flight.inference import FixedNetwork, FloatNetwork

    rows = [np.ascontiguousarray(nets.xs[k:k + 1]) for k in range(len(nets.xs))]
    out: list[Sampler] = []
    kernel = ""
    for name, net in (("lstm_step_fixed", FixedNetwork(nets.lstm_fixed)),
                      ("lstm_step_float", FloatNetwork(nets.lstm_float)),
                      ("gru_step_fixed", FixedNetwork(nets.gru_fixed))):
        if name == "lstm_step_fixed":
            kernel = net._core.kernel
        nxt = _counter()
        out.append(Sampler(name, lambda net=net, nxt=nxt: net.time_steps(
            1, rows[nxt() % len(rows)]), s.samples, s.warmup, "native"))
    return out, kernel


def ekf_sampler(work: EkfWork, s: BenchSettings) -> Sampler:
    """``Ekf.time_cycles`` on one cycle's arrays per call, walking along the scenario."""
    from flight.ekf import make_ekf

    ekf = make_ekf(work.settings)
    ekf.reset(work.x0, work.p0, 0)
    t, u, z = work.t_ns, work.thrust, work.meas
    nxt = _counter()

    def call() -> float:
        k = nxt()
        return ekf.time_cycles(t[k:k + 1], u[k:k + 1], z[k:k + 1])

    return Sampler("ekf_cycle", call, s.samples, s.warmup, "native")


def plan_sampler(s: BenchSettings) -> Sampler:
    """``plan_bench(request, config, 1)``: one native solve (Planner set up outside the timer)."""
    req, cfg = plan_inputs()
    return Sampler("plan_solve", lambda: _core.plan_bench(req, cfg, 1)[1], s.plan_samples,
                   max(s.warmup // 10, 5), "native")


def fsw_sampler(stream: TickStream, s: BenchSettings) -> Sampler:
    """One ``FlightSoftware.tick`` of the recorded stream per call, perf_counter_ns around it."""
    fsw = make_flight_software(stream.x0, stream.p0)
    nxt = _counter()

    def call() -> float:
        k = nxt()
        times: list[int] = []
        replay_ticks(fsw, stream, k, k + 1, times)
        return times[0] * 1e-9

    return Sampler("fsw_tick", call, s.samples, s.warmup, "python")


# ------------------------------------------------------------------------------------------
# Peers


def _torch_net(weights: RnnWeights) -> torch.nn.Module:
    """nn.LSTM + Linear holding the same weights (internal gate order i, f, g, o is torch's)."""
    import torch

    class Net(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.rnn = torch.nn.LSTM(weights.input_size, weights.hidden_size,
                                     num_layers=weights.layers)
            self.head = torch.nn.Linear(weights.hidden_size, weights.output_size)

        def forward(self, x, h, c):
            y, (h1, c1) = self.rnn(x, (h, c))
            return self.head(y), h1, c1

    net = Net().eval()
    with torch.no_grad():
        for li in range(weights.layers):
            for name, arr in (("weight_ih", weights.w[li]), ("weight_hh", weights.r[li]),
                              ("bias_ih", weights.b_x[li]), ("bias_hh", weights.b_h[li])):
                getattr(net.rnn, f"{name}_l{li}").copy_(torch.from_numpy(arr))
        net.head.weight.copy_(torch.from_numpy(weights.head_w))
        net.head.bias.copy_(torch.from_numpy(weights.head_b))
    return net


def lstm_peer_samplers(nets: Networks, s: BenchSettings) -> list[Sampler]:
    """One LSTM step per call, state fed back: ONNX Runtime and PyTorch eager, 1 thread each."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    import onnxruntime as ort
    import torch

    from flight.inference import FloatNetwork
    from ground.ort_bound import BoundOnnxStepper

    torch.set_num_threads(1)
    w = nets.lstm_weights
    net = _torch_net(w)
    x32 = nets.xs.astype(np.float32)
    h0 = torch.zeros(w.layers, 1, w.hidden_size)
    with torch.inference_mode():  # same network as the flight float engine, or stop
        y_torch = net(torch.from_numpy(x32[:20]).unsqueeze(1), h0, torch.zeros_like(h0))[0]
    diff = float(np.max(np.abs(y_torch.numpy()[:, 0] - FloatNetwork(nets.lstm_float).run(
        nets.xs[:20]))))
    if not diff < 1e-5:
        raise RuntimeError(f"torch LSTM disagrees with the flight float LSTM: {diff:.2e}")
    f = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(net, (torch.zeros(1, 1, w.input_size), h0, torch.zeros_like(h0)), f,
                          dynamo=False, opset_version=17, input_names=["x", "h0", "c0"],
                          output_names=["y", "h1", "c1"])
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    sess = ort.InferenceSession(f.getvalue(), so, providers=["CPUExecutionProvider"])
    # IO binding: sess.run's per-call NumPy <-> OrtValue marshalling is the binding's cost, not
    # the engine's (ground/ort_bound.py); what is left is one Python call, which the native
    # figures of the flight functions do not carry (docs/bench.md).
    ort_step = BoundOnnxStepper(sess)
    diff = ort_step.max_diff_from_run(x32[:20])
    if diff != 0.0:
        raise RuntimeError(f"ORT with IO binding disagrees with sess.run: {diff:.2e}")
    ort_k = _counter()

    def ort_call() -> float:
        xk = x32[ort_k() % len(x32)]
        t0 = time.perf_counter_ns()
        ort_step.step(xk)
        return (time.perf_counter_ns() - t0) * 1e-9

    xt = torch.from_numpy(x32)
    torch_state = [torch.zeros_like(h0), torch.zeros_like(h0)]
    torch_k = _counter()

    def torch_call() -> float:
        xk = xt[torch_k() % len(xt)].reshape(1, 1, -1)
        with torch.inference_mode():
            t0 = time.perf_counter_ns()
            _, h, c = net(xk, *torch_state)
            t1 = time.perf_counter_ns()
        torch_state[:] = [h, c]
        return (t1 - t0) * 1e-9

    return [Sampler("ort_lstm_step", ort_call, s.ort_samples, s.warmup, "python"),
            Sampler("torch_lstm_step", torch_call, s.torch_samples, s.warmup, "python")]


def _skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


class NumpyEkfModel:
    """The EKF's process model in NumPy from the equations of docs/ekf.md (what a ground-side
    Python filter would run); from tools/bench_ekf.py. Checked against the C++ f and F."""

    def __init__(self, cfg) -> None:
        self.c = cfg
        self.bands = np.array(_core.EXPONENTIAL_BANDS)

    def thrust(self, u: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        mag = float(np.linalg.norm(u))
        if mag == 0.0:
            return np.zeros(3), np.zeros((3, 2))
        z = u / mag
        xt = np.array([1.0, 0.0, 0.0]) - z[0] * z  # R made perpendicular to z (ekf.cpp)
        if np.linalg.norm(xt) < 1e-3:
            xt = np.array([0.0, 0.0, 1.0]) - z[2] * z
        xt /= np.linalg.norm(xt)
        yt = np.cross(z, xt)
        c1, s1, c2, s2 = math.cos(b[0]), math.sin(b[0]), math.cos(b[1]), math.sin(b[1])
        w = mag * (z * c1 * c2 + xt * s1 * c2 + yt * s2)
        dw = mag * np.column_stack([z * (-s1 * c2) + xt * (c1 * c2),
                                    z * (-c1 * s2) + xt * (-s1 * s2) + yt * c2])
        return w, dw

    def deriv(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c = self.c
        r, v, b, k = x[:3], x[3:6], x[6:8], x[8]
        rn = float(np.linalg.norm(r))
        r2 = rn * rn
        zc = r[2]
        s = zc * zc / r2
        cj = -1.5 * c.j2 * c.mu * c.r_ref**2
        d = np.array([1 - 5 * s, 1 - 5 * s, 3 - 5 * s])
        g = d * r
        a = -c.mu / rn**3 * r + cj / rn**5 * g
        rh = r / rn
        grad_s = -2 * zc * zc / r2**2 * r
        grad_s[2] += 2 * zc / r2
        grav_grad = (c.mu / rn**3 * (3 * np.outer(rh, rh) - np.eye(3))
                     + cj / rn**5 * (np.diag(d) - 5 * np.outer(r, grad_s))
                     - 5 * cj / rn**7 * np.outer(g, r))
        om = np.array([0.0, 0.0, c.omega_earth])
        vr = v - np.cross(om, r)
        vn = float(np.linalg.norm(vr))
        h0, rho0, scale_h = self.bands[_core.exponential_band(rn - c.r_ref)]
        rho = rho0 * math.exp(-(rn - c.r_ref - h0) / scale_h)
        hb = 0.5 * c.ballistic_m2kg
        dn = -hb * rho * vn * vr
        a = a + k * dn
        h = np.cross(r, v)
        hn = float(np.linalg.norm(h))
        n_hat = h / hn
        t_hat = np.cross(n_hat, rh)
        w, dw = self.thrust(u, b)
        c_rtn = np.column_stack([rh, t_hat, n_hat])
        a = a + c_rtn @ w
        dq = vn * np.eye(3) + np.outer(vr, vr) / vn
        dad_dv = -k * hb * rho * dq
        dad_dr = -k * hb * (-rho / scale_h) * vn * np.outer(vr, rh) - dad_dv @ _skew(om)
        dr_hat = (np.eye(3) - np.outer(rh, rh)) / rn
        proj_n = (np.eye(3) - np.outer(n_hat, n_hat)) / hn
        dn_dr, dn_dv = -proj_n @ _skew(v), proj_n @ _skew(r)
        dt_dr = -_skew(rh) @ dn_dr + _skew(n_hat) @ dr_hat
        dt_dv = -_skew(rh) @ dn_dv
        jac = np.zeros((6, 9))
        jac[:3, 3:6] = np.eye(3)
        jac[3:, :3] = grav_grad + dad_dr + w[0] * dr_hat + w[1] * dt_dr + w[2] * dn_dr
        jac[3:, 3:6] = dad_dv + w[1] * dt_dv + w[2] * dn_dv
        jac[3:, 6:8] = c_rtn @ dw
        jac[3:, 8] = dn
        xd = np.zeros(9)
        xd[:3], xd[3:6] = v, a
        return xd, jac

    def propagate(self, x: np.ndarray, dt: float, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = math.ceil(dt / self.c.h_max_s)
        h = dt / n if n else 0.0
        phi = np.eye(9)

        def rhs(xx: np.ndarray, pp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            xd, jac = self.deriv(xx, u)
            dp = np.zeros((9, 9))
            dp[:6] = jac @ pp
            return xd, dp

        for _ in range(n):  # classic RK4 on (x, Phi)
            k1 = rhs(x, phi)
            k2 = rhs(x + 0.5 * h * k1[0], phi + 0.5 * h * k1[1])
            k3 = rhs(x + 0.5 * h * k2[0], phi + 0.5 * h * k2[1])
            k4 = rhs(x + h * k3[0], phi + h * k3[1])
            x = x + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            phi = phi + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        return x, phi


def numpy_model_difference(model: NumpyEkfModel, cfg, x0: np.ndarray, dt_s: float = EKF_DT_S,
                           u_thrust: np.ndarray | None = None) -> float:
    """Max relative difference of the NumPy f and F against the C++ ones, coasting and
    thrusting (``u_thrust`` [m/s^2, RTN], default 4.2e-3 m/s^2 along-track), over ``dt_s``."""
    u1 = np.array([0.0, 4.2e-3, 0.0]) if u_thrust is None else np.asarray(u_thrust, float)
    worst = 0.0
    for uk in (np.zeros(3), u1, np.array([1e-3, 0.0, 3e-3])):
        x = x0 + np.array([0.0] * 6 + [0.04, -0.02, 0.3])
        xn, fn = model.propagate(x, dt_s, uk)
        xc, fc = _core.ekf_propagate(x, dt_s, uk, cfg)
        worst = max(worst, float(np.max(np.abs(xn - xc) / np.abs(xc))),
                    float(np.linalg.norm(fn - fc) / np.linalg.norm(fc)))
    return worst


def filterpy_sampler(work: EkfWork, s: BenchSettings) -> Sampler:
    """filterpy's ExtendedKalmanFilter, model f/F in NumPy, perf_counter_ns per cycle."""
    from filterpy.kalman import ExtendedKalmanFilter

    from flight.ekf import ekf_measurement_noise, ekf_process_noise

    cfg = work.settings.to_core()
    model = NumpyEkfModel(cfg)
    diff = numpy_model_difference(model, cfg, work.x0)
    if not diff < 1e-10:
        raise RuntimeError(f"NumPy EKF model disagrees with the C++ model: {diff:.2e}")

    class ModelEkf(ExtendedKalmanFilter):
        def predict_x(self, u=0):
            self.x = self.x_next[:, None]

    f = ModelEkf(dim_x=9, dim_z=6)
    f.x = work.x0[:, None].copy()
    f.P = work.p0.copy()
    f.R = ekf_measurement_noise(cfg)
    nxt = _counter()

    def call() -> float:
        k = nxt()
        uk, z = work.thrust[k], work.meas[k][:, None]
        t0 = time.perf_counter_ns()
        f.x_next, f.F = model.propagate(f.x[:, 0], EKF_DT_S, uk)
        f.Q = ekf_process_noise(EKF_DT_S, cfg)
        f.predict(uk)
        f.update(z, HJacobian=lambda _x: _H, Hx=lambda x: _H @ x)
        return (time.perf_counter_ns() - t0) * 1e-9

    return Sampler("filterpy_ekf_cycle", call, s.filterpy_samples, min(s.warmup, 20), "python")


# ------------------------------------------------------------------------------------------
# Callgrind


class ValgrindMissingError(InputError):
    """valgrind is not installed (Debian package ``valgrind``)."""


def inclusive_instructions(path: Path, prefixes: Iterable[str]) -> dict[str, int]:
    """Inclusive Ir of every function whose name starts with one of prefixes, from a callgrind
    file written with ``--compress-strings=no --compress-pos=no``: the function's own cost
    lines plus the inclusive cost line that follows each of its ``calls=`` lines."""
    prefixes = tuple(prefixes)
    totals = dict.fromkeys(prefixes, 0)
    current: str | None = None
    with open(path, encoding="utf-8", errors="replace") as fh:
        for line in fh:
            if line.startswith("fn="):
                name = line[3:].strip()
                current = next((p for p in prefixes if name.startswith(p)), None)
            elif current is not None and line[:1].isdigit():
                parts = line.split()
                if len(parts) >= 2:
                    totals[current] += int(parts[1])
    return totals


def _dump_files(out: Path) -> list[Path]:
    files = [p for p in out.parent.glob(out.name + ".*") if p.suffix[1:].isdigit()]
    return sorted(files, key=lambda p: int(p.suffix[1:]))


@dataclass(frozen=True)
class CallgrindRun:
    """Per-call instructions of each function and the child's facts."""

    instructions: dict[str, int]
    iterations: dict[str, int]  #: calls the count was divided by
    kernel: str


def callgrind_instructions(nets: Networks, ekf: EkfWork, stream: TickStream,
                           functions: Sequence[str] = FUNCTIONS, iterations: int = 50,
                           tick_offset: int = 0, timeout_s: float = 600.0) -> CallgrindRun:
    """Instructions per call of each function, counted by callgrind.

    Method: the fixtures go to a temporary directory; a child Python (``python -m ground.bench
    --callgrind-child DIR``) runs under ``valgrind --tool=callgrind --dump-before=cubecorr::crc32``.
    It builds every object first, then for each function calls ``_core.nn_crc32`` (a phase
    marker: callgrind dumps its counters there), runs ``iterations`` calls in a native loop
    (``time_steps``, ``time_cycles``, ``plan_bench``; ``fsw_tick``: a Python loop of
    ``FlightSoftware.tick``), and ends with one more marker. The dump of each phase holds the
    inclusive instruction count of the function's C++ entry point (CALLGRIND_ENTRIES), which
    leaves out the interpreter, the loop and the timer; divided by the calls, it is one call.
    The fixed-point nets run the portable kernel there (set explicitly: valgrind runs no
    AVX-512, and one kernel on every host keeps the counts comparable).
    """
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        raise ValgrindMissingError("valgrind not found: install the Debian package 'valgrind'")
    unknown = [f for f in functions if f not in CALLGRIND_ENTRIES]
    if unknown:
        raise InputError(f"unknown bench function(s) {unknown}; known: {', '.join(FUNCTIONS)}")
    with tempfile.TemporaryDirectory(prefix="cubecorr-cg-") as tmp:
        d = Path(tmp)
        (d / "lstm_fixed.blob").write_bytes(nets.lstm_fixed)
        (d / "lstm_float.blob").write_bytes(nets.lstm_float)
        (d / "gru_fixed.blob").write_bytes(nets.gru_fixed)
        np.savez(d / "work.npz", xs=nets.xs, ekf_x0=ekf.x0, ekf_p0=ekf.p0, ekf_t=ekf.t_ns,
                 ekf_u=ekf.thrust, ekf_z=ekf.meas, tick_t=stream.t_ns, tick_z=stream.fixes,
                 tick_x0=stream.x0, tick_p0=stream.p0)
        (d / "phases.txt").write_text(f"{iterations} {tick_offset}\n" + "\n".join(functions))
        out = d / "cg.out"
        env = dict(os.environ, PYTHONHASHSEED="0", OPENBLAS_NUM_THREADS="1",
                   OMP_NUM_THREADS="1")
        cmd = [valgrind, "--tool=callgrind", f"--callgrind-out-file={out}",
               "--compress-strings=no", "--compress-pos=no", f"--dump-before={MARKER}*",
               sys.executable, "-m", "ground.bench", "--callgrind-child", str(d)]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, env=env,
                              cwd=str(Path(__file__).resolve().parents[1]))
        if proc.returncode != 0:
            raise RuntimeError(f"callgrind child failed ({proc.returncode}): "
                               f"{proc.stderr[-2000:]}")
        facts = dict(line.split("=", 1) for line in (d / "facts.txt").read_text().split())
        dumps = _dump_files(out)
        markers = dumps[-(len(functions) + 1):]
        if len(dumps) < len(functions) + 1:
            raise RuntimeError(f"callgrind wrote {len(dumps)} dumps, expected "
                               f">= {len(functions) + 1}")
        counts: dict[str, int] = {}
        calls: dict[str, int] = {}
        for p, name in enumerate(functions):
            incl = inclusive_instructions(markers[p + 1], CALLGRIND_ENTRIES[name])
            n = int(facts[f"calls_{name}"])
            total = sum(incl.values())
            if total <= 0 or n <= 0:
                raise RuntimeError(f"callgrind: no instructions for {name} ({incl}, {n} calls)")
            counts[name] = round(total / n)
            calls[name] = n
    return CallgrindRun(counts, calls, facts.get("kernel", "portable"))


def _callgrind_child(d: Path) -> None:
    """Runs under valgrind: every object first, then marker, loop, marker, ... (see above)."""
    from flight.ekf import EkfSettings, make_ekf
    from flight.inference import FixedNetwork, FloatNetwork

    head, *functions = (d / "phases.txt").read_text().split("\n")
    n, tick_offset = (int(v) for v in head.split())
    w = np.load(d / "work.npz")
    xs = np.ascontiguousarray(w["xs"])
    nets = {"lstm_step_fixed": FixedNetwork(d / "lstm_fixed.blob"),
            "lstm_step_float": FloatNetwork(d / "lstm_float.blob"),
            "gru_step_fixed": FixedNetwork(d / "gru_fixed.blob")}
    for key in ("lstm_step_fixed", "gru_step_fixed"):
        nets[key]._core.kernel = "portable"  # what valgrind can run anyway

    ekf = make_ekf(EkfSettings(gate_nis=math.inf))
    ekf.reset(w["ekf_x0"], w["ekf_p0"], 0)
    t, u, z = (np.ascontiguousarray(w[k][:n]) for k in ("ekf_t", "ekf_u", "ekf_z"))
    req, cfg = plan_inputs()
    stream = TickStream(w["tick_t"], w["tick_z"], w["tick_x0"], w["tick_p0"])
    fsw = make_flight_software(stream.x0, stream.p0)
    replay_ticks(fsw, stream, 0, tick_offset)
    facts = [f"kernel={nets['lstm_step_fixed']._core.kernel}"]
    marker = b"phase"
    _core.nn_crc32(marker)
    for name in functions:
        if name in nets:
            nets[name].time_steps(n, xs)
        elif name == "ekf_cycle":
            ekf.time_cycles(t, u, z)
        elif name == "plan_solve":
            _core.plan_bench(req, cfg, n)
        elif name == "fsw_tick":
            replay_ticks(fsw, stream, tick_offset, tick_offset + n)
        _core.nn_crc32(marker)
        facts.append(f"calls_{name}={n}")
    (d / "facts.txt").write_text("\n".join(facts) + "\n")


# ------------------------------------------------------------------------------------------
# The whole benchmark


def run_bench(settings: BenchSettings | None = None,
              progress: Callable[[str], None] | None = None) -> BenchResult:
    """Every figure of ``cubecorr bench``; progress(label) is called at each stage."""
    s = settings or BenchSettings()
    s.validate()
    step = progress or (lambda _label: None)
    step("fixtures")
    nets = paper_networks()
    ekf = ekf_work(max(calls_needed(s, s.samples, s.warmup),
                       calls_needed(s, s.filterpy_samples, s.warmup), s.callgrind_iterations))
    stream = tick_stream(max(calls_needed(s, s.samples, s.warmup),
                             s.warmup + s.callgrind_iterations))
    step("set-up (ONNX export, model checks)")
    flight, kernel = network_samplers(nets, s)
    flight += [ekf_sampler(ekf, s), plan_sampler(s), fsw_sampler(stream, s)]
    peers = [*lstm_peer_samplers(nets, s), filterpy_sampler(ekf, s)]
    lat = interleaved([*flight, *peers], s.rounds, s.rewarm, step)
    step("callgrind")
    cg = callgrind_instructions(nets, ekf, stream, FUNCTIONS, s.callgrind_iterations,
                                tick_offset=s.warmup)
    return BenchResult({k: lat[k] for k in FUNCTIONS}, cg.instructions,
                       {k: lat[k] for k in PEERS}, s, kernel, cg.kernel)


def _main(argv: Sequence[str]) -> int:
    if len(argv) == 2 and argv[0] == "--callgrind-child":
        _callgrind_child(Path(argv[1]))
        return 0
    sys.stderr.write("usage: python -m ground.bench --callgrind-child DIR (internal); "
                     "the benchmark itself is `cubecorr bench`\n")
    return 2


if __name__ == "__main__":
    raise SystemExit(_main(sys.argv[1:]))
