"""Physical constants of the flight core, read from the C++ build so that Python and C++ can
never disagree. Sources are in ``core_cpp/include/cubecorr/constants.hpp`` (EGM2008)."""

from flight import _core

MU_EARTH: float = _core.MU_EARTH  #: GM [m^3/s^2], EGM2008
R_EARTH: float = _core.R_EARTH  #: reference radius [m], EGM2008
J2: float = _core.J2  #: unnormalised zonal coefficients, EGM2008 tide-free
J3: float = _core.J3
J4: float = _core.J4
J5: float = _core.J5
J6: float = _core.J6
G0: float = _core.G0  #: standard gravity [m/s^2]
OMEGA_EARTH: float = _core.OMEGA_EARTH  #: Earth rotation rate [rad/s], WGS-84


def as_dict() -> dict[str, float]:
    """The constants with their units in the key, as reported by ``cubecorr ... --json``."""
    return {
        "mu_m3ps2": MU_EARTH,
        "r_earth_m": R_EARTH,
        "j2": J2,
        "j3": J3,
        "j4": J4,
        "j5": J5,
        "j6": J6,
    }
