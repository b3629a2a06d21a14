"""Processor-in-the-loop of the planner and the full flight-software tick on the emulated Cortex-M7.

Same method as ``ground.pil`` and ``ground.pil_core`` (docs/pil.md): golden inputs made on the
host, the flight sources cross-built by ``core_cpp/targets/cortex_m7/Makefile`` (target ``fsw``,
runner ``pil_fsw.cpp``), QEMU with ``-icount shift=0``, instructions = SysTick ticks x 40.

- ``plan_solve``: ``Planner::plan`` on the default scenario's request and configuration (as
  ``cubecorr plan`` and ``cubecorr bench``), ``PLAN_REPS`` solves. Every double of the plan
  (transfer orbit, residuals, drift elements, every arc) is compared with the host's.
- ``fsw_tick``: ``FlightSoftware::tick`` with the shipped 3 x 128 LSTM corrector
  (``ground/data/models/lstm/flight.blob``, ``NnCorrector``) in its *direct* form (the network's
  output is the correction; no bias compensation, no trim reserve), as the first shipped models
  flew. The shipped model is the residual form (feedback + network, docs/learning.md), whose
  tick also runs feedback, the bias compensation and the second-order target: those call sin,
  cos, atan2 ..., where newlib and glibc differ in the last bit, and the tick state then
  matched the host's to 4.3e-11 relative (7813 of 13563 values identical), not bit for bit
  (measured 2026-12-19, session 4). Bit-exact residual ticks need the libm calls of those paths
  made deterministic; until then this case holds the network and the tick to bit-exactness.
  The ticks are a closed-loop stream of the default scenario
  recorded on the host (``ground.bench.tick_stream``: GNSS fixes every 10 s, event ticks at
  ``next_event_ns``, the truth flying the commanded arcs), followed by a GNSS outage (event
  ticks only, each after the gap ``next_event_ns`` announces) and one tick after the longest
  gap ``FlightSoftware::predict_to`` accepts (``kFswMaxPredictChunks`` EKF chunks). After every
  tick the target prints the EKF state and, when an arc starts, the thrust command; at the end
  the counters and the covariance. The host values come from the shipped module
  (``flight._core``) replaying the same ticks.

Each tick is classified from the host's counters (fix, LSTM decision, arc start, outage, long
gap) and the table gives the instructions per class: the steady-state tick (a GNSS fix), the
tick with an LSTM decision, and the worst tick.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ground import pil

#: Closed-loop ticks replayed (fixes every 10 s plus event ticks: ~4.2 h, six arcs with their
#: LSTM decisions), then outage ticks at next_event_ns, then one maximal-gap tick.
STREAM_TICKS = 1500
OUTAGE_TICKS = 4
PLAN_REPS = 2
TRACE_FIX_TICKS = 10  #: fix ticks whose libm calls the trace image prints (see traced_ticks)
CONTROLLER = "lstm"
#: kFswMaxPredictChunks (fsw_tick.hpp) and kEkfMaxSubsteps (ekf.hpp): the longest gap a tick
#: may close is 64 chunks of 256 RK4 steps of h_max.
MAX_PREDICT_CHUNKS = 64
EKF_MAX_SUBSTEPS = 256

_NAN6 = np.full(6, np.nan)
#: Largest relative difference (against max(|x|, 1)) of any compared double, target vs the host
#: module, with the same schedule (commands, their times, counters). The ticks are bit-exact; the
#: plan parts at 1.2e-12 (newlib's libm against glibc's, 1 ulp on 4 % of its calls); docs/pil.md.
FSW_REL_TOLERANCE = 1e-10


# ------------------------------------------------------------------------------------------
# Plan: the doubles compared, as attribute paths valid in Python (binding) and C++ (struct)

_ELEMENTS = ("a", "ex", "ey", "i", "raan", "u")
PLAN_FIELDS: tuple[str, ...] = (
    "window_s", "total_dv_mps", "final_mass_kg", "initial_energy_jpkg", "target_energy_jpkg",
    "shortest_window_s",
    *(f"transfer.{f}" for f in ("a_m", "i_rad", "raan_rate_radps", "u_rate_radps", "guess_a_m",
                                "guess_i_rad", "split_raan_rad", "pure_estimate_mps",
                                "hybrid_estimate_mps")),
    *(f"residuals.{f}" for f in ("raan_rad", "u_rad", "a_m", "i_rad", "ex", "ey")),
    *(f"initial_drift.{f}" for f in _ELEMENTS), *(f"target_drift.{f}" for f in _ELEMENTS),
    "baseline.total_dv_mps",
)
ARC_FIELDS: tuple[str, ...] = (
    "t_start_s", "duration_s", "t_center_s", "u_anchor_rad", "dv_rtn_mps[0]", "dv_rtn_mps[1]",
    "dv_rtn_mps[2]", "accel_mps2", "mass_kg", *(f"waypoint.{f}" for f in _ELEMENTS))
PLAN_INTS: tuple[str, ...] = ("n_arcs", "transfer.k", "residuals.newton_iterations",
                              "residuals.passes")
COUNTERS: tuple[str, ...] = ("ticks", "ticks_rejected", "fixes_offered", "fixes_accepted",
                             "fixes_rejected", "decisions", "coast_decisions",
                             "corrector_failures", "estimate_failures", "commands", "replans",
                             "replan_failures", "ekf_reseeds", "catchup_slices", "fixes_dropped")
#: Per fired command: t_start_ns (int) and these doubles.
CMD_FIELDS: tuple[str, ...] = ("duration_s", "thrust_n", "dir_rtn[0]", "dir_rtn[1]",
                               "dir_rtn[2]", "dv_rtn_mps[0]", "dv_rtn_mps[1]", "dv_rtn_mps[2]",
                               "dv_correction_rtn_mps[0]", "dv_correction_rtn_mps[1]",
                               "dv_correction_rtn_mps[2]")


def _get(obj, path: str):
    for part in path.split("."):
        m = re.fullmatch(r"(\w+)\[(\d+)\]", part)
        obj = getattr(obj, m[1])[int(m[2])] if m else getattr(obj, part)
    return obj


def _cpp(path: str) -> str:
    """C++ spelling of an attribute path: Eigen vectors index with (i)."""
    return re.sub(r"\[(\d+)\]", r"(\1)", path)


def plan_values(plan) -> np.ndarray:
    vals = [float(_get(plan, f)) for f in PLAN_FIELDS]
    for k in range(plan.n_arcs):
        vals += [float(_get(plan.arcs[k], f)) for f in ARC_FIELDS]
    return np.asarray(vals)


# ------------------------------------------------------------------------------------------
# Golden inputs and the host's outputs


@dataclass
class TickClass:
    """What one tick did on the host (from the counters before and after it)."""

    fix: bool
    decision: bool
    command: bool
    gap_s: float  #: time since the previous accepted tick
    refused: bool = False  #: the tick was refused (kFswGapTooLong), state unchanged
    #: FlightSoftware::tick calls the tick took (its catch-up slices + the completing one)
    slices: int = 1


@dataclass
class FswGolden:
    plan_request: object  #: _core.PlanRequest
    planner_config: object  #: _core.PlannerConfig
    fsw_config: object  #: _core.FswConfig
    blob: bytes
    #: _core.NnCorrectorConfig of the host's corrector (the residual form and its feedback
    #: settings come from the shipped model's export.json, ground/learned.py)
    nn_config: object
    x0: np.ndarray
    p0: np.ndarray
    t_ns: np.ndarray
    fixes: np.ndarray  #: (n, 6), NaN rows: no fix
    plan: np.ndarray  #: host plan_values of the solve
    plan_ints: list[int]
    x: np.ndarray  #: (n, 9) host EKF state after each tick
    cmds: dict[int, tuple[int, np.ndarray]]  #: tick -> (t_start_ns, CMD_FIELDS values)
    counters: list[int]
    p_final: np.ndarray
    classes: list[TickClass]
    chunk_s: float


def golden_fsw(stream_ticks: int = STREAM_TICKS, outage_ticks: int = OUTAGE_TICKS) -> FswGolden:
    from flight import _core
    from flight.errors import InputError
    from ground import bench
    from ground.learned import model_path

    cfg = _fsw_config()
    req, pcfg = bench.plan_inputs()
    pcfg.arc_half_angle_rad = cfg.planner.arc_half_angle_rad  # the network's arcs
    plan = _core.Planner(pcfg).plan(req)
    stream = bench.tick_stream(stream_ticks, controller=CONTROLLER, direct_nn=True)
    fsw = bench.make_flight_software(stream.x0, stream.p0, CONTROLLER, direct_nn=True)
    ts = [int(t) for t in stream.t_ns]
    zs = [z for z in stream.fixes]
    xs, cmds, classes = [], {}, []
    prev = fsw.counters.as_dict()
    t_prev = 0
    # FlightSoftware::chunk_ns: kEkfMaxSubsteps steps of h_max, shortened by 0.1 %.
    chunk_s = 0.999 * EKF_MAX_SUBSTEPS * cfg.ekf.h_max_s

    def one(t: int, z: np.ndarray, may_refuse: bool = False) -> bool:
        """Tick the host; False when it refused the tick (only where may_refuse)."""
        nonlocal prev, t_prev
        try:
            cmd = fsw.tick(t) if np.isnan(z[0]) else fsw.tick(t, z[:3], z[3:])
        except InputError:
            if not may_refuse:
                raise
            cmd = None
        c = fsw.counters.as_dict()
        k = len(classes)
        classes.append(TickClass(fix=not np.isnan(z[0]),
                                 decision=c["decisions"] > prev["decisions"],
                                 command=cmd is not None and bool(cmd.fire),
                                 gap_s=(t - t_prev) / 1e9, refused=cmd is None,
                                 slices=1 + c["catchup_slices"] - prev["catchup_slices"]))
        xs.append(np.array(fsw.ekf.state, dtype=np.float64))  # a copy: the binding returns a view
        if cmd is not None and cmd.fire:
            cmds[k] = (int(cmd.t_start_ns), np.array([float(_get(cmd, f)) for f in CMD_FIELDS]))
        prev = c
        if cmd is not None:
            t_prev = t
        return cmd is not None

    for t, z in zip(ts, zs, strict=True):
        one(t, z)
    for _ in range(outage_ticks):  # GNSS outage: event ticks only
        ts.append(int(fsw.next_event_ns()))
        zs.append(_NAN6)
        one(ts[-1], zs[-1])
    # The longest gap predict_to accepts: kFswMaxPredictChunks chunks of kEkfMaxSubsteps steps
    # (one fewer when an arc is on: the gap is then split at the arc's end). A refused tick
    # (kFswGapTooLong) leaves the filter and the schedule unchanged (fsw_tick.hpp); it stays in
    # the stream, so the target takes the same refusal.
    chunk_ns = round(chunk_s * 1e9)
    t_last = ts[-1]
    for chunks in (MAX_PREDICT_CHUNKS + 1, MAX_PREDICT_CHUNKS, MAX_PREDICT_CHUNKS - 1):
        ts.append(t_last + chunks * chunk_ns)
        zs.append(_NAN6)
        if one(ts[-1], zs[-1], may_refuse=True):
            break
    counters = [int(getattr(fsw.counters, n)) for n in COUNTERS]
    return FswGolden(plan_request=req, planner_config=pcfg, fsw_config=cfg,
                     blob=model_path(CONTROLLER).read_bytes(), nn_config=_nn_config(),
                     x0=stream.x0, p0=stream.p0,
                     t_ns=np.asarray(ts, dtype=np.int64), fixes=np.asarray(zs),
                     plan=plan_values(plan), plan_ints=[int(_get(plan, f)) for f in PLAN_INTS],
                     x=np.asarray(xs), cmds=cmds, counters=counters,
                     p_final=np.array(fsw.ekf.covariance, dtype=np.float64), classes=classes,
                     chunk_s=chunk_s)


def _nn_config():
    """The NnCorrectorConfig of the host's corrector: the direct form (module docstring)."""
    from flight import _core

    return _core.NnCorrectorConfig()


