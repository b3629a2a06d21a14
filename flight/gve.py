"""Gauss variational equations and secular J2 rates (C++: ``cubecorr/gve.hpp``,
``cubecorr/j2_secular.hpp``).

- :func:`gve_control_matrix` ``B(x)``: 6x3, rates of ``[a, ex, ey, i, raan, u]`` per unit RTN
  acceleration (m/s^2).
- :func:`gve_derivative`: osculating rates ``h/r^2 e_u + B(x) f_rtn``.
- :func:`paper_state_space`: the paper's ``x' = A(x) + B(x) f + d`` (eqs. 1-3, corrected as in
  ``shared/paper/ERRATA.md``); ``A`` holds Keplerian motion plus first-order secular J2 drift.
- :func:`j2_secular_rates`: Kozai's first-order rates (nbar, raan_dot, argp_dot, u_dot).
"""

from flight._core import (
    J2Rates,
    StateSpace,
    gve_control_matrix,
    gve_derivative,
    j2_secular_drift,
    j2_secular_propagate,
    j2_secular_rates,
    paper_state_space,
)

__all__ = [
    "J2Rates",
    "StateSpace",
    "gve_control_matrix",
    "gve_derivative",
    "j2_secular_drift",
    "j2_secular_propagate",
    "j2_secular_rates",
    "paper_state_space",
]
