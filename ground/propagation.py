"""Cartesian orbit propagation with the truth model (C++: ``core_cpp/sim/propagator.hpp``).

Point mass plus zonal J2..J6 (EGM2008), integrated with DOP853 (Hairer, Norsett & Wanner,
*Solving ODEs I*, §II.5) with step control; the end time is hit exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flight import _core
from flight.elements import (
    CartesianState,
    ClassicalElements,
    cartesian_to_classical,
    check_classical,
    classical_to_cartesian,
    classical_to_qns,
)
from flight.errors import InputError
from flight.mean_osc import osculating_to_mean

#: The core's default integrator tolerances (core_cpp/sim/propagator.hpp documents them).
DEFAULT_RTOL: float = _core.PropagatorOptions().rtol
DEFAULT_ATOL: float = _core.PropagatorOptions().atol

#: Gravity model names as users type them, mapped to the core's enum.
GRAVITY_MODELS: dict[str, _core.GravityModel] = {
    "point": _core.GravityModel.point,
    "j2": _core.GravityModel.j2,
    "j2-j6": _core.GravityModel.j2_j6,
}


@dataclass(frozen=True)
class PropagationRequest:
    """What to propagate: initial osculating classical elements (SI), a duration and a model."""

    initial: ClassicalElements
    duration_s: float
    gravity: str = "j2-j6"
    rtol: float = DEFAULT_RTOL
    atol: float = DEFAULT_ATOL

    def __post_init__(self) -> None:
        if self.gravity not in GRAVITY_MODELS:
            raise InputError(
                f"gravity must be one of {', '.join(GRAVITY_MODELS)} (got {self.gravity!r})"
            )
        if not math.isfinite(self.duration_s) or self.duration_s < 0.0:
            raise InputError(f"duration_s must be finite and >= 0 s (got {self.duration_s})")
        for name in ("rtol", "atol"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0.0:
                raise InputError(f"{name} must be finite and > 0 (got {value})")
        status = check_classical(self.initial)
        if status != _core.Status.ok:
            raise InputError(f"initial elements: {_core.status_message(status)}")


@dataclass(frozen=True)
class PropagationResult:
    """Final state and its element views, plus integrator statistics."""

    request: PropagationRequest
    final: CartesianState
    osculating: ClassicalElements
    mean: _core.MeanElements
    steps_accepted: int
    steps_rejected: int
    rhs_evaluations: int


def force_model(gravity: str) -> _core.ForceModel:
    """The core's force model for a gravity model name (``point``, ``j2`` or ``j2-j6``)."""
    force = _core.ForceModel()
    force.gravity = GRAVITY_MODELS[gravity]
    return force


def options(rtol: float, atol: float) -> _core.PropagatorOptions:
    opts = _core.PropagatorOptions()
    opts.rtol = rtol
    opts.atol = atol
    return opts


def propagate(request: PropagationRequest) -> PropagationResult:
    """Propagate ``request.initial`` over ``request.duration_s`` seconds."""
    start = classical_to_cartesian(request.initial)
    r, v, stats = _core.propagate(
        np.asarray(start.r_eci),
        np.asarray(start.v_eci),
        request.duration_s,
        force_model(request.gravity),
        options(request.rtol, request.atol),
    )
    final = CartesianState(np.asarray(r), np.asarray(v))
    osc = cartesian_to_classical(final)
    mean = osculating_to_mean(classical_to_qns(osc))
    return PropagationResult(
        request=request,
        final=final,
        osculating=osc,
        mean=mean,
        steps_accepted=stats.steps_accepted,
        steps_rejected=stats.steps_rejected,
        rhs_evaluations=stats.rhs_evals,
    )