def _fsw_config():
    """The direct form's tick configuration (bench.make_flight_software direct_nn), planned
    with the network's arcs (ground/learned.py model_arc_half_angle_rad)."""
    from ground.learned import model_arc_half_angle_rad
    from ground.scenario import load_scenario
    from ground.simulation import SimulationSettings, fsw_config

    cfg = fsw_config(load_scenario(None), SimulationSettings(), "open-loop")
    cfg.planner.arc_half_angle_rad = model_arc_half_angle_rad(CONTROLLER)
    return cfg


# ------------------------------------------------------------------------------------------
# Header


def _literal(v) -> str | None:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return _hex(v)
    if hasattr(type(v), "__members__"):  # a pybind11 enum
        return f"static_cast<cubecorr::{type(v).__name__}>({int(v)})"
    return None


def _hex(v: float) -> str:
    if math.isinf(v):
        return ("" if v > 0 else "-") + "std::numeric_limits<double>::infinity()"
    if math.isnan(v):  # a "not set" field, e.g. PlanRequest::hybrid_phase_hint_rad
        return "std::numeric_limits<double>::quiet_NaN()"
    return float(v).hex()


def struct_assignments(obj, prefix: str) -> list[str]:
    """``prefix.field = literal;`` for every bound field of a pybind11 struct, nested structs
    included (every field the host can set is written, so the target sees the host's config)."""
    out = []
    for name in sorted(n for n in dir(obj) if not n.startswith("_")):
        v = getattr(obj, name)
        if callable(v) and not hasattr(type(v), "__members__"):
            continue
        lit = _literal(v)
        if lit is None:
            out += struct_assignments(v, f"{prefix}.{name}")
        else:
            out.append(f"  {prefix}.{name} = {lit};")
    return out


