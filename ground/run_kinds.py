"""The kinds of run a campaign can hold: pure functions from a parameter dict to a result dict.

Each takes every random choice from the seed in its parameters, so a run gives the same result
wherever and whenever it executes.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from flight import _core, constants
from flight.elements import ClassicalElements, classical_to_cartesian
from ground.force_model import build_force_model
from ground.propagation import DEFAULT_EPOCH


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


#: Registered run kinds (name -> function).
RUN_KINDS: dict[str, Callable[[dict], dict]] = {"dispersion": dispersion_run}
