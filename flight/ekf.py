"""Onboard navigation EKF (C++: ``cubecorr/ekf.hpp``; model and tuning in ``docs/ekf.md``).

State (9, SI): ``r_eci`` [m], ``v_eci`` [m/s], thrust-pointing bias ``(b1, b2)`` [rad] in the
thruster frame, drag scale ``k_drag`` [-]. Process model: point mass + J2, exponential drag
(Vallado Table 8-4) with a co-rotating atmosphere, commanded RTN thrust rotated by the bias;
RK4 with the STM integrated alongside. GNSS position/velocity updates in Joseph form with a
chi-square gate on the NIS.

Usage::

    from flight.ekf import Ekf, EkfSettings
    ekf = Ekf(EkfSettings().to_core())
    ekf.reset(x0, P0, t0_ns=0)
    ekf.predict(10_000_000_000, thrust_cmd_rtn)      # int64 ns since the scenario epoch
    result = ekf.update_gnss(10_000_000_000, r_eci, v_eci)   # EkfUpdateResult, never raises
                                                           # for NaN or outliers (counted)
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

from flight import _core
from flight.errors import InputError

Ekf = _core.Ekf
EkfConfig = _core.EkfConfig
EkfCounters = _core.EkfCounters
EkfUpdateResult = _core.EkfUpdateResult
ekf_propagate = _core.ekf_propagate
ekf_process = _core.ekf_process
ekf_jacobian = _core.ekf_jacobian
ekf_dynamics = _core.ekf_dynamics
ekf_process_noise = _core.ekf_process_noise
ekf_measurement_noise = _core.ekf_measurement_noise
ekf_thrust_rtn = _core.ekf_thrust_rtn
exponential_density = _core.exponential_density

STATE_DIM: int = _core.EKF_STATE_DIM
MEAS_DIM: int = _core.EKF_MEAS_DIM
MAX_SUBSTEPS: int = _core.EKF_MAX_SUBSTEPS
CHI2_GATE_6DOF_999: float = _core.CHI2_GATE_6DOF_999

#: State indices.
IDX_R = slice(0, 3)
IDX_V = slice(3, 6)
IDX_BIAS = slice(6, 8)
IDX_DRAG = 8

_MAX_STEP_S: float = _core.EKF_MAX_STEP_S


@dataclass(frozen=True)
class EkfSettings:
    """Typed EKF configuration; :meth:`validate` names the field and its range.

    Defaults: EGM2008 gravity, the scenario spacecraft's Cd A / m = 2.2 * 0.06 / 12, GNSS
    5 m / 0.05 m/s, the 99.9 % chi-square gate for 6 dof and the process noise tuned in
    ``docs/ekf.md``.
    """

    mu: float = _core.MU_EARTH  #: [m^3/s^2]
    j2: float = _core.J2  #: [-]
    r_ref: float = _core.R_EARTH  #: [m]
    omega_earth: float = _core.OMEGA_EARTH  #: [rad/s]
    ballistic_m2kg: float = 2.2 * 0.06 / 12.0  #: Cd A / m [m^2/kg]
    h_max_s: float = 10.0  #: RK4 maximum step [s]
    q_accel_m2s3: float = EkfConfig().q_accel_m2s3  #: white acceleration PSD [m^2/s^3]
    q_bias_rad2s: float = EkfConfig().q_bias_rad2s  #: bias random-walk PSD [rad^2/s]
    q_drag_1s: float = EkfConfig().q_drag_1s  #: k_drag random-walk PSD [1/s]
    sigma_pos_m: float = 5.0  #: GNSS position noise, 1 sigma per axis [m]
    sigma_vel_mps: float = 0.05  #: GNSS velocity noise, 1 sigma per axis [m/s]
    gate_nis: float = CHI2_GATE_6DOF_999  #: NIS gate (math.inf disables gating)

    def validate(self) -> None:
        """Raise :class:`InputError` naming the first field outside its range."""
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise InputError(f"EkfSettings.{f.name} must be a number, got {value!r}")
            if math.isnan(value) or (math.isinf(value) and f.name != "gate_nis"):
                raise InputError(f"EkfSettings.{f.name} must be finite, got {value!r}")
        checks = (
            ("mu", self.mu > 0.0, "> 0 m^3/s^2"),
            ("r_ref", self.r_ref > 0.0, "> 0 m"),
            ("j2", 0.0 <= self.j2 < 0.1, "in [0, 0.1)"),
            ("omega_earth", abs(self.omega_earth) < 1e-3, "in (-1e-3, 1e-3) rad/s"),
            ("ballistic_m2kg", 0.0 <= self.ballistic_m2kg <= 10.0, "in [0, 10] m^2/kg"),
            ("h_max_s", 0.0 < self.h_max_s <= _MAX_STEP_S, f"in (0, {_MAX_STEP_S:g}] s"),
            ("q_accel_m2s3", self.q_accel_m2s3 >= 0.0, ">= 0 m^2/s^3"),
            ("q_bias_rad2s", self.q_bias_rad2s >= 0.0, ">= 0 rad^2/s"),
            ("q_drag_1s", self.q_drag_1s >= 0.0, ">= 0 1/s"),
            ("sigma_pos_m", self.sigma_pos_m > 0.0, "> 0 m"),
            ("sigma_vel_mps", self.sigma_vel_mps > 0.0, "> 0 m/s"),
            ("gate_nis", self.gate_nis > 0.0, "> 0 (math.inf: no gating)"),
        )
        for name, good, allowed in checks:
            if not good:
                raise InputError(
                    f"EkfSettings.{name} must be {allowed}, got {getattr(self, name)!r}"
                )

    def to_core(self) -> EkfConfig:
        """Validated C++ configuration object."""
        self.validate()
        cfg = EkfConfig()
        for name, value in asdict(self).items():
            setattr(cfg, name, float(value))
        return cfg


def make_ekf(settings: EkfSettings | None = None) -> Ekf:
    """An initialised (not yet reset) filter."""
    return Ekf((settings or EkfSettings()).to_core())


__all__ = [
    "CHI2_GATE_6DOF_999",
    "IDX_BIAS",
    "IDX_DRAG",
    "IDX_R",
    "IDX_V",
    "MAX_SUBSTEPS",
    "MEAS_DIM",
    "STATE_DIM",
    "Ekf",
    "EkfConfig",
    "EkfCounters",
    "EkfSettings",
    "EkfUpdateResult",
    "ekf_dynamics",
    "ekf_jacobian",
    "ekf_measurement_noise",
    "ekf_process",
    "ekf_process_noise",
    "ekf_propagate",
    "ekf_thrust_rtn",
    "exponential_density",
    "make_ekf",
]
