"""The cheapest linearised transfer and the pointing-error lower bound on a mission's dv.

The 10 % dv target of the closed loop (docs/closed-loop.md, "The 10 % target and the pointing
bound") is judged against the plan. This module computes, independently of the planner, what
any transfer needs in the linearised first-order J2 model, and what any *causal* controller
needs when every thrust arc's direction carries an independent N(0, alpha) error per axis:

- The transfer. An impulse ``v_k`` (RTN, m/s) at ``t_k`` changes the mean elements
  ``x = [a/a0, ex, ey, i, raan, u]`` at the window end ``T`` by ``B_k v_k``, with
  ``B_k = Phi(T, t_k) G(x_k)``: ``G`` the Gauss variational equations of the quasi-nonsingular
  elements (``flight._core.gve_control_matrix``, per unit dv) and ``Phi`` the state transition
  of Kozai's first-order secular J2 drift (``flight._core.j2_secular_propagate``, by central
  differences), both about the free coast of the initial orbit. The required change ``dx`` is
  the target slot minus the free coast at ``T``.
- The cheapest transfer ``P*(dx) = min sum |v_k| s.t. sum B_k v_k = dx, |v_k| <= c_k`` over
  time bins of ``bin_s`` seconds, ``c_k`` the most the thruster gives in a bin (``c_k``
  infinite: impulsive).
- The pointing bound. With the arc's direction rotated by ``R_k`` (two independent rotations
  about axes perpendicular to the command, N(0, alpha) each), ``E[R_k v | past] = rho v``,
  ``rho = exp(-alpha^2)``. Reaching ``dx`` in the mean then needs ``sum B_k E[v_k] = dx / rho``
  (the expectation taken after the projection, which is linear), so by convexity of the cost
  ``E sum |v_k| >= P*(dx / rho)`` for any causal controller (the thrust bound holds for the
  commands and so for their mean, ``|E v_k| <= E |v_k| <= c_k``). For impulsive transfers
  that is ``P*(dx) / rho``; with the thrust bound it is at least that. The argument takes the
  columns ``B_k`` as fixed (first order: along a noisy path they move with its phase error),
  and the other revolution branches each have their own ``P*``; the bound is the least.
- What ``flyable_transfer`` reports is the cost of a transfer that exists: an upper bound on
  ``P*`` of its branch, so on the pointing bound too. ``cheapest_transfer`` brackets ``P*`` of
  one fixed linearisation.

Numerics: the primal restricted to a finite set of directions per bin (an LP, scipy's HiGHS)
is an upper bound on ``P*``; its equality multipliers ``lam`` give, through the exact dual
function ``lam . dx - sum c_k max(0, |B_k^T lam| - 1)``, a lower bound. Column generation adds
the directions the multipliers ask for until the two meet (``cheapest_transfer``). About the
free coast the columns put late arcs at the wrong argument of latitude once early arcs have
moved the phase by radians, so ``flyable_transfer`` re-linearises about the path it flies.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog

from flight import _core
from flight.elements import wrap_pi
from flight.errors import InputError

#: Central-difference step of Phi in every element [a/a0, ex, ey, i, raan, u] (dimensionless or
#: rad). The secular drift is smooth (polynomial in 1/a, e, cos i), so 1e-7 keeps the truncation
#: error of the second differences below 1e-12 of the entries and the rounding near 1e-9.
_PHI_STEP = 1e-7


@dataclass(frozen=True)
class TransferProblem:
    """The linearised transfer: per bin ``k`` the columns ``B[k]`` (6x3, per m/s), the bin's
    centre ``t_s[k]`` [s], its capacity ``cap_mps[k]`` [m/s] (inf: impulsive), and ``dx`` (6,)
    the required change of ``[a/a0, ex, ey, i, raan, u]`` at the window end."""

    B: np.ndarray
    t_s: np.ndarray
    cap_mps: np.ndarray
    dx: np.ndarray
    a0_m: float


@dataclass(frozen=True)
class TransferCost:
    """``P*`` bracketed: ``lower_mps <= P* <= upper_mps``; ``dv_rtn_mps`` the primal's impulse
    per bin (K x 3) and ``lam`` the dual multipliers of the lower bound; ``converged`` whether
    the bracket closed."""

    lower_mps: float
    upper_mps: float
    dv_rtn_mps: np.ndarray
    lam: np.ndarray
    converged: bool  #: the bracket closed to ``rtol`` within ``max_rounds``


def _wrap(x: np.ndarray) -> np.ndarray:
    """Angles wrapped into (-pi, pi] by the flight core's ``wrap_pi``, element by element."""
    return np.array([wrap_pi(float(v)) for v in x])


