"""NumPy reference of the truth force model: point mass + zonal J2..J6 (+ constant RTN thrust).

An independent implementation of what core_cpp/src/gravity_zonal.cpp and core_cpp/sim/propagator.cpp
compute, for SciPy comparisons (tools/bench_propagate.py, tests/test_propagator_scipy.py):

- the J_n come from the EGM2008 normalised coefficients here, J_n = -sqrt(2n+1) Cbar_n0
  (as documented in core_cpp/include/cubecorr/constants.hpp), not from the C++ constants;
- the Legendre polynomials P_n and their derivatives are closed forms (numpy.polynomial's
  Legendre basis for the NumPy-array field; Abramowitz & Stegun Table 22.9 written out for the
  scalar-Python field), not the C++ recursion;
- a_n = mu J_n R^n / r^(n+2) [((n+1) P_n + s P_n') r_hat - P_n' z_hat], s = z/r, the gradient of
  U_n = -mu J_n R^n P_n(s) / r^(n+1) (Montenbruck & Gill, Satellite Orbits, Sec. 3.2, zonal terms).

Only NumPy is needed; SciPy is used by the callers.
"""

from __future__ import annotations

import math

import numpy as np

# EGM2008 (Pavlis et al. 2012): GM [m^3/s^2] and reference radius [m].
MU_EARTH = 3.986004415e14
R_EARTH = 6378136.3

# EGM2008 tide-free normalised zonal coefficients Cbar_n0, n = 2..6.
_CBAR_N0 = {
    2: -0.484165143790815e-3,
    3: 0.957161207093473e-6,
    4: 0.539965866638991e-6,
    5: 0.686702913736681e-7,
    6: -0.149953927978527e-6,
}
# Unnormalised J_n = -sqrt(2n+1) Cbar_n0.
J = {n: -math.sqrt(2 * n + 1) * c for n, c in _CBAR_N0.items()}

GRAVITY_DEGREE = {"point": 0, "j2": 2, "j2-j6": 6}


def _legendre(s: float) -> tuple[list[float], list[float]]:
    """P_n(s) and P_n'(s) for n = 0..6, closed forms (Abramowitz & Stegun Table 22.9)."""
    s2 = s * s
    s3 = s2 * s
    s4 = s2 * s2
    s5 = s4 * s
    s6 = s3 * s3
    p = [
        1.0,
        s,
        (3.0 * s2 - 1.0) / 2.0,
        (5.0 * s3 - 3.0 * s) / 2.0,
        (35.0 * s4 - 30.0 * s2 + 3.0) / 8.0,
        (63.0 * s5 - 70.0 * s3 + 15.0 * s) / 8.0,
        (231.0 * s6 - 315.0 * s4 + 105.0 * s2 - 5.0) / 16.0,
    ]
    dp = [
        0.0,
        1.0,
        3.0 * s,
        (15.0 * s2 - 3.0) / 2.0,
        (140.0 * s3 - 60.0 * s) / 8.0,
        (315.0 * s4 - 210.0 * s2 + 15.0) / 8.0,
        (1386.0 * s5 - 1260.0 * s3 + 210.0 * s) / 16.0,
    ]
    return p, dp


# Power-series coefficients of P_2..P_6 and of their derivatives (rows n = 2..6, columns
# s^0..s^6), from numpy.polynomial's Legendre basis: an independent source for the array form.
_N = np.arange(2, 7)
_P_COEF = np.zeros((5, 7))
_DP_COEF = np.zeros((5, 7))
for _k, _n in enumerate(_N):
    _c = np.polynomial.legendre.leg2poly(np.eye(7)[_n])
    _P_COEF[_k, : _c.size] = _c
    _dc = np.polynomial.polynomial.polyder(_c)
    _DP_COEF[_k, : _dc.size] = _dc
_J_VEC = np.array([J[n] for n in _N])
_Z_HAT = np.array([0.0, 0.0, 1.0])
_POWERS = np.arange(7)


