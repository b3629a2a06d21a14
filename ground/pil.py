"""Processor-in-the-loop timing of the fixed-point LSTM step on an emulated Cortex-M7 (issue 10).

Method (../shared/DESIGN.md, "Processor-in-the-loop timing"; docs/pil.md):

1. Golden vectors on the host: seeded synthetic networks (``ground.nn_synthetic``), quantised
   (``ground.quantize``) into int8 flight blobs (``ground.flight_blob``), and a feature sequence;
   the host's fixed-point results come from ``flight.inference`` (the same C++ core, built for
   the host).
2. A generated header ``pil_golden.h`` (blobs and inputs, the doubles as exact hex literals) is
   written into the build directory, never the source tree.
3. ``core_cpp/targets/cortex_m7/Makefile`` cross-compiles the flight sources themselves with
   ``arm-none-eabi-g++ -mcpu=cortex-m7 -mthumb -mfpu=fpv5-d16 -mfloat-abi=hard -O2
   -ffp-contract=off -fno-exceptions -fno-rtti``.
4. ``qemu-system-arm -M mps2-an500 -cpu cortex-m7 -icount shift=0`` runs the image; SysTick on
   the processor clock counts 1 tick per 40 instructions, so instructions = ticks x 40.
5. The outputs printed by the target (every step's doubles as bit patterns, every head
   accumulator, CRC-32s of the final h and c) are compared with the host's, exactly.

Usage: python tools/pil.py [--small-only] [--profile stm32f7|stm32h7|zynq7020] [--json]
       [--build-dir build/pil] [--timeout 120] [--record]
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ground import cpu_profiles
from ground.cpu_profiles import CpuProfile

# The PIL builds the flight sources of a source checkout (it is a developer tool).
ROOT = Path(__file__).resolve().parents[1]
TARGET_DIR = ROOT / "core_cpp" / "targets" / "cortex_m7"
INSTRUCTIONS_PER_TICK = 40  # 25 MHz SysTick, 1 ns per instruction with -icount shift=0
RAM_BASE = 0x20000000

# Tool -> Debian package that provides it (issue 10: a missing toolchain names the package).
TOOLS: dict[str, str] = {
    "arm-none-eabi-g++": "gcc-arm-none-eabi",
    "arm-none-eabi-size": "binutils-arm-none-eabi (pulled in by gcc-arm-none-eabi)",
    "qemu-system-arm": "qemu-system-arm",
}
NEWLIB_SPECS = Path("/usr/lib/arm-none-eabi/newlib/rdimon.specs")
# C++ headers and libraries for the cross compiler: libstdc++-arm-none-eabi-newlib (+ its -dev),
# a Recommends of libnewlib-arm-none-eabi, so a default `apt-get install` of the Makefile's
# three packages brings it; `--no-install-recommends` would not.
CXX_HEADERS = Path("/usr/include/newlib/c++")


#: Issue 10 target for the paper-sized 3 x 128 LSTM step (= the stm32f7 budget of
#: ground/data/cpu_profiles.toml: 2.5 ms at 216 MHz, CPI 1).
LSTM_STEP_BUDGET_INSTRUCTIONS = 540_000


class ToolchainMissingError(RuntimeError):
    """The cross toolchain or QEMU is not installed; the message names the Debian package."""


@dataclass(frozen=True)
class PilCaseSpec:
    """A golden case: a seeded synthetic network and its input sequence."""

    name: str
    cell: str
    layers: int
    hidden: int
    steps: int
    seed: int
    #: Features (calibration and sequence) multiplied by this: a gain of 100 drives layer 0's
    #: multiplier shifts below 33, which takes the Cortex-M kernel's 64-bit epilogue path.
    input_gain: float = 1.0
    #: 16: the int16-weight option (blob dtype 2), two int8 planes per matrix on the target.
    weight_bits: int = 8
    #: 16: layer 0's W alone int16 (QuantConfig.input_weight_bits; two planes for that matrix).
    input_weight_bits: int | None = None
    #: The shipped trained model of ``cell`` (ground/data/models) instead of a seeded synthetic
    #: network: its flight blob on the first ``steps`` decisions of the episodes it flies
    #: (tests/data/nn_closed_loop_<cell>.npz).
    shipped: bool = False
    #: With ``shipped``: the model re-quantised with ``weight_bits`` / ``input_weight_bits``
    #: (``cubecorr export --requantize``) instead of the blob that ships.
    requantize: bool = False


def step_key(spec: PilCaseSpec) -> str:
    """The issue-10 function key of a case's step(): lstm_step_fixed or gru_step_fixed."""
    return f"{spec.cell}_step_fixed"