def _elements(m: _core.MeanElements, a0: float) -> np.ndarray:
    return np.array([m.a / a0, m.ex, m.ey, m.i, m.raan, m.u])


def _mean(x: np.ndarray, a0: float) -> _core.MeanElements:
    return _core.MeanElements(x[0] * a0, x[1], x[2], x[3], x[4], x[5])


def _propagate(x: np.ndarray, dt_s: float, a0: float) -> np.ndarray:
    return _elements(_core.j2_secular_propagate(_mean(x, a0), dt_s), a0)


def _stm(x: np.ndarray, dt_s: float, a0: float) -> np.ndarray:
    """d x(t + dt) / d x(t) of the first-order secular drift, by central differences."""
    phi = np.empty((6, 6))
    for j in range(6):
        h = np.zeros(6)
        h[j] = _PHI_STEP
        d = _propagate(x + h, dt_s, a0) - _propagate(x - h, dt_s, a0)
        d[4:] = _wrap(d[4:])
        phi[:, j] = d / (2.0 * _PHI_STEP)
    return phi


def _control(x: np.ndarray, a0: float) -> np.ndarray:
    """d x / d dv (6x3) of an impulse at ``x``: the GVE per unit dv, with the a row in a0."""
    g = np.asarray(_core.gve_control_matrix(_core.QnsElements.from_array(
        _mean(x, a0).to_array())))
    return np.diag([1.0 / a0, 1, 1, 1, 1, 1]) @ g


def _jump(x: np.ndarray, dv_rtn: np.ndarray, a0: float) -> np.ndarray:
    """The first-order element jump of an impulse."""
    return x + _control(x, a0) @ dv_rtn


def fly(initial: _core.MeanElements, t_s: np.ndarray, dv_rtn_mps: np.ndarray,
        window_s: float) -> _core.MeanElements:
    """The mean elements at ``window_s`` after the impulses ``dv_rtn_mps[k]`` at ``t_s[k]``
    (ascending), each a first-order GVE jump, with the secular drift between them: the
    nonlinear check of a linearised solution."""
    a0 = initial.a
    x, t = _elements(initial, a0), 0.0
    for tk, v in zip(t_s, dv_rtn_mps, strict=True):
        if np.any(v):
            x = _jump(_propagate(x, float(tk) - t, a0), v, a0)
            t = float(tk)
    return _mean(_propagate(x, window_s - t, a0), a0)


def build_problem(initial: _core.MeanElements, target: _core.MeanElements, window_s: float,
                  bin_s: float, accel_max_mps2: float | None,
                  reference_dv_rtn_mps: np.ndarray | None = None,
                  revolutions: int = 0) -> TransferProblem:
    """The linearised transfer from ``initial`` to the slot ``target`` (mean elements at the
    epoch) over ``window_s``, with impulse bins of ``bin_s``; ``accel_max_mps2`` the thruster's
    largest acceleration (``None``: impulsive, no capacity).

    The columns are taken along the path that flies ``reference_dv_rtn_mps`` (K x 3, one
    impulse per bin; ``None``: the free coast), and ``dx`` is the total change the impulses
    must make to first order about it: ``target - x_ref(T) + sum_k B_k v_ref_k``, with
    ``revolutions`` whole turns added to the argument-of-latitude gap (the planner's ``k``:
    the transfer may arrive a turn ahead or behind)."""
    if not (np.isfinite(window_s) and window_s > 0.0):
        raise InputError(f"window_s must be a finite number > 0 (got {window_s})")
    if not (np.isfinite(bin_s) and 0.0 < bin_s <= window_s):
        raise InputError(f"bin_s must be in (0, window_s = {window_s}] s (got {bin_s})")
    if accel_max_mps2 is not None and not (np.isfinite(accel_max_mps2) and accel_max_mps2 > 0):
        raise InputError(f"accel_max_mps2 must be a finite number > 0 (got {accel_max_mps2})")
    a0 = initial.a
    n = int(np.floor(window_s / bin_s))
    t = (np.arange(n) + 0.5) * bin_s
    ref = np.zeros((n, 3)) if reference_dv_rtn_mps is None else np.asarray(
        reference_dv_rtn_mps, float)
    if ref.shape != (n, 3) or not np.all(np.isfinite(ref)):
        raise InputError(f"reference_dv_rtn_mps must be a finite {n} x 3 array (one impulse "
                         f"per bin; got shape {ref.shape})")
    cols = np.empty((n, 6, 3))
    x, t_prev = _elements(initial, a0), 0.0
    for k, tk in enumerate(t):
        x = _propagate(x, float(tk) - t_prev, a0)
        t_prev = float(tk)
        cols[k] = _stm(x, window_s - float(tk), a0) @ _control(x, a0)
        if np.any(ref[k]):
            x = _jump(x, ref[k], a0)
    x_end = _propagate(x, window_s - t_prev, a0)
    dx = _elements(_core.j2_secular_propagate(target, window_s), a0) - x_end
    dx[4:] = _wrap(dx[4:])
    dx[5] += 2.0 * np.pi * revolutions
    dx += np.einsum("kij,kj->i", cols, ref)
    cap = np.full(n, np.inf) if accel_max_mps2 is None else np.full(n, accel_max_mps2 * bin_s)
    return TransferProblem(B=cols, t_s=t, cap_mps=cap, dx=dx, a0_m=a0)


