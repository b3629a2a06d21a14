"""Small frame and state helpers shared by the truth model, the slot and the simulation."""

from __future__ import annotations

import numpy as np

from flight.elements import CartesianState, MeanElements, qns_to_cartesian
from flight.mean_osc import mean_to_osculating


def rtn_matrix(r: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Columns R, T, N of the instantaneous RTN frame (R = r/|r|, N = r x v / |r x v|)."""
    rr = r / np.linalg.norm(r)
    nn = np.cross(r, v)
    nn /= np.linalg.norm(nn)
    return np.column_stack([rr, np.cross(nn, rr), nn])


def state_from_mean(mean: MeanElements) -> CartesianState:
    """The osculating Cartesian state of mean elements (first-order J2 mapping)."""
    return qns_to_cartesian(mean_to_osculating(mean))


def osculating_state(mean: MeanElements) -> tuple[np.ndarray, np.ndarray]:
    """(r_eci, v_eci) arrays of mean elements."""
    s = state_from_mean(mean)
    return np.asarray(s.r_eci), np.asarray(s.v_eci)
