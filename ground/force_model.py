"""Building the core's truth force model from user-level names and SI values."""

from __future__ import annotations

from datetime import datetime

from flight import _core
from flight.errors import InputError
from ground.timescales import jd_tt

#: Gravity model names as users type them, mapped to the core's enum.
GRAVITY_MODELS: dict[str, _core.GravityModel] = {
    "point": _core.GravityModel.point,
    "j2": _core.GravityModel.j2,
    "j2-j6": _core.GravityModel.j2_j6,
}
#: Drag model names as users type them.
DRAG_MODELS: dict[str, _core.DragModel] = {
    "none": _core.DragModel.none,
    "exponential": _core.DragModel.exponential,
    "harris-priester": _core.DragModel.harris_priester,
}


def build_force_model(*, gravity: str, drag: str, srp: bool, third_body: bool, mass_kg: float,
                      area_m2: float, cd: float, cr: float, epoch: datetime) -> _core.ForceModel:
    """A validated coasting force model (raises InputError naming the bad field)."""
    if gravity not in GRAVITY_MODELS:
        raise InputError(f"gravity must be one of {', '.join(GRAVITY_MODELS)} (got {gravity!r})")
    if drag not in DRAG_MODELS:
        raise InputError(f"drag must be one of {', '.join(DRAG_MODELS)} (got {drag!r})")
    f = _core.ForceModel()
    f.gravity = GRAVITY_MODELS[gravity]
    f.drag = DRAG_MODELS[drag]
    f.srp = srp
    f.third_body = third_body
    f.mass_kg = mass_kg
    f.area_m2 = area_m2
    f.cd = cd
    f.cr = cr
    f.jd_tt_epoch = jd_tt(epoch)
    f.check()
    return f
