"""Independent NumPy references used by the tests (never imported by flight or ground)."""

import math

import numpy as np

from flight import constants


def rot3(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def rot1(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])


def coe_to_rv_reference(a, e, i, raan, argp, nu, mu=constants.MU_EARTH):
    """Independent NumPy COE -> RV (Vallado Algorithm 10) used as a test reference.

    Perifocal -> ECI is R3(-raan) R1(-i) R3(-argp) with the passive rotation matrices above.
    """
    p = a * (1.0 - e * e)
    r_pqw = p / (1.0 + e * math.cos(nu)) * np.array([math.cos(nu), math.sin(nu), 0.0])
    v_pqw = math.sqrt(mu / p) * np.array([-math.sin(nu), e + math.cos(nu), 0.0])
    m = rot3(-raan) @ rot1(-i) @ rot3(-argp)
    return m @ r_pqw, m @ v_pqw
