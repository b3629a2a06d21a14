"""Write the shared HIL codec vectors (tests/data/ccsds_vectors.json) and the libFuzzer seed
corpus (core_cpp/fuzz/corpus/) from the Python codec (ground/hil/packets.py).

The C++ codec tests (core_cpp/tests/test_hil_codec.cpp) and the Python tests
(tests/test_hil_packets.py) both check every vector, so the two codecs stay byte-compatible.
Rerun after a layout change: ``.venv/bin/python tools/gen_hil_vectors.py``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from flight import _core
from ground.hil import packets
from ground.hil.packets import Apid
from ground.hil.proxy import config_fields, target_fields
from ground.scenario import load_scenario
from ground.simulation import SimulationSettings, fsw_config, make_corrector

ROOT = Path(__file__).resolve().parents[1]
VECTORS = ROOT / "tests" / "data" / "ccsds_vectors.json"
CORPUS = ROOT / "core_cpp" / "fuzz" / "corpus"
DECODER_CORPUS = ROOT / "core_cpp" / "fuzz" / "decoder_corpus"


def default_session() -> tuple[dict, dict]:
    """Load-config and load-target fields of the default scenario (feedback controller)."""
    sc = load_scenario(ROOT / "ground" / "data" / "default_scenario.toml")
    settings = SimulationSettings()
    cfg = fsw_config(sc, settings, "feedback")
    corr = make_corrector("feedback", settings)
    req = _core.PlanRequest(sc.initial.elements, sc.target.elements, sc.window_s)
    r0 = _core.mean_to_osculating(sc.initial.elements)
    cart = _core.qns_to_cartesian(r0)
    x0 = np.concatenate([np.asarray(cart.r_eci), np.asarray(cart.v_eci), [0.0, 0.0, 1.0]])
    p0 = np.diag([25.0] * 3 + [0.0025] * 3 + [math.radians(1.0) ** 2] * 2 + [0.25])
    return config_fields(cfg, corr), target_fields(req, x0, p0, 0)


def tick_fields() -> dict[Apid, dict]:
    return {
        Apid.TIME_SYNC: {"t_ns": 86_400_000_000_000},
        Apid.GNSS: {"t_ns": 10_000_000_000, "r_eci_x_m": 6123456.789012345,
                    "r_eci_y_m": -1234567.0625, "r_eci_z_m": 3.0e-300, "v_eci_x_mps": -0.0,
                    "v_eci_y_mps": 7450.123456789, "v_eci_z_mps": -1.5e-5},
        Apid.THRUSTER_STATUS: {"arc_index": 3, "t_start_ns": 123_456_789_012_345, "fired": 0,
                               "duration_s": 0.0},
        Apid.TC_SET_MODE: {"mode": 2},
        Apid.TC_REQUEST_TELEMETRY: {},
        Apid.TC_SHUTDOWN: {"key": packets.SHUTDOWN_KEY},
    }


def telemetry_fields() -> dict[Apid, dict]:
    tc = {name: 0 for name, _ in packets.LAYOUTS[Apid.THRUST_COMMAND]}
    tc.update({"echo_apid": 0x101, "echo_seq": 16383, "status": 0, "t_ns": 3_600_000_000_000,
               "next_event_ns": 2**63 - 1, "fire": 1, "impulsive": 0, "arc_index": 7,
               "maneuver": -1, "t_start_ns": 3_600_000_000_000, "duration_s": 612.25,
               "thrust_n": 0.05, "dir_r": 0.01, "dir_t": 0.9999, "dir_n": -0.002,
               "dv_r_mps": 0.0, "dv_t_mps": 2.5, "dv_n_mps": -0.125, "dv_corr_r_mps": 1e-9,
               "dv_corr_t_mps": -3.25e-3, "dv_corr_n_mps": 0.0})
    hk: dict = {}
    for k, (name, code) in enumerate(packets.LAYOUTS[Apid.HOUSEKEEPING]):
        hk[name] = (k * 1.25 - 7.0) if code == "d" else (k * 37) % (256 if code == "B" else 65536)
    hk.update({"echo_apid": 0x304, "status": 0, "mode": 1, "ekf_time_ns": -5,
               "next_event_ns": 2**62, "next_arc": -1, "blob_crc32": 0xCBF43926})
    return {Apid.THRUST_COMMAND: tc, Apid.HOUSEKEEPING: hk}


def vector(name: str, apid: Apid, fields: dict, seq: int, telecommand: bool = True,
           seq_flags: int = 3, extra: bytes = b"") -> dict:
    payload = packets.encode_payload(apid, fields) + extra
    raw = packets.encode_packet(apid, payload, seq, telecommand=telecommand, seq_flags=seq_flags)
    return {"name": name, "apid": int(apid), "telecommand": telecommand, "seq_flags": seq_flags,
            "seq_count": seq, "fields": fields, "extra_hex": extra.hex(), "hex": raw.hex()}


def build_vectors() -> dict:
    cfg, tgt = default_session()
    out = []
    for k, (apid, fields) in enumerate(tick_fields().items()):
        out.append(vector(apid.name.lower(), apid, fields, seq=k * 4099 % 16384))
    for apid, fields in telemetry_fields().items():
        out.append(vector(apid.name.lower(), apid, fields, seq=42, telecommand=False))
    out.append(vector("tc_load_config", Apid.TC_LOAD_CONFIG, cfg, seq=1))
    out.append(vector("tc_load_target", Apid.TC_LOAD_TARGET, tgt, seq=2))
    blob = bytes(range(7))
    out.append(vector("tc_blob_segment_first", Apid.TC_BLOB_SEGMENT,
                      {"total_size": 100, "offset": 0, "n": len(blob)}, seq=5, seq_flags=1,
                      extra=blob))
    good = bytes.fromhex(out[0]["hex"])
    bad_crc = good[:-1] + bytes([good[-1] ^ 0x01])
    bad_len = good[:5] + bytes([good[5] + 1]) + good[6:]
    nan_target = dict(tgt, tgt_a_m=math.nan)
    malformed = [
        {"name": "bad_crc", "hex": bad_crc.hex(), "status": "pkt_bad_crc"},
        {"name": "bad_length_field", "hex": bad_len.hex(), "status": "pkt_bad_length"},
        {"name": "truncated", "hex": good[:7].hex(), "status": "pkt_truncated"},
        {"name": "version_1", "hex": _recrc(bytes([good[0] | 0x20]) + good[1:]).hex(),
         "status": "pkt_bad_header"},
        {"name": "secondary_header_flag", "hex": _recrc(bytes([good[0] | 0x08]) + good[1:]).hex(),
         "status": "pkt_bad_header"},
    ]
    hostile = [
        {"name": "nan_target_a", "apid": int(Apid.TC_LOAD_TARGET),
         "hex": packets.encode_packet(Apid.TC_LOAD_TARGET,
                                      packets.encode_payload(Apid.TC_LOAD_TARGET, nan_target),
                                      3).hex()},
    ]
    return {
        "about": "HIL packet codec vectors, generated by tools/gen_hil_vectors.py from "
                 "ground/hil/packets.py; checked by core_cpp/tests/test_hil_codec.cpp and "
                 "tests/test_hil_packets.py. Layout: docs/packets.md.",
        "crc16_check": {"ascii": "123456789", "crc": 0x29B1},
        "packets": out,
        "malformed": malformed,
        "hostile": hostile,
    }


def _recrc(body_with_crc: bytes) -> bytes:
    body = body_with_crc[:-2]
    return body + packets.crc16_ccitt(body).to_bytes(2, "big")


def _nan_safe(doc: dict) -> str:
    return json.dumps(doc, indent=1, allow_nan=False) + "\n"


def fuzz_input(datagrams: list[bytes], fix_crc: bool) -> bytes:
    """The fuzz target's input format (core_cpp/fuzz/fuzz_packets.cpp)."""
    out = bytearray([1 if fix_crc else 0])
    for d in datagrams:
        out += len(d).to_bytes(2, "big") + d
    return bytes(out)


