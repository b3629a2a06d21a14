"""Unit conversions at the user boundary. Inside the code everything is SI (m, s, rad)."""

import math

KM = 1000.0  #: metres per kilometre


def deg_to_rad(x_deg: float) -> float:
    return math.radians(x_deg)


def rad_to_deg(x_rad: float) -> float:
    return math.degrees(x_rad)
