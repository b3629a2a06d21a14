"""The target slot and the distance figures measured against it (docs/closed-loop.md).

The target slot is a reference spacecraft started from the target's mean elements converted to
osculating at the epoch, flown in the truth model's gravity field alone (no drag, SRP, third
body or thrust; shared/DESIGN.md "Target slot"). The miss distance is |r_sc - r_slot| at the
window end. The same helpers serve tests/test_planner_truth.py's open-loop flight.
"""

from __future__ import annotations

import numpy as np

from flight import _core
from ground.force_model import GRAVITY_MODELS
from ground.frames import osculating_state
from ground.scenario import Scenario

#: Tight tolerances: the slot is a reference, its integration error must be far below a metre.
SLOT_OPTIONS = _core.PropagatorOptions(rtol=1e-12, atol=1e-6)


def slot_propagator(scenario: Scenario) -> _core.Propagator:
    """The target slot at t = 0, ready to be propagated (gravity of the scenario only)."""
    force = _core.ForceModel()
    force.gravity = GRAVITY_MODELS[scenario.environment.gravity]
    prop = _core.Propagator(force, SLOT_OPTIONS)
    r, v = osculating_state(scenario.target.elements)
    prop.reset(r, v, 0.0)
    return prop


def distance_to_orbit(r_sc: np.ndarray, slot_rv: np.ndarray) -> np.ndarray:
    """Distance [m] from spacecraft positions (N, 3) to the slot's osculating orbit (a curve).

    For each time: the slot's osculating conic from its (r, v) (N, 6); the spacecraft position is
    split into its out-of-plane part z = r . h_hat and its in-plane projection at polar angle
    theta from the slot's perigee; the distance is sqrt(z^2 + (rho - r_orbit(theta))^2) with
    r_orbit = p / (1 + e cos theta). This is exact for a circular orbit and first order in e
    otherwise (the nearest point of an ellipse of e = 0.001 differs from the radial one by
    O(e^2 r) ~ 7 m at most).
    """
    r_sc = np.atleast_2d(r_sc)
    slot_rv = np.atleast_2d(slot_rv)
    rs, vs = slot_rv[:, :3], slot_rv[:, 3:]
    mu = _core.MU_EARTH
    h = np.cross(rs, vs)
    h_norm = np.linalg.norm(h, axis=1)
    h_hat = h / h_norm[:, None]
    p = h_norm**2 / mu
    rs_norm = np.linalg.norm(rs, axis=1)
    e_vec = np.cross(vs, h) / mu - rs / rs_norm[:, None]
    e = np.linalg.norm(e_vec, axis=1)
    z = np.einsum("ij,ij->i", r_sc, h_hat)
    in_plane = r_sc - z[:, None] * h_hat
    rho = np.linalg.norm(in_plane, axis=1)
    # Perigee direction (falls back to the slot's radius direction for e = 0).
    safe = e > 1e-12
    p_hat = np.where(safe[:, None], e_vec / np.where(safe, e, 1.0)[:, None],
                     rs / rs_norm[:, None])
    q_hat = np.cross(h_hat, p_hat)
    theta = np.arctan2(np.einsum("ij,ij->i", in_plane, q_hat),
                       np.einsum("ij,ij->i", in_plane, p_hat))
    r_orbit = p / (1.0 + e * np.cos(theta))
    return np.hypot(z, rho - r_orbit)