SMALL = PilCaseSpec("small_lstm_2x32", "lstm", 2, 32, 20, 7)
PAPER = PilCaseSpec("paper_lstm_3x128", "lstm", 3, 128, 8, 3)
WIDE = PilCaseSpec("wide_input_lstm_2x32", "lstm", 2, 32, 12, 11, input_gain=100.0)
#: Layer-0 shifts of 30-31: the fused path's short-shift form (rescale_lo32), which the shipped
#: LSTM re-quantised all int8 exercised until session 11 and again since session 15 (shifts
#: 28-31; the session-11 network had a shift of 27); this case keeps it covered either way.
MID = PilCaseSpec("mid_input_lstm_2x32", "lstm", 2, 32, 12, 11, input_gain=20.0)
SMALL_GRU = PilCaseSpec("small_gru_2x32", "gru", 2, 32, 12, 5)
#: int16 weights: the target runs them on the SMLALD kernel, unfused (lstm_fixed.hpp); a
#: 3 x 128 int16 network does not fit the Cortex-M7 build's one-plane arena.
SMALL_INT16 = PilCaseSpec("small_lstm_int16_2x32", "lstm", 2, 32, 12, 9, weight_bits=16)
SMALL_GRU_INT16 = PilCaseSpec("small_gru_int16_2x32", "gru", 2, 32, 8, 6, weight_bits=16)
#: int8 with int16 input weights: layer 0's W int16 (the SMLALD kernel; the one-plane arena keeps
#: room for it), the other matrices int8. The shipped LSTM (27 inputs, int16 input weights since
#: session 8) and the same model re-quantised all int8: what the network that flies costs on
#: the target, and what the option changes.
SMALL_INT16_INPUT = PilCaseSpec("small_lstm_int16_input_2x32", "lstm", 2, 32, 12, 10,
                                input_weight_bits=16)
#: The int16 W's other target paths: layer-0 shifts too short for the fused bound (features
#: x 4000: the unfused SMLALD pass, rescale_wide with shifts below 32 too), and a GRU (the
#: generic matvec on the int16 matrix).
WIDE_INT16_INPUT = PilCaseSpec("wide_input_lstm_int16_input_2x32", "lstm", 2, 32, 12, 12,
                               input_gain=4000.0, input_weight_bits=16)
SMALL_GRU_INT16_INPUT = PilCaseSpec("small_gru_int16_input_2x32", "gru", 2, 32, 8, 13,
                                    input_weight_bits=16)
SHIPPED_LSTM = PilCaseSpec("shipped_lstm_3x128", "lstm", 3, 128, 8, 0, shipped=True)
SHIPPED_LSTM_INT8 = PilCaseSpec("shipped_lstm_int8_3x128", "lstm", 3, 128, 8, 0, shipped=True,
                                requantize=True)
PAPER_GRU = PilCaseSpec("paper_gru_3x128", "gru", 3, 128, 6, 4)
#: The shipped GRU (int16 input weights since session 11) on its own first decisions.
SHIPPED_GRU = PilCaseSpec("shipped_gru_3x128", "gru", 3, 128, 8, 0, shipped=True)
#: The cases the test suite builds: every kernel path of the target, each a few seconds.
TEST_CASES = [SMALL, WIDE, MID, SMALL_GRU, SMALL_INT16, SMALL_GRU_INT16, SMALL_INT16_INPUT,
              WIDE_INT16_INPUT, SMALL_GRU_INT16_INPUT]
#: Everything: the test cases, the shipped LSTM and the paper-sized networks the budgets are
#: about (PAPER last of the 3 x 128 LSTMs: of cases of one size, the last gives the function
#: keys).
ALL_CASES = [*TEST_CASES, SHIPPED_LSTM, SHIPPED_LSTM_INT8, PAPER, SHIPPED_GRU, PAPER_GRU]


@dataclass
class GoldenCase:
    spec: PilCaseSpec
    blob: bytes
    xs: np.ndarray  #: (steps, input_size) float64
    y_bits: np.ndarray  #: (steps, outputs) uint64, host step() outputs
    acc: np.ndarray  #: (steps, outputs) int64, host step_q() accumulators
    h_crc: int
    c_crc: int


@dataclass
class FunctionCount:
    """SysTick-derived count of one function: per call (mean over reps), min and max."""

    reps: int
    ticks_total: int
    ticks_min: int
    ticks_max: int

    @property
    def instructions(self) -> int:
        return round(self.ticks_total * INSTRUCTIONS_PER_TICK / self.reps)


@dataclass
class CaseResult:
    name: str
    cell: str
    layers: int
    hidden: int
    blob_bytes: int
    steps: int
    bit_exact: bool
    mismatches: list[str]
    functions: dict[str, FunctionCount]


@dataclass
class PilResult:
    cases: list[CaseResult]
    flash_bytes: int
    ram_bytes: int
    stack_bytes: int
    sizeof_fixed_rnn: int
    global_functions: dict[str, FunctionCount]  #: once per image (the FixedRnn construction)
    sections: dict[str, int]
    profile: CpuProfile
    raw_output: str = field(repr=False, default="")
    #: The float flight core's image (EKF), when it ran: ground.pil_core.CoreResult
    core: object | None = None
    #: The planner + full-tick image, when it ran: ground.pil_fsw.FswResult
    fsw: object | None = None

    @property
    def bit_exact(self) -> bool:
        return all(c.bit_exact for c in self.cases)


