"""The cheapest first-order transfer and the pointing bound (ground/transfer_bound.py)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from flight import _core
from flight.constants import MU_EARTH
from flight.errors import InputError
from ground import transfer_bound as tb
from ground.scenario import load_scenario

# Thruster of the shipped scenario at 97 % of its 12 kg (docs/scenario.md): 50 mN.
_ACCEL = 50e-3 / (12.0 * 0.97)


def _circular(a: float, i: float, raan: float = 0.5, u: float = 0.0) -> _core.MeanElements:
    return _core.MeanElements(a, 0.0, 0.0, i, raan, u)


def _plane_change_pair(di: float):
    """A 2-orbit window from the ascending node, and the same orbit tilted by ``di``."""
    a, i = 7.128e6, np.deg2rad(98.4)
    window = 2.0 * 2 * np.pi * np.sqrt(a**3 / MU_EARTH)
    return _circular(a, i), _circular(a, i + di), window, a, i


def test_node_plane_change_costs_v_di():
    # Analytic reference: a plane change of di at the node costs v di (Vallado, 4th ed.,
    # eq. 6-23 for a circular orbit, impulsive). The window starts at the ascending node, so
    # the first bin holds the cheapest impulse; the J2 coupling of di into the RAAN and u
    # drift over 2 orbits adds about 1e-4 (measured 0.74787 against 0.74780 m/s).
    di = 1e-4
    x0, target, window, a, _ = _plane_change_pair(di)
    p = tb.build_problem(x0, target, window, 30.0, None)
    c = tb.cheapest_transfer(p)
    v_di = np.sqrt(MU_EARTH / a) * di
    assert c.lower_mps <= c.upper_mps
    assert c.upper_mps == pytest.approx(v_di, rel=3e-4)
    assert c.lower_mps >= v_di * (1 - 3e-4)
    n = c.dv_rtn_mps[:, 2]
    # Most of it is normal and at a node (cos u ~ +-1 at the bins of t = 0 and half a period).
    assert np.abs(n).sum() / np.linalg.norm(c.dv_rtn_mps, axis=1).sum() > 0.95


def test_bracket_closes_and_scales():
    sc = load_scenario()
    p = tb.build_problem(sc.initial.elements, sc.target.elements, sc.window_s, 2400.0, None)
    c1 = tb.cheapest_transfer(p)
    assert c1.lower_mps <= c1.upper_mps <= c1.lower_mps * (1 + 1e-4) + 1e-9
    # The impulsive problem is positively homogeneous: P*(f dx) = f P*(dx).
    c2 = tb.cheapest_transfer(p, 1.13)
    assert c2.upper_mps == pytest.approx(1.13 * c1.upper_mps, rel=2e-4)
    # The thrust bound can only add cost, and more so for the larger transfer.
    q = dataclasses.replace(p, cap_mps=np.full(p.t_s.size, _ACCEL * 2400.0))
    d1, d2 = tb.cheapest_transfer(q), tb.cheapest_transfer(q, 1.13)
    for d in (c1, c2, d1, d2):
        assert d.converged and d.lower_mps <= d.upper_mps <= d.lower_mps * (1 + 1e-4)
    assert d1.lower_mps >= c1.lower_mps * (1 - 1e-4)
    assert d2.lower_mps >= 1.13 * d1.lower_mps * (1 - 2e-4)
    # The primal's impulses meet the bins' capacity and reach dx.
    mag = np.linalg.norm(d1.dv_rtn_mps, axis=1)
    assert np.all(mag <= q.cap_mps * (1 + 1e-6))
    reached = np.einsum("kij,kj->i", q.B, d1.dv_rtn_mps)
    np.testing.assert_allclose(reached, q.dx, rtol=1e-6, atol=1e-10)


def test_columns_match_the_flown_jump():
    # One small impulse flown through the nonlinear secular model and GVE jump (fly) changes
    # the end state by B_k v to first order.
    sc = load_scenario()
    p = tb.build_problem(sc.initial.elements, sc.target.elements, sc.window_s, 3600.0, None)
    x_free = np.array(tb.fly(sc.initial.elements, p.t_s, np.zeros((p.t_s.size, 3)),
                             sc.window_s).to_array())
    for k, v in ((0, (0.0, 0.0, 0.1)), (3, (0.0, 0.1, 0.0)), (500, (0.05, 0.0, 0.05))):
        dv = np.zeros((p.t_s.size, 3))
        dv[k] = v
        d = np.array(tb.fly(sc.initial.elements, p.t_s, dv, sc.window_s).to_array()) - x_free
        d[0] /= p.a0_m
        np.testing.assert_allclose(d, p.B[k] @ np.array(v), rtol=2e-3,
                                   atol=1e-3 * np.abs(p.B[k] @ np.array(v)).max())


def _assert_reaches_the_slot(f: tb.FlownTransfer, a0: float) -> None:
    # Flown in the same model: within 50 m of a and 2 km of the slot in e, i, RAAN and u
    # (measured at 1200 s bins after 4 rounds: -11 m and 1.1 km; the LP's degeneracy leaves
    # the rounds wandering at that level, 300 s bins converge to 0.3 mm and 6e-8 rad).
    e = f.final_error
    assert abs(e[0]) < 50.0
    assert a0 * np.abs(e[1:]).max() < 2e3


def test_flyable_transfer_reaches_the_slot_below_the_plan():
    # The finding of docs/planner.md ("The cheapest first-order transfer"): on the plan's
    # revolution branch oblique arcs reach the slot for ~26 m/s against the plan's 34.9.
    sc = load_scenario()
    f = tb.flyable_transfer(sc.initial.elements, sc.target.elements, sc.window_s, 1200.0,
                            _ACCEL, revolutions=1, rounds=4)
    _assert_reaches_the_slot(f, sc.initial.elements.a)
    assert 24.0 < f.cost_mps < 28.0
    # Flown with the pointing factor, the commands are that factor times the mean achieved
    # impulses, and the cost grows at least in proportion.
    g = tb.flyable_transfer(sc.initial.elements, sc.target.elements, sc.window_s, 1200.0,
                            _ACCEL, revolutions=1, factor=tb.pointing_factor(np.deg2rad(20)),
                            rounds=4)
    _assert_reaches_the_slot(g, sc.initial.elements.a)  # the mean achieved impulses fly there
    assert g.cost_mps >= f.cost_mps * np.exp(np.deg2rad(20) ** 2) * 0.99


@pytest.mark.parametrize("kwargs, field", [
    (dict(window_s=float("nan")), "window_s"),
    (dict(window_s=-1.0), "window_s"),
    (dict(bin_s=0.0), "bin_s"),
    (dict(bin_s=1e9), "bin_s"),
    (dict(accel_max_mps2=-1.0), "accel_max_mps2"),
    (dict(reference_dv_rtn_mps=np.zeros((3, 3))), "reference_dv_rtn_mps"),
])
def test_bad_problem_input(kwargs, field):
    sc = load_scenario()
    args = dict(initial=sc.initial.elements, target=sc.target.elements, window_s=86400.0,
                bin_s=3600.0, accel_max_mps2=None)
    args.update(kwargs)
    with pytest.raises(InputError, match=field):
        tb.build_problem(**args)


def test_bad_scale_alpha_and_rounds():
    sc = load_scenario()
    p = tb.build_problem(sc.initial.elements, sc.target.elements, 86400.0, 3600.0, None)
    with pytest.raises(InputError, match="dx_scale"):
        tb.cheapest_transfer(p, float("nan"))
    with pytest.raises(InputError, match="alpha"):
        tb.pointing_factor(-0.1)
    with pytest.raises(InputError, match="rounds"):
        tb.flyable_transfer(sc.initial.elements, sc.target.elements, 86400.0, 3600.0, None,
                            rounds=0)
    assert tb.pointing_factor(np.deg2rad(20)) == pytest.approx(1.1296, abs=1e-4)
