"""Miss distance against alpha per controller from a ``cubecorr montecarlo --json`` output:
a PNG (mean with the 5-95 % band, log scale) and a CSV of the summary (docs/learning.md).

    cubecorr montecarlo ... --json > eval.json
    python tools/plot_campaign_miss.py eval.json out_prefix
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path


def main(src: str, prefix: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    summary = json.loads(Path(src).read_text())["summary"]
    with open(f"{prefix}.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(summary[0]))
        w.writeheader()
        w.writerows(summary)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for k, ctl in enumerate(sorted({s["controller"] for s in summary})):
        pts = sorted((s for s in summary if s["controller"] == ctl), key=lambda s: s["alpha_deg"])
        a = [s["alpha_deg"] for s in pts]
        ax.plot(a, [max(s["mean_miss_m"], 0.1) for s in pts], "o-", color=f"C{k}", label=ctl)
        ax.fill_between(a, [max(s["p5_miss_m"], 0.1) for s in pts],
                        [max(s["p95_miss_m"], 0.1) for s in pts], color=f"C{k}", alpha=0.12)
    ax.set_yscale("log")
    ax.set_xlabel("pointing sigma alpha [deg]")
    ax.set_ylabel("miss distance to the slot at the window end [m]")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(f"{prefix}.png", dpi=110)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