def check_toolchain() -> None:
    """Raise ToolchainMissingError naming the Debian package of the first missing piece."""
    for tool, pkg in TOOLS.items():
        if shutil.which(tool) is None:
            raise ToolchainMissingError(f"{tool} not found: install the Debian package {pkg}")
    if not NEWLIB_SPECS.exists():
        raise ToolchainMissingError(f"{NEWLIB_SPECS} not found: install the Debian package "
                                    "libnewlib-arm-none-eabi")
    if not CXX_HEADERS.is_dir():
        raise ToolchainMissingError(f"{CXX_HEADERS} not found: install the Debian package "
                                    "libstdc++-arm-none-eabi-newlib")


def _crc16(a: np.ndarray) -> int:
    return zlib.crc32(np.ascontiguousarray(a, dtype="<i2").tobytes())


def golden(spec: PilCaseSpec) -> GoldenCase:
    """Blob, inputs and the host's fixed-point results for one case."""
    from flight.inference import FixedNetwork, load_network
    from ground.flight_blob import write_fixed_blob
    from ground.nn_synthetic import N_FEATURES, N_OUTPUTS, feature_sequences, random_weights
    from ground.quantize import QuantConfig, quantize

    if spec.shipped:
        blob, xs = _shipped(spec)
    else:
        rng = np.random.default_rng(spec.seed)
        w = random_weights(rng, spec.cell, N_FEATURES, spec.hidden, N_OUTPUTS, spec.layers)
        blob = write_fixed_blob(quantize(w, feature_sequences(rng, 4, 300) * spec.input_gain,
                                         QuantConfig(weight_bits=spec.weight_bits,
                                                     input_weight_bits=spec.input_weight_bits)))
        xs = feature_sequences(rng, 1, spec.steps)[0] * spec.input_gain
    net = load_network(blob)
    assert isinstance(net, FixedNetwork)
    net.reset()
    y = np.asarray(net.run(xs), dtype=np.float64)
    st = net.state()
    h1, c1 = _crc16(st.h_raw), _crc16(st.c_raw)
    net.reset()
    xq = np.stack([net.quantize(x) for x in xs])
    acc = np.asarray(net.run_quantized(xq), dtype=np.int64)
    st = net.state()
    if (_crc16(st.h_raw), _crc16(st.c_raw)) != (h1, c1):
        raise RuntimeError(f"{spec.name}: host step() and step_q() states differ")
    return GoldenCase(spec=spec, blob=blob, xs=xs, y_bits=y.view(np.uint64), acc=acc,
                      h_crc=h1, c_crc=c1)


def _shipped(spec: PilCaseSpec) -> tuple[bytes, np.ndarray]:
    """A shipped model's blob (or, with ``requantize``, ``cubecorr export --requantize`` with
    the case's widths) and the first decisions of the episodes it flies."""
    from ground.export import calibration_sets, export_quant, stack_sequences
    from ground.flight_blob import weights_from_onnx, write_fixed_blob
    from ground.learned import SHIPPED_MODELS
    from ground.quantize import quantize

    d = SHIPPED_MODELS / spec.cell
    if not spec.requantize:
        blob = (d / "flight.blob").read_bytes()
    else:
        seqs, _, _ = calibration_sets(d)
        weights = weights_from_onnx((d / "model.onnx").read_bytes())
        blob = write_fixed_blob(quantize(weights, stack_sequences(seqs),
                                         export_quant(spec.weight_bits, spec.input_weight_bits)))
    rec = np.load(ROOT / "tests" / "data" / f"nn_closed_loop_{spec.cell}.npz")
    return blob, rec["features"][: spec.steps].astype(np.float64)


def _c_ident(name: str) -> str:
    return re.sub(r"\W", "_", name)


def write_header(cases: list[GoldenCase], path: Path) -> None:
    """pil_golden.h: blobs (bytes) and inputs (exact hex-float literals) for the target."""
    nx = max(c.xs.shape[1] for c in cases)
    ny = max(c.y_bits.shape[1] for c in cases)
    out = ["// Generated by tools/pil.py: do not edit, do not commit.", "#pragma once",
           '#include "pil_case.hpp"', "namespace pil {",
           f"inline constexpr int kMaxInput = {nx};", f"inline constexpr int kMaxOutput = {ny};"]
    for c in cases:
        ident = _c_ident(c.spec.name)
        out.append(f"alignas(8) const std::uint8_t kBlob_{ident}[{len(c.blob)}] = {{")
        for k in range(0, len(c.blob), 24):
            out.append(",".join(str(b) for b in c.blob[k:k + 24]) + ",")
        out.append("};")
        out.append(f"const double kXs_{ident}[{c.xs.size}] = {{")
        out.extend(", ".join(float(v).hex() for v in row) + "," for row in c.xs)
        out.append("};")
    out.append(f"inline constexpr int kNumCases = {len(cases)};")
    out.append("const Case kCases[kNumCases] = {")
    for c in cases:
        ident = _c_ident(c.spec.name)
        out.append(f'  {{"{c.spec.name}", kBlob_{ident}, {len(c.blob)}, {c.xs.shape[0]}, '
                   f"{c.xs.shape[1]}, {c.y_bits.shape[1]}, kXs_{ident}, "
                   f'"{step_key(c.spec)}"}},')
    out.extend(["};", "}  // namespace pil", ""])
    path.write_text("\n".join(out))


