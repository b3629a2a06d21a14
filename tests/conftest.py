"""Shared fixtures for the pytest suite."""

import math

import pytest

from flight import constants

#: The default orbit of the paper's setting: 750 km, e = 0.001, near sun-synchronous.
A_750 = constants.R_EARTH + 750e3
I_SSO = math.radians(98.4)


@pytest.fixture
def leo_750():
    return {"a": A_750, "e": 0.001, "i": I_SSO, "raan": math.radians(30.0),
            "argp": math.radians(90.0), "nu": 0.0}
