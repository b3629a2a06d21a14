"""Fault injection on the HIL link and in the simulated hardware (docs/hil.md "Faults").

``--faults SPEC`` is a comma-separated list of ``key=value`` items (or one preset name):

==================  =====================================================================
``loss=P``          each datagram, in each direction, is lost with probability P
``corrupt=P``       each datagram to the FSW gets one random bit flipped with probability P
                    (the FSW's CRC-16 check catches it: ``rx_crc_errors``)
``duplicate=P``     each datagram to the FSW is sent twice with probability P (the sequence
                    count catches the copy: ``seq_duplicates``)
``reorder=P``       with probability P a copy of a datagram is held back and delivered after
                    the next one, i.e. out of order (``seq_out_of_order``)
``gnss-outage=D@T`` no GNSS fix is delivered for D starting at T (durations with a unit:
                    ``30m@6h``; s, m, h, d); time syncs still run the tick at events
``thruster-fail=K`` the K-th thrust command (0-based) is not executed: the truth does not
                    burn and the FSW receives a "failed to fire" thruster status
``seed=N``          seed of the injector's generator (default: the run's seed)
==================  =====================================================================

Presets (the issue's list): ``none``, ``loss`` (loss=0.1), ``corrupt`` (corrupt=0.01),
``duplicate`` (duplicate=0.01,reorder=0.01), ``gnss-outage`` (gnss-outage=30m@6h),
``thruster-fail`` (thruster-fail=0). ``sweep`` (CLI only) runs all of them.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, fields

import numpy as np

from flight.errors import InputError

PRESETS: dict[str, str] = {
    "none": "",
    "loss": "loss=0.1",
    "corrupt": "corrupt=0.01",
    "duplicate": "duplicate=0.01,reorder=0.01",
    "gnss-outage": "gnss-outage=30m@6h",
    "thruster-fail": "thruster-fail=0",
}

_UNITS_S = {"s": 1.0, "m": 60.0, "h": 3600.0, "d": 86400.0}


@dataclass(frozen=True)
class FaultSpec:
    """What to inject (all off by default)."""

    loss: float = 0.0
    corrupt: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    gnss_outage_start_s: float = 0.0
    gnss_outage_s: float = 0.0
    thruster_fail_command: int | None = None
    seed: int | None = None

    @property
    def any_link_fault(self) -> bool:
        return any(p > 0.0 for p in (self.loss, self.corrupt, self.duplicate, self.reorder))

    def in_outage(self, t_s: float) -> bool:
        return self.gnss_outage_start_s <= t_s < self.gnss_outage_start_s + self.gnss_outage_s

    def describe(self) -> str:
        parts = [f"{f.name}={getattr(self, f.name)}" for f in fields(self)
                 if getattr(self, f.name) != f.default]
        return ",".join(parts) if parts else "none"


def _duration_s(text: str, key: str) -> float:
    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+)\s*([smhd])\s*", text)
    if m is None:
        raise InputError(f"faults: {key} durations need a unit s, m, h or d, e.g. 30m "
                         f"(got {text!r})")
    return float(m.group(1)) * _UNITS_S[m.group(2)]


def _probability(text: str, key: str) -> float:
    try:
        p = float(text)
    except ValueError:
        p = math.nan
    if not (math.isfinite(p) and 0.0 <= p < 1.0):
        raise InputError(f"faults: {key} must be a probability in [0, 1) (got {text!r})")
    return p


def _count(text: str, key: str) -> int:
    if not re.fullmatch(r"[0-9]+", text.strip()):
        raise InputError(f"faults: {key} must be an integer >= 0 (got {text!r})")
    return int(text)


def parse_faults(spec: str | None) -> FaultSpec:
    """The FaultSpec of a ``--faults`` string (module docstring); InputError naming the item."""
    text = (spec or "").strip()
    if text in PRESETS:
        text = PRESETS[text]
    values: dict = {}
    for item in filter(None, (s.strip() for s in text.split(","))):
        key, sep, value = item.partition("=")
        if not sep:
            raise InputError(f"faults: items are key=value or one of {', '.join(PRESETS)} "
                             f"(got {item!r})")
        if key in ("loss", "corrupt", "duplicate", "reorder"):
            values[key] = _probability(value, key)
        elif key == "gnss-outage":
            dur, at, start = value.partition("@")
            if not at:
                raise InputError(f"faults: gnss-outage is DURATION@START, e.g. 30m@6h "
                                 f"(got {value!r})")
            values["gnss_outage_s"] = _duration_s(dur, key)
            values["gnss_outage_start_s"] = _duration_s(start, key)
        elif key == "thruster-fail":
            values["thruster_fail_command"] = _count(value, key)
        elif key == "seed":
            values["seed"] = _count(value, key)
        else:
            raise InputError(f"faults: unknown item {key!r}; allowed: loss, corrupt, duplicate, "
                             f"reorder, gnss-outage, thruster-fail, seed, or a preset "
                             f"({', '.join(PRESETS)})")
    return FaultSpec(**values)


@dataclass
class InjectorStats:
    """What the injector did (compare with the FSW's counters)."""

    lost_out: int = 0
    lost_in: int = 0
    corrupted: int = 0
    duplicated: int = 0
    reordered: int = 0


@dataclass
class FaultInjector:
    """Applies a FaultSpec's link faults to datagrams (seeded, so a run is reproducible)."""

    spec: FaultSpec
    seed: int = 0
    stats: InjectorStats = field(default_factory=InjectorStats)

    def __post_init__(self) -> None:
        seed = self.spec.seed if self.spec.seed is not None else self.seed
        self._rng = np.random.default_rng([seed, 0x1F])
        self._held: bytes | None = None

    def outgoing(self, datagram: bytes) -> list[bytes]:
        """The datagrams actually put on the wire for one send, in order."""
        out: list[bytes] = []
        held, self._held = self._held, None
        rng, sp = self._rng, self.spec
        if sp.loss > 0.0 and rng.random() < sp.loss:
            self.stats.lost_out += 1
        else:
            data = datagram
            if sp.corrupt > 0.0 and rng.random() < sp.corrupt:
                bit = int(rng.integers(0, 8 * len(data)))
                buf = bytearray(data)
                buf[bit // 8] ^= 1 << (bit % 8)
                data = bytes(buf)
                self.stats.corrupted += 1
            out.append(data)
            if sp.duplicate > 0.0 and rng.random() < sp.duplicate:
                out.append(data)
                self.stats.duplicated += 1
            if sp.reorder > 0.0 and rng.random() < sp.reorder:
                self._held = data
                self.stats.reordered += 1
        if held is not None:
            out.append(held)  # the held-back copy arrives after a newer packet
        return out

    def incoming(self, datagram: bytes) -> bytes | None:
        """The reply as received (None: lost)."""
        if self.spec.loss > 0.0 and self._rng.random() < self.spec.loss:
            self.stats.lost_in += 1
            return None
        return datagram
