"""A stand-in for ``flight._core.FlightSoftware`` that runs the real one in the ``cubecorr-fsw``
process over the packet link (docs/hil.md). ``ground.simulation.simulate`` drives it through its
``fsw_factory`` injection point with exactly the calls it makes in-process: ``start``, ``tick``,
``run_fixes``, ``next_event_ns``, ``initial_plan``, ``ekf.state``, ``ekf.time_ns`` and
``counters``.

Each tick is one GNSS (APID 0x101) or time-sync (0x100) packet answered by one thrust-command
packet, so the FSW sees the same ticks, at the same times, with the same doubles as in-process.
Telemetry (EKF state, counters) comes from housekeeping (0x201), requested when read and
cached until the next tick. Injected hardware faults live here: a GNSS outage withholds fixes
(a tick at an event then goes out as a time sync), and a failed thruster is not fired in the
truth (the command is handed to the loop with ``fire = False``) while the FSW gets a "failed to
fire" thruster status.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from flight import _core
from flight.errors import InputError
from ground.hil import packets
from ground.hil.faults import FaultSpec
from ground.hil.link import Link, LinkError
from ground.hil.packets import Apid, Mode

_NS = 1_000_000_000
_FSW_COUNTERS = ("ticks", "ticks_rejected", "fixes_offered", "fixes_accepted", "fixes_rejected",
                 "decisions", "coast_decisions", "corrector_failures", "estimate_failures",
                 "commands", "replans", "replan_failures", "ekf_reseeds", "dv_commanded_mps",
                 "dv_corrections_mps", "last_predicted_miss_m", "trim_decisions", "trims",
                 "dv_trims_mps", "burns_clipped", "burns_refused", "ekf_reset_failures",
                 "catchup_slices", "fixes_dropped")


class FswRejectedError(InputError):
    """The FSW answered a packet with a non-ok Status (message: the flight core's)."""


def _check(fields: dict, what: str) -> dict:
    code = int(fields["status"])
    if code != 0:
        status = _core.Status(code)
        raise FswRejectedError(f"{what}: FSW answered {status.name}: "
                               f"{_core.status_message(status)}")
    return fields


def config_fields(cfg: _core.FswConfig, corrector: _core.Corrector) -> dict:
    """The load-configuration payload (APID 0x300) of a tick configuration and corrector
    (corrector 2, the learned network, flies the blob uploaded before it: ``upload_blob``)."""
    nn = _core.NnCorrectorConfig()
    if isinstance(corrector, _core.FeedbackCorrector):
        kind, fb = 1, corrector.config
    elif isinstance(corrector, _core.OpenLoopCorrector):
        kind, fb = 0, _core.FeedbackConfig()
    elif isinstance(corrector, _core.NnCorrector):
        kind, nn = 2, corrector.config
        fb = nn.feedback
    else:
        raise InputError(f"HIL: corrector {corrector.name!r} has no telecommand (open-loop, "
                         "feedback, lstm and gru; the ONNX Runtime lstm-float and the "
                         "ground-only oracle do not run in the flight software)")
    e, p = cfg.ekf, cfg.planner
    return {
        "nn_residual": int(nn.residual), "nn_cap_fraction": nn.cap_fraction,
        "nn_cap_abs_mps": nn.cap_abs_mps,
        "corrector": kind, "fb_replan_threshold_m": fb.replan_threshold_m,
        "fb_damping_fraction": fb.damping_fraction, "fb_cap_fraction": fb.cap_fraction,
        "fb_cap_abs_mps": fb.cap_abs_mps, "fb_deadband_m": fb.deadband_m,
        "ekf_mu": e.mu, "ekf_j2": e.j2, "ekf_r_ref": e.r_ref, "ekf_omega_earth": e.omega_earth,
        "ekf_ballistic_m2kg": e.ballistic_m2kg, "ekf_h_max_s": e.h_max_s,
        "ekf_q_accel_m2s3": e.q_accel_m2s3, "ekf_q_bias_rad2s": e.q_bias_rad2s,
        "ekf_q_drag_1s": e.q_drag_1s, "ekf_sigma_pos_m": e.sigma_pos_m,
        "ekf_sigma_vel_mps": e.sigma_vel_mps, "ekf_gate_nis": e.gate_nis,
        "pl_mass_kg": p.mass_kg, "pl_thrust_n": p.thrust_n, "pl_isp_s": p.isp_s,
        "pl_mode": int(p.mode), "pl_min_perigee_altitude_m": p.min_perigee_altitude_m,
        "pl_max_arc_half_angle_rad": p.max_arc_half_angle_rad,
        "pl_arc_half_angle_rad": p.arc_half_angle_rad,
        "pl_start_delay_s": p.start_delay_s, "pl_end_margin_s": p.end_margin_s,
        "pl_min_arc_gap_s": p.min_arc_gap_s, "pl_energy_degree": p.energy_degree,
        "pl_oblique_arcs": int(p.oblique_arcs),
        "decision_lead_s": cfg.decision_lead_s, "max_timing_shift_s": cfg.max_timing_shift_s,
        "coast_decision_interval_s": cfg.coast_decision_interval_s,
        "min_replan_window_s": cfg.min_replan_window_s,
        "min_replan_interval_s": cfg.min_replan_interval_s,
        "compensate_bias": int(cfg.compensate_bias),
        "second_order_reference": int(cfg.second_order_reference),
        "impulse_pointing_var_rad2": cfg.impulse_pointing_var_rad2,
        "arc_execution_sigma_rad": cfg.arc_execution_sigma_rad,
        "gate_reset_count": cfg.gate_reset_count,
        "averaging_interval_s": cfg.averaging_interval_s,
        "phase_fit_min_span_s": cfg.phase_fit_min_span_s,
        "fb_trim_damping": fb.trim_damping, "fb_trim_max_dv_mps": fb.trim_max_dv_mps,
        "fb_trim_horizon_s": fb.trim_horizon_s, "trim_reserve_s": cfg.trim_reserve_s,
        "trim_interval_s": cfg.trim_interval_s, "trim_end_margin_s": cfg.trim_end_margin_s,
        "trim_min_dv_mps": cfg.trim_min_dv_mps, "dry_mass_kg": cfg.dry_mass_kg,
        "have_target_e_center": int(cfg.have_target_e_center),
        "target_e_center_ex": cfg.target_e_center_ex,
        "target_e_center_ey": cfg.target_e_center_ey,
        "fb_retarget_raan": int(fb.retarget_raan), "fb_retarget_e": int(fb.retarget_e),
        "fb_coast_phase_keeping": int(fb.coast_phase_keeping),
        "fb_coast_keep_min_time_s": fb.coast_keep_min_time_s,
        "fb_coast_keep_min_dv_mps": fb.coast_keep_min_dv_mps,
        "fb_spread_corrections": int(fb.spread_corrections),
        "have_external_drift": int(cfg.have_external_drift),
        "ext_a_dot_mps": cfg.external_rates.a_dot_mps,
        "ext_i_dot_rad_s": cfg.external_rates.i_dot_rad_s,
        "ext_raan_dot_rad_s": cfg.external_rates.raan_dot_rad_s,
        "ext_u_dot_rad_s": cfg.external_rates.u_dot_rad_s,
    }


def _elements(prefix: str, m: _core.MeanElements) -> dict:
    return {f"{prefix}a_m": m.a, f"{prefix}ex": m.ex, f"{prefix}ey": m.ey, f"{prefix}i_rad": m.i,
            f"{prefix}raan_rad": m.raan, f"{prefix}u_rad": m.u}


def target_fields(req: _core.PlanRequest, x0: np.ndarray, p0: np.ndarray, t0_ns: int) -> dict:
    """The load-target payload (APID 0x301)."""
    out = {**_elements("init_", req.initial), **_elements("tgt_", req.target),
           "window_s": req.window_s, "t0_ns": int(t0_ns)}
    out["x0"] = [float(x) for x in np.asarray(x0, dtype=float).reshape(9)]
    out["p0"] = [float(x) for x in np.asarray(p0, dtype=float).reshape(81)]
    return out


@dataclass(frozen=True)
class Command:
    """The ThrustCommand fields the loop reads (fsw_tick.hpp)."""

    fire: bool
    impulsive: bool
    arc_index: int
    maneuver: int
    t_start_ns: int
    duration_s: float
    thrust_n: float
    dir_rtn: np.ndarray
    dv_rtn_mps: np.ndarray
    dv_correction_rtn_mps: np.ndarray

    @classmethod
    def from_fields(cls, f: dict, fire: bool) -> Command:
        return cls(fire=fire, impulsive=bool(f["impulsive"]), arc_index=f["arc_index"],
                   maneuver=f["maneuver"], t_start_ns=f["t_start_ns"],
                   duration_s=f["duration_s"], thrust_n=f["thrust_n"],
                   dir_rtn=np.array([f["dir_r"], f["dir_t"], f["dir_n"]]),
                   dv_rtn_mps=np.array([f["dv_r_mps"], f["dv_t_mps"], f["dv_n_mps"]]),
                   dv_correction_rtn_mps=np.array([f["dv_corr_r_mps"], f["dv_corr_t_mps"],
                                                   f["dv_corr_n_mps"]]))


@dataclass(frozen=True)
class Counters:
    """FswCounters from housekeeping, with the same as_dict() as the binding's."""

    values: dict

    def __getattr__(self, name: str) -> float:
        try:
            return self.__dict__["values"][name]
        except KeyError as err:
            raise AttributeError(name) from err

    def as_dict(self) -> dict:
        return {k: self.values[k] for k in _FSW_COUNTERS}


@dataclass(frozen=True)
class EkfView:
    state: np.ndarray
    sigma: np.ndarray
    time_ns: int


@dataclass(frozen=True)
class PlanView:
    total_dv_mps: float
    n_arcs: int


@dataclass
class HilFlightSoftware:
    """The FlightSoftware interface of ground.simulation, over a Link to cubecorr-fsw."""

    link: Link
    config: _core.FswConfig
    corrector: _core.Corrector
    faults: FaultSpec = field(default_factory=FaultSpec)
    #: The flight blob of a learned corrector (``NnCorrector``), uploaded before the
    #: configuration that selects it (``start``).
    blob: bytes | None = None
    commands_seen: int = 0
    thruster_failures_injected: int = 0
    fixes_withheld: int = 0
    _next_event_ns: int = field(default=2**63 - 1, repr=False)
    _hk: dict | None = field(default=None, repr=False)

    # --- telecommands ------------------------------------------------------------------------
    def telecommand(self, apid: Apid, fields: dict | None = None, what: str = "",
                    timeout_s: float | None = None) -> dict:
        payload = packets.encode_payload(apid, fields or {})
        hk = self.link.exchange(apid, payload, Apid.HOUSEKEEPING, timeout_s=timeout_s)
        self._hk = hk
        return _check(hk, what or apid.name)

    def invalidate(self) -> None:
        """Forget the cached housekeeping (the next read requests it)."""
        self._hk = None

    def housekeeping(self) -> dict:
        if self._hk is None:
            self._hk = self.link.exchange(Apid.TC_REQUEST_TELEMETRY, b"", Apid.HOUSEKEEPING)
        return self._hk

    def set_mode(self, mode: Mode) -> dict:
        return self.telecommand(Apid.TC_SET_MODE, {"mode": int(mode)}, f"mode {mode.name}")

    def start(self, request: _core.PlanRequest, x0: np.ndarray, p0: np.ndarray,
              t0_ns: int = 0) -> None:
        fields = config_fields(self.config, self.corrector)
        if fields["corrector"] == 2:
            if not self.blob:
                raise InputError(f"HIL: the {self.corrector.name} corrector flies an uploaded "
                                 "flight blob: HilFlightSoftware.blob is empty")
            self.upload_blob(self.blob)
        self.telecommand(Apid.TC_LOAD_CONFIG, fields, "load configuration")
        # Planning takes milliseconds: a generous first timeout spares retransmissions.
        hk = self.telecommand(Apid.TC_LOAD_TARGET, target_fields(request, x0, p0, t0_ns),
                              "load target", timeout_s=0.5)
        self._next_event_ns = int(hk["next_event_ns"])
        self.set_mode(Mode.STANDBY)
        self.set_mode(Mode.MANEUVER)

    # --- ticks -------------------------------------------------------------------------------
    def _tick_exchange(self, t_ns: int, fix: np.ndarray | None) -> dict:
        if fix is not None and self.faults.in_outage(t_ns / _NS):
            self.fixes_withheld += 1
            fix = None
        if fix is None:
            apid, payload = Apid.TIME_SYNC, packets.encode_payload(Apid.TIME_SYNC,
                                                                  {"t_ns": int(t_ns)})
        else:
            apid = Apid.GNSS
            payload = packets.encode_payload(apid, {
                "t_ns": int(t_ns), "r_eci_x_m": float(fix[0]), "r_eci_y_m": float(fix[1]),
                "r_eci_z_m": float(fix[2]), "v_eci_x_mps": float(fix[3]),
                "v_eci_y_mps": float(fix[4]), "v_eci_z_mps": float(fix[5])})
        reply = self.link.exchange(apid, payload, Apid.THRUST_COMMAND)
        self._hk = None
        self._next_event_ns = int(reply["next_event_ns"])
        return _check(reply, f"tick at t = {t_ns} ns")

    def tick(self, t_ns: int, r_eci: np.ndarray | None = None,
             v_eci: np.ndarray | None = None) -> Command:
        if (r_eci is None) != (v_eci is None):
            raise InputError("FlightSoftware.tick: give both r_eci and v_eci or neither")
        fix = None if r_eci is None else np.concatenate([np.asarray(r_eci, dtype=float),
                                                         np.asarray(v_eci, dtype=float)])
        reply = self._tick_exchange(int(t_ns), fix)
        fire = bool(reply["fire"])
        if fire:
            fire = self._report_thruster(reply)
        return Command.from_fields(reply, fire)

    def _report_thruster(self, reply: dict) -> bool:
        """Thruster status for a command; False when the injected failure keeps it unfired."""
        fails = self.faults.thruster_fail_command == self.commands_seen
        self.commands_seen += 1
        if fails:
            self.thruster_failures_injected += 1
        self.telecommand(Apid.THRUSTER_STATUS, {
            "arc_index": reply["arc_index"], "t_start_ns": reply["t_start_ns"],
            "fired": 0 if fails else 1, "duration_s": 0.0 if fails else reply["duration_s"]},
            "thruster status")
        return not fails

    def run_fixes(self, t_ns: np.ndarray, fixes: np.ndarray) -> int:
        t = np.asarray(t_ns, dtype=np.int64)
        z = np.asarray(fixes, dtype=float)
        if t.ndim != 1 or z.ndim != 2 or z.shape != (t.size, 6):
            raise InputError("FlightSoftware.run_fixes: t_ns must be (N,) int64 and "
                             "fixes (N, 6)")
        for k in range(t.size):
            tk = int(t[k])
            if tk >= self._next_event_ns:
                return k
            if self.faults.in_outage(tk / _NS):
                self.fixes_withheld += 1  # no fix: the receiver has nothing to send
                continue
            reply = self._tick_exchange(tk, z[k])
            if reply["fire"]:
                raise LinkError(f"FSW commanded a burn on a fix before next_event_ns ({tk} ns)")
        return t.size

    def next_event_ns(self) -> int:
        return self._next_event_ns

    # --- telemetry ---------------------------------------------------------------------------
    @property
    def ekf(self) -> EkfView:
        hk = self.housekeeping()
        return EkfView(state=np.array([hk[n] for n in packets.STATE_FIELDS]),
                       sigma=np.array([hk[n] for n in packets.SIGMA_FIELDS]),
                       time_ns=int(hk["ekf_time_ns"]))

    @property
    def counters(self) -> Counters:
        return Counters(dict(self.housekeeping()))

    @property
    def initial_plan(self) -> PlanView:
        hk = self.housekeeping()
        return PlanView(total_dv_mps=float(hk["initial_plan_dv_mps"]),
                        n_arcs=int(hk["plan_arcs"]))

    @property
    def mode(self) -> Mode:
        return Mode(int(self.housekeeping()["mode"]))

    def upload_blob(self, blob: bytes) -> dict:
        """Upload a flight blob (flight_blob.hpp) in CCSDS-segmented packets (SAFE only); the
        last segment's housekeeping reports the FSW's validation (blob_loaded, blob_crc32)."""
        if not blob:
            raise InputError("upload_blob: the blob must not be empty")
        step = packets.BLOB_SEGMENT_MAX
        chunks = [blob[k:k + step] for k in range(0, len(blob), step)]
        hk: dict = {}
        for k, chunk in enumerate(chunks):
            first, last = k == 0, k == len(chunks) - 1
            flags = 3 if first and last else 1 if first else 2 if last else 0
            payload = packets.encode_payload(Apid.TC_BLOB_SEGMENT, {
                "total_size": len(blob), "offset": k * step, "n": len(chunk)}) + chunk
            hk = self.link.exchange(Apid.TC_BLOB_SEGMENT, payload, Apid.HOUSEKEEPING,
                                    seq_flags=flags)
            self._hk = hk
            _check(hk, f"blob segment {k + 1} of {len(chunks)}")
        return hk

    def shutdown(self) -> dict:
        return self.telecommand(Apid.TC_SHUTDOWN, {"key": packets.SHUTDOWN_KEY}, "shutdown")


def finite_state(view: EkfView) -> bool:
    return all(math.isfinite(x) for x in view.state)
