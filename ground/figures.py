"""Figures of missions and campaigns: one PNG per function, with the plotted numbers in a CSV
beside it (same stem), so that every curve can be checked or re-plotted without matplotlib.

matplotlib is used through its object API (``Figure`` + the Agg canvas), never through
``pyplot``: no global backend is switched and nothing needs a display. Floats go to the CSVs as
``repr`` (Python's shortest round-trip form), so a CSV holds exactly the numbers of the store.

- :func:`distance_to_slot` and :func:`element_histories`: the hourly ``series`` of
  :class:`ground.simulation.SimulationResult` for several controllers.
- :func:`campaign_points`, :func:`miss_vs_alpha`, :func:`dv_vs_alpha` and
  :func:`campaign_figures`: a Monte Carlo campaign read back from the SQLite store
  (:mod:`ground.campaign_store`), one point per (controller, alpha).
- :func:`latency_vs_budget`: host latencies and target estimates against a CPU budget.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ground.campaign_store import CampaignStore, RunRow

DAY_S = 86400.0
KM = 1e3
DPI = 110
#: The paper's one quoted closed-loop number (section 4, Fig. 3): "with alpha = 20 degrees, the
#: average miss distance remains around 10 km" (LSTM + Kalman filter; its miss is the minimum
#: distance to the target orbit). Fig. 2 (open loop) is given as a plot only, no numbers.
PAPER_FIG3_ALPHA_DEG = 20.0
PAPER_FIG3_MEAN_MISS_M = 10.0e3
#: Tolerance of the dv target of the Closed-loop issue: dv used within 10 % of the plan.
DV_TOLERANCE = 0.10


@dataclass(frozen=True)
class FigureFiles:
    """A written figure: the PNG and the CSV of its numbers."""

    png: Path
    csv: Path


def _save(fig: Figure, png: Path) -> None:
    FigureCanvasAgg(fig)
    fig.savefig(png, dpi=DPI)


def write_csv(path: Path, header: Sequence[str], rows: Iterable[Sequence[object]]) -> Path:
    """CSV with a header row; floats as repr (exact round trip)."""
    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        for row in rows:
            writer.writerow([repr(v) if isinstance(v, float) else v for v in row])
    return path


def _out(out_dir: Path, stem: str) -> tuple[Path, Path]:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return out_dir / f"{stem}.png", out_dir / f"{stem}.csv"


# ------------------------------------------------------------------------------------------
# One mission per controller: the hourly time series


def distance_to_slot(runs: Mapping[str, Mapping[str, Sequence[float]]], out_dir: Path,
                     stem: str = "distance_to_slot") -> FigureFiles:
    """Distance to the target slot and to the target orbit over the window, per controller
    (log scale: open loop ends thousands of km off, a corrected run kilometres).

    ``runs``: controller -> ``SimulationResult.series``.
    """
    png, csv_path = _out(out_dir, stem)
    fig = Figure(figsize=(9.0, 4.2))
    ax_slot, ax_orbit = fig.subplots(1, 2, sharex=True)
    rows = []
    for name, s in runs.items():
        t_d = np.asarray(s["t_s"]) / DAY_S
        ax_slot.semilogy(t_d, np.asarray(s["dist_to_slot_m"]) / KM, label=name)
        ax_orbit.semilogy(t_d, np.asarray(s["dist_to_orbit_m"]) / KM, label=name)
        rows += [(name, t, d, o) for t, d, o in zip(s["t_s"], s["dist_to_slot_m"],
                                                    s["dist_to_orbit_m"], strict=True)]
    ax_slot.set(title="distance to the target slot", xlabel="time [day]", ylabel="[km]")
    ax_orbit.set(title="distance to the target orbit", xlabel="time [day]", ylabel="[km]")
    for ax in (ax_slot, ax_orbit):
        ax.grid(True, which="both", alpha=0.3)
    ax_slot.legend()
    fig.tight_layout()
    _save(fig, png)
    write_csv(csv_path, ("controller", "t_s", "dist_to_slot_m", "dist_to_orbit_m"), rows)
    return FigureFiles(png, csv_path)


#: Element-history panels: (series key, scale to the plotted unit, axis label).
ELEMENT_PANELS: tuple[tuple[str, float, str], ...] = (
    ("mean_a_m", 1.0 / KM, "mean a - R_E [km]"),
    ("err_a_m", 1.0 / KM, "a error (drift) [km]"),
    ("err_i_rad", 1e3 * 180.0 / math.pi, "i error [mdeg]"),
    ("err_raan_rad", 180.0 / math.pi, "RAAN error [deg]"),
    ("err_u_rad", 180.0 / math.pi, "u error [deg]"),
    ("mean_i_rad", 180.0 / math.pi, "mean i [deg]"),
)


def break_at_wraps(t: np.ndarray, angle_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A wrapped angle history with a NaN point inserted where it jumps by more than pi between
    samples, so that a plot does not draw the wrap as a vertical line."""
    y = np.asarray(angle_rad, dtype=float)
    jumps = np.flatnonzero(np.abs(np.diff(y)) > math.pi) + 1
    t_mid = 0.5 * (np.asarray(t)[jumps - 1] + np.asarray(t)[jumps])
    return np.insert(np.asarray(t, dtype=float), jumps, t_mid), np.insert(y, jumps, np.nan)