_AXES = np.vstack([np.eye(3), -np.eye(3)])


def dual_value(p: TransferProblem, lam: np.ndarray, dx: np.ndarray) -> float:
    """The exact dual function ``s lam . dx - sum c_k max(0, s |B_k^T lam| - 1)`` at its best
    scale ``s >= 0`` (impulsive: ``s = 1 / max_k |B_k^T lam|``): a lower bound on ``P*(dx)``
    for any ``lam`` (weak duality). In ``s`` it is concave and piecewise linear with kinks at
    ``1 / g_k``; its slope ``lam . dx - sum_{s g_k > 1} c_k g_k`` first turns <= 0 at the
    maximum, found by walking the kinks in order."""
    g = np.linalg.norm(np.einsum("kij,i->kj", p.B, lam), axis=1)
    lin = float(lam @ dx)
    if not (lin > 0.0 and g.max() > 0.0):
        return 0.0  # s = 0: the trivial bound
    if np.all(np.isinf(p.cap_mps)):
        return lin / float(g.max())
    order = np.argsort(-g)
    order = order[g[order] > 0.0]
    slope = lin - np.cumsum(p.cap_mps[order] * g[order])
    j = int(np.argmax(slope <= 0.0)) if np.any(slope <= 0.0) else order.size - 1
    s_best = 1.0 / float(g[order[j]])
    excess = s_best * g - 1.0
    return float(s_best * lin - np.sum(np.where(excess > 0.0, p.cap_mps * excess, 0.0)))


def _solve(p: TransferProblem, dx: np.ndarray, bins: np.ndarray, dirs: np.ndarray):
    from scipy.sparse import csr_matrix

    n = p.B.shape[0]
    cols = np.einsum("kij,kj->ik", p.B[bins], dirs)
    # Each element's row divided by its largest response, so that HiGHS sees entries of
    # order 1 (a/a0 and the angles differ by orders of magnitude per m/s).
    row = np.abs(cols).max(axis=1)
    kw = {}
    if not np.all(np.isinf(p.cap_mps)):
        kw = dict(A_ub=csr_matrix((np.ones(bins.size), (bins, np.arange(bins.size))),
                                  shape=(n, bins.size)), b_ub=p.cap_mps)
    res = linprog(np.ones(bins.size), A_eq=cols / row[:, None], b_eq=dx / row,
                  bounds=(0, None), method="highs", **kw)
    if res.status == 2:
        raise InputError("bin_s / accel_max_mps2: the thruster's capacity in the window "
                         f"cannot make the transfer ({res.message})")
    if res.status != 0:
        raise RuntimeError(f"transfer LP did not solve: {res.message}")
    return res, np.asarray(res.eqlin.marginals) / row


def cheapest_transfer(p: TransferProblem, dx_scale: float = 1.0, rtol: float = 1e-4,
                      max_rounds: int = 40) -> TransferCost:
    """``P*(dx_scale * dx)`` bracketed (module docstring) by column generation: the primal
    starts with the six RTN axes in every bin; each round adds, in every bin where the dual
    multipliers price an impulse below its cost, the direction ``B_k^T lam / |B_k^T lam|``
    (the dual's cutting plane), until the bracket is within ``rtol``."""
    if not (np.isfinite(dx_scale) and dx_scale > 0.0):
        raise InputError(f"dx_scale must be a finite number > 0 (got {dx_scale})")
    dx = p.dx * dx_scale
    n = p.B.shape[0]
    bins = np.repeat(np.arange(n), 6)
    dirs = np.tile(_AXES, (n, 1))
    lower = -np.inf
    for _ in range(max_rounds):
        res, lam = _solve(p, dx, bins, dirs)
        lower = max(lower, dual_value(p, lam, dx))
        if res.fun - lower <= rtol * res.fun:
            break
        g = np.einsum("kij,i->kj", p.B, lam)
        gn = np.linalg.norm(g, axis=1)
        new = np.flatnonzero(gn > 1.0 + 1e-9)
        if new.size == 0:
            break
        bins = np.concatenate([bins, new])
        dirs = np.vstack([dirs, g[new] / gn[new, None]])
    dv = np.zeros((n, 3))
    np.add.at(dv, bins, res.x[:, None] * dirs)
    return TransferCost(lower_mps=lower, upper_mps=float(res.fun), dv_rtn_mps=dv, lam=lam,
                        converged=bool(res.fun - lower <= rtol * res.fun))


