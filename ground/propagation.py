"""Cartesian orbit propagation with the truth model (C++: ``core_cpp/sim/propagator.hpp``).

Point mass plus zonal J2..J6 (EGM2008), optional drag, SRP and Sun/Moon, integrated with DOP853
(Hairer, Norsett & Wanner, *Solving ODEs I*, §II.5) with step control; the end time is hit
exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from datetime import datetime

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
from ground.force_model import build_force_model
from ground.scenario import Spacecraft
from ground.timescales import parse_utc

#: The core's default integrator tolerances (core_cpp/sim/propagator.hpp documents them).
DEFAULT_RTOL: float = _core.PropagatorOptions().rtol
DEFAULT_ATOL: float = _core.PropagatorOptions().atol
#: Default epoch, the default scenario's.
DEFAULT_EPOCH: datetime = parse_utc("2027-03-01T00:00:00Z")


@dataclass(frozen=True)
class PropagationRequest:
    """What to propagate: initial osculating classical elements (SI), a duration and a model."""

    initial: ClassicalElements
    duration_s: float
    gravity: str = "j2-j6"
    drag: str = "none"
    srp: bool = False
    third_body: bool = False
    spacecraft: Spacecraft = field(default_factory=Spacecraft.default)
    epoch: datetime = DEFAULT_EPOCH
    rtol: float = DEFAULT_RTOL
    atol: float = DEFAULT_ATOL

    def __post_init__(self) -> None:
        if not math.isfinite(self.duration_s) or self.duration_s < 0.0:
            raise InputError(f"duration_s must be finite and >= 0 s (got {self.duration_s})")
        for name in ("rtol", "atol"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0.0:
                raise InputError(f"{name} must be finite and > 0 (got {value})")
        status = check_classical(self.initial)
        if status != _core.Status.ok:
            raise InputError(f"initial elements: {_core.status_message(status)}")
        self.force_model()  # validates the model names and the spacecraft

    def force_model(self) -> _core.ForceModel:
        sc = self.spacecraft
        return build_force_model(gravity=self.gravity, drag=self.drag, srp=self.srp,
                                 third_body=self.third_body, mass_kg=sc.mass_kg,
                                 area_m2=sc.area_m2, cd=sc.cd, cr=sc.cr, epoch=self.epoch)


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


def propagate(request: PropagationRequest) -> PropagationResult:
    """Propagate ``request.initial`` over ``request.duration_s`` seconds."""
    start = classical_to_cartesian(request.initial)
    r, v, stats = _core.propagate(
        np.asarray(start.r_eci),
        np.asarray(start.v_eci),
        request.duration_s,
        request.force_model(),
        _core.PropagatorOptions(rtol=request.rtol, atol=request.atol),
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
