"""The HIL packet set (docs/packets.md): CCSDS Space Packets (CCSDS 133.0-B-2) with a
CRC-16/CCITT packet error control field, the Python mirror of the C++ codec
``core_cpp/include/cubecorr/hil_packets.hpp``.

The primary header is packed and parsed by ``spacepackets`` (``SpacePacketHeader``), the CRC
is ``fastcrc.crc16.ibm_3740`` (CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, the ECSS PUS packet
error control), and the payloads are fixed big-endian field lists (``struct``), doubles as their
IEEE-754 binary64 bits so that the flight software computes with exactly the values the
simulator holds. ``tests/data/ccsds_vectors.json`` pins both codecs to the same bytes.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from enum import IntEnum

from fastcrc import crc16
from spacepackets.ccsds.spacepacket import PacketType, SequenceFlags, SpacePacketHeader

from flight.errors import InputError

HEADER_SIZE = 6
CRC_SIZE = 2
MAX_PACKET_SIZE = 2048  #: kSpMaxPacketSize (space_packet.hpp)
SEQ_MODULO = 1 << 14
SHUTDOWN_KEY = 0x5AFE0FF  #: kShutdownKey (hil_packets.hpp)
BLOB_SEGMENT_MAX = 1024  #: kBlobSegmentMax


class Apid(IntEnum):
    """APIDs of the packet set (hil_packets.hpp ``apid::``)."""

    TIME_SYNC = 0x100
    GNSS = 0x101
    THRUSTER_STATUS = 0x102
    THRUST_COMMAND = 0x200
    HOUSEKEEPING = 0x201
    TC_LOAD_CONFIG = 0x300
    TC_LOAD_TARGET = 0x301
    TC_SET_MODE = 0x302
    TC_BLOB_SEGMENT = 0x303
    TC_REQUEST_TELEMETRY = 0x304
    TC_SHUTDOWN = 0x305


class Mode(IntEnum):
    """FswMode (mode_manager.hpp)."""

    SAFE = 0
    STANDBY = 1
    MANEUVER = 2


def _fields(*spec: tuple[str, str]) -> tuple[tuple[str, str], ...]:
    return spec


def _chain(*parts: list[tuple[str, str]]) -> tuple[tuple[str, str], ...]:
    return tuple(f for part in parts for f in part)


def _series(names: list[str], code: str) -> list[tuple[str, str]]:
    return [(n, code) for n in names]


_XS = ["x_rx_m", "x_ry_m", "x_rz_m", "x_vx_mps", "x_vy_mps", "x_vz_mps", "x_bias1_rad",
       "x_bias2_rad", "x_drag"]
_SIGS = ["sig_rx_m", "sig_ry_m", "sig_rz_m", "sig_vx_mps", "sig_vy_mps", "sig_vz_mps",
         "sig_bias1_rad", "sig_bias2_rad", "sig_drag"]
#: Housekeeping names of the EKF state and of its 1-sigma, in state order (ekf.hpp).
STATE_FIELDS = tuple(_XS)
SIGMA_FIELDS = tuple(_SIGS)
_EL = ["a_m", "ex", "ey", "i_rad", "raan_rad", "u_rad"]

#: Payload layouts in transmission order: (field name, struct code). The names are those of
#: the C++ visit() lists and of docs/packets.md. ``x0`` (9) and ``p0`` (81, row-major) repeat.
LAYOUTS: dict[Apid, tuple[tuple[str, str], ...]] = {
    Apid.TIME_SYNC: _fields(("t_ns", "q")),
    Apid.GNSS: _fields(("t_ns", "q"), ("r_eci_x_m", "d"), ("r_eci_y_m", "d"),
                       ("r_eci_z_m", "d"), ("v_eci_x_mps", "d"), ("v_eci_y_mps", "d"),
                       ("v_eci_z_mps", "d")),
    Apid.THRUSTER_STATUS: _fields(("arc_index", "i"), ("t_start_ns", "q"), ("fired", "B"),
                                  ("duration_s", "d")),
    Apid.THRUST_COMMAND: _fields(
        ("echo_apid", "H"), ("echo_seq", "H"), ("status", "B"), ("t_ns", "q"),
        ("next_event_ns", "q"), ("fire", "B"), ("impulsive", "B"), ("arc_index", "i"),
        ("maneuver", "i"), ("t_start_ns", "q"), ("duration_s", "d"), ("thrust_n", "d"),
        ("dir_r", "d"), ("dir_t", "d"), ("dir_n", "d"), ("dv_r_mps", "d"), ("dv_t_mps", "d"),
        ("dv_n_mps", "d"), ("dv_corr_r_mps", "d"), ("dv_corr_t_mps", "d"),
        ("dv_corr_n_mps", "d")),
    Apid.HOUSEKEEPING: _chain(
        [("echo_apid", "H"), ("echo_seq", "H"), ("status", "B"), ("mode", "B"),
         ("configured", "B"), ("plan_valid", "B"), ("blob_loaded", "B"), ("blob_status", "B"),
         ("blob_size", "I"), ("blob_crc32", "I"), ("ekf_time_ns", "q")],
        _series(_XS, "d") + _series(_SIGS, "d"),
        [("next_event_ns", "q"), ("window_end_ns", "q"), ("next_arc", "i"),
           ("plan_arcs", "i"), ("initial_plan_dv_mps", "d"), ("mass_kg", "d")],
        _series(["ticks", "ticks_rejected", "fixes_offered", "fixes_accepted",
                   "fixes_rejected", "decisions", "coast_decisions", "corrector_failures",
                   "estimate_failures", "commands", "replans", "replan_failures",
                   "ekf_reseeds"], "I"),
        _series(["dv_commanded_mps", "dv_corrections_mps", "last_predicted_miss_m"], "d"),
        [("trim_decisions", "I"), ("trims", "I"), ("dv_trims_mps", "d"), ("burns_clipped", "I"),
         ("burns_refused", "I"), ("ekf_reset_failures", "I"), ("catchup_slices", "I"),
         ("fixes_dropped", "I")],
        _series(["rx_datagrams", "rx_accepted", "rx_malformed", "rx_crc_errors",
                   "rx_unknown_apid", "rx_bad_payload", "seq_duplicates", "seq_out_of_order",
                   "seq_gaps", "retransmits_answered", "tc_accepted", "tc_rejected",
                   "ticks_refused_mode", "commands_inhibited", "thruster_reports",
                   "thruster_failures", "blob_segments", "mode_transitions",
                   "mode_refusals"], "I"),
        [("last_reject_apid", "H"), ("last_reject_status", "B")]),
    Apid.TC_LOAD_CONFIG: _chain(
        [("corrector", "B")],
        _series(["fb_replan_threshold_m", "fb_damping_fraction", "fb_cap_fraction",
                   "fb_cap_abs_mps", "fb_deadband_m", "ekf_mu", "ekf_j2", "ekf_r_ref",
                   "ekf_omega_earth", "ekf_ballistic_m2kg", "ekf_h_max_s", "ekf_q_accel_m2s3",
                   "ekf_q_bias_rad2s", "ekf_q_drag_1s", "ekf_sigma_pos_m", "ekf_sigma_vel_mps",
                   "ekf_gate_nis", "pl_mass_kg", "pl_thrust_n", "pl_isp_s"], "d"),
        [("pl_mode", "B")],
        _series(["pl_min_perigee_altitude_m", "pl_max_arc_half_angle_rad",
                   "pl_arc_half_angle_rad",
                   "pl_start_delay_s", "pl_end_margin_s", "pl_min_arc_gap_s"], "d"),
        [("pl_energy_degree", "i")],
        _series(["decision_lead_s", "max_timing_shift_s", "coast_decision_interval_s",
                   "min_replan_window_s", "min_replan_interval_s"], "d"),
        [("compensate_bias", "B"), ("second_order_reference", "B"),
           ("impulse_pointing_var_rad2", "d"), ("arc_execution_sigma_rad", "d"),
           ("gate_reset_count", "i"), ("averaging_interval_s", "d"),
           ("phase_fit_min_span_s", "d")],
        _series(["fb_trim_damping", "fb_trim_max_dv_mps", "fb_trim_horizon_s",
                 "trim_reserve_s", "trim_interval_s", "trim_end_margin_s", "trim_min_dv_mps",
                 "dry_mass_kg"], "d"),
        [("have_target_e_center", "B"), ("target_e_center_ex", "d"),
         ("target_e_center_ey", "d")],
        [("fb_retarget_raan", "B"), ("fb_retarget_e", "B"), ("fb_coast_phase_keeping", "B"),
         ("fb_coast_keep_min_time_s", "d"), ("fb_coast_keep_min_dv_mps", "d"),
         ("fb_spread_corrections", "B")],
        [("nn_residual", "B"), ("nn_cap_fraction", "d"), ("nn_cap_abs_mps", "d")],
        [("pl_oblique_arcs", "B")],
        [("have_external_drift", "B")],
        _series(["ext_a_dot_mps", "ext_i_dot_rad_s", "ext_raan_dot_rad_s", "ext_u_dot_rad_s"],
                "d")),
    Apid.TC_LOAD_TARGET: _chain(
        _series(["init_" + n for n in _EL], "d"), _series(["tgt_" + n for n in _EL], "d"),
        [("window_s", "d")], [("x0", "d")] * 9, [("p0", "d")] * 81, [("t0_ns", "q")]),
    Apid.TC_SET_MODE: _fields(("mode", "B")),
    Apid.TC_BLOB_SEGMENT: _fields(("total_size", "I"), ("offset", "I"), ("n", "H")),
    Apid.TC_REQUEST_TELEMETRY: (),
    Apid.TC_SHUTDOWN: _fields(("key", "I")),
}

_STRUCTS = {a: struct.Struct(">" + "".join(code for _, code in lay)) for a, lay in LAYOUTS.items()}
#: Repeated names whose values travel as one list.
ARRAY_FIELDS = ("x0", "p0")


def payload_size(apid: Apid) -> int:
    return _STRUCTS[apid].size


def encode_payload(apid: Apid, fields: dict) -> bytes:
    """Pack ``fields`` (every name of the layout; x0 and p0 as lists) big-endian."""
    values: list = []
    index = {n: 0 for n in ARRAY_FIELDS}
    for name, _ in LAYOUTS[apid]:
        if name in index:
            values.append(fields[name][index[name]])
            index[name] += 1
        else:
            values.append(fields[name])
    return _STRUCTS[apid].pack(*values)


def decode_payload(apid: Apid, data: bytes) -> dict:
    """The field dict of a payload; ValueError when its length is not the layout's."""
    st = _STRUCTS[apid]
    if len(data) != st.size:
        raise ValueError(f"payload of APID {apid:#x} must be {st.size} octets "
                         f"(got {len(data)})")
    out: dict = {}
    for (name, _), value in zip(LAYOUTS[apid], st.unpack(data), strict=True):
        if name in ARRAY_FIELDS:
            out.setdefault(name, []).append(value)
        else:
            out[name] = value
    return out


