"""The truth force model: drag decay, finite burns, execution errors, reproducibility."""

import math
import tomllib

import numpy as np
import pytest
from scipy import stats

from flight import _core, constants
from flight.ekf import ekf_thrust_rtn
from flight.elements import CartesianState, ClassicalElements, classical_to_cartesian
from ground.scenario import DEFAULT_SCENARIO, ScenarioError, scenario_from_dict
from ground.thrust_errors import draw_arc, perpendicular_axes
from ground.truth import TruthModel


def default_doc():
    return tomllib.loads(DEFAULT_SCENARIO.read_text())


def test_circular_decay_in_an_exponential_atmosphere_matches_the_analytic_rate():
    """da/dt = -rho (Cd A / m) sqrt(mu a) (Vallado §8.6.4, King-Hele) for a circular orbit.

    Polar orbit: the co-rotating atmosphere's velocity is then perpendicular to the orbit and
    changes |v_rel| by only (omega r / v)^2 / 2 ~ 0.2 % on average.
    """
    a0 = constants.R_EARTH + 400e3
    el = ClassicalElements(a=a0, e=0.0, i=math.pi / 2, raan=0.0, argp=0.0, nu=0.0)
    s0 = classical_to_cartesian(el)
    force = _core.ForceModel(_core.GravityModel.point)
    force.drag = _core.DragModel.exponential
    force.mass_kg, force.area_m2, force.cd = 12.0, 0.06, 2.2
    period = 2 * math.pi * math.sqrt(constants.MU_EARTH / a0**3)
    t = np.linspace(0.0, 10 * period, 401)
    states = np.asarray(_core.propagate_many(np.asarray(s0.r_eci), np.asarray(s0.v_eci), t,
                                             force, _core.PropagatorOptions()))
    a = np.array([_core.cartesian_to_classical(_core.CartesianState(s[:3], s[3:])).a
                  for s in states])
    fitted = np.polyfit(t, a, 1)[0]
    rho = _core.exponential_density(a.mean() - constants.R_EARTH)
    analytic = -rho * (2.2 * 0.06 / 12.0) * math.sqrt(constants.MU_EARTH * a.mean())
    assert fitted == pytest.approx(analytic, rel=0.01)
    assert fitted < -1e-4  # m/s: the decay is real (about 60 m/day here)


def test_finite_burn_dv_equals_the_rocket_equation():
    # No gravity and an inertially held thrust direction: v1 - v0 is the burn's dV exactly.
    force = _core.ForceModel(_core.GravityModel.point, mu=0.0)
    force.mass_kg = 12.0
    arc = _core.ThrustArc()
    arc.active, arc.inertial = True, True
    arc.dir_rtn = np.array([0.6, 0.0, 0.8])
    arc.thrust_n, arc.isp_s, arc.t_start_s, arc.mass_start_kg = 0.05, 220.0, 0.0, 12.0
    force.arc = arc
    s0 = CartesianState(np.array([7.0e6, 0.0, 0.0]), np.array([0.0, 7.5e3, 0.0]))
    _, v1, _ = _core.propagate(np.asarray(s0.r_eci), np.asarray(s0.v_eci), 3600.0, force,
                                _core.PropagatorOptions(rtol=1e-13))
    m1 = force.mass_at(3600.0)
    assert m1 == pytest.approx(12.0 - 0.05 / (220.0 * constants.G0) * 3600.0, rel=1e-15)
    dv = np.linalg.norm(np.asarray(v1) - np.asarray(s0.v_eci))
    assert dv == pytest.approx(220.0 * constants.G0 * math.log(12.0 / m1), rel=1e-9)


def test_truth_model_burn_tracks_mass_and_switches_forces_at_the_arc_ends():
    tm = TruthModel(scenario_from_dict(default_doc()), np.random.default_rng(3))
    rec = tm.burn(600.0, np.array([0.0, 1.0, 0.0]))
    assert tm.t_s == 600.0  # the arc end is an exact stop
    assert rec.mass_end_kg == pytest.approx(12.0 - 0.05 / (220 * constants.G0) * 600.0)
    assert tm.mass_kg == rec.mass_end_kg
    # After the arc the force model is coasting again (no thrust in the acceleration).
    s = tm.state()
    coast = tm.propagator.force.acceleration(s.r_eci, s.v_eci, tm.t_s)
    assert tm.propagator.force.arc.active is False
    assert np.isfinite(coast).all()


