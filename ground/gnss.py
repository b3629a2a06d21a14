"""GNSS receiver model: position and velocity fixes with white noise, a rate, and outages.

Noise is Gaussian, independent per axis (defaults 5 m and 0.05 m/s 1 sigma, DESIGN.md). Outages
are scheduled windows plus, optionally, random ones drawn once per run from the run's generator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from flight.errors import InputError


@dataclass(frozen=True)
class Outage:
    """No fixes in [start_s, start_s + duration_s)."""

    start_s: float
    duration_s: float

    def covers(self, t_s: float) -> bool:
        return self.start_s <= t_s < self.start_s + self.duration_s


@dataclass(frozen=True)
class GnssFix:
    t_s: float
    r_eci_m: np.ndarray
    v_eci_mps: np.ndarray


@dataclass
class GnssReceiver:
    """Fixes every ``interval_s`` seconds, noisy, except during outages."""

    pos_sigma_m: float = 5.0
    vel_sigma_mps: float = 0.05
    interval_s: float = 10.0
    outages: list[Outage] = field(default_factory=list)

    def __post_init__(self) -> None:
        for name, lo in (("pos_sigma_m", 0.0), ("vel_sigma_mps", 0.0)):
            value = getattr(self, name)
            if not math.isfinite(value) or value < lo:
                raise InputError(f"gnss.{name} must be finite and >= 0 (got {value})")
        if not math.isfinite(self.interval_s) or self.interval_s <= 0.0:
            raise InputError(f"gnss.interval_s must be finite and > 0 s (got {self.interval_s})")
        for o in self.outages:
            if not (math.isfinite(o.start_s) and math.isfinite(o.duration_s)) or o.duration_s < 0:
                raise InputError(f"gnss outage must have finite start and duration >= 0 (got {o})")

    def sample_times(self, t_end_s: float) -> np.ndarray:
        """Fix times in [0, t_end_s], outages removed."""
        t = np.arange(0.0, t_end_s + 0.5 * self.interval_s, self.interval_s)
        t = t[t <= t_end_s]
        keep = [not any(o.covers(tt) for o in self.outages) for tt in t]
        return t[np.asarray(keep, dtype=bool)]

    def measure(self, t_s: float, r_eci_m: np.ndarray, v_eci_mps: np.ndarray,
                rng: np.random.Generator) -> GnssFix:
        """One noisy fix of the true state (six normal draws, position first)."""
        noise = rng.standard_normal(6)
        return GnssFix(t_s, np.asarray(r_eci_m) + self.pos_sigma_m * noise[:3],
                       np.asarray(v_eci_mps) + self.vel_sigma_mps * noise[3:])

    def with_random_outages(self, t_end_s: float, count: int, duration_s: float,
                            rng: np.random.Generator) -> GnssReceiver:
        """A copy with ``count`` extra outages of ``duration_s`` at uniform random starts."""
        starts = rng.uniform(0.0, max(t_end_s - duration_s, 0.0), size=count)
        extra = [Outage(float(s), duration_s) for s in starts]
        return GnssReceiver(self.pos_sigma_m, self.vel_sigma_mps, self.interval_s,
                            [*self.outages, *extra])
