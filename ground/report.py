"""The demo report: Markdown (``report.md``) and an HTML copy (``report.html``) beside the
figures, written from a :class:`ground.demo.DemoResult`. Every number is formatted from the
result; the text around it is fixed.

HTML comes from Python-Markdown (the PyPI ``markdown`` package, tables extension): a well-kept
converter, rather than a hand-written one, so the HTML copy says exactly what the Markdown does.
"""

from __future__ import annotations

import html
from pathlib import Path
from typing import TYPE_CHECKING

from ground.figures import FigureFiles

if TYPE_CHECKING:
    from ground.demo import DemoResult, PlanStep, SimulateStep, SweepStep
    from ground.demo_timing import TimingStep

KM = 1e3


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _fig(f: FigureFiles, base: Path, caption: str) -> str:
    png = f.png.relative_to(base).as_posix()
    csv = f.csv.relative_to(base).as_posix()
    return f"![{caption}]({png})\n\n*{caption}* (numbers: [{f.csv.name}]({csv}))"


def _us(value: float | None) -> str:
    if value is None:
        return "–"
    return f"{value:,.1f}" if value >= 100 else f"{value:.2f}"


# ------------------------------------------------------------------------------------------
# Sections


def plan_section(p: PlanStep) -> str:
    base = "none (no phasing orbit above the minimum perigee)" if p.baseline_dv_mps is None \
        else f"{p.baseline_dv_mps:.3f} m/s"
    saving = "" if p.baseline_dv_mps is None else \
        f" The J2 sequence needs {100 * (1 - p.total_dv_mps / p.baseline_dv_mps):.1f} % less dv."
    rows = [[m["name"], str(m["arcs"]), f"{m['start_day']:.4f}", f"{m['end_day']:.4f}",
             f"{m['burn_s']:.1f}", f"{m['dv_mps']:.4f}"] for m in p.maneuvers]
    return "\n\n".join([
        "## 1. The J2-optimised plan",
        f"Scenario `{p.scenario}`, window {p.window_days:.2f} days. J2 sequence: total dv "
        f"**{p.total_dv_mps:.3f} m/s**; direct baseline (plane change plus phasing, no J2): "
        f"**{base}**.{saving} Transfer orbit: mean altitude {p.transfer_altitude_km:.3f} km, "
        f"i {p.transfer_i_deg:.5f} deg, {p.transfer_revolutions} revolutions; model residuals "
        f"at the window end RAAN {p.residual_raan_rad:.2e} rad, u {p.residual_u_rad:.2e} rad.",
        _table(["manoeuvre", "arcs", "start [day]", "end [day]", "burn [s]", "dv [m/s]"], rows),
    ])


def simulate_section(s: SimulateStep, figs: list[FigureFiles], base: Path) -> str:
    rows = []
    for name, r in s.results.items():
        rtn = ", ".join(f"{x / KM:.2f}" for x in r.miss_rtn_m)
        rows.append([name, f"{r.miss_distance_m / KM:.3f}", rtn,
                     f"{r.min_distance_to_orbit_m:.1f}",
                     f"{r.dv_used_mps:.3f} / {r.dv_planned_mps:.3f}",
                     f"{r.propellant_kg * 1e3:.1f}", str(r.arcs_flown), str(r.replans),
                     f"{r.wall_s:.2f}"])
    parts = [
        "## 2. The 30-day correction, one mission per controller",
        f"The default scenario in the full truth model (J2-J6, Harris-Priester drag, SRP with "
        f"shadow, Sun and Moon), GNSS every 10 s into the onboard EKF, thrust-pointing error "
        f"sigma alpha = {s.alpha_deg:g} deg per arc, seed {s.seed}: the same noise and the same "
        f"execution draws for every controller.",
        _table(["controller", "miss to slot [km]", "miss RTN [km]", "min dist. to orbit [m]",
                "dv used / planned [m/s]", "propellant [g]", "arcs", "re-plans", "wall [s]"],
               rows),
    ]
    if s.skipped:
        parts.append("Not flown: " + "; ".join(f"`{c}` ({why})" for c, why in s.skipped.items())
                     + ".")
    parts += [_fig(figs[0], base, "Distance to the target slot and to the target orbit"),
              _fig(figs[1], base, "Element histories: mean elements and their errors to "
                                   "the slot")]
    return "\n\n".join(parts)


def oracle_note(s: SimulateStep, w: SweepStep) -> str:
    """Why the oracle is not in the sweep, from its measured cost (empty when it did not fly or
    is in the sweep)."""
    orc, ref = s.results.get("oracle"), s.results.get("feedback")
    if orc is None or "oracle" in w.controllers:
        return ""
    ratio = f" ({orc.wall_s / ref.wall_s:.0f} times `feedback`'s)" if ref else ""
    n = len(w.alphas_deg) * w.runs_per_point
    return (f" The `oracle` is not in the sweep: its one mission above took {orc.wall_s:.1f} s"
            f"{ratio}, so its {n} sweep missions would add about {n * orc.wall_s / w.workers:.0f}"
            f" s on {w.workers} workers.")


