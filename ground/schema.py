"""The scenario TOML schema: every key with its type, unit, default and allowed range.

The section and key names of ``shared/DESIGN.md`` are fixed so that users' files keep working;
keys the project added are marked ``added``. ``docs/scenario.md`` documents the same table and a
test keeps the two in step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from flight.planner import MAX_ARC_HALF_ANGLE_DEG


@dataclass(frozen=True)
class Key:
    """One scenario key. ``lo``/``hi`` bound numbers (inclusive unless ``lo_open``/``hi_open``)."""

    kind: type
    default: object
    doc: str
    unit: str = ""
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[str, ...] = ()
    required: bool = False

    def range_text(self) -> str:
        if self.choices:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.kind is bool:
            return "true or false"
        if self.kind is str:
            return "text"
        lo = "-inf" if self.lo is None else f"{self.lo:g}"
        hi = "inf" if self.hi is None else f"{self.hi:g}"
        left = "(" if self.lo_open or self.lo is None else "["
        right = ")" if self.hi_open or self.hi is None else "]"
        return f"{left}{lo}, {hi}{right}"

    def admits(self, value: float) -> bool:
        if not math.isfinite(value):
            return False
        if self.lo is not None and (value < self.lo or (self.lo_open and value == self.lo)):
            return False
        too_high = self.hi is not None and (value > self.hi or (self.hi_open and value == self.hi))
        return not too_high


def _orbit_section(i_deg: float, raan_deg: float, u_deg: float) -> dict[str, Key]:
    return {
        "epoch": Key(str, "2027-03-01T00:00:00Z", "epoch, ISO 8601 UTC (initial only; the "
                     "target shares it)", "UTC"),
        "altitude_km": Key(float, 750.0, "mean altitude a - R_earth (give this or a_km)", "km",
                           lo=0.0),
        "a_km": Key(float, None, "mean semi-major axis (give this or altitude_km)", "km",
                    lo=6378.1363),
        "e": Key(float, 0.001, "mean eccentricity", "", lo=0.0, hi=1.0, hi_open=True),
        "i_deg": Key(float, i_deg, "mean inclination", "deg", lo=0.0, hi=180.0),
        "raan_deg": Key(float, raan_deg, "mean right ascension of the ascending node", "deg",
                        lo=-360.0, hi=360.0),
        "argp_deg": Key(float, 90.0, "mean argument of perigee", "deg", lo=-360.0, hi=360.0),
        "u_deg": Key(float, u_deg, "mean argument of latitude argp + M", "deg", lo=-360.0,
                     hi=360.0),
    }


SCHEMA: dict[str, dict[str, Key]] = {
    "initial": _orbit_section(98.4, 30.0, 0.0),
    "target": _orbit_section(98.45, 30.5, 60.0),
    "window": {
        "days": Key(float, 30.0, "time allowed for the correction", "day", lo=0.0, lo_open=True,
                    hi=365.0),
    },
    "spacecraft": {
        "mass_kg": Key(float, 12.0, "wet mass at the epoch", "kg", lo=0.0, lo_open=True,
                       hi=1000.0),
        "area_m2": Key(float, 0.06, "cross-section for drag and SRP", "m^2", lo=0.0, hi=100.0),
        "cd": Key(float, 2.2, "drag coefficient", "", lo=0.0, hi=10.0),
        "cr": Key(float, 1.3, "radiation-pressure coefficient", "", lo=0.0, hi=2.0),
        "dry_mass_kg": Key(float, 0.0, "mass with empty tanks: no burn goes below it (0: the "
                           "whole mass is propellant); must be below mass_kg", "kg", lo=0.0,
                           hi=1000.0),
    },
    "thruster": {
        "thrust_mN": Key(float, 50.0, "thrust (0 allowed only when no burn is planned)", "mN",
                         lo=0.0, hi=1e5),
        "isp_s": Key(float, 220.0, "specific impulse", "s", lo=0.0, lo_open=True, hi=1e4),
        "mode": Key(str, "finite", "burn model", choices=("finite", "impulsive")),
    },
    "planner": {  # added
        "arcs": Key(str, "separate", "how the phasing changes fly: 'separate' tangential pairs "
                    "(the paper's four burns) or 'oblique', as the tangential component of the "
                    "plane-change arcs (finite mode only; added key)", choices=("separate",
                                                                                "oblique")),
        "arc_half_angle_deg": Key(float, 7.5, "half-width in argument of latitude the thrust "
                                  "arcs are split to, widened up to 15 deg only where a "
                                  "manoeuvre would need more than 48 arcs or the burns would "
                                  "not fit the window (finite mode; added key)", "deg", lo=0.0,
                                  lo_open=True, hi=MAX_ARC_HALF_ANGLE_DEG),
    },
    "errors": {
        "pointing_sigma_deg": Key(float, 0.0, "alpha: per-burn-arc direction error, 1 sigma",
                                  "deg", lo=0.0, hi=90.0),
        "misalignment_deg": Key(float, 0.0, "fixed thrust-direction bias", "deg", lo=0.0,
                                hi=90.0),
        "magnitude_sigma": Key(float, 0.0, "thrust magnitude error, fractional 1 sigma", "",
                               lo=0.0, hi=1.0),
    },
    "gnss": {
        "pos_sigma_m": Key(float, 5.0, "position white noise, 1 sigma per axis", "m", lo=0.0,
                           hi=1e4),
        "vel_sigma_mps": Key(float, 0.05, "velocity white noise, 1 sigma per axis", "m/s",
                             lo=0.0, hi=100.0),
        "interval_s": Key(float, 10.0, "measurement interval", "s", lo=0.0, lo_open=True,
                          hi=86400.0),
    },
    "environment": {
        "gravity": Key(str, "j2-j6", "truth gravity", choices=("point", "j2", "j2-j6")),
        "drag": Key(str, "harris-priester", "truth drag model",
                    choices=("none", "exponential", "harris-priester")),
        "srp": Key(bool, True, "solar radiation pressure with conical shadow"),
        "third_body": Key(bool, True, "Sun and Moon point-mass perturbations"),
    },
    "controller": {
        "name": Key(str, "feedback", "low-level corrector",
                    choices=("open-loop", "feedback", "lstm", "gru", "lstm-float", "oracle")),
    },
    "run": {  # added
        "seed": Key(int, 1, "seed of every random draw of the run (added key)", "", lo=0.0,
                    hi=2.0**63 - 1),
    },
}
