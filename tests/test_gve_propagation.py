"""GVE against the truth propagator: finite differences of Cartesian propagation under a small
constant RTN thrust must give the rates of the quasi-nonsingular GVE."""

import math

import numpy as np
import pytest

from flight import _core, constants
from flight.elements import QnsElements, cartesian_to_qns, qns_to_cartesian
from flight.gve import gve_control_matrix, gve_derivative

A = constants.R_EARTH + 750e3


def propagate_qns(q0, dt_s, accel_rtn):
    force = _core.ForceModel()
    force.gravity = _core.GravityModel.point
    force.accel_rtn_mps2 = np.asarray(accel_rtn, dtype=float)
    opts = _core.PropagatorOptions()
    opts.rtol, opts.atol = 1e-13, 1e-10
    prop = _core.Propagator(force, opts)
    s0 = qns_to_cartesian(q0)
    prop.reset(s0, 0.0)
    prop.propagate_to(dt_s)
    return np.asarray(cartesian_to_qns(prop.state()).to_array())


def central_rate(q0, accel_rtn, h=1.0):
    """(x(+h) - x(-h)) / 2h with angles unwrapped.

    The truncation error scales as h^2 (measured worst relative error of the thrust part:
    5e-4 at h = 10 s, 2e-5 at 2 s, 4e-6 at 1 s, on the small u row); rounding stays far below.
    """
    fwd, bwd = propagate_qns(q0, h, accel_rtn), propagate_qns(q0, -h, accel_rtn)
    d = fwd - bwd
    d[4] = math.remainder(d[4], 2 * math.pi)
    d[5] = math.remainder(d[5], 2 * math.pi)
    return d / (2.0 * h)


@pytest.mark.parametrize("e", [0.0, 0.001, 0.02])
@pytest.mark.parametrize("u", [0.3, 2.2, 4.4])
def test_gve_rates_match_finite_differences_of_cartesian_propagation(e, u):
    q0 = QnsElements(a=A, ex=e * math.cos(1.1), ey=e * math.sin(1.1), i=math.radians(98.4),
                     raan=0.5, u=u)
    f_rtn = np.array([3e-5, 4e-5, -5e-5])  # m/s^2: 0.5 mN on a 12 kg CubeSat
    # The thrust part: difference of thrusting and coasting finite differences.
    fd_thrust = central_rate(q0, f_rtn) - central_rate(q0, np.zeros(3))
    gve_thrust = np.asarray(gve_control_matrix(q0)) @ f_rtn
    for k in range(6):
        # 5e-5: ten times the measured truncation at h = 1 s; a wrong term would be O(1).
        assert abs(fd_thrust[k] - gve_thrust[k]) <= 5e-5 * abs(gve_thrust[k]), f"row {k}"
    # Total u rate (Keplerian h/r^2 plus thrust) too.
    total = central_rate(q0, f_rtn)
    assert gve_derivative(q0, f_rtn)[5] == pytest.approx(total[5], rel=1e-6)
