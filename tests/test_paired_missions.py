"""tools/paired_missions.py: the same seeds for every variant (a controller against itself
differs by exactly 0 on every mission), the paired report, and bad input (exit 2)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np

_SPEC = importlib.util.spec_from_file_location(
    "paired_missions", Path(__file__).parents[1] / "tools" / "paired_missions.py")
pm = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(pm)


def test_a_controller_against_itself_differs_by_zero(tmp_path, capsys):
    out = tmp_path / "pm.json"
    assert pm.main(["--alpha", "10", "--runs", "2", "--seed", "5", "--workers", "1",
                    "--json", str(out), "feedback", "feedback"]) == 0
    rec = json.loads(out.read_text())
    missions = np.array(rec["missions"])
    assert missions.shape == (2, 2, 2)
    np.testing.assert_array_equal(missions[0], missions[1])
    assert missions[0, 0, 0] != missions[0, 1, 0]  # two seeds, two missions
    assert "vs first: miss +0.0 +- 0.0 m (better in 0/2)" in capsys.readouterr().out


def test_report_is_the_paired_difference():
    ref = np.array([[10.0, 1.0], [20.0, 2.0], [30.0, 3.0]])
    x = ref + np.array([[-1.0, 0.1], [-2.0, 0.1], [-3.0, 0.1]])
    line = pm.report("x", x, ref)
    # mean -2, std 1, se 1/sqrt(3) = 0.577; better in all 3; dv +0.1 exactly, se 0
    assert "miss -2.0 +- 0.6 m (better in 3/3)" in line and "dv +0.100 +- 0.000" in line


def test_bad_input_exits_2(capsys):
    assert pm.main(["nope"]) == 2
    assert "controller must be one of" in capsys.readouterr().err
    assert pm.main(["--alpha", "nan", "feedback"]) == 2
    assert pm.main(["--runs", "1", "feedback"]) == 2
    capsys.readouterr()
    for bad in ("feedback@diagonal", "feedback@"):
        assert pm.main([bad]) == 2
        assert "arcs after @ must be one of separate, oblique" in capsys.readouterr().err


def test_variants_name_their_arcs():
    assert pm.parse_variant("feedback") == ("feedback", "", "separate")
    assert pm.parse_variant("lstm:/m@oblique") == ("lstm", "/m", "oblique")
    # A model directory may hold an @; only a known suffix after the last one names the arcs.
    assert pm.parse_variant("lstm:/m@v2") == ("lstm", "/m@v2", "separate")
    assert pm.parse_variant("lstm:/m@v2@oblique") == ("lstm", "/m@v2", "oblique")