def _doubles(name: str, vals) -> str:
    return f"const double {name}[{len(vals)}] = {{{', '.join(_hex(float(v)) for v in vals)}}};"


def traced_ticks(g: FswGolden) -> set[int]:
    """Ticks whose libm calls the trace image prints: the first TRACE_FIX_TICKS fix ticks,
    the first LSTM decision and the first arc start."""
    out = set(range(TRACE_FIX_TICKS))
    for want in ("decision", "command"):
        out |= {next(k for k, c in enumerate(g.classes) if getattr(c, want))}
    return out


def write_header(g: FswGolden, path: Path) -> None:
    traced = traced_ticks(g)
    traced_flags = ", ".join("1" if k in traced else "0" for k in range(len(g.t_ns)))
    has_fix = ~np.isnan(g.fixes[:, 0])
    fixes = np.where(has_fix[:, None], g.fixes, 0.0)
    blob_rows = [",".join(str(b) for b in g.blob[k:k + 32]) + ","
                 for k in range(0, len(g.blob), 32)]
    plan_emit = "\n".join(f"  e({k}, p.{_cpp(f)});" for k, f in enumerate(PLAN_FIELDS))
    arc_emit = "\n".join(f"    e(base + {k}, a.{_cpp(f)});" for k, f in enumerate(ARC_FIELDS))
    ints_emit = "\n".join(f"  ei(\"{f}\", p.{f});" for f in PLAN_INTS)
    cnt_emit = "\n".join(f"  ei(\"{f}\", c.{f});" for f in COUNTERS)
    cmd_emit = "\n".join(f"  e({k}, c.{_cpp(f)});" for k, f in enumerate(CMD_FIELDS))
    text = f"""// Generated by ground/pil_fsw.py: do not edit, do not commit.
#pragma once
#include <cstdint>
#include <limits>
#include "cubecorr/fsw_tick.hpp"
#include "cubecorr/nn_corrector.hpp"
#include "cubecorr/planner.hpp"
namespace pil_fsw {{
inline constexpr int kPlanReps = {PLAN_REPS};
inline constexpr int kTicks = {len(g.t_ns)};
inline constexpr int kPlanFields = {len(PLAN_FIELDS)};
inline constexpr int kArcFields = {len(ARC_FIELDS)};
inline cubecorr::PlannerConfig planner_config() {{
  cubecorr::PlannerConfig c;
{chr(10).join(struct_assignments(g.planner_config, "c"))}
  return c;
}}
inline cubecorr::PlanRequest plan_request() {{
  cubecorr::PlanRequest c;
{chr(10).join(struct_assignments(g.plan_request, "c"))}
  return c;
}}
inline cubecorr::FswConfig fsw_config() {{
  cubecorr::FswConfig c;
{chr(10).join(struct_assignments(g.fsw_config, "c"))}
  return c;
}}
inline cubecorr::NnCorrectorConfig nn_config() {{
  cubecorr::NnCorrectorConfig c;
{chr(10).join(struct_assignments(g.nn_config, "c"))}
  return c;
}}
inline cubecorr::EkfVec ekf_x0() {{
  cubecorr::EkfVec x;
  x << {", ".join(_hex(v) for v in g.x0)};
  return x;
}}
inline cubecorr::EkfMat ekf_p0() {{
  cubecorr::EkfMat p;
  p << {", ".join(_hex(v) for v in g.p0.reshape(-1))};
  return p;
}}
template <class E>
void emit_plan(const cubecorr::Plan& p, E e) {{
{plan_emit}
  for (int k = 0; k < p.n_arcs; ++k) {{
    const cubecorr::BurnArc& a = p.arcs[static_cast<std::size_t>(k)];
    const int base = kPlanFields + kArcFields * k;
{arc_emit}
  }}
}}
template <class E>
void emit_plan_ints(const cubecorr::Plan& p, E ei) {{
{ints_emit}
}}
template <class E>
void emit_counters(const cubecorr::FswCounters& c, E ei) {{
{cnt_emit}
}}
template <class E>
void emit_cmd(const cubecorr::ThrustCommand& c, E e) {{
{cmd_emit}
}}
const std::int64_t kTns[kTicks] = {{{", ".join(str(int(t)) for t in g.t_ns)}}};
const std::uint8_t kHasFix[kTicks] = {{{", ".join("1" if f else "0" for f in has_fix)}}};
// 1: libm calls traced in this tick (trace image only).
const std::uint8_t kTraced[kTicks] = {{{traced_flags}}};
// 1: the host refused this tick with kFswGapTooLong (the target must refuse it too).
const std::uint8_t kRefused[kTicks] = {{{", ".join("1" if c.refused else "0" for c in g.classes)}}};
{_doubles("kFix", fixes.reshape(-1))}
inline constexpr std::size_t kBlobSize = {len(g.blob)};
alignas(8) const std::uint8_t kBlob[kBlobSize] = {{
{chr(10).join(blob_rows)}
}};
}}  // namespace pil_fsw
"""
    path.write_text(text)


