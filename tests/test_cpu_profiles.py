"""CPU budget profiles (issue 10): the packaged TOML loads, carries what the issue names, and
converts budgets to instruction counts (ground/cpu_profiles.py, docs/cpu-budgets.md)."""

import pytest

from flight.errors import InputError
from ground import cpu_profiles

FUNCTIONS = {"lstm_step_fixed", "gru_step_fixed", "ekf_cycle", "fsw_tick", "plan_solve"}


def test_the_three_profiles_of_issue_10():
    assert cpu_profiles.names() == ["stm32f7", "stm32h7", "zynq7020"]
    f7, h7, zq = (cpu_profiles.load(n) for n in cpu_profiles.names())
    assert (f7.core, f7.clock_hz, f7.sram_bytes, f7.flash_bytes) == (
        "Cortex-M7", 216e6, 512 * 1024, 2 * 1024 * 1024)
    assert (h7.core, h7.clock_hz, h7.sram_bytes) == ("Cortex-M7", 480e6, 1024 * 1024)
    assert (zq.core, zq.clock_hz) == ("Cortex-A9", 667e6)
    for p in (f7, h7, zq):
        assert p.cpi > 0 and len(p.cpi_source) > 40 and p.control_period_s > 0
        assert set(p.budgets_us) == FUNCTIONS


def test_budgets_as_instructions_match_the_issue_targets():
    f7 = cpu_profiles.load("stm32f7")
    assert f7.budget_instructions("lstm_step_fixed") == 540_000  # 2.5 ms at 216 MHz, CPI 1
    assert f7.budgets_us["fsw_tick"] == 5000.0
    assert f7.time_us(540_000) == pytest.approx(2500.0)
    assert cpu_profiles.load("stm32h7").budget_instructions("lstm_step_fixed") == 1_200_000


def test_unknown_profile_and_bad_values_are_input_errors(tmp_path):
    with pytest.raises(InputError, match="stm32f7, stm32h7, zynq7020"):
        cpu_profiles.load("esp32")
    bad = tmp_path / "p.toml"
    bad.write_text('[x]\ncore = "M7"\nclock_hz = -1.0\ncpi = 1.0\ncpi_source = "s"\n'
                   "control_period_s = 10.0\n")
    with pytest.raises(InputError, match="clock_hz must be a number > 0"):
        cpu_profiles.load("x", bad)