def build(cases: list[GoldenCase], build_dir: Path) -> Path:
    """Write the golden header and cross-compile; returns the ELF image."""
    build_dir.mkdir(parents=True, exist_ok=True)
    write_header(cases, build_dir / "pil_golden.h")
    make_target(None, build_dir, jobs=min(8, _ncpu()))
    return build_dir / "pil.elf"


def make_target(target: str | None, build_dir: Path, jobs: int = 2) -> None:
    """Run the cross Makefile (``target`` None: its default image) with the golden header
    already in ``build_dir``; RuntimeError with make's output when the build fails."""
    cmd = ["make", "-s", "-C", str(TARGET_DIR)] + ([target] if target else [])
    cmd += [f"BUILD={build_dir.resolve()}", f"GOLDEN_DIR={build_dir.resolve()}", f"-j{jobs}"]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"cross build failed:\n{proc.stdout}\n{proc.stderr}")


def _ncpu() -> int:
    import os

    return os.cpu_count() or 1


def run_qemu(elf: Path, timeout_s: float) -> str:
    """Run the image; the target's semihosting exit status is QEMU's exit status."""
    cmd = ["qemu-system-arm", "-M", "mps2-an500", "-cpu", "cortex-m7", "-nographic",
           "-monitor", "none", "-serial", "none",
           "-semihosting-config", "enable=on,target=native", "-icount", "shift=0",
           "-kernel", str(elf)]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s,
                              check=False)
    except subprocess.TimeoutExpired as e:
        raise RuntimeError(f"qemu did not finish within {timeout_s} s") from e
    if proc.returncode != 0 or "PIL done rc=0" not in proc.stdout:
        raise RuntimeError(f"target run failed (qemu rc {proc.returncode}):\n"
                           f"{proc.stdout[-3000:]}\n{proc.stderr[-2000:]}")
    return proc.stdout


def footprint(elf: Path) -> tuple[int, int, dict[str, int]]:
    """(flash bytes, RAM bytes, section sizes) from ``arm-none-eabi-size -A``.

    Flash: every allocated section below RAM_BASE plus the .data initialisers; RAM: every section
    at or above RAM_BASE (.data, .bss, the newlib heap reserve and the fixed stack region).
    """
    txt = subprocess.run(["arm-none-eabi-size", "-A", str(elf)], capture_output=True, text=True,
                         check=True).stdout
    flash = ram = 0
    sections: dict[str, int] = {}
    for line in txt.splitlines():
        parts = line.split()
        if len(parts) != 3 or not parts[0].startswith(".") or not parts[1].isdigit():
            continue
        name, size, addr = parts[0], int(parts[1]), int(parts[2])
        if addr == 0 and name not in (".isr_vector", ".text"):
            continue  # debug / comment sections are not loaded
        sections[name] = size
        if addr >= RAM_BASE:
            ram += size
            if name == ".data":
                flash += size
        else:
            flash += size
    return flash, ram, sections


_Y = re.compile(r"^PIL y (\S+) (\d+) (\d+) ([0-9a-f]{16})$")
_ACC = re.compile(r"^PIL acc (\S+) (\d+) (\d+) (-?\d+)$")
_STATE = re.compile(r"^PIL state (\S+) (\S+) h_crc=([0-9a-f]{8}) c_crc=([0-9a-f]{8})$")
_TIME = re.compile(r"^PIL time (\S+) (\S+) reps=(\d+) ticks_total=(\d+) ticks_min=(\d+) "
                   r"ticks_max=(\d+)$")
_STACK = re.compile(r"^PIL stack_bytes=(\d+)$")
_SIZEOF = re.compile(r"^PIL sizeof_fixed_rnn=(\d+)$")


def _int_line(out: str, pat: re.Pattern) -> int:
    m = next((m for ln in out.splitlines() if (m := pat.match(ln.strip()))), None)
    return int(m[1]) if m else -1