# ------------------------------------------------------------------------------------------
# Build, run, compare


def build(g: FswGolden, build_dir: Path) -> tuple[Path, Path]:
    """The timed image and the libm-trace image (the same objects, libm calls wrapped)."""
    build_dir.mkdir(parents=True, exist_ok=True)
    write_header(g, build_dir / "pil_fsw_golden.h")
    pil.make_target("fsw", build_dir)
    return build_dir / "pil_fsw.elf", build_dir / "pil_fsw_trace.elf"


def _bits(h: str) -> float:
    return float(np.uint64(int(h, 16)).view(np.float64))


@dataclass
class Diff:
    """Target vs host over a set of doubles."""

    n: int
    identical: int
    max_rel: float  #: max |t - h| / max(|h|, 1)
    max_ulp: int

    @property
    def bit_exact(self) -> bool:
        return self.n > 0 and self.identical == self.n

    def as_dict(self) -> dict:
        return {"values": self.n, "identical": self.identical, "bit_exact": self.bit_exact,
                "max_rel_diff": self.max_rel, "max_ulp": self.max_ulp}


def diff(target: np.ndarray, host: np.ndarray) -> Diff:
    t = np.ascontiguousarray(target, dtype=np.float64).reshape(-1)
    h = np.ascontiguousarray(host, dtype=np.float64).reshape(-1)
    if t.shape != h.shape or t.size == 0:
        return Diff(max(t.size, h.size), 0, math.inf, -1)
    same = t.view(np.uint64) == h.view(np.uint64)
    rel = np.abs(t - h) / np.maximum(np.abs(h), 1.0)  # as ground.pil_core: against max(|x|, 1)
    # ULPs between two finite doubles of the same sign: difference of their ordered bit patterns.
    ti, hi = t.view(np.int64), h.view(np.int64)
    ulp = np.where(np.sign(t) == np.sign(h), np.abs(ti - hi), -1)
    rel = np.where(same, 0.0, rel)
    return Diff(int(t.size), int(same.sum()), float(rel.max()), int(ulp.max()))


