"""Scenario files: TOML in user units, validated against :mod:`ground.schema`, turned into SI.

Every key has a default, a unit and a range (``docs/scenario.md``). Unknown keys, wrong types and
out-of-range values raise :class:`ScenarioError` (an ``InputError``, so a ``ValueError``) whose
message names the key as ``section.key`` and its allowed range.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

from flight import constants
from flight.elements import MeanElements
from flight.errors import InputError
from ground.schema import SCHEMA, Key
from ground.timescales import parse_utc
from ground.units import KM

#: The shipped default scenario (the paper's setting).
DEFAULT_SCENARIO = Path(__file__).parent / "data" / "default_scenario.toml"


class ScenarioError(InputError):
    """A scenario file that cannot be used; the message names the key."""


@dataclass(frozen=True)
class OrbitSpec:
    """Mean elements of one orbit, SI."""

    elements: MeanElements

    @property
    def perigee_altitude_m(self) -> float:
        e = math.hypot(self.elements.ex, self.elements.ey)
        return self.elements.a * (1.0 - e) - constants.R_EARTH


@dataclass(frozen=True)
class Spacecraft:
    mass_kg: float
    area_m2: float
    cd: float
    cr: float
    dry_mass_kg: float = 0.0  #: no burn takes the mass below this (propellant exhausted)

    @classmethod
    def default(cls) -> Spacecraft:
        """The schema's defaults (the default scenario's 6U CubeSat)."""
        keys = SCHEMA["spacecraft"]
        return cls(*(float(keys[k].default) for k in ("mass_kg", "area_m2", "cd", "cr",
                                                     "dry_mass_kg")))


@dataclass(frozen=True)
class Thruster:
    thrust_n: float
    isp_s: float
    mode: str


@dataclass(frozen=True)
class ThrustErrors:
    pointing_sigma_rad: float
    misalignment_rad: float
    magnitude_sigma: float


@dataclass(frozen=True)
class Gnss:
    pos_sigma_m: float
    vel_sigma_mps: float
    interval_s: float


@dataclass(frozen=True)
class Environment:
    gravity: str
    drag: str
    srp: bool
    third_body: bool


@dataclass(frozen=True)
class Scenario:
    """A validated scenario in SI units."""

    epoch: datetime
    initial: OrbitSpec
    target: OrbitSpec
    window_s: float
    spacecraft: Spacecraft
    thruster: Thruster
    errors: ThrustErrors
    gnss: Gnss
    environment: Environment
    controller: str
    seed: int
    source: str = "<defaults>"
    #: planner.arcs: "separate" or "oblique" (PlannerConfig.oblique_arcs; docs/planner.md)
    arcs: str = "separate"
    #: planner.arc_half_angle_deg in rad (PlannerConfig.arc_half_angle_rad; docs/planner.md)
    arc_half_angle_rad: float = math.radians(7.5)

    def require_thrust(self) -> None:
        """Raise unless the thruster can fly a plan (thrust 0 is valid only with no burns)."""
        if self.thruster.thrust_n <= 0.0:
            raise ScenarioError(
                f"{self.source}: thruster.thrust_mN must be > 0 when burns are planned (got 0)"
            )


def _check_value(section: str, name: str, key: Key, value: Any, where: str) -> Any:
    label = f"{where}: {section}.{name}"
    if key.kind is bool:
        if not isinstance(value, bool):
            raise ScenarioError(f"{label} must be true or false (got {value!r})")
        return value
    if key.kind is str:
        if not isinstance(value, str):
            raise ScenarioError(f"{label} must be a string, {key.range_text()} (got {value!r})")
        if key.choices and value not in key.choices:
            raise ScenarioError(f"{label} must be {key.range_text()} (got {value!r})")
        return value
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ScenarioError(f"{label} must be a number in {key.range_text()} {key.unit} "
                            f"(got {value!r})")
    if key.kind is int and not isinstance(value, int):
        raise ScenarioError(f"{label} must be an integer in {key.range_text()} (got {value!r})")
    try:
        number = float(value)
    except OverflowError:
        number = math.inf
    if not key.admits(number):
        raise ScenarioError(f"{label} must be in {key.range_text()} {key.unit} (got {value!r})"
                            .replace("  ", " "))
    return key.kind(value)


def _merge(doc: dict[str, Any], where: str) -> dict[str, dict[str, Any]]:
    """Defaults overlaid with the file's values, every key checked."""
    for section, body in doc.items():
        if section not in SCHEMA:
            raise ScenarioError(f"{where}: unknown section [{section}] (allowed: "
                                f"{', '.join(SCHEMA)})")
        if not isinstance(body, dict):
            raise ScenarioError(f"{where}: {section} must be a [section] table")
        for name in body:
            if name not in SCHEMA[section]:
                raise ScenarioError(f"{where}: unknown key {section}.{name} (allowed: "
                                    f"{', '.join(SCHEMA[section])})")
    merged: dict[str, dict[str, Any]] = {}
    for section, keys in SCHEMA.items():
        body = doc.get(section, {})
        merged[section] = {}
        for name, key in keys.items():
            if name in body:
                merged[section][name] = _check_value(section, name, key, body[name], where)
            else:
                merged[section][name] = key.default
    return merged


