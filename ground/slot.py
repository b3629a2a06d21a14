"""The target slot and the distance figures measured against it (docs/closed-loop.md).

The target slot is a reference spacecraft started from the target's mean elements converted to
osculating at the epoch, flown in the truth model's gravity field alone (no drag, SRP, third
body or thrust; shared/DESIGN.md "Target slot"). The miss distance is |r_sc - r_slot| at the
window end. The same helpers serve tests/test_planner_truth.py's open-loop flight.
"""

from __future__ import annotations

import math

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


def frozen_e_center(scenario: Scenario, span_s: float = 3.0 * 86400.0,
                    step_s: float = 60.0) -> tuple[float, float]:
    """The point (ex, ey) about which the slot's first-order mean e-vector librates.

    Under J2 and the odd zonals (J3, J5) the mean e-vector of a near-frozen orbit circles a
    frozen point c at the apsidal rate w (Cook 1966, Geophys. J. R. Astr. Soc. 10, 245). The
    slot is flown in the truth gravity over ``span_s`` and ``e(t) = c + R(w t) (e0' - c)`` is
    fitted by linear least squares for (c, e0'), w the Kozai argp rate of the target. This is
    the ground's product the flight software uses as its target e-vector model (fsw_tick.hpp
    ``target_e_center``): the J3-only value is 7 % (8e-5, about 550 m of position) off for the
    default slot (J5 and the J2^2 terms; docs/closed-loop.md).
    """
    prop = slot_propagator(scenario)
    t = np.arange(0.0, span_s + 0.5 * step_s, step_s)
    states = np.asarray(prop.propagate_through(t))
    e = np.array([(m.ex, m.ey) for m in (
        _core.osculating_to_mean(_core.cartesian_to_qns(_core.CartesianState(row[:3], row[3:])))
        for row in states)])
    tgt = scenario.target.elements
    w = _core.j2_secular_rates(tgt.a, math.hypot(tgt.ex, tgt.ey), tgt.i).argp_dot
    c, s = np.cos(w * t), np.sin(w * t)
    # e = (I - R) c + R e0' : rows (ex, ey) for each sample, unknowns (cx, cy, e0x, e0y).
    design = np.zeros((2 * t.size, 4))
    design[0::2] = np.column_stack([1.0 - c, s, c, -s])
    design[1::2] = np.column_stack([-s, 1.0 - c, s, c])
    sol = np.linalg.lstsq(design, e.reshape(-1), rcond=None)[0]
    return float(sol[0]), float(sol[1])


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