@dataclass
class FswResult:
    plan: Diff
    plan_ints_equal: bool
    ticks_state: Diff  #: EKF state after every tick
    covariance: Diff
    commands: Diff
    command_ticks_equal: bool  #: the same ticks fired, at the same t_start_ns
    counters_equal: bool
    first_state_diff_tick: int  #: -1: none
    functions: dict[str, pil.FunctionCount]
    tick_instructions: np.ndarray  #: per tick: its largest slice (one tick() call)
    tick_total: np.ndarray  #: per tick: all its slices
    tick_slices: np.ndarray  #: per tick: tick() calls on the target
    slices_equal: bool  #: the target took the host's slices, tick by tick
    classes: list[TickClass]
    flash_bytes: int
    ram_bytes: int
    stack_bytes: int
    sections: dict[str, int]
    sizes: dict[str, int]
    chunk_s: float
    #: context ("plan", "ticks") -> libm function -> {"calls", "differ", "max_ulp"}
    libm: dict[str, dict[str, dict[str, int]]] = field(default_factory=dict)
    raw_output: str = field(repr=False, default="")
    #: per tick: the instructions of each of its slices
    slice_instructions: list[np.ndarray] = field(repr=False, default_factory=list)

    @property
    def bit_exact(self) -> bool:
        return (self.plan.bit_exact and self.plan_ints_equal and self.ticks_state.bit_exact
                and self.covariance.bit_exact and self.command_ticks_equal
                and (self.commands.n == 0 or self.commands.bit_exact) and self.counters_equal)

    @property
    def within_tolerance(self) -> bool:
        """Same schedule as the host and every double within FSW_REL_TOLERANCE."""
        return self.same_decisions and all(
            d.max_rel <= FSW_REL_TOLERANCE for d in (self.plan, self.ticks_state,
                                                     self.covariance, self.commands) if d.n)

    def function_counts(self) -> dict[str, pil.FunctionCount]:
        """plan_solve, fsw_start and the tick classes as FunctionCounts (in SysTick ticks) over
        the tick() calls (slices) of the class's ticks: ``fsw_tick`` is the tick with an LSTM
        decision; ``fsw_tick_<class>`` the others."""
        out = {k: self.functions[k] for k in ("plan_solve", "fsw_start") if k in self.functions}
        per = pil.INSTRUCTIONS_PER_TICK
        for name, ks in self.tick_indices().items():
            if not ks or name == "refused_gap":
                continue
            t = np.concatenate([self.slice_instructions[k] for k in ks]) // per
            key = "fsw_tick" if name == "lstm_decision" else f"fsw_tick_{name}"
            out[key] = pil.FunctionCount(len(t), int(t.sum()), int(t.min()), int(t.max()))
        return out

    def float_bit_exact(self) -> dict[str, dict]:
        return {"plan_solve": {**self.plan.as_dict(), "integers_equal": self.plan_ints_equal},
                "fsw_tick": {**self.ticks_state.as_dict(),
                             "first_differing_tick": self.first_state_diff_tick,
                             "covariance": self.covariance.as_dict(),
                             "commands": self.commands.as_dict(),
                             "same_commands_and_counters": self.same_decisions}}

    def as_json(self, p) -> dict:
        return {"ticks": self.tick_summary(), "bit_exact": self.bit_exact,
                "within_tolerance": self.within_tolerance, "rel_tolerance": FSW_REL_TOLERANCE,
                "compare": self.float_bit_exact(), "libm_newlib_vs_glibc": self.libm,
                "sizes": self.sizes,
                "flash_bytes": self.flash_bytes, "ram_bytes": self.ram_bytes,
                "stack_bytes": self.stack_bytes, "sections": self.sections,
                "chunk_s": self.chunk_s,
                "est_us": {k: p.time_us(v["instructions"])
                           for k, v in self.tick_summary().items()}}

    def render(self, p) -> list[str]:
        out = [f"planner + tick image (3 x 128 LSTM corrector, {len(self.classes)} ticks):"]
        f = self.functions.get("plan_solve")
        if f is not None:
            out.append(f"  plan_solve {f.instructions:,} instructions "
                       f"({p.time_us(f.instructions):,.0f} us)")
        out.append(f"  {'tick class':<16}{'ticks':>6}{'calls':>7}{'instr/call':>12}{'max':>11}"
                   f"{'est. us (max)':>15}{'whole tick max':>16}{'gap s (max)':>13}")
        for name, v in self.tick_summary().items():
            if name == "worst_in_stream":
                continue
            out.append(f"  {name:<16}{v['ticks']:>6}{v['slices']:>7}{v['instructions']:>12,}"
                       f"{v['instructions_max']:>11,}{p.time_us(v['instructions_max']):>15,.0f}"
                       f"{v['tick_total_max']:>16,}{v['gap_s_max']:>13,.0f}")
        for name, d in (("plan", self.plan), ("tick states", self.ticks_state),
                        ("covariance", self.covariance), ("commands", self.commands)):
            out.append(f"  vs host module, {name}: {d.identical}/{d.n} bit-identical, max "
                       f"relative {d.max_rel:.1e}, max {d.max_ulp} ulp")
        for ctx, fns in self.libm.items():
            calls = sum(v["calls"] for v in fns.values())
            differ = {k: v["differ"] for k, v in fns.items() if v["differ"]}
            which = ", ".join(f"{k} {v}" for k, v in differ.items()) or "none"
            out.append(f"  libm in the traced {ctx}: {calls} calls, newlib != glibc on "
                       f"{sum(differ.values())} ({which})")
        out.append(f"  same commands, times and counters as the host: "
                   f"{'yes' if self.same_decisions else 'NO'}; first differing tick state: "
                   f"{self.first_state_diff_tick}")
        s = self.sections
        out.append(f"  image: flash {self.flash_bytes:,} B, RAM {self.ram_bytes:,} B "
                   f"(.bss {s.get('.bss', 0):,}: FlightSoftware "
                   f"{self.sizes.get('flight_software', 0):,} + NnCorrector "
                   f"{self.sizes.get('nn_corrector', 0):,}), stack high-water "
                   f"{self.stack_bytes:,} B")
        return out

    @property
    def same_decisions(self) -> bool:
        """The target flew the host's schedule: same commands at the same times, same counters."""
        return (self.plan_ints_equal and self.command_ticks_equal and self.counters_equal
                and self.slices_equal)

    def tick_indices(self) -> dict[str, list[int]]:
        """Tick indices per class: steady state (fix every 10 s), the first fix after an arc,
        LSTM decision, arc start, outage, refused gap, maximal gap."""
        cl = self.classes
        last = len(cl) - 1  # the maximal-gap tick
        ok_ = [k for k, c in enumerate(cl[:last]) if not c.refused]
        idx = {
            "fix": [k for k in ok_ if cl[k].fix and not cl[k].decision and not cl[k].command
                    and cl[k].gap_s < 60.0],
            # The first fix after an arc: no fixes during a burn, so it closes the arc's gap.
            "after_arc": [k for k in ok_ if cl[k].fix and cl[k].gap_s >= 60.0],
            "lstm_decision": [k for k in ok_ if cl[k].decision and cl[k].gap_s < 60.0],
            "arc_start": [k for k in ok_ if cl[k].command and cl[k].gap_s < 60.0],
            "outage": [k for k in ok_ if not cl[k].fix and cl[k].gap_s >= 60.0],
            "refused_gap": [k for k, c in enumerate(cl) if c.refused],
            "max_gap": [last],
        }
        return idx

    def tick_summary(self) -> dict[str, dict]:
        """Instructions per tick class (tick_indices) and the worst accepted tick before the
        maximal gap."""
        n = self.tick_instructions
        cl = self.classes
        idx = self.tick_indices()
        ok_ = [k for k, c in enumerate(cl[:-1]) if not c.refused]
        out = {}
        for name, ks in idx.items():
            if not ks:
                continue
            sl = np.concatenate([self.slice_instructions[k] for k in ks])
            out[name] = {"ticks": len(ks), "slices": int(self.tick_slices[ks].sum()),
                         "slices_max": int(self.tick_slices[ks].max()),
                         "instructions": round(float(sl.mean())),
                         "instructions_min": int(sl.min()), "instructions_max": int(sl.max()),
                         "tick_total_max": int(self.tick_total[ks].max()),
                         "gap_s_max": max(cl[k].gap_s for k in ks)}
        worst = ok_[int(np.argmax(n[ok_]))]  # worst of the stream and outage (max gap apart)
        out["worst_in_stream"] = {"tick": worst, "instructions": int(n[worst]),
                                  "gap_s": cl[worst].gap_s, "fix": cl[worst].fix,
                                  "decision": cl[worst].decision, "command": cl[worst].command}
        return out


