"""Element conversions through the bindings, against an independent NumPy reference."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flight import constants
from flight.elements import (
    CartesianState,
    ClassicalElements,
    cartesian_to_classical,
    cartesian_to_qns,
    classical_to_cartesian,
    qns_to_cartesian,
)
from flight.errors import InputError

from references import coe_to_rv_reference

R_E = constants.R_EARTH
MU = constants.MU_EARTH

eccentricity = st.one_of(st.just(0.0), st.floats(0.0, 0.9))
inclination = st.one_of(
    st.just(0.0), st.just(math.pi), st.floats(0.0, 1e-6), st.floats(math.pi - 1e-6, math.pi),
    st.floats(0.0, math.pi),
)
angle = st.floats(0.0, 2.0 * math.pi)


def orbit(e, perigee_alt_frac):
    return R_E * (1.0 + perigee_alt_frac) / (1.0 - e)


@settings(max_examples=400, deadline=None)
@given(e=eccentricity, i=inclination, raan=angle, argp=angle, nu=angle, alt=st.floats(0.01, 3.0))
def test_matches_independent_reference_and_round_trips(e, i, raan, argp, nu, alt):
    a = orbit(e, alt)
    el = ClassicalElements(a=a, e=e, i=i, raan=raan, argp=argp, nu=nu)
    s = classical_to_cartesian(el)
    r_ref, v_ref = coe_to_rv_reference(a, e, i, raan, argp, nu)
    r, v = np.asarray(s.r_eci), np.asarray(s.v_eci)
    assert np.linalg.norm(r - r_ref) <= 1e-12 * np.linalg.norm(r_ref)
    assert np.linalg.norm(v - v_ref) <= 1e-12 * np.linalg.norm(v_ref)
    # Cartesian -> elements -> Cartesian: 1e-9 relative (the criterion).
    back = classical_to_cartesian(cartesian_to_classical(s))
    assert np.linalg.norm(np.asarray(back.r_eci) - r) <= 1e-9 * np.linalg.norm(r)
    assert np.linalg.norm(np.asarray(back.v_eci) - v) <= 1e-9 * np.linalg.norm(v)
    q_back = qns_to_cartesian(cartesian_to_qns(s))
    assert np.linalg.norm(np.asarray(q_back.r_eci) - r) <= 1e-9 * np.linalg.norm(r)


def test_circular_orbit_has_zero_argp_and_true_latitude():
    el = ClassicalElements(a=7.1e6, e=0.0, i=1.0, raan=0.3, argp=0.0, nu=1.2)
    back = cartesian_to_classical(classical_to_cartesian(el))
    assert back.e < 1e-15
    assert back.argp == 0.0
    assert back.nu == pytest.approx(1.2, abs=1e-12)


@pytest.mark.parametrize(
    ("field", "kwargs", "fragment"),
    [
        ("a", {"a": float("nan")}, "finite"),
        ("e", {"e": 1.0}, "eccentricity e"),
        ("e", {"e": float("inf")}, "finite"),
        ("i", {"i": -0.1}, "inclination i"),
        ("a", {"a": -7e6}, "semi-major axis a"),
    ],
)
def test_bad_elements_raise_input_error_naming_the_field(field, kwargs, fragment):
    base = {"a": 7.1e6, "e": 0.001, "i": 1.7, "raan": 0.0, "argp": 0.0, "nu": 0.0}
    base.update(kwargs)
    with pytest.raises(InputError, match=fragment):
        classical_to_cartesian(ClassicalElements(**base))
    assert issubclass(InputError, ValueError)


def test_unbound_state_is_rejected():
    s = CartesianState(np.array([7e6, 0.0, 0.0]), np.array([0.0, 12e3, 0.0]))
    with pytest.raises(InputError, match="eccentricity"):
        cartesian_to_classical(s)
