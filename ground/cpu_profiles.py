"""CPU budget profiles (issue 10): the CubeSat-class CPUs that instruction counts are judged on.

The profiles live in ``ground/data/cpu_profiles.toml`` (package data; docs/cpu-budgets.md): per
CPU its clock, memory, an assumed CPI with its source, the control period and a time budget per
flight function. Estimated time = instructions x CPI / clock.

    from ground.cpu_profiles import load
    p = load("stm32f7")
    p.budget_instructions("lstm_step_fixed")   # 540000
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

from flight.errors import InputError

PROFILES_TOML = Path(__file__).parent / "data" / "cpu_profiles.toml"
DEFAULT_PROFILE = "stm32f7"


@dataclass(frozen=True)
class CpuProfile:
    """One CPU: estimated time of n instructions = n cpi / clock_hz."""

    name: str
    core: str
    clock_hz: float
    cpi: float  #: assumed cycles per instruction
    cpi_source: str
    control_period_s: float
    sram_bytes: int | None
    flash_bytes: int | None
    #: function key (as ``cubecorr bench`` / ``pil`` name it) -> budget per call [us]
    budgets_us: MappingProxyType = field(default_factory=lambda: MappingProxyType({}))

    def time_us(self, instructions: float) -> float:
        """Estimated time of ``instructions`` on this CPU [us]."""
        return instructions * self.cpi / self.clock_hz * 1e6

    def budget_instructions(self, function: str) -> int:
        """The budget of ``function`` as an instruction count (floor of budget x clock / CPI)."""
        return math.floor(self.budgets_us[function] * 1e-6 * self.clock_hz / self.cpi + 1e-6)

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "core": self.core, "clock_hz": self.clock_hz, "cpi": self.cpi,
                "cpi_source": self.cpi_source, "control_period_s": self.control_period_s,
                "sram_bytes": self.sram_bytes, "flash_bytes": self.flash_bytes,
                "budgets_us": dict(self.budgets_us)}


def _read(path: Path) -> dict[str, Any]:
    with path.open("rb") as f:
        return tomllib.load(f)


def names(path: Path = PROFILES_TOML) -> list[str]:
    """Profile names in the file, in file order."""
    return list(_read(path))


def _positive(name: str, key: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not v > 0:
        raise InputError(f"cpu profile {name}: {key} must be a number > 0 (got {v!r})")
    return float(v)


def load(name: str = DEFAULT_PROFILE, path: Path = PROFILES_TOML) -> CpuProfile:
    """The profile ``name`` from ``path`` (default: the packaged cpu_profiles.toml)."""
    data = _read(path)
    if name not in data:
        raise InputError(f"cpu profile must be one of {', '.join(data)} (got {name!r})")
    d = data[name]
    budgets = {k: _positive(name, f"budgets_us.{k}", v)
               for k, v in d.get("budgets_us", {}).items()}
    mem = {}
    for key in ("sram_bytes", "flash_bytes"):
        mem[key] = None if key not in d else int(_positive(name, key, d[key]))
    return CpuProfile(name=name, core=str(d["core"]),
                      clock_hz=_positive(name, "clock_hz", d["clock_hz"]),
                      cpi=_positive(name, "cpi", d["cpi"]), cpi_source=str(d["cpi_source"]),
                      control_period_s=_positive(name, "control_period_s",
                                                 d["control_period_s"]),
                      sram_bytes=mem["sram_bytes"], flash_bytes=mem["flash_bytes"],
                      budgets_us=MappingProxyType(budgets))