_TT = re.compile(r"^PIL tt (\d+) (\d+) (\d+)$")  # tick, slice, SysTick ticks
_X = re.compile(r"^PIL x (\d+) ((?:[0-9a-f]{16} ?){9})$")
_CMD = re.compile(r"^PIL cmd (\d+) ([0-9a-f]{16}) ((?:[0-9a-f]{16} ?)+)$")
_PLAN = re.compile(r"^PIL plan (\d+) ([0-9a-f]{16})$")
_INT = re.compile(r"^PIL (plan_int|counter) (\S+) (-?\d+)$")
_P = re.compile(r"^PIL p (\d+) ([0-9a-f]{16})$")
_SIZE = re.compile(r"^PIL sizeof (\S+)=(\d+)$")


def compare(g: FswGolden, out: str) -> dict:
    lines = out.replace("\r", "").splitlines()
    n = len(g.t_ns)
    x = np.full((n, 9), np.nan)
    slices: list[list[int]] = [[] for _ in range(n)]
    cmds: dict[int, tuple[int, np.ndarray]] = {}
    plan = np.full(g.plan.shape, np.nan)
    ints: dict[str, dict[str, int]] = {"plan_int": {}, "counter": {}}
    p = np.full(81, np.nan)
    sizes = {}
    for ln in lines:
        if m := _TT.match(ln):
            k, j = int(m[1]), int(m[2])
            if k < n and j == len(slices[k]):
                slices[k].append(int(m[3]) * pil.INSTRUCTIONS_PER_TICK)
        elif m := _X.match(ln):
            x[int(m[1])] = [_bits(h) for h in m[2].split()]
        elif m := _CMD.match(ln):
            t_start = int(np.uint64(int(m[2], 16)).view(np.int64))
            cmds[int(m[1])] = (t_start, np.array([_bits(h) for h in m[3].split()]))
        elif (m := _PLAN.match(ln)) and int(m[1]) < plan.size:
            plan[int(m[1])] = _bits(m[2])
        elif m := _INT.match(ln):
            ints[m[1]][m[2]] = int(m[3])
        elif m := _P.match(ln):
            p[int(m[1])] = _bits(m[2])
        elif m := _SIZE.match(ln):
            sizes[m[1]] = int(m[2])
    state = diff(x, g.x)
    first = np.flatnonzero((x.view(np.uint64) != g.x.view(np.uint64)).any(axis=1))
    same_ticks = sorted(cmds) == sorted(g.cmds) and all(
        cmds[k][0] == g.cmds[k][0] for k in g.cmds)
    if same_ticks and g.cmds:
        cd = diff(np.concatenate([cmds[k][1] for k in sorted(g.cmds)]),
                  np.concatenate([g.cmds[k][1] for k in sorted(g.cmds)]))
    else:
        cd = Diff(0, 0, 0.0 if not g.cmds else math.inf, 0)
    return {"plan": diff(plan, g.plan),
            "plan_ints_equal": [ints["plan_int"].get(f) for f in PLAN_INTS] == g.plan_ints,
            "ticks_state": state, "covariance": diff(p, g.p_final.reshape(-1)),
            "commands": cd, "command_ticks_equal": same_ticks,
            "counters_equal": [ints["counter"].get(f) for f in COUNTERS] == g.counters,
            "first_state_diff_tick": int(first[0]) if first.size else -1,
            "tick_instructions": np.array([max(v) if v else -1 for v in slices], dtype=np.int64),
            "tick_total": np.array([sum(v) if v else -1 for v in slices], dtype=np.int64),
            "tick_slices": np.array([len(v) for v in slices], dtype=np.int64),
            "slices_equal": [len(v) for v in slices] == [c.slices for c in g.classes],
            "slice_instructions": [np.asarray(v if v else [-1], dtype=np.int64) for v in slices],
            "sizes": sizes}