def session_datagrams() -> list[bytes]:
    cfg, tgt = default_session()
    seqs: dict[int, int] = {}

    def pkt(apid: Apid, fields: dict, flags: int = 3, extra: bytes = b"") -> bytes:
        s = seqs.get(apid, 0)
        seqs[apid] = s + 1
        return packets.encode_packet(apid, packets.encode_payload(apid, fields) + extra, s,
                                     seq_flags=flags)

    x = tgt["x0"]
    out = [pkt(Apid.TC_REQUEST_TELEMETRY, {}), pkt(Apid.TC_LOAD_CONFIG, cfg),
           pkt(Apid.TC_LOAD_TARGET, tgt), pkt(Apid.TC_SET_MODE, {"mode": 1}),
           pkt(Apid.TC_SET_MODE, {"mode": 2})]
    for k in range(1, 4):
        out.append(pkt(Apid.GNSS, {"t_ns": k * 10_000_000_000, "r_eci_x_m": x[0],
                                   "r_eci_y_m": x[1], "r_eci_z_m": x[2], "v_eci_x_mps": x[3],
                                   "v_eci_y_mps": x[4], "v_eci_z_mps": x[5]}))
    out.append(pkt(Apid.TIME_SYNC, {"t_ns": 40_000_000_000}))
    out.append(pkt(Apid.THRUSTER_STATUS, {"arc_index": 0, "t_start_ns": 0, "fired": 1,
                                          "duration_s": 1.0}))
    out.append(pkt(Apid.TC_SET_MODE, {"mode": 0}))
    out.append(pkt(Apid.TC_BLOB_SEGMENT, {"total_size": 8, "offset": 0, "n": 4}, 1, b"CCNN"))
    out.append(pkt(Apid.TC_BLOB_SEGMENT, {"total_size": 8, "offset": 4, "n": 4}, 2, b"\0\1\0\0"))
    out.append(pkt(Apid.TC_SHUTDOWN, {"key": packets.SHUTDOWN_KEY}))
    return out


def main() -> None:
    VECTORS.parent.mkdir(parents=True, exist_ok=True)
    VECTORS.write_text(_nan_safe(build_vectors()))
    CORPUS.mkdir(parents=True, exist_ok=True)
    session = session_datagrams()
    (CORPUS / "session").write_bytes(fuzz_input(session, fix_crc=False))
    (CORPUS / "session_fix_crc").write_bytes(fuzz_input(session, fix_crc=True))
    (CORPUS / "telemetry_only").write_bytes(fuzz_input(session[:1], fix_crc=False))
    # core_cpp/fuzz/fuzz_decoder.cpp: a mode octet (0: the CRC is left as it is) and one datagram
    DECODER_CORPUS.mkdir(parents=True, exist_ok=True)
    for k, d in enumerate(session):
        (DECODER_CORPUS / f"datagram_{k:02d}").write_bytes(bytes([0]) + d)
    print(f"wrote {VECTORS}, {len(list(CORPUS.iterdir()))} corpus files in {CORPUS} and "
          f"{len(session)} in {DECODER_CORPUS}")


if __name__ == "__main__":
    main()
