"""Orbit element sets and conversions (C++: ``cubecorr/elements.hpp``, ``cubecorr/kepler.hpp``).

- :class:`ClassicalElements` ``(a, e, i, raan, argp, nu)``: osculating, true anomaly.
- :class:`QnsElements` ``(a, ex, ey, i, raan, u)``: osculating quasi-nonsingular,
  ``u = argp + nu``.
- :class:`MeanElements`: mean quasi-nonsingular, ``u = argp + M`` (mean argument of latitude).
- :class:`CartesianState` ``(r_eci, v_eci)`` in m and m/s.

The elements-to-ECI rotation is R3(-raan) R1(-i) R3(-argp) (Vallado, 4th ed., Algorithm 10).
"""

from flight._core import (
    CartesianState,
    ClassicalElements,
    MeanElements,
    QnsElements,
    cartesian_to_classical,
    cartesian_to_qns,
    check_classical,
    classical_to_cartesian,
    classical_to_qns,
    eccentric_from_true,
    mean_from_true,
    qns_to_cartesian,
    qns_to_classical,
    solve_kepler,
    true_from_eccentric,
    true_from_mean,
    wrap_pi,
    wrap_two_pi,
)

__all__ = [
    "CartesianState",
    "ClassicalElements",
    "MeanElements",
    "QnsElements",
    "cartesian_to_classical",
    "cartesian_to_qns",
    "check_classical",
    "classical_to_cartesian",
    "classical_to_qns",
    "eccentric_from_true",
    "mean_from_true",
    "qns_to_cartesian",
    "qns_to_classical",
    "solve_kepler",
    "true_from_eccentric",
    "true_from_mean",
    "wrap_pi",
    "wrap_two_pi",
]