def element_histories(runs: Mapping[str, Mapping[str, Sequence[float]]], out_dir: Path,
                      r_earth_m: float, stem: str = "element_histories") -> FigureFiles:
    """Mean elements of the spacecraft and their errors to the slot (spacecraft - slot, first
    order mean, ``a`` drift-consistent) over the window, per controller.

    ``runs``: controller -> ``SimulationResult.series`` (keys of
    :func:`ground.simulation.element_sample`).
    """
    png, csv_path = _out(out_dir, stem)
    fig = Figure(figsize=(10.0, 7.5))
    axes = fig.subplots(3, 2, sharex=True).ravel()
    keys = [k for k, _, _ in ELEMENT_PANELS]
    rows = []
    for name, s in runs.items():
        t_d = np.asarray(s["t_s"]) / DAY_S
        for ax, (key, scale, label) in zip(axes, ELEMENT_PANELS, strict=True):
            y = np.asarray(s[key], dtype=float)
            if key == "mean_a_m":
                y = y - r_earth_m
            t_k = t_d
            if key == "err_u_rad":
                t_k, y = break_at_wraps(t_d, y)
            ax.plot(t_k, y * scale, label=name)
            ax.set_ylabel(label)
        rows += [(name, t, *vals) for t, *vals in zip(s["t_s"], *(s[k] for k in keys),
                                                       strict=True)]
    for ax in axes:
        ax.grid(True, alpha=0.3)
    for ax in axes[-2:]:
        ax.set_xlabel("time [day]")
    axes[0].legend(fontsize="small")
    fig.suptitle("element histories (mean elements; errors: spacecraft - slot)")
    fig.tight_layout()
    _save(fig, png)
    write_csv(csv_path, ("controller", "t_s", *keys), rows)
    return FigureFiles(png, csv_path)


# ------------------------------------------------------------------------------------------
# Campaigns: one point per (controller, alpha)


@dataclass(frozen=True)
class CampaignPoint:
    """Statistics of one (controller, alpha) point of a campaign (percentiles: NumPy's
    default linear interpolation)."""

    controller: str
    alpha_deg: float
    runs: int
    mean_miss_m: float
    p5_miss_m: float
    p50_miss_m: float
    p95_miss_m: float
    mean_min_distance_to_orbit_m: float
    mean_dv_mps: float
    p5_dv_mps: float
    p95_dv_mps: float
    mean_dv_planned_mps: float


def campaign_points(rows: Sequence[RunRow]) -> list[CampaignPoint]:
    """Group the runs of a mission campaign by (controller, alpha), sorted."""
    groups: dict[tuple[str, float], list[dict]] = {}
    for row in rows:
        key = (row.params["controller"], float(row.params["alpha_deg"]))
        groups.setdefault(key, []).append(row.result)
    out = []
    for (controller, alpha), results in sorted(groups.items()):
        miss = np.array([r["miss_distance_m"] for r in results])
        orbit = np.array([r["min_distance_to_orbit_m"] for r in results])
        dv = np.array([r["dv_used_mps"] for r in results])
        planned = np.array([r["dv_planned_mps"] for r in results])
        out.append(CampaignPoint(
            controller, alpha, len(results), float(miss.mean()),
            float(np.percentile(miss, 5)), float(np.percentile(miss, 50)),
            float(np.percentile(miss, 95)), float(orbit.mean()), float(dv.mean()),
            float(np.percentile(dv, 5)), float(np.percentile(dv, 95)), float(planned.mean())))
    return out


def _by_controller(points: Sequence[CampaignPoint]) -> dict[str, list[CampaignPoint]]:
    out: dict[str, list[CampaignPoint]] = {}
    for p in points:
        out.setdefault(p.controller, []).append(p)
    return out


def _points_csv(path: Path, points: Sequence[CampaignPoint]) -> Path:
    names = [f.name for f in fields(CampaignPoint)]
    return write_csv(path, names, ([asdict(p)[n] for n in names] for p in points))


