"""ground/plan_figure.py and tools/plot_plan_arcs.py: the figure's CSV holds every arc of both
plans (the oblique ones with T and N), and the tool exits 2 on a bad scenario."""

from __future__ import annotations

import csv
import importlib.util
from pathlib import Path

_SPEC = importlib.util.spec_from_file_location(
    "plot_plan_arcs", Path(__file__).parents[1] / "tools" / "plot_plan_arcs.py")
tool = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(tool)


def test_the_csv_holds_every_arc_of_both_plans(tmp_path, capsys):
    assert tool.main(["--out", str(tmp_path)]) == 0
    assert "oblique arcs 25.933 m/s (0.740 x)" in capsys.readouterr().out
    assert (tmp_path / "plan_arcs.png").stat().st_size > 10_000
    with (tmp_path / "plan_arcs.csv").open(encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    sep = [r for r in rows if r["plan"] == "separate"]
    obl = [r for r in rows if r["plan"] == "oblique"]
    assert {r["axis"] for r in sep} == {"transverse", "normal"} and len(sep) == 39
    assert {r["axis"] for r in obl} == {"oblique"} and len(obl) == 30
    assert all(float(r["dv_t_mps"]) != 0.0 and float(r["dv_n_mps"]) != 0.0 for r in obl)
    assert {r["maneuver"] for r in obl} == {"2", "4"}


def test_a_bad_scenario_exits_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('[planner]\narcs = "oblique"\n[thruster]\nmode = "impulsive"\n')
    assert tool.main([str(bad), "--out", str(tmp_path)]) == 2
    assert "needs thruster.mode" in capsys.readouterr().err