def _parse_epoch(text: str, label: str) -> datetime:
    try:
        return parse_utc(text)
    except ValueError as err:
        raise ScenarioError(f"{label} {err}") from err


def _orbit(section: str, body: dict[str, Any], raw: dict[str, Any], where: str) -> OrbitSpec:
    given = raw.get(section, {})
    if "a_km" in given and "altitude_km" in given:
        raise ScenarioError(f"{where}: {section}: give altitude_km or a_km, not both")
    a_m = (body["a_km"] * KM if "a_km" in given
           else constants.R_EARTH + body["altitude_km"] * KM)
    e = body["e"]
    argp = math.radians(body["argp_deg"])
    elements = MeanElements(
        a=a_m, ex=e * math.cos(argp), ey=e * math.sin(argp), i=math.radians(body["i_deg"]),
        raan=math.radians(body["raan_deg"]) % (2.0 * math.pi),
        u=math.radians(body["u_deg"]) % (2.0 * math.pi),
    )
    spec = OrbitSpec(elements)
    if spec.perigee_altitude_m < 0.0:
        raise ScenarioError(
            f"{where}: {section}: perigee a(1 - e) is inside the Earth "
            f"(perigee altitude {spec.perigee_altitude_m / KM:.1f} km; must be >= 0 km)"
        )
    return spec


def scenario_from_dict(doc: dict[str, Any], where: str = "<dict>") -> Scenario:
    """Validate a parsed TOML document and convert it to SI."""
    body = _merge(doc, where)
    epoch = _parse_epoch(body["initial"]["epoch"], f"{where}: initial.epoch")
    if "epoch" in doc.get("target", {}):
        target_epoch = _parse_epoch(body["target"]["epoch"], f"{where}: target.epoch")
        if target_epoch != epoch:
            raise ScenarioError(f"{where}: target.epoch must equal initial.epoch")
    sc, th, er, gn, en = (body[k] for k in ("spacecraft", "thruster", "errors", "gnss",
                                           "environment"))
    if body["planner"]["arcs"] == "oblique" and th["mode"] != "finite":
        raise ScenarioError(f"{where}: planner.arcs = 'oblique' needs thruster.mode = 'finite' "
                            f"(got {th['mode']!r})")
    if not sc["dry_mass_kg"] < sc["mass_kg"]:
        raise ScenarioError(f"{where}: spacecraft.dry_mass_kg must be below spacecraft.mass_kg "
                            f"({sc['mass_kg']} kg; got {sc['dry_mass_kg']} kg)")
    return Scenario(
        epoch=epoch,
        initial=_orbit("initial", body["initial"], doc, where),
        target=_orbit("target", body["target"], doc, where),
        window_s=body["window"]["days"] * 86400.0,
        spacecraft=Spacecraft(sc["mass_kg"], sc["area_m2"], sc["cd"], sc["cr"],
                              sc["dry_mass_kg"]),
        thruster=Thruster(th["thrust_mN"] * 1e-3, th["isp_s"], th["mode"]),
        errors=ThrustErrors(math.radians(er["pointing_sigma_deg"]),
                            math.radians(er["misalignment_deg"]), er["magnitude_sigma"]),
        gnss=Gnss(gn["pos_sigma_m"], gn["vel_sigma_mps"], gn["interval_s"]),
        environment=Environment(en["gravity"], en["drag"], en["srp"], en["third_body"]),
        controller=body["controller"]["name"],
        seed=body["run"]["seed"],
        source=where,
        arcs=body["planner"]["arcs"],
        arc_half_angle_rad=math.radians(body["planner"]["arc_half_angle_deg"]),
    )


def load_scenario(path: str | Path | None = None) -> Scenario:
    """Read and validate a scenario TOML file (the shipped default when ``path`` is None)."""
    p = Path(path) if path is not None else DEFAULT_SCENARIO
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as err:
        raise ScenarioError(f"{p}: cannot read scenario file ({err.strerror})") from err
    except UnicodeDecodeError as err:
        raise ScenarioError(f"{p}: not a UTF-8 text file ({err.reason} at byte {err.start})") \
            from err
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"{p}: not valid TOML ({err})") from err
    return scenario_from_dict(doc, str(p))
