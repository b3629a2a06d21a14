"""First-order J2 mean <-> osculating mapping (C++: ``cubecorr/mean_osc.hpp``).

Brouwer's short-period J2 terms in Lyddane's nonsingular form; the long-period terms are left
out (see ``docs/mean-osculating.md``), so the map is regular for every inclination and for
e = 0. :func:`osculating_to_mean` is the exact inverse of :func:`mean_to_osculating` to
``MEAN_OSC_TOL`` within ``MEAN_OSC_MAX_ITER`` fixed-point corrections.
"""

from flight._core import (
    MEAN_OSC_MAX_ITER,
    MEAN_OSC_TOL,
    mean_to_osculating,
    mean_to_osculating_array,
    osculating_to_mean,
    osculating_to_mean_array,
    osculating_to_mean_info,
)

__all__ = [
    "MEAN_OSC_MAX_ITER",
    "MEAN_OSC_TOL",
    "mean_to_osculating",
    "mean_to_osculating_array",
    "osculating_to_mean",
    "osculating_to_mean_array",
    "osculating_to_mean_info",
]