def compare(cases: list[GoldenCase], out: str) -> list[CaseResult]:
    """Parse the target's lines and compare every printed value with the host's."""
    lines = out.replace("\r", "").splitlines()
    results = []
    for g in cases:
        name = g.spec.name
        y = np.full(g.y_bits.shape, -1, dtype=np.int64)
        y_seen = np.zeros(g.y_bits.shape, dtype=bool)
        acc = np.zeros(g.acc.shape, dtype=np.int64)
        acc_seen = np.zeros(g.acc.shape, dtype=bool)
        states: dict[str, tuple[int, int]] = {}
        funcs: dict[str, FunctionCount] = {}
        for ln in lines:
            if (m := _Y.match(ln)) and m[1] == name:
                k, o = int(m[2]), int(m[3])
                y[k, o] = np.int64(np.uint64(int(m[4], 16)).view(np.int64))
                y_seen[k, o] = True
            elif (m := _ACC.match(ln)) and m[1] == name:
                acc[int(m[2]), int(m[3])] = int(m[4])
                acc_seen[int(m[2]), int(m[3])] = True
            elif (m := _STATE.match(ln)) and m[1] == name:
                states[m[2]] = (int(m[3], 16), int(m[4], 16))
            elif (m := _TIME.match(ln)) and m[1] == name:
                funcs[m[2]] = FunctionCount(int(m[3]), int(m[4]), int(m[5]), int(m[6]))
        bad = []
        if not y_seen.all():
            bad.append(f"{int((~y_seen).sum())} step() outputs missing")
        elif not np.array_equal(y, g.y_bits.view(np.int64)):
            bad.append(f"step() outputs differ at {np.argwhere(y != g.y_bits.view(np.int64))[:5]}")
        if not acc_seen.all():
            bad.append(f"{int((~acc_seen).sum())} accumulators missing")
        elif not np.array_equal(acc, g.acc):
            bad.append(f"step_q() accumulators differ at {np.argwhere(acc != g.acc)[:5]}")
        for p in ("step", "step_q"):
            if states.get(p) != (g.h_crc, g.c_crc):
                bad.append(f"{p}: state CRC {states.get(p)} != host {(g.h_crc, g.c_crc)}")
        if step_key(g.spec) not in funcs:
            bad.append(f"no {step_key(g.spec)} timing")
        results.append(CaseResult(name=name, cell=g.spec.cell, layers=g.spec.layers,
                                  hidden=g.spec.hidden, blob_bytes=len(g.blob), steps=g.spec.steps,
                                  bit_exact=not bad, mismatches=bad, functions=funcs))
    return results


def run_pil(specs: list[PilCaseSpec], build_dir: Path, profile: str = "stm32f7",
            timeout_s: float = 120.0, with_core: bool = False) -> PilResult:
    """The inference-core image on ``specs``; with ``with_core`` also the float core's image
    (``ground.pil_core``) and the planner + tick image (``ground.pil_fsw``), both in
    ``build_dir / "core"`` (they share the objects of the EKF's sources)."""
    check_toolchain()
    core = fsw = None
    if with_core:
        from ground import pil_core, pil_fsw

        core = pil_core.run_core_pil(build_dir / "core", timeout_s)
        fsw = pil_fsw.run_fsw_pil(build_dir / "core", max(timeout_s, 300.0))
    cases = [golden(s) for s in specs]
    elf = build(cases, build_dir)
    out = run_qemu(elf, timeout_s)
    flash, ram, sections = footprint(elf)
    glob = {m[2]: FunctionCount(int(m[3]), int(m[4]), int(m[5]), int(m[6]))
            for ln in out.splitlines() if (m := _TIME.match(ln.strip())) and m[1] == "all"}
    return PilResult(cases=compare(cases, out), flash_bytes=flash, ram_bytes=ram,
                     stack_bytes=_int_line(out, _STACK),
                     sizeof_fixed_rnn=_int_line(out, _SIZEOF), global_functions=glob,
                     sections=sections,
                     profile=cpu_profiles.load(profile), raw_output=out, core=core, fsw=fsw)


def _time_us(instructions: float, p: CpuProfile) -> float:
    return p.time_us(instructions)


def timed_functions(r: PilResult) -> dict[str, tuple[str, FunctionCount]]:
    """Function key -> (case, count), each key from the largest case that times it (the
    paper-sized networks when they ran)."""
    out: dict[str, tuple[str, FunctionCount]] = {}
    for c in sorted(r.cases, key=lambda c: c.layers * c.hidden):
        for k, f in c.functions.items():
            if k != "empty":
                out[k] = (c.name, f)
    if r.core is not None:
        for k, f in r.core.functions.items():
            out[k] = ("ekf_scenario", f)
    if r.fsw is not None:
        out.update({k: (FSW_CASE, f) for k, f in r.fsw.function_counts().items()})
    return out


#: The case name of the planner + tick image's functions (JSON "case", the fixture's key).
FSW_CASE = "fsw_scenario"


@dataclass(frozen=True)
class Verdict:
    function: str
    instructions: int | None  #: None: not measured on the target (yet)
    est_us: float | None
    budget_us: float
    budget_instructions: int
    case: str | None

    @property
    def verdict(self) -> str:
        if self.instructions is None:
            return "not measured"
        return "pass" if self.instructions <= self.budget_instructions else "fail"


