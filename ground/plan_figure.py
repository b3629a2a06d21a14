"""The arcs of one or more plans side by side: each arc's tangential and normal dv against the
time from the first burn of the opening and of the closing burns (docs/planner.md "Oblique
arcs", where the separate and the oblique plans of the default scenario are compared).

Written as a PNG with the plotted numbers in a CSV beside it (same stem), as
:mod:`ground.figures` does.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from flight import planner
from ground.figures import DPI, FigureFiles, write_csv

HOUR_S = 3600.0


def plan_arcs(plans: Mapping[str, planner.Plan], out_dir: Path,
              stem: str = "plan_arcs") -> FigureFiles:
    """Two panels (opening burns M1-M2, closing burns M3-M4): per arc its T (circles) and N
    (squares) dv component [m/s] at its centre, hours after the panel's first arc of any plan.
    ``plans``: label -> plan; the legend carries each plan's total dv."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    png, csv_path = out_dir / f"{stem}.png", out_dir / f"{stem}.csv"
    fig = Figure(figsize=(9.0, 4.6))
    panels = fig.subplots(1, 2, sharey=True)
    titles = ("opening burns (M1, M2)", "closing burns (M3, M4)")
    rows = []
    for side, ax in enumerate(panels):
        arcs = {label: [a for a in p.arcs if (a.maneuver >= 2) == bool(side)]
                for label, p in plans.items()}
        starts = [a.t_center_s for group in arcs.values() for a in group]
        t0 = min(starts) if starts else 0.0
        for k, (label, group) in enumerate(arcs.items()):
            t_h = (np.array([a.t_center_s for a in group]) - t0) / HOUR_S
            dv = np.array([a.dv_rtn_mps for a in group]).reshape(-1, 3)
            total = plans[label].total_dv_mps
            color = f"C{k}"
            ax.plot(t_h, dv[:, 1], "o", color=color, label=f"{label} T ({total:.2f} m/s total)")
            ax.plot(t_h, dv[:, 2], "s", mfc="none", color=color, label=f"{label} N")
            rows += [(label, a.maneuver + 1, a.axis, a.t_center_s, *map(float, a.dv_rtn_mps))
                     for a in group]
        ax.axhline(0.0, color="0.6", lw=0.8)
        ax.set(title=titles[side], xlabel="hours after the first arc")
        ax.grid(True, alpha=0.3)
    panels[0].set_ylabel("arc dv component [m/s]")
    handles, labels = panels[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=4, fontsize=8)
    fig.tight_layout(rect=(0.0, 0.08, 1.0, 1.0))
    FigureCanvasAgg(fig)
    fig.savefig(png, dpi=DPI)
    write_csv(csv_path, ("plan", "maneuver", "axis", "t_center_s", "dv_r_mps", "dv_t_mps",
                         "dv_n_mps"), rows)
    return FigureFiles(png, csv_path)
