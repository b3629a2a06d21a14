"""JSON views of the flight types, with units in the keys (``a_m``, ``i_rad``...)."""

from __future__ import annotations

from flight.elements import ClassicalElements, MeanElements, QnsElements


def classical_dict(el: ClassicalElements) -> dict[str, float]:
    return {
        "a_m": el.a,
        "e": el.e,
        "i_rad": el.i,
        "raan_rad": el.raan,
        "argp_rad": el.argp,
        "nu_rad": el.nu,
    }


def qns_dict(el: QnsElements | MeanElements) -> dict[str, float]:
    return {
        "a_m": el.a,
        "ex": el.ex,
        "ey": el.ey,
        "i_rad": el.i,
        "raan_rad": el.raan,
        "u_rad": el.u,
    }