def miss_vs_alpha(points: Sequence[CampaignPoint], out_dir: Path,
                  stem: str = "miss_vs_alpha") -> FigureFiles:
    """Miss distance to the slot against alpha per controller: mean (solid), median (dashed) and
    the 5-95 % band, log scale; right: the paper's figure of merit (mean minimum distance to the
    target orbit). The paper's Fig. 3 value is marked."""
    png, csv_path = _out(out_dir, stem)
    fig = Figure(figsize=(10.0, 4.4))
    ax, ax_orbit = fig.subplots(1, 2, sharex=True)
    for name, pts in _by_controller(points).items():
        a = [p.alpha_deg for p in pts]
        (line,) = ax.semilogy(a, [p.mean_miss_m / KM for p in pts], "o-", label=f"{name} mean")
        ax.semilogy(a, [p.p50_miss_m / KM for p in pts], "--", color=line.get_color(),
                    label=f"{name} median")
        ax.fill_between(a, [p.p5_miss_m / KM for p in pts], [p.p95_miss_m / KM for p in pts],
                        color=line.get_color(), alpha=0.15)
        ax_orbit.semilogy(a, [p.mean_min_distance_to_orbit_m / KM for p in pts], "o-",
                          color=line.get_color(), label=name)
    for target in (ax, ax_orbit):
        target.plot([PAPER_FIG3_ALPHA_DEG], [PAPER_FIG3_MEAN_MISS_M / KM], "k*", ms=12,
                    label="paper Fig. 3 (LSTM+KF), ~10 km")
        target.grid(True, which="both", alpha=0.3)
        target.set_xlabel("pointing error sigma alpha [deg]")
    ax.set(title="miss distance to the slot at the window end (band: 5-95 %)",
           ylabel="[km]")
    ax_orbit.set(title="paper's figure: min distance to the target orbit", ylabel="[km]")
    ax.legend(fontsize="small", loc="upper left")
    ax_orbit.legend(fontsize="small", loc="lower right")
    fig.tight_layout()
    _save(fig, png)
    _points_csv(csv_path, points)
    return FigureFiles(png, csv_path)


def dv_vs_alpha(points: Sequence[CampaignPoint], out_dir: Path,
                stem: str = "dv_vs_alpha") -> FigureFiles:
    """dv used against alpha per controller (mean, 5-95 % bars), the plan's mean dv and the
    +10 % line of the dv target."""
    png, csv_path = _out(out_dir, stem)
    fig = Figure(figsize=(6.4, 4.4))
    ax = fig.subplots()
    by = _by_controller(points)
    width = 0.6
    for k, (name, pts) in enumerate(by.items()):
        a = np.array([p.alpha_deg for p in pts]) + (k - (len(by) - 1) / 2) * width
        mean = np.array([p.mean_dv_mps for p in pts])
        err = np.array([[m - p.p5_dv_mps for m, p in zip(mean, pts, strict=True)],
                        [p.p95_dv_mps - m for m, p in zip(mean, pts, strict=True)]])
        ax.errorbar(a, mean, yerr=err, fmt="o-", capsize=3, label=name)
    planned = float(np.mean([p.mean_dv_planned_mps for p in points]))
    ax.axhline(planned, color="k", lw=1, label=f"planned (mean) {planned:.2f} m/s")
    ax.axhline(planned * (1 + DV_TOLERANCE), color="k", lw=1, ls=":", label="planned + 10 %")
    ax.set(title="dv used against alpha (bars: 5-95 %)",
           xlabel="pointing error sigma alpha [deg]", ylabel="dv used [m/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    fig.tight_layout()
    _save(fig, png)
    _points_csv(csv_path, points)
    return FigureFiles(png, csv_path)


def campaign_figures(store: CampaignStore, campaign_id: str, out_dir: Path) -> list[FigureFiles]:
    """The campaign's figures from the rows in the store: miss and dv against alpha."""
    points = campaign_points(store.runs(campaign_id))
    return [miss_vs_alpha(points, out_dir), dv_vs_alpha(points, out_dir)]


# ------------------------------------------------------------------------------------------
# Latency against a CPU budget


@dataclass(frozen=True)
class LatencyRow:
    """One flight function: host figures, an estimate on the target CPU and its budget."""

    function: str
    host_median_us: float
    host_p99_us: float
    target_us: float | None  #: estimated on the target CPU (None: not measured there)
    budget_us: float | None  #: the profile's budget for the function (None: none set)


def latency_vs_budget(rows: Sequence[LatencyRow], out_dir: Path, target: str,
                      stem: str = "latency_vs_budget") -> FigureFiles:
    """Horizontal bars (log scale): host median and p99, the target estimate, and the budget
    as a red tick."""
    png, csv_path = _out(out_dir, stem)
    fig = Figure(figsize=(8.0, 0.55 * len(rows) + 1.6))
    ax = fig.subplots()
    y = np.arange(len(rows))
    h = 0.27
    ax.barh(y - h, [r.host_median_us for r in rows], h, label="host median")
    ax.barh(y, [r.host_p99_us for r in rows], h, label="host p99")
    ax.barh(y + h, [np.nan if r.target_us is None else r.target_us for r in rows], h,
            label=f"{target} estimate")
    first = True
    for k, r in enumerate(rows):
        if r.budget_us is not None:
            ax.plot([r.budget_us] * 2, [k - 0.45, k + 0.45], "r-", lw=2.5,
                    label=f"{target} budget" if first else None)
            first = False
    ax.set_xscale("log")
    ax.set_yticks(y, [r.function for r in rows])
    ax.invert_yaxis()
    ax.set(xlabel="time per call [us]", title=f"flight functions against the {target} budget")
    ax.grid(True, axis="x", which="both", alpha=0.3)
    ax.legend(fontsize="small")
    fig.tight_layout()
    _save(fig, png)
    names = [f.name for f in fields(LatencyRow)]
    write_csv(csv_path, names, ([("" if v is None else v) for v in
                                 (getattr(r, n) for n in names)] for r in rows))
    return FigureFiles(png, csv_path)
