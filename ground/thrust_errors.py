"""Thruster execution errors: what the truth model flies instead of the command.

Per burn arc the direction error is two small rotations about the axes perpendicular to the
commanded direction, each drawn from N(0, alpha) (the paper's pointing accuracy alpha, 1 sigma per
axis); a fixed misalignment rotates every arc by the same angle, tilting it towards -x_t of the
EKF's thruster frame (misalignment_axes); the magnitude is scaled by 1 + N(0, magnitude_sigma).
Draws come from the caller's seeded NumPy generator, in a fixed order per arc, so a scenario and
seed reproduce every arc.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ArcExecution:
    """The realised thrust of one arc."""

    dir_rtn: np.ndarray  #: unit direction actually flown, RTN
    magnitude_factor: float  #: achieved / commanded thrust, >= 0 (0: the thruster failed)
    error_angles_rad: tuple[float, float]  #: drawn pointing error about (p1, p2)


def perpendicular_axes(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit axes completing d to a right-handed triad (p1 is in the plane of d and N)."""
    ref = np.array([0.0, 0.0, 1.0]) if abs(d[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    p1 = np.cross(ref, d)
    p1 /= np.linalg.norm(p1)
    p2 = np.cross(d, p1)
    return p1, p2


#: Below this |R - (R . d) d| the EKF's thruster frame takes its x axis from N instead of R
#: (core_cpp/src/ekf.cpp kRadialCommandTol): a command within ~1e-3 rad of +-R.
RADIAL_COMMAND_TOL = 1e-3


def misalignment_axes(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(p1, p2) of the fixed misalignment: the EKF's thruster frame (ekf.hpp, ekf.cpp
    ``thruster_frame``) negated, p1 = -x_t with x_t = unit(R - (R . d) d) (N instead of R within
    RADIAL_COMMAND_TOL of +-R) and p2 = d x p1. A tilt towards p1 is then the EKF's bias
    b = (-angle, 0) for every commanded direction, and the same body-fixed tilt (towards -R)
    for every arc in the T-N plane: tangential, normal and oblique arcs, corrected or not."""
    d = np.asarray(d, dtype=float)
    xt = np.array([1.0, 0.0, 0.0]) - d[0] * d
    if np.linalg.norm(xt) < RADIAL_COMMAND_TOL:
        xt = np.array([0.0, 0.0, 1.0]) - d[2] * d
    p1 = -xt / np.linalg.norm(xt)
    return p1, np.cross(d, p1)


def rotate(v: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' rotation of v about a unit axis."""
    c, s = math.cos(angle), math.sin(angle)
    return v * c + np.cross(axis, v) * s + axis * np.dot(axis, v) * (1.0 - c)


def draw_arc(commanded_dir_rtn: np.ndarray, pointing_sigma_rad: float, misalignment_rad: float,
             magnitude_sigma: float, rng: np.random.Generator) -> ArcExecution:
    """Draw one arc's execution error (always three draws, so streams stay aligned)."""
    d = np.asarray(commanded_dir_rtn, dtype=float)
    d = d / np.linalg.norm(d)
    e1, e2, em = rng.standard_normal(3)
    # The random draws keep perpendicular_axes: they are isotropic about d, so their axes do
    # not change their statistics, and every recorded sequence stays as it was.
    p1, p2 = perpendicular_axes(d)
    flown = rotate(d, misalignment_axes(d)[1], misalignment_rad)  # fixed bias, the EKF's frame
    a1, a2 = pointing_sigma_rad * e1, pointing_sigma_rad * e2
    flown = rotate(rotate(flown, p2, a1), p1, -a2)
    flown /= np.linalg.norm(flown)
    return ArcExecution(flown, max(1.0 + magnitude_sigma * em, 0.0), (a1, a2))