def test_pointing_error_components_follow_n_0_alpha():
    alpha = math.radians(5.0)
    rng = np.random.default_rng(2027)
    d = np.array([0.0, 1.0, 0.0])
    p1, p2 = perpendicular_axes(d)
    e1, e2 = [], []
    for _ in range(4000):
        ex = draw_arc(d, alpha, 0.0, 0.0, rng)
        # Exact inverse of the two rotations (see thrust_errors.draw_arc).
        e1.append(math.asin(float(np.dot(ex.dir_rtn, p1))))
        e2.append(math.atan2(float(np.dot(ex.dir_rtn, p2)), float(np.dot(ex.dir_rtn, d))))
    for sample in (np.array(e1), np.array(e2)):
        assert stats.kstest(sample, "norm", args=(0.0, alpha)).pvalue > 0.01
        assert sample.std() == pytest.approx(alpha, rel=0.05)
    # A wrong sigma must be rejected by the same test (the check has power).
    assert stats.kstest(np.array(e1), "norm", args=(0.0, 1.3 * alpha)).pvalue < 1e-6


def test_misalignment_is_a_fixed_bias_and_magnitude_error_scales_thrust():
    rng = np.random.default_rng(5)
    d = np.array([0.0, 1.0, 0.0])
    p1, _ = perpendicular_axes(d)
    bias = math.radians(2.0)
    tilts = [math.asin(float(np.dot(draw_arc(d, 0.0, bias, 0.0, rng).dir_rtn, p1)))
             for _ in range(10)]
    assert np.allclose(tilts, bias, rtol=0, atol=1e-15)
    factors = [draw_arc(d, 0.0, 0.0, 0.02, rng).magnitude_factor for _ in range(4000)]
    assert np.std(factors) == pytest.approx(0.02, rel=0.05)


