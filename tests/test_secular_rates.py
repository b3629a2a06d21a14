"""Second-order secular rates (J2^2, J4, J6; secular_rates.hpp) against a fitted 30-day J2-J6
truth propagation of the default scenario's target slot and transfer orbit.

Measured when the test was written (x86-64), error of the model rate times 30 days:
  absolute  RAAN: Kozai +8.0e-4 rad, second order +2.8e-6 rad (target; transfer alike)
            u:    Kozai -1.7e-3 rad, second order -6.5e-6 rad
  transfer minus target (the differential rates):
            RAAN: Kozai +1.6e-5 rad, second order +6.9e-8 rad
            u:    Kozai -2.5e-5 rad, second order -9.9e-8 rad
"""

import numpy as np
import pytest

from flight import _core, planner
from ground.frames import osculating_state
from ground.scenario import load_scenario

DAY = 86400.0
TAU = 30.0 * DAY


def with_drift_a(m, a_drift, i):
    """First-order mean elements with inclination i whose drift-consistent a is a_drift."""
    x = _core.MeanElements(m.a, m.ex, m.ey, i, m.raan, m.u)
    for _ in range(6):
        d, _e = planner.drift_elements(x)
        x = _core.MeanElements(x.a + a_drift - d.a, x.ex, x.ey, x.i, x.raan, x.u)
    return x


def fitted(m):
    r, v = osculating_state(m)
    force = _core.ForceModel()
    force.gravity = _core.GravityModel.j2_j6
    t = np.arange(0.0, TAU + 1.0, 600.0)
    states = np.asarray(_core.propagate_many(np.asarray(r), np.asarray(v), t, force,
                                             _core.PropagatorOptions(rtol=1e-12, atol=1e-6)))
    hist = []
    for row in states:
        q = _core.osculating_to_mean(_core.cartesian_to_qns(_core.CartesianState(row[:3],
                                                                                 row[3:])))
        hist.append(planner.drift_elements(q)[0].to_array())
    h = np.array(hist)
    a, e, i = h[:, 0].mean(), float(np.hypot(h[:, 1], h[:, 2]).mean()), h[:, 3].mean()
    raan_dot = np.polyfit(t, np.unwrap(h[:, 4]), 1)[0]
    u_dot = np.polyfit(t, np.unwrap(h[:, 5]), 1)[0]
    return (raan_dot, u_dot), _core.j2_secular_rates(a, e, i), \
        _core.secular_rates_second_order(a, e, i)


@pytest.fixture(scope="module")
def fits():
    sc = load_scenario(None)
    # The paper's node sequence: its 726 km transfer is the one the figures below were measured
    # on (the default, cheaper hybrid plan coasts at 737 km, closer to the slot).
    cfg = planner.PlannerConfig(sc.spacecraft.mass_kg, sc.thruster.thrust_n, sc.thruster.isp_s,
                                plane_change="nodes")
    plan = planner.plan(sc.initial.elements, sc.target.elements, sc.window_s, cfg)
    target = sc.target.elements
    transfer = with_drift_a(target, plan.transfer.a_m, plan.transfer.i_rad)
    return fitted(target), fitted(transfer)


def test_absolute_rates_are_predicted_far_better_than_by_kozai(fits):
    for (raan_dot, u_dot), kozai, second in fits:
        k_err = np.array([kozai.raan_dot - raan_dot, kozai.u_dot - u_dot]) * TAU
        s_err = np.array([second.raan_dot - raan_dot, second.u_dot - u_dot]) * TAU
        print(f"30-day error: Kozai {k_err}, second order {s_err} rad")
        assert np.all(np.abs(k_err) > 5e-4)   # measured 8e-4 (RAAN), 1.7e-3 (u)
        assert np.all(np.abs(s_err) < 2e-5)   # measured 2.8e-6, 6.5e-6
        assert np.all(np.abs(s_err) < np.abs(k_err) / 50.0)


def test_differential_rates_between_transfer_and_target(fits):
    (tr_truth, tr_k, tr_s), (tg_truth, tg_k, tg_s) = fits[1], fits[0]
    truth = np.array(tr_truth) - np.array(tg_truth)
    kozai = np.array([tr_k.raan_dot - tg_k.raan_dot, tr_k.u_dot - tg_k.u_dot])
    second = np.array([tr_s.raan_dot - tg_s.raan_dot, tr_s.u_dot - tg_s.u_dot])
    k_err, s_err = (kozai - truth) * TAU, (second - truth) * TAU
    print(f"differential 30-day error: Kozai {k_err}, second order {s_err} rad")
    assert np.all(np.abs(k_err) > 1e-5)   # measured 1.6e-5 (RAAN), 2.5e-5 (u)
    assert np.all(np.abs(s_err) < 1e-6)   # measured 6.9e-8, 9.9e-8
    assert np.all(np.abs(s_err) < np.abs(k_err) / 20.0)


