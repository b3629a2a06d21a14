"""``cubecorr propagate``: the JSON contract and bad-input handling (exit 2, one line)."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from ground.cli import main

from references import coe_to_rv_reference


def run_cli(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_json_has_the_fixed_keys_and_a_two_body_result(capsys):
    code, out, err = run_cli(capsys, "propagate", "--a-km", "7128.1363", "--e", "0.001",
                             "--i-deg", "98.4", "--raan-deg", "30", "--argp-deg", "90",
                             "--nu-deg", "0", "--duration-s", "5400", "--gravity", "point",
                             "--json")
    assert code == 0 and err == ""
    doc = json.loads(out)
    for key in ("r_eci_m", "v_eci_mps", "osculating", "mean", "steps", "constants"):
        assert key in doc
    for key in ("mu_m3ps2", "r_earth_m", "j2"):
        assert key in doc["constants"]
    # Point mass: the final osculating elements equal the initial ones but for nu (Kepler).
    osc = doc["osculating"]
    assert osc["a_m"] == pytest.approx(7128136.3, rel=1e-11)
    assert osc["e"] == pytest.approx(0.001, rel=1e-8)
    assert math.degrees(osc["i_rad"]) == pytest.approx(98.4, abs=1e-9)
    # Final position against the analytic Kepler solution with the reference COE -> RV.
    a, e = 7128136.3, 0.001
    n = math.sqrt(doc["constants"]["mu_m3ps2"] / a**3)
    from flight.elements import true_from_mean

    nu = true_from_mean(n * 5400.0, e)
    r_ref, _ = coe_to_rv_reference(a, e, math.radians(98.4), math.radians(30),
                                   math.radians(90), nu)
    assert np.linalg.norm(np.asarray(doc["r_eci_m"]) - r_ref) < 1e-3
    assert doc["steps"] > 10


def test_human_output_names_the_elements(capsys):
    code, out, _ = run_cli(capsys, "propagate", "--duration-s", "600")
    assert code == 0
    assert "osculating" in out and "mean" in out


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["--e", "nan"], "finite"),
        (["--e", "inf"], "finite"),
        (["--e", "1.0"], "eccentricity"),
        (["--e", "1.5"], "eccentricity"),
        (["--a-km", "6000"], "perigee"),
        (["--a-km", "7000", "--e", "0.2"], "perigee"),
        (["--duration-s", "-1"], "duration"),
        (["--duration-s", "nan"], "duration"),
        (["--i-deg", "200"], "inclination"),
        (["--gravity", "j7"], "gravity"),
        (["--a-km", "abc"], "a-km"),
        (["--drag", "jacchia"], "drag"),
        (["--mass-kg", "-1"], "mass_kg"),
        (["--mass-kg", "nan"], "mass_kg"),
        (["--epoch", "yesterday"], "epoch"),
        (["--epoch", "9999-12-31T23:00:00-05:00"], "epoch"),
        (["--epoch", "2027-03-01T00:00:00"], "epoch"),
    ],
)
def test_bad_input_exits_2_with_one_line(capsys, argv, fragment):
    with pytest.raises(SystemExit) as exc:
        code = main(["propagate", *argv])
        raise SystemExit(code)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert fragment in err


def test_console_script_exit_code():
    proc = subprocess.run(
        [sys.executable, "-m", "ground.cli", "propagate", "--e", "2", "--json"],
        capture_output=True, text=True, check=False,
    )
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert proc.stderr.count("\n") == 1


def test_each_force_model_can_be_switched_on_alone(capsys):
    base = ["propagate", "--duration-s", "5400", "--gravity", "point", "--json"]
    _, out, _ = run_cli(capsys, *base)
    r_point = np.asarray(json.loads(out)["r_eci_m"])
    shifts = {}
    for extra in (["--drag", "harris-priester"], ["--drag", "exponential"], ["--srp"],
                  ["--third-body"]):
        code, out, err = run_cli(capsys, *base, *extra)
        assert code == 0, err
        doc = json.loads(out)
        shifts[extra[-1]] = np.linalg.norm(np.asarray(doc["r_eci_m"]) - r_point)
    # One orbit at 750 km: each perturbation moves the spacecraft, by metres or less.
    assert all(0.0 < s < 100.0 for s in shifts.values()), shifts
    # A heavier spacecraft feels less drag.
    _, out, _ = run_cli(capsys, *base, "--drag", "exponential", "--mass-kg", "120")
    heavy = np.linalg.norm(np.asarray(json.loads(out)["r_eci_m"]) - r_point)
    assert heavy == pytest.approx(shifts["exponential"] / 10.0, rel=0.05)