def pointing_factor(alpha_rad: float) -> float:
    """``1 / E[cos a1 cos a2] = exp(alpha^2)`` for two independent N(0, alpha) rotations."""
    if not (np.isfinite(alpha_rad) and alpha_rad >= 0.0):
        raise InputError(f"alpha must be a finite angle >= 0 (got {alpha_rad} rad)")
    return float(np.exp(alpha_rad ** 2))


@dataclass(frozen=True)
class FlownTransfer:
    """A transfer re-linearised about its own path until flown (``fly``) it reaches the slot:
    ``cost_mps`` its LP objective (>= ``sum |dv|`` of the impulses), ``dv_rtn_mps`` (K x 3)
    the impulses commanded (the mean achieved ones are ``dv_rtn_mps / factor``), ``costs_mps``
    every round's cost and
    ``final_error`` the flown end state minus the slot's ``[a (m), ex, ey, i, raan, u]``."""

    cost_mps: float
    dv_rtn_mps: np.ndarray
    t_s: np.ndarray
    costs_mps: tuple[float, ...]
    final_error: np.ndarray


def slot_error(initial: _core.MeanElements, target: _core.MeanElements, window_s: float,
               t_s: np.ndarray, dv_rtn_mps: np.ndarray) -> np.ndarray:
    """``fly`` 's end state minus the slot's, ``[a (m), ex, ey, i, raan, u]`` (angles wrapped)."""
    m = np.array(fly(initial, t_s, dv_rtn_mps, window_s).to_array())
    e = m - np.array(_core.j2_secular_propagate(target, window_s).to_array())
    e[4:] = _wrap(e[4:])
    return e


def flyable_transfer(initial: _core.MeanElements, target: _core.MeanElements, window_s: float,
                     bin_s: float, accel_max_mps2: float | None, revolutions: int = 0,
                     factor: float = 1.0, rounds: int = 8) -> FlownTransfer:
    """The cheapest transfer, sequentially re-linearised about the mean path it flies (the
    columns of the free coast put the late arcs at the wrong argument of latitude once the early
    ones have changed the phase by radians). ``factor``: the pointing factor (the commands are
    ``factor`` times the mean achieved impulses, module docstring). Returns the round whose
    flown end state is closest to the slot in position (``a`` for ``a``, ``a0`` times the
    e-vector and the angles); the LP's degeneracy makes the rounds wander by a few tenths of a
    per cent. The cost is that of a transfer that exists (an upper bound on ``P*``), not a
    certified lower bound: the columns are re-linearised about a path that a local iteration
    chose."""
    if not (isinstance(rounds, int) and 1 <= rounds <= 50):
        raise InputError(f"rounds must be an integer in [1, 50] (got {rounds})")
    ref = None
    best = None
    costs = []
    for r in range(rounds):
        p = build_problem(initial, target, window_s, bin_s, accel_max_mps2, ref,
                          revolutions if r == 0 else 0)
        c = cheapest_transfer(p, factor)
        if not c.converged:
            raise RuntimeError(f"transfer LP bracket did not close in round {r}: "
                               f"[{c.lower_mps:.4f}, {c.upper_mps:.4f}] m/s")
        ref = c.dv_rtn_mps / factor
        err = slot_error(initial, target, window_s, p.t_s, ref)
        miss = float(np.hypot(err[0], initial.a * np.linalg.norm(err[1:])))
        costs.append(c.upper_mps)
        if best is None or miss < best[0]:
            best = (miss, c.upper_mps, c.dv_rtn_mps, p.t_s, err)
    _, cost, dv, t, err = best
    return FlownTransfer(cost_mps=cost, dv_rtn_mps=dv, t_s=t, costs_mps=tuple(costs),
                         final_error=err)