def sweep_section(w: SweepStep, base: Path, oracle: str = "") -> str:
    rows = [[p.controller, f"{p.alpha_deg:g}", str(p.runs), f"{p.mean_miss_m / KM:.3f}",
             f"{p.p5_miss_m / KM:.3f}", f"{p.p50_miss_m / KM:.3f}", f"{p.p95_miss_m / KM:.3f}",
             f"{p.mean_min_distance_to_orbit_m:.1f}", f"{p.mean_dv_mps:.3f}",
             f"{100 * (p.mean_dv_mps / p.mean_dv_planned_mps - 1):+.1f}"] for p in w.points]
    return "\n\n".join([
        "## 3. Monte Carlo sweep over alpha",
        f"{w.runs_per_point} runs per (controller, alpha) point, initial mean altitude drawn "
        f"uniformly in 700-800 km (the paper's setting; the target keeps its offsets), run k "
        f"with seed {w.base_seed} + k on every point (common random numbers). "
        f"{w.runs_completed} missions on {w.workers} local worker processes in "
        f"{w.wall_s:.1f} s, campaign `{w.campaign_id}` in `{w.db}`. With "
        f"this few runs the percentiles are rough; `cubecorr montecarlo --runs 100` gives "
        f"the campaign of the Closed-loop issue." + oracle,
        _table(["controller", "alpha [deg]", "runs", "mean miss [km]", "p5 [km]", "p50 [km]",
                "p95 [km]", "mean min dist. to orbit [m]", "mean dv [m/s]", "dv vs plan [%]"],
               rows),
        f"The same campaign again, from the command line (same campaign id: it skips the runs "
        f"already in the store and writes the same figures):\n\n```\n{w.command} "
        f"--figures {w.db.parent / 'figures'}\n```",
        _fig(w.figures[0], base, "Miss distance against alpha (mean, median, 5-95 % band); "
                                 "right: the paper's figure of merit"),
        _fig(w.figures[1], base, "dv used against alpha"),
    ])


def timing_section(t: TimingStep, base: Path) -> str:
    b = t.budget
    rows = [[r.function, _us(r.host_median_us), _us(r.host_p99_us),
             f"{t.host_instructions[r.function]:,d}" if r.function in t.host_instructions
             else "–", _us(r.target_us), _us(r.budget_us), t.verdicts[r.function]]
            for r in t.rows]
    parts = [
        "## 4. Flight functions against the CPU budget",
        f"Host figures: {t.mode}; x86-64, this machine. Target: `{b.profile}` ({b.core}, "
        f"{b.clock_hz / 1e6:.0f} MHz, assumed CPI {b.cpi:g}); budget source: {b.source}. The "
        f"verdict uses the Cortex-M7 instruction count of the PIL run (qemu, `-icount shift=0`) "
        f"times CPI over the clock; host times do not decide it.",
        _table(["function", "host median [us]", "host p99 [us]", "host instructions",
                f"{b.profile} estimate [us]", "budget [us]", "verdict"], rows),
    ]
    if t.pil is not None:
        parts.append(f"PIL (paper-sized 3 x 128 LSTM on the emulated Cortex-M7): outputs "
                     f"bit-exact with the host: **{'yes' if t.pil.bit_exact else 'NO'}**; flash "
                     f"{t.pil.flash_bytes:,d} B, RAM {t.pil.ram_bytes:,d} B, stack high-water "
                     f"{t.pil.stack_bytes:,d} B.")
        if t.pil.worst_ticks:
            parts.append("Other ticks against the same tick budget (docs/pil.md): " + "; ".join(
                f"`{k}` {n:,d} instructions ({b.time_us(n):,.0f} us): **{v}**"
                for k, (n, v) in t.pil.worst_ticks.items()) + ".")
        if t.pil.fsw_image is not None:
            parts.append(f"Flight image (planner, EKF, tick, 3 x 128 LSTM): RAM "
                         f"{t.pil.fsw_image[0]:,d} B against {b.profile}: "
                         f"**{t.pil.fsw_image[1]}**.")
    else:
        parts.append(f"PIL not run: {t.pil_note}.")
    if t.peers:
        parts.append("Peers, same work, same run (ratio = peer median / ours): " + "; ".join(
            f"`{name}` {p['median_us']:.1f} us (" + ", ".join(
                f"{r:.1f}x {fn}" for fn, r in p["ratios"].items()) + ")"
            for name, p in t.peers.items()) + ".")
    parts.append(_fig(t.figure, base, f"Flight functions against the {b.profile} budget"))
    return "\n\n".join(parts)