@pytest.mark.parametrize("d", [(0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (0.0, 0.0, -1.0),
                               (0.0, -0.652, 1.612), (0.0, 0.848, -1.229), (0.0, 0.05, 1.0),
                               (0.1, 0.5, 0.8), (0.0, 1e-4, 1.0)])
def test_misalignment_is_the_ekfs_bias_for_every_direction(d):
    """The truth's fixed misalignment is what the EKF models as b = (-angle, 0) in its thruster
    frame (flight.ekf.ekf_thrust_rtn) for any command: tangential, normal, oblique arcs (the
    default plan's (0, -0.652, 1.612) and (0, 0.848, -1.229) m/s) and corrected normal arcs.
    Before session 12 the truth's axes switched at |d_N| = 0.9 and tilted those towards T where
    the EKF expected R (measured: 3 deg apart for a 3 deg misalignment)."""
    u = np.asarray(d) / np.linalg.norm(d)
    bias = math.radians(3.0)
    flown = draw_arc(u, 0.0, bias, 0.0, np.random.default_rng(0)).dir_rtn
    model = np.asarray(ekf_thrust_rtn(u, np.array([-bias, 0.0])))
    np.testing.assert_allclose(flown, model / np.linalg.norm(model), rtol=0, atol=1e-15)
    assert math.degrees(math.acos(min(1.0, float(np.dot(flown, u))))) == pytest.approx(3.0)


def fly(seed, doc):
    tm = TruthModel(scenario_from_dict(doc), np.random.default_rng(seed))
    tm.coast_to(3000.0)
    tm.burn(300.0, np.array([0.0, 1.0, 0.0]))
    tm.coast_to(9000.0)
    s = tm.state()
    return np.concatenate([s.r_eci, s.v_eci])


def test_same_seed_is_bit_identical_and_another_seed_differs():
    doc = default_doc()
    doc["errors"]["pointing_sigma_deg"] = 5.0
    a, b, c = fly(1, doc), fly(1, doc), fly(2, doc)
    assert np.array_equal(a, b)
    assert np.linalg.norm(a[:3] - c[:3]) > 1.0


def test_zero_thrust_with_a_burn_planned_is_an_error_naming_the_key():
    doc = default_doc()
    doc["thruster"]["thrust_mN"] = 0.0
    tm = TruthModel(scenario_from_dict(doc), np.random.default_rng(1))
    with pytest.raises(ScenarioError, match=r"thruster\.thrust_mN"):
        tm.burn(10.0, np.array([0.0, 1.0, 0.0]))


def test_bad_force_model_is_rejected_by_the_core():
    force = _core.ForceModel()
    force.mass_kg = -1.0
    with pytest.raises(ValueError, match="mass_kg must be > 0"):
        force.check()
    prop = _core.Propagator(force)
    with pytest.raises(ValueError, match="force model"):
        prop.reset(_core.CartesianState(np.array([7e6, 0, 0]), np.array([0, 7.5e3, 0])), 0.0)


def test_impulsive_burn_adds_the_commanded_dv_and_spends_rocket_equation_mass():
    doc = default_doc()
    doc["thruster"]["mode"] = "impulsive"
    tm = TruthModel(scenario_from_dict(doc), np.random.default_rng(4))
    before = tm.state()
    rec = tm.impulse(np.array([0.0, 1.5, 0.0]))
    after = tm.state()
    dv = np.asarray(after.v_eci) - np.asarray(before.v_eci)
    assert np.linalg.norm(dv) == pytest.approx(1.5, rel=1e-14)
    along = np.asarray(before.v_eci) / np.linalg.norm(before.v_eci)
    assert np.dot(dv, along) == pytest.approx(1.5, rel=1e-5)  # e = 0.001: T is almost v_hat
    assert np.array_equal(np.asarray(after.r_eci), np.asarray(before.r_eci))
    assert rec.mass_end_kg == pytest.approx(12.0 * math.exp(-1.5 / (220.0 * constants.G0)))
    assert tm.mass_kg == rec.mass_end_kg


def test_a_burn_stops_when_the_tank_runs_dry():
    doc = default_doc()
    doc["spacecraft"]["dry_mass_kg"] = 11.99  # 10 g: 0.05 N / (220 s g0) burns it in 431 s
    tm = TruthModel(scenario_from_dict(doc), np.random.default_rng(3))
    rec = tm.burn(600.0, np.array([0.0, 1.0, 0.0]))
    burn_s = 0.01 * 220.0 * constants.G0 / 0.05
    assert rec.duration_s == pytest.approx(burn_s, rel=1e-12)
    assert tm.t_s == pytest.approx(burn_s, rel=1e-12)
    assert rec.mass_end_kg == pytest.approx(11.99, rel=1e-12)
    assert tm.propellant_exhausted
    empty = tm.burn(100.0, np.array([0.0, 1.0, 0.0]))  # nothing left: a coast
    assert empty.mass_end_kg == empty.mass_start_kg == tm.mass_kg
    doc["thruster"]["mode"] = "impulsive"
    tm = TruthModel(scenario_from_dict(doc), np.random.default_rng(4))
    before = tm.state()
    tm.impulse(np.array([0.0, 5.0, 0.0]))  # more than the 1.8 m/s the 10 g can give
    dv = np.linalg.norm(np.asarray(tm.state().v_eci) - np.asarray(before.v_eci))
    assert dv == pytest.approx(220.0 * constants.G0 * math.log(12.0 / 11.99), rel=1e-12)
    assert tm.mass_kg == pytest.approx(11.99, rel=1e-12)


def test_dry_mass_at_or_above_the_wet_mass_is_an_error_naming_the_key():
    doc = default_doc()
    doc["spacecraft"]["dry_mass_kg"] = 12.0
    with pytest.raises(ScenarioError, match=r"spacecraft\.dry_mass_kg must be below"):
        scenario_from_dict(doc)