def zonal_acceleration(
    r_eci: np.ndarray, degree: int = 6, mu: float = MU_EARTH, r_ref: float = R_EARTH
) -> np.ndarray:
    """Acceleration [m/s^2, ECI] of point mass + J2..J_degree at r_eci [m] (NumPy arrays).

    All degrees at once: P_n(s) and P_n'(s) as matrix-vector products of the power series with
    [1, s, ..., s^6], then a = mu/r^2 [(-1 + sum c_n ((n+1) P_n + s P_n')) r_hat
    - (sum c_n P_n') z_hat] with c_n = J_n (R/r)^n.
    """
    r_eci = np.asarray(r_eci, dtype=float)
    r = np.linalg.norm(r_eci)
    r_hat = r_eci / r
    s = r_hat[2]
    m = max(0, degree - 1)  # number of zonal terms n = 2..degree
    s_pow = s**_POWERS
    p = _P_COEF[:m] @ s_pow
    dp = _DP_COEF[:m] @ s_pow
    c = _J_VEC[:m] * (r_ref / r) ** _N[:m]
    radial = -1.0 + np.dot(c, (_N[:m] + 1) * p + s * dp)
    polar = -np.dot(c, dp)
    return mu / (r * r) * (radial * r_hat + polar * _Z_HAT)


def zonal_acceleration_scalar(
    r_eci: np.ndarray, degree: int = 6, mu: float = MU_EARTH, r_ref: float = R_EARTH
) -> np.ndarray:
    """Same field as zonal_acceleration, in scalar Python floats (faster for one 3-vector)."""
    x, y, z = float(r_eci[0]), float(r_eci[1]), float(r_eci[2])
    r = math.sqrt(x * x + y * y + z * z)
    s = z / r
    p, dp = _legendre(s)
    radial = -1.0
    polar = 0.0
    rr = r_ref / r
    rr_n = rr
    for n in range(2, degree + 1):
        rr_n *= rr
        c = J[n] * rr_n
        radial += c * ((n + 1) * p[n] + s * dp[n])
        polar -= c * dp[n]
    k = mu / (r * r)
    return np.array([k * radial * x / r, k * radial * y / r, k * (radial * s + polar)])


def zonal_potential(
    r_eci: np.ndarray, degree: int = 6, mu: float = MU_EARTH, r_ref: float = R_EARTH
) -> float:
    """U [m^2/s^2] with a = +grad U: U = mu/r [1 - sum J_n (R/r)^n P_n(z/r)]."""
    r = float(np.linalg.norm(r_eci))
    p, _ = _legendre(float(r_eci[2]) / r)
    total = sum(J[n] * (r_ref / r) ** n * p[n] for n in range(2, degree + 1))
    return mu / r * (1.0 - total)


def rtn_to_eci(r_eci: np.ndarray, v_eci: np.ndarray, a_rtn: np.ndarray) -> np.ndarray:
    """Rotate an RTN vector to ECI: R = r_hat, N = h_hat, T = N x R."""
    r_hat = r_eci / np.linalg.norm(r_eci)
    h = np.cross(r_eci, v_eci)
    n_hat = h / np.linalg.norm(h)
    t_hat = np.cross(n_hat, r_hat)
    return a_rtn[0] * r_hat + a_rtn[1] * t_hat + a_rtn[2] * n_hat


def make_rhs(degree: int = 6, accel_rtn_mps2: np.ndarray | None = None, scalar: bool = False):
    """f(t, y) for scipy.integrate.solve_ivp with y = [r (m), v (m/s)].

    scalar=False uses the NumPy-array field (zonal_acceleration), scalar=True the scalar-Python
    one (zonal_acceleration_scalar); they agree to rounding.
    """
    field = zonal_acceleration_scalar if scalar else zonal_acceleration
    thrust = None if accel_rtn_mps2 is None else np.asarray(accel_rtn_mps2, dtype=float)
    if thrust is not None and not np.any(thrust):
        thrust = None

    def rhs(_t: float, y: np.ndarray) -> np.ndarray:
        r = y[:3]
        a = field(r, degree)
        if thrust is not None:
            a = a + rtn_to_eci(r, y[3:], thrust)
        return np.concatenate((y[3:], a))

    return rhs


def scipy_step_counts(sol) -> tuple[int, int]:
    """(accepted, rejected) steps of a solve_ivp(method="DOP853") result without t_eval.

    SciPy's DOP853 evaluates f twice before the first step (f(t0) and the initial-step probe)
    and 12 times per attempted step (11 stages and f at the new point), accepted or not.
    """
    accepted = len(sol.t) - 1
    attempts, rest = divmod(sol.nfev - 2, 12)
    if rest != 0:
        raise ValueError(f"unexpected nfev {sol.nfev} for DOP853")
    return accepted, attempts - accepted