_LIBM = re.compile(r"^PIL libm (\w+) ((?:[0-9a-f]{16} ?){2,3})$")


def _glibc():
    import ctypes
    import ctypes.util

    lib = ctypes.CDLL(ctypes.util.find_library("m"))
    fns = {}
    for name, n in (("sin", 1), ("cos", 1), ("atan", 1), ("asin", 1), ("acos", 1), ("exp", 1),
                    ("log", 1), ("atan2", 2), ("hypot", 2), ("pow", 2)):
        f = getattr(lib, name)
        f.restype = ctypes.c_double
        f.argtypes = [ctypes.c_double] * n
        fns[name] = f
    return fns


def libm_compare(out: str) -> dict[str, dict[str, dict[str, int]]]:
    """Every traced newlib call against glibc (the host's libm, called through ctypes) on the
    same arguments: calls, results that differ, largest difference in ulp; per context (the
    first plan solve, the traced ticks)."""
    glibc = _glibc()
    res: dict[str, dict[str, dict[str, int]]] = {"plan": {}, "ticks": {}}
    ctx = "plan"
    for ln in out.replace("\r", "").splitlines():
        if ln.startswith("PIL trace_tick "):
            ctx = "ticks"
        elif m := _LIBM.match(ln):
            *args, r = (_bits(h) for h in m[2].split())
            ref = glibc[m[1]](*args)
            d = res[ctx].setdefault(m[1], {"calls": 0, "differ": 0, "max_ulp": 0})
            d["calls"] += 1
            if np.float64(ref).view(np.int64) != np.float64(r).view(np.int64):
                d["differ"] += 1
                ulp = int(np.float64(ref).view(np.int64)) - int(np.float64(r).view(np.int64))
                d["max_ulp"] = max(d["max_ulp"], abs(ulp))
    return res


def run_fsw_pil(build_dir: Path, timeout_s: float = 300.0) -> FswResult:
    pil.check_toolchain()
    g = golden_fsw()
    elf, trace_elf = build(g, build_dir)
    out = pil.run_qemu(elf, timeout_s)
    libm = libm_compare(pil.run_qemu(trace_elf, timeout_s))
    flash, ram, sections = pil.footprint(elf)
    c = compare(g, out)
    funcs = {m[2]: pil.FunctionCount(int(m[3]), int(m[4]), int(m[5]), int(m[6]))
             for ln in out.splitlines() if (m := pil._TIME.match(ln.strip()))}
    stack = next((int(ln.split("=")[1]) for ln in out.splitlines()
                  if ln.startswith("PIL stack_bytes=")), -1)
    return FswResult(**c, libm=libm, functions=funcs, classes=g.classes, flash_bytes=flash,
                     ram_bytes=ram, stack_bytes=stack, sections=sections, chunk_s=g.chunk_s,
                     raw_output=out)