def crc16_ccitt(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (crc16.hpp): check value of b"123456789" is 0x29B1."""
    return crc16.ibm_3740(bytes(data))


@dataclass(frozen=True)
class Packet:
    """A decoded space packet: header fields and payload (CRC checked and stripped)."""

    apid: int
    telecommand: bool
    seq_flags: int
    seq_count: int
    payload: bytes
    crc: int


def encode_packet(apid: int, payload: bytes, seq_count: int, telecommand: bool = True,
                  seq_flags: int = SequenceFlags.UNSEGMENTED) -> bytes:
    """Header (spacepackets) + payload + CRC-16 over both."""
    if len(payload) + HEADER_SIZE + CRC_SIZE > MAX_PACKET_SIZE:
        raise InputError(f"packet payload must be at most {MAX_PACKET_SIZE - 8} octets "
                         f"(got {len(payload)})")
    header = SpacePacketHeader(
        packet_type=PacketType.TC if telecommand else PacketType.TM, apid=apid,
        seq_count=seq_count % SEQ_MODULO, data_len=len(payload) + CRC_SIZE - 1,
        sec_header_flag=False, seq_flags=SequenceFlags(seq_flags))
    body = bytes(header.pack()) + payload
    return body + crc16_ccitt(body).to_bytes(2, "big")


class PacketError(ValueError):
    """A datagram that is not one valid packet (the reason names the check)."""


def decode_packet(data: bytes) -> Packet:
    """Parse one datagram: the same checks, in the same order, as sp_decode (space_packet.hpp)."""
    if len(data) < HEADER_SIZE + CRC_SIZE:
        raise PacketError(f"truncated: {len(data)} octets, at least 8 needed")
    header = SpacePacketHeader.unpack(data[:HEADER_SIZE])
    if header.ccsds_version != 0 or header.sec_header_flag:
        raise PacketError("bad header: version must be 0 and the secondary header flag 0")
    if header.packet_len != len(data) or len(data) > MAX_PACKET_SIZE:
        raise PacketError(f"bad length: header says {header.packet_len} octets, "
                          f"datagram has {len(data)}")
    crc = int.from_bytes(data[-2:], "big")
    if crc16_ccitt(data[:-2]) != crc:
        raise PacketError("CRC-16 mismatch")
    return Packet(apid=header.apid, telecommand=header.packet_type == PacketType.TC,
                  seq_flags=int(header.seq_flags), seq_count=header.seq_count,
                  payload=bytes(data[HEADER_SIZE:-2]), crc=crc)