def _judged(fn_key: str, f: FunctionCount) -> int:
    """The count a budget judges: the mean per call, but for the flight-software tick classes
    the worst call (one FlightSoftware::tick slice), since the budget is a deadline per call."""
    if fn_key == "fsw_tick" or fn_key.startswith("fsw_tick_"):
        return f.ticks_max * INSTRUCTIONS_PER_TICK
    return f.instructions


def verdicts(r: PilResult) -> list[Verdict]:
    """Every budgeted function of the profile against what the target measured."""
    p = r.profile
    timed = timed_functions(r)
    out = []
    for fn_key, budget in p.budgets_us.items():
        case, f = timed.get(fn_key, (None, None))
        n = None if f is None else _judged(fn_key, f)
        out.append(Verdict(fn_key, n, None if n is None else p.time_us(n), budget,
                           p.budget_instructions(fn_key), case))
    # The other measured ticks (the worst ones) against the same tick budget: they are
    # reported, pass or fail, never hidden (docs/pil.md "The full tick").
    if "fsw_tick" in p.budgets_us:
        for fn_key, (case, f) in timed.items():
            if fn_key.startswith("fsw_tick_"):
                n = _judged(fn_key, f)
                out.append(Verdict(fn_key, n, p.time_us(n),
                                   p.budgets_us["fsw_tick"], p.budget_instructions("fsw_tick"),
                                   case))
    return out


def images(r: PilResult) -> dict[str, dict[str, int]]:
    """Footprint of every image that ran: ``nn`` (the test networks), ``ekf``, ``fsw`` (the
    flight configuration: planner, EKF, tick and the 3 x 128 LSTM corrector)."""
    out = {"nn": {"flash_bytes": r.flash_bytes, "ram_bytes": r.ram_bytes,
                  "stack_bytes": r.stack_bytes}}
    for name, im in (("ekf", r.core), ("fsw", r.fsw)):
        if im is not None:
            out[name] = {"flash_bytes": im.flash_bytes, "ram_bytes": im.ram_bytes,
                         "stack_bytes": im.stack_bytes}
    if r.fsw is not None:
        # Without the runner's fixed 32 KiB stack region and 8 KiB newlib heap reserve: the
        # static data plus the measured stack high-water mark.
        sec = r.fsw.sections
        out["fsw"]["ram_min_bytes"] = (sec.get(".data", 0) + sec.get(".bss", 0)
                                       + r.fsw.stack_bytes)
    return out


def image_verdict(p: CpuProfile, im: dict[str, int]) -> str:
    ok = p.sram_bytes is None or im["ram_bytes"] <= p.sram_bytes
    ok = ok and (p.flash_bytes is None or im["flash_bytes"] <= p.flash_bytes)
    return "pass" if ok else "fail"


def memory_verdict(r: PilResult) -> str:
    """pass when every image that ran fits the profile's SRAM and flash."""
    ims = images(r)
    return "pass" if all(image_verdict(r.profile, im) == "pass" for im in ims.values()) \
        else "fail"


def to_json(r: PilResult) -> dict:
    """The issue-10 JSON object. ``functions`` holds each function from the largest case that
    times it; every case is under ``cases``; ``verdicts`` is pass/fail per budgeted function
    (functions not on the target yet are listed under ``not_measured``) and for ``memory``."""
    p = r.profile

    def fn(f: FunctionCount) -> dict:
        return {"instructions": f.instructions, "instructions_min": f.ticks_min * 40,
                "instructions_max": f.ticks_max * 40, "reps": f.reps,
                "est_us": _time_us(f.instructions, p)}

    timed = timed_functions(r)
    vs = verdicts(r)
    verdict = {v.function: v.verdict for v in vs if v.instructions is not None}
    verdict["memory"] = memory_verdict(r)
    return {
        "functions": {k: {**fn(f), "case": case} for k, (case, f) in timed.items()},
        "bit_exact": r.bit_exact,
        "flash_bytes": r.flash_bytes,
        "ram_bytes": r.ram_bytes,
        "stack_bytes": r.stack_bytes,
        "sizeof_fixed_rnn": r.sizeof_fixed_rnn,
        "global_functions": {k: fn(v) for k, v in r.global_functions.items()},
        "sections": r.sections,
        "profile": p.to_dict(),
        "verdicts": verdict,
        "budgets": [{"function": v.function, "instructions": v.instructions,
                     "est_us": v.est_us, "budget_us": v.budget_us,
                     "budget_instructions": v.budget_instructions, "case": v.case,
                     "verdict": v.verdict} for v in vs],
        "not_measured": [v.function for v in vs if v.instructions is None],
        "float_core": None if r.core is None else core_json(r.core),
        "fsw": None if r.fsw is None else r.fsw.as_json(p),
        "images": {k: {**im, "verdict": image_verdict(p, im)} for k, im in images(r).items()},
        "float_bit_exact": float_bit_exact(r),
        "lstm_step_budget_instructions": LSTM_STEP_BUDGET_INSTRUCTIONS,
        "cases": [{"name": c.name, "cell": c.cell, "layers": c.layers, "hidden": c.hidden,
                   "blob_bytes": c.blob_bytes, "steps": c.steps, "bit_exact": c.bit_exact,
                   "mismatches": c.mismatches,
                   "functions": {k: fn(v) for k, v in c.functions.items()}} for c in r.cases],
    }


