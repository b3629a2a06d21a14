"""Step 4 of the demo: the flight functions timed on the host (ground/bench.py), counted on an
emulated Cortex-M7 (ground/pil.py) where the cross toolchain is installed, against a CPU budget.

The budget comes from the CPU profiles file when this checkout has one (``ground.cpu_profiles``);
otherwise from the targets of the Timing issue (#10) for ``stm32f7``, and the report says which.
Host times are x86-64 figures: they show the code's cost on this machine and against its peers,
not on the flight CPU. The verdict against the budget is taken only from Cortex-M7 instruction
counts (PIL), converted at the profile's clock and assumed CPI.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from ground import bench
from ground.figures import FigureFiles, LatencyRow, latency_vs_budget


@dataclass(frozen=True)
class CpuBudget:
    """A flight CPU and the time each flight function may take on it."""

    profile: str
    core: str
    clock_hz: float
    cpi: float  #: assumed cycles per instruction
    budgets_us: dict[str, float]
    source: str

    def time_us(self, instructions: float) -> float:
        """Estimated time of an instruction count: n CPI / f."""
        return instructions * self.cpi / self.clock_hz * 1e6


#: Issue 10's targets for stm32f7 (Cortex-M7, 216 MHz): an LSTM step of at most 540,000
#: instructions (2.5 ms at CPI 1) and a full flight-software tick with the LSTM of at most 5 ms.
ISSUE_10_STM32F7 = CpuBudget(
    profile="stm32f7", core="Cortex-M7", clock_hz=216e6, cpi=1.0,
    budgets_us={"lstm_step_fixed": 540_000 / 216e6 * 1e6, "fsw_tick": 5000.0},
    source="the targets of issue #10 (Timing): LSTM step <= 540,000 instructions, i.e. 2.5 ms "
    "at 216 MHz and CPI 1; full flight-software tick with the LSTM <= 5 ms "
    "(no CPU profiles file in this checkout)")


def load_budget(profile: str = "stm32f7") -> CpuBudget:
    """The profile from ground/data/cpu_profiles.toml (``ground.cpu_profiles``, Timing issue)
    when this checkout has it, else issue 10's stm32f7 targets."""
    try:
        from ground import cpu_profiles
    except ImportError:
        return ISSUE_10_STM32F7
    p = cpu_profiles.load(profile)
    return CpuBudget(profile=p.name, core=p.core, clock_hz=p.clock_hz, cpi=p.cpi,
                     budgets_us=dict(p.budgets_us),
                     source=f"`ground/data/cpu_profiles.toml` [{p.name}] (docs/cpu-budgets.md; "
                     f"control period {p.control_period_s:g} s). CPI: {p.cpi_source}")


#: Tiny sample counts for ``--quick`` (no peers, no callgrind): the figures are noisy.
MINIMAL = bench.BenchSettings(samples=100, warmup=20, plan_samples=10, ort_samples=2,
                              torch_samples=2, filterpy_samples=2, callgrind_iterations=2,
                              rounds=2, rewarm=1, quick=True)


def host_latencies(s: bench.BenchSettings,
                   progress: Callable[[str], None]) -> dict[str, bench.Latency]:
    """The flight functions alone, interleaved as in ``cubecorr bench`` (no peers, no
    callgrind)."""
    n = bench.calls_needed(s, s.samples, s.warmup)
    samplers, _kernel = bench.network_samplers(bench.paper_networks(), s)
    samplers += [bench.ekf_sampler(bench.ekf_work(n), s), bench.plan_sampler(s),
                 bench.fsw_sampler(bench.tick_stream(n), s)]
    return bench.interleaved(samplers, s.rounds, s.rewarm, progress)


@dataclass(frozen=True)
class PilFacts:
    """The Cortex-M7 run of the paper-sized LSTM (ground/pil.py)."""

    instructions: dict[str, int]
    bit_exact: bool
    flash_bytes: int
    ram_bytes: int
    stack_bytes: int
    #: The other tick classes against the tick budget (fsw_tick_after_arc, ..._max_gap), the
    #: worst call (catch-up slice) of each:
    #: function -> (instructions, verdict); the worst ticks are reported, never left out.
    worst_ticks: dict[str, tuple[int, str]] = field(default_factory=dict)
    #: The flight configuration's image (planner + tick + LSTM): (RAM bytes, verdict).
    fsw_image: tuple[int, str] | None = None


