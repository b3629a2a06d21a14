"""The kinds of run a campaign can hold: pure functions from a parameter dict to a result dict.

Each takes every random choice from the seed in its parameters, so a run gives the same result
wherever and whenever it executes.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from flight import _core, constants
from flight.elements import ClassicalElements, classical_to_cartesian
from ground.dataset import episode_run
from ground.force_model import build_force_model
from ground.propagation import DEFAULT_EPOCH
from ground.scenario import OrbitSpec, Scenario, scenario_from_dict


def dispersion_run(params: dict) -> dict:
    """Propagate a CubeSat whose altitude is drawn uniformly in [alt_min_km, alt_max_km].

    The full truth environment over ``duration_s``; returns the final state, the altitude drawn
    and the along-track shift with respect to the same orbit without drag (what a drag dispersion
    study tabulates).
    """
    rng = np.random.default_rng(params["seed"])
    alt_km = rng.uniform(params["alt_min_km"], params["alt_max_km"])
    el = ClassicalElements(a=constants.R_EARTH + alt_km * 1e3, e=0.001,
                           i=math.radians(params.get("i_deg", 98.4)), raan=0.5, argp=1.5, nu=0.0)
    s0 = classical_to_cartesian(el)
    results = {}
    for drag in ("harris-priester", "none"):
        force = build_force_model(gravity="j2-j6", drag=drag, srp=True, third_body=True,
                                  mass_kg=12.0, area_m2=0.06, cd=2.2, cr=1.3,
                                  epoch=DEFAULT_EPOCH)
        r, v, _ = _core.propagate(np.asarray(s0.r_eci), np.asarray(s0.v_eci),
                                  params["duration_s"], force, _core.PropagatorOptions())
        results[drag] = (np.asarray(r), np.asarray(v))
    r, v = results["harris-priester"]
    r_free, _ = results["none"]
    return {"alt_km": alt_km, "final_r_eci_m": r.tolist(), "final_v_eci_mps": v.tolist(),
            "drag_shift_m": float(np.linalg.norm(r - r_free))}


def _shift_altitude(sc: Scenario, alt_km: float) -> Scenario:
    """The scenario with the initial mean altitude set to alt_km and the target moved by the
    same amount (the target keeps the scenario's offsets relative to the spacecraft)."""
    da = constants.R_EARTH + alt_km * 1e3 - sc.initial.elements.a

    def moved(spec: OrbitSpec) -> OrbitSpec:
        m = spec.elements
        return OrbitSpec(_core.MeanElements(m.a + da, m.ex, m.ey, m.i, m.raan, m.u))

    return replace(sc, initial=moved(sc.initial), target=moved(sc.target))


def mission_run(params: dict) -> dict:
    """One closed-loop mission (ground.simulation.simulate).

    Parameters: ``scenario`` (a scenario document as parsed from TOML, {} for the shipped
    default's keys), ``controller``, ``seed``, optional ``alpha_deg`` and optional
    ``alt_min_km``/``alt_max_km``: the initial mean altitude is then drawn uniformly from that
    range with a generator seeded by (seed, 1), independent of the mission's own streams, and
    the target keeps its offsets. Returns the figures of merit without the time series.
    """
    from ground.simulation import simulate  # the loop imports the CLI helpers; keep it lazy

    sc = scenario_from_dict(params.get("scenario", {}), "<campaign scenario>")
    seed = int(params["seed"])
    alt_km = (sc.initial.elements.a - constants.R_EARTH) / 1e3
    if "alt_min_km" in params:
        alt_km = float(np.random.default_rng([seed, 1]).uniform(params["alt_min_km"],
                                                                params["alt_max_km"]))
        sc = _shift_altitude(sc, alt_km)
    res = simulate(sc, params["controller"], seed=seed, alpha_deg=params.get("alpha_deg"))
    out = res.as_dict()
    out.pop("series")
    out.pop("wall_s")  # results must be identical wherever the run executes
    out["alt_km"] = alt_km
    return out


#: Registered run kinds (name -> function).
RUN_KINDS: dict[str, Callable[[dict], dict]] = {"dispersion": dispersion_run,
                                                "mission": mission_run}
RUN_KINDS["oracle_episode"] = episode_run  # ground/dataset.py (cubecorr dataset)