def float_bit_exact(r: PilResult) -> dict[str, dict]:
    """Per float function: target == host module (``flight._core``), bit for bit, or the
    measured difference (docs/pil.md "Bit-exactness across builds")."""
    out: dict[str, dict] = {}
    if r.core is not None:
        out["ekf_cycle"] = {"bit_exact": r.core.bit_exact,
                            "identical_fraction": r.core.identical_fraction,
                            "max_rel_diff": r.core.max_rel_diff}
    if r.fsw is not None:
        out.update(r.fsw.float_bit_exact())
    return out


def core_json(c) -> dict:
    """The float core's comparison (ground.pil_core.CoreResult) for the JSON."""
    return {"bit_exact": c.bit_exact,
            "identical_fraction": c.identical_fraction,
            "max_rel_diff": c.max_rel_diff, "rel_tolerance": c.rel_tolerance,
            "within_tolerance": c.within_tolerance, "libm_differs": c.libm_differs,
            "mismatches": c.mismatches, "flash_bytes": c.flash_bytes, "ram_bytes": c.ram_bytes,
            "stack_bytes": c.stack_bytes}


def render_table(r: PilResult) -> str:
    """The human-readable PIL report."""
    out: list[str] = []
    p = r.profile
    out.append(f"PIL: qemu mps2-an500 Cortex-M7, -icount shift=0, instructions = SysTick ticks x "
          f"{INSTRUCTIONS_PER_TICK}")
    out.append(f"profile {p.name}: {p.core} {p.clock_hz / 1e6:.0f} MHz, CPI {p.cpi:g} "
               f"({p.cpi_source})")
    for c in r.cases:
        out.append(f"\n{c.name}: {c.layers} x {c.hidden} {c.cell.upper()}, "
                   f"blob {c.blob_bytes} B, "
                   f"{c.steps} steps, bit-exact vs host: {'yes' if c.bit_exact else 'NO'}")
        for m in c.mismatches:
            out.append(f"  mismatch: {m}")
        out.append(f"  {'function':<18}{'reps':>5}{'instr/call':>13}{'min':>11}{'max':>11}"
              f"{'est. us':>11}")
        for k, f in c.functions.items():
            out.append(f"  {k:<18}{f.reps:>5}{f.instructions:>13,}{f.ticks_min * 40:>11,}"
                  f"{f.ticks_max * 40:>11,}{_time_us(f.instructions, p):>11.1f}")
    for k, f in r.global_functions.items():
        out.append(f"\n{k} (once per image): {f.instructions:,} instructions, "
              f"{_time_us(f.instructions, p):.1f} us")
    out.append(f"FixedRnn object: {r.sizeof_fixed_rnn:,} B (static, .bss)")
    stack_region = r.sections.get(".stack", 0)
    out.append(f"\nflash {r.flash_bytes:,} B, RAM {r.ram_bytes:,} B (incl. {stack_region:,}"
          f" B stack region, {r.sections.get('.heap', 0):,} B heap reserve), stack high-water "
          f"{r.stack_bytes:,} B")
    if r.core is not None:
        c = r.core
        out.append(f"\nfloat core (EKF, {len(c.functions) and c.functions['ekf_cycle'].reps} "
                   f"cycles): {c.identical_fraction:.1%} of states/covariance bit-identical, "
                   f"max relative difference {c.max_rel_diff:.2e} (tolerance "
                   f"{c.rel_tolerance:.0e}: {'ok' if c.within_tolerance else 'EXCEEDED'})")
        out.append("  both builds: EIGEN_DONT_VECTORIZE, -ffp-contract=off; bit-identical to the "
                   "host module: " + ("yes" if c.bit_exact else "NO"))
        out.append("  libm (newlib vs glibc) differs on "
                   + ", ".join(f"{k} {v:.0%}" for k, v in c.libm_differs.items())
                   + " of probe arguments")
        for k, f in c.functions.items():
            out.append(f"  {k:<18}{f.reps:>5}{f.instructions:>13,}{f.ticks_min * 40:>11,}"
                       f"{f.ticks_max * 40:>11,}{_time_us(f.instructions, p):>11.1f}")
        out.append(f"  image: flash {c.flash_bytes:,} B, RAM {c.ram_bytes:,} B, stack "
                   f"high-water {c.stack_bytes:,} B")
    if r.fsw is not None:
        out.append("")
        out.extend(r.fsw.render(p))
    out.append(f"\nbudgets, profile {p.name} (ground/data/cpu_profiles.toml; the fsw_tick "
               "classes: their worst call):")
    out.append(f"  {'function':<18}{'instr':>11}{'est. us':>11}{'budget us':>12}"
               f"{'budget instr':>14}  verdict")
    for v in verdicts(r):
        n = "-" if v.instructions is None else f"{v.instructions:,}"
        t = "-" if v.est_us is None else f"{v.est_us:.1f}"
        out.append(f"  {v.function:<18}{n:>11}{t:>11}{v.budget_us:>12,.0f}"
                   f"{v.budget_instructions:>14,}  {v.verdict}")
    sram = "-" if p.sram_bytes is None else f"{p.sram_bytes // 1024} KB"
    flash = "-" if p.flash_bytes is None else f"{p.flash_bytes // 1024} KB"
    for name, im in images(r).items():
        out.append(f"  {'memory ' + name:<18}RAM {im['ram_bytes']:,} B of {sram}, flash "
                   f"{im['flash_bytes']:,} B of {flash}  {image_verdict(p, im)}")
    return "\n".join(out)