def reproduce_section(r: DemoResult) -> str:
    """The commands that give each step's numbers on their own."""
    s = r.simulate
    lines = [f"cubecorr plan {r.plan.scenario}"]
    lines += [f"cubecorr simulate {r.plan.scenario} --controller {c} --alpha {s.alpha_deg:g} "
              f"--seed {s.seed}" for c in s.results]
    lines.append(r.sweep.command)
    lines.append("cubecorr bench --quick" if not r.settings.quick else "cubecorr bench --quick"
                 "   # the demo's --quick used fewer samples and no peers")
    if r.timing.pil is not None:
        lines.append("cubecorr pil --profile " + r.timing.budget.profile)
    return "\n\n".join(["## 5. Reproduce each step", "From the repository root, with "
                         "`.venv/bin/` in front of `cubecorr` (or the venv activated):",
                         "```\n" + "\n".join(lines) + "\n```"])


def summary_rows(r: DemoResult) -> list[list[str]]:
    """The short summary (printed at the end of the demo and heading the report)."""
    p = r.plan
    base = "n/a" if p.baseline_dv_mps is None else f"{p.baseline_dv_mps:.3f}"
    rows = [["plan", f"J2 sequence {p.total_dv_mps:.3f} m/s, direct baseline {base} m/s",
             f"{p.wall_s:.2f}"]]
    for name, res in r.simulate.results.items():
        rows.append([f"simulate {name}", f"miss {res.miss_distance_m / KM:.3f} km, dv "
                     f"{res.dv_used_mps:.3f} m/s (alpha {r.simulate.alpha_deg:g} deg)",
                     f"{res.wall_s:.2f}"])
    top = max(r.sweep.alphas_deg)
    worst = [p for p in r.sweep.points if p.alpha_deg == top]
    rows.append(["sweep", f"mean miss at alpha {top:g} deg: " + ", ".join(
        f"{p.controller} {p.mean_miss_m / KM:.3f} km" for p in worst)
        + f" ({r.sweep.runs_per_point} runs/point)", f"{r.sweep.wall_s:.1f}"])
    t = r.timing
    lstm = next(x for x in t.rows if x.function == "lstm_step_fixed")
    est = "" if lstm.target_us is None else \
        f", {t.budget.profile} {lstm.target_us:,.0f} us vs budget {_us(lstm.budget_us)} us: " \
        f"{t.verdicts['lstm_step_fixed']}"
    rows.append(["timing", f"LSTM step host median {lstm.host_median_us:.2f} us{est}",
                 f"{t.wall_s:.1f}"])
    rows.append(["total", f"report {r.report_md or r.settings.out_dir / 'report.md'}",
                 f"{r.wall_s:.1f}"])
    return rows


def header(r: DemoResult) -> str:
    m = r.machine
    load = "" if m.get("load_1min") is None else f", load average {m['load_1min']} at start"
    mode = "`cubecorr demo --quick` (reduced)" if r.settings.quick else "`cubecorr demo`"
    return "\n\n".join([
        "# cubecorr demo report",
        f"Written by {mode} on {r.started_utc}; {m['cpus']} CPUs ({m['machine']}), Python "
        f"{m['python']}{load}. Total wall time {r.wall_s:.1f} s. Every number below was "
        f"computed in this run.",
        _table(["step", "result", "wall [s]"], summary_rows(r)),
    ])


def markdown_text(r: DemoResult) -> str:
    base = r.settings.out_dir
    return "\n\n".join([header(r), plan_section(r.plan),
                        simulate_section(r.simulate, r.mission_figures, base),
                        sweep_section(r.sweep, base, oracle_note(r.simulate, r.sweep)),
                        timing_section(r.timing, base),
                        reproduce_section(r)]) + "\n"


def to_html(md_text: str, title: str) -> str:
    import markdown

    body = markdown.markdown(md_text, extensions=["tables", "fenced_code"])
    return (f"<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{html.escape(title)}"
            "</title><style>body{font-family:sans-serif;max-width:70em;margin:2em auto;}"
            "table{border-collapse:collapse}td,th{border:1px solid #bbb;padding:2px 6px}"
            "img{max-width:100%}</style></head><body>\n" + body + "\n</body></html>\n")


def write_report(r: DemoResult, out_dir: Path) -> tuple[Path, Path]:
    md_path, html_path = out_dir / "report.md", out_dir / "report.html"
    r.report_md = md_path
    text = markdown_text(r)
    md_path.write_text(text, encoding="utf-8")
    html_path.write_text(to_html(text, "cubecorr demo report"), encoding="utf-8")
    return md_path, html_path