def test_first_order_terms_alone_are_the_kozai_rates():
    a, e, i = 7.128e6, 1e-3, np.radians(98.4)
    k = _core.j2_secular_rates(a, e, i)
    s = _core.secular_rates_second_order(a, e, i, j2_squared=False, j4=False, j6=False,
                                         a_is_drift=False)
    # j2_secular_rates multiplies the node and perigee rates by n_bar = n (1 + O(J2)), Brouwer
    # by n0: they agree to first order in J2 (relative 1.5 J2 (R/a)^2 ~ 1e-3).
    assert s.raan_dot == pytest.approx(k.raan_dot, rel=2e-3)
    assert s.argp_dot == pytest.approx(k.argp_dot, rel=2e-3)
    assert s.u_dot - s.mean_motion == pytest.approx(k.u_dot - k.mean_motion, rel=2e-3)
    assert s.mean_motion == pytest.approx(k.mean_motion, rel=1e-14)


def test_bad_elements_raise():
    with pytest.raises(ValueError):
        _core.secular_rates_second_order(-1.0, 0.0, 1.0)
    with pytest.raises(ValueError):
        _core.secular_rates_second_order(7e6, 1.5, 1.0)


OPTS = _core.PropagatorOptions(rtol=1e-12, atol=1e-6)


def _propagate(r, v, t0, t1, accel_rtn=(0.0, 0.0, 0.0)):
    if t1 == t0:
        return r, v
    force = _core.ForceModel(_core.GravityModel.j2_j6, np.asarray(accel_rtn))
    prop = _core.Propagator(force, OPTS)
    prop.reset(r, v, t0)
    prop.propagate_to(t1)
    s = prop.state()
    return np.asarray(s.r_eci), np.asarray(s.v_eci)


def test_differential_end_error_proxy_with_perfect_knowledge():
    """The default scenario's node-sequence plan (plane_change="nodes") flown open-loop with
    exact burns in the J2-J6 truth ends 341 m from the slot (test_planner_truth.py). Read from
    the true state every day, the Kozai proxy of feedback (predicted_end_error_m) says up to
    27 km; the differential one, which carries the estimate and the target with the same
    second-order rates, says 0.22-0.40 km (measured)."""
    sc = load_scenario(None)
    cfg = planner.PlannerConfig(sc.spacecraft.mass_kg, sc.thruster.thrust_n, sc.thruster.isp_s,
                                plane_change="nodes")
    plan = planner.plan(sc.initial.elements, sc.target.elements, sc.window_s, cfg)
    samples = [d * DAY for d in range(0, 30)]
    events = sorted([(a.t_start_s, a) for a in plan.arcs] + [(s, None) for s in samples],
                    key=lambda x: x[0])
    r, v = osculating_state(sc.initial.elements)
    t = 0.0
    old, new = [], []
    for te, arc in events:
        r, v = _propagate(r, v, t, te)
        t = te
        if arc is not None:
            dv = np.asarray(arc.dv_rtn_mps)
            r, v = _propagate(r, v, t, t + arc.duration_s, dv / arc.duration_s)
            t += arc.duration_s
            continue
        q = _core.osculating_to_mean(_core.cartesian_to_qns(_core.CartesianState(r, v)))
        est = planner.drift_elements(q)[0]
        pl = planner.propagate_plan(plan, t)
        target = _core.secular_propagate_second_order(plan.core.target_drift, t)
        t_rem = plan.window_s - t
        old.append(_core.predicted_end_error_m(est, pl, t_rem))
        new.append(_core.predicted_end_error_differential_m(est, pl, plan.core, t, target,
                                                            t_rem))
        # Compared at the plan's end whatever the window left after it (a trim reserve):
        # carrying the target a day further read ~14.6 orbits of phase as error (wrapped:
        # up to 20 000 km) and spent every re-plan on it.
        assert _core.predicted_end_error_differential_m(est, pl, plan.core, t, target,
                                                        t_rem + DAY) == new[-1]
    print(f"Kozai proxy max {max(old):.0f} m; differential proxy {min(new):.0f}..{max(new):.0f} m")
    assert max(old) > 5000.0        # measured 27 km
    assert max(new) < 600.0         # measured 0.40 km; the truth miss is 341 m
    assert min(new) > 100.0         # it does see the real 341 m