#: Recorded instruction counts, the regression fixture of issue 10 (tests/test_pil.py fails on
#: a rise of more than REGRESSION_TOLERANCE); rewrite it with ``tools/pil.py --record``.
COUNTS_FIXTURE = ROOT / "tests" / "data" / "instruction_counts.json"
REGRESSION_TOLERANCE = 0.10
#: Per-call functions recorded (load and the once-per-image construction are start-up costs).
RECORDED_FUNCTIONS = ("lstm_step_fixed", "gru_step_fixed", "lstm_step_q", "quantize", "reset")


def counts(r: PilResult) -> dict[str, dict[str, int]]:
    """case -> function -> instructions per call, for the recorded functions (and the float
    core's EKF scenario when it ran)."""
    out = {c.name: {k: f.instructions for k, f in c.functions.items()
                    if k in RECORDED_FUNCTIONS} for c in r.cases}
    if r.core is not None:
        out["ekf_scenario"] = {k: f.instructions for k, f in r.core.functions.items()}
    if r.fsw is not None:
        out[FSW_CASE] = {k: f.instructions for k, f in r.fsw.function_counts().items()}
    return out


def regressions(measured: dict[str, dict[str, int]], recorded: dict[str, dict[str, int]],
                tolerance: float = REGRESSION_TOLERANCE) -> list[str]:
    """Every recorded (case, function) that is missing or rose by more than ``tolerance``."""
    bad = []
    for case, fns in recorded.items():
        for fn_key, n0 in fns.items():
            n = measured.get(case, {}).get(fn_key)
            if n is None:
                bad.append(f"{case}/{fn_key}: not measured")
            elif n > n0 * (1.0 + tolerance):
                bad.append(f"{case}/{fn_key}: {n:,} instructions, {n / n0 - 1.0:+.1%} over the "
                           f"recorded {n0:,}")
    return bad


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--small-only", action="store_true", help="only the small test cases")
    ap.add_argument("--profile", choices=cpu_profiles.names(), default=cpu_profiles.DEFAULT_PROFILE)
    ap.add_argument("--build-dir", type=Path, default=ROOT / "build" / "pil")
    ap.add_argument("--timeout", type=float, default=300.0, help="qemu timeout [s]")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--record", action="store_true",
                    help=f"write the counts to {COUNTS_FIXTURE.relative_to(ROOT)} (all cases)")
    a = ap.parse_args(argv)
    if a.record and a.small_only:
        print("pil: --record needs every case (drop --small-only)", file=sys.stderr)
        return 2
    specs = TEST_CASES if a.small_only else ALL_CASES
    try:
        r = run_pil(specs, a.build_dir, a.profile, a.timeout, with_core=not a.small_only)
    except ToolchainMissingError as e:
        print(f"pil: {e}", file=sys.stderr)
        return 2
    if a.record:
        if not r.bit_exact:
            print("pil: not bit-exact, counts not recorded", file=sys.stderr)
            return 1
        COUNTS_FIXTURE.parent.mkdir(parents=True, exist_ok=True)
        COUNTS_FIXTURE.write_text(json.dumps({"_about": "Cortex-M7 PIL instructions per call "
                                              "(tools/pil.py --record; docs/pil.md)",
                                              "pil": counts(r)}, indent=1) + "\n")
    if a.json:
        print(json.dumps(to_json(r), indent=2))
    else:
        print(render_table(r))
    core_ok = r.core is None or r.core.within_tolerance
    fsw_ok = r.fsw is None or r.fsw.within_tolerance
    return 0 if r.bit_exact and core_ok and fsw_ok else 1


if __name__ == "__main__":
    sys.exit(main())