def pil_facts(build_dir: Path, timeout_s: float = 180.0) -> tuple[PilFacts | None, str]:
    """The PIL counts, or None and why not (toolchain missing, not a source checkout)."""
    from ground import pil

    if not pil.TARGET_DIR.is_dir():
        return None, f"not a source checkout ({pil.TARGET_DIR} missing)"
    try:
        specs = [c for c in (pil.PAPER, getattr(pil, "PAPER_GRU", None)) if c is not None]
        # with_core: the EKF image and the planner + tick image, for the ekf_cycle, plan_solve
        # and fsw_tick rows (the build directory keeps their objects between runs).
        res = pil.to_json(pil.run_pil(specs, build_dir, "stm32f7", timeout_s, with_core=True))
    except pil.ToolchainMissingError as err:
        return None, str(err)
    worst = {k: (int(v["instructions_max"]), res["verdicts"][k])
             for k, v in res["functions"].items()
             if k.startswith("fsw_tick_") and k in res["verdicts"]}
    im = (res.get("images") or {}).get("fsw")
    return PilFacts({k: int(v["instructions"]) for k, v in res["functions"].items()},
                    bool(res["bit_exact"]), int(res["flash_bytes"]), int(res["ram_bytes"]),
                    int(res["stack_bytes"]), worst,
                    None if im is None else (int(im["ram_bytes"]), im["verdict"])), ""


@dataclass
class TimingStep:
    budget: CpuBudget
    rows: list[LatencyRow]
    host_instructions: dict[str, int]  #: callgrind, x86-64 (empty when not run)
    peers: dict[str, dict]  #: peer -> {"median_us", "ratios"}
    pil: PilFacts | None
    pil_note: str  #: why the PIL did not run ("" when it did)
    mode: str  #: what bench settings gave the host figures
    figure: FigureFiles | None = None
    verdicts: dict[str, str] = field(default_factory=dict)
    wall_s: float = 0.0


def verdict(row: LatencyRow) -> str:
    """pass/fail of the target estimate against the budget, or why there is none."""
    if row.budget_us is None:
        return "no budget"
    if row.target_us is None:
        return "no target count"
    return "pass" if row.target_us <= row.budget_us else "fail"


def _bar(total: int):
    import sys

    from tqdm import tqdm

    return tqdm(total=total, desc="timing", file=sys.stderr, leave=False, disable=None,
                bar_format="{desc}: {n_fmt}/{total_fmt} {postfix}")


def timing_step(quick: bool, fig_dir: Path, pil_build_dir: Path | None = None) -> TimingStep:
    """Full: ``cubecorr bench --quick``'s settings (peers and callgrind included) and the PIL.
    Quick: the flight functions with tiny sample counts, no peers, callgrind or PIL."""
    t0 = time.perf_counter()
    budget = load_budget()
    settings = MINIMAL if quick else bench.BenchSettings.quick_settings()
    bar = _bar(settings.rounds + (0 if quick else 4))  # + fixtures, set-up, callgrind, pil

    def progress(label: str) -> None:
        bar.update(1)
        bar.set_postfix_str(label)

    instructions: dict[str, int] = {}
    peers: dict[str, dict] = {}
    try:
        if quick:
            latencies = host_latencies(settings, progress)
            mode = "minimal (100 calls per function, no peers, no callgrind)"
        else:
            try:
                res = bench.run_bench(settings, progress)
                latencies, instructions = res.functions, res.instructions
                peers = {k: {"median_us": v.median_us, "ratios": res.ratios(k)}
                         for k, v in res.peers.items()}
                mode = "cubecorr bench --quick settings (peers and callgrind in the same run)"
            except bench.ValgrindMissingError as err:
                latencies = host_latencies(settings, progress)
                mode = f"bench --quick settings without callgrind ({err})"
        if quick:
            pil, note = None, "not run in --quick"
        else:
            progress("pil")
            pil, note = pil_facts(pil_build_dir or bench_pil_dir())
    finally:
        bar.close()
    rows = []
    for name in bench.FUNCTIONS:
        lat = latencies[name]
        count = pil.instructions.get(name) if pil is not None else None
        rows.append(LatencyRow(name, lat.median_us, lat.p99_us,
                               None if count is None else budget.time_us(count),
                               budget.budgets_us.get(name)))
    step = TimingStep(budget, rows, instructions, peers, pil, note, mode)
    step.verdicts = {r.function: verdict(r) for r in rows}
    step.figure = latency_vs_budget(rows, fig_dir, budget.profile)
    step.wall_s = time.perf_counter() - t0
    return step


def bench_pil_dir() -> Path:
    """The PIL's own build directory of this checkout (the image is rebuilt incrementally)."""
    from ground import pil

    return pil.ROOT / "build" / "pil"
