"""The Python HIL codec (ground/hil/packets.py, spacepackets + fastcrc) against the shared
vectors tests/data/ccsds_vectors.json, which core_cpp/tests/test_hil_codec.cpp checks against
the C++ codec: both sides produce and accept the same bytes. The CRC is also checked against an
independent bit-by-bit CRC-16/CCITT written here from its definition."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from spacepackets.ccsds.spacepacket import SpacePacketHeader

from ground.hil import packets
from ground.hil.packets import Apid, PacketError

VECTORS = json.loads((Path(__file__).parent / "data" / "ccsds_vectors.json").read_text())


def crc16_bitwise(data: bytes) -> int:
    """CRC-16/CCITT-FALSE from its definition: poly 0x1021, init 0xFFFF, MSB first."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


def test_crc_check_value_and_independent_reference():
    assert packets.crc16_ccitt(b"123456789") == 0x29B1 == VECTORS["crc16_check"]["crc"]
    for v in VECTORS["packets"]:
        raw = bytes.fromhex(v["hex"])
        assert crc16_bitwise(raw[:-2]) == int.from_bytes(raw[-2:], "big"), v["name"]


@pytest.mark.parametrize("vec", VECTORS["packets"], ids=lambda v: v["name"])
def test_vectors_encode_and_decode(vec):
    apid = Apid(vec["apid"])
    extra = bytes.fromhex(vec["extra_hex"])
    payload = packets.encode_payload(apid, vec["fields"]) + extra
    raw = packets.encode_packet(apid, payload, vec["seq_count"], telecommand=vec["telecommand"],
                                seq_flags=vec["seq_flags"])
    assert raw.hex() == vec["hex"]
    pkt = packets.decode_packet(bytes.fromhex(vec["hex"]))
    assert (pkt.apid, pkt.seq_count, pkt.seq_flags, pkt.telecommand) == (
        vec["apid"], vec["seq_count"], vec["seq_flags"], vec["telecommand"])
    # spacepackets agrees on the primary header.
    hdr = SpacePacketHeader.unpack(raw[:6])
    assert hdr.apid == vec["apid"] and hdr.packet_len == len(raw)
    fields = packets.decode_payload(apid, pkt.payload[:len(pkt.payload) - len(extra)])
    for name, want in vec["fields"].items():
        got = fields[name]
        if isinstance(want, float):
            assert math.copysign(1.0, got) == math.copysign(1.0, want) and got == want, name
        else:
            assert got == want, name


@pytest.mark.parametrize("vec", VECTORS["malformed"], ids=lambda v: v["name"])
def test_malformed_vectors_are_refused(vec):
    reason = {"pkt_bad_crc": "CRC", "pkt_bad_length": "length", "pkt_truncated": "truncated",
              "pkt_bad_header": "header"}[vec["status"]]
    with pytest.raises(PacketError, match=reason):
        packets.decode_packet(bytes.fromhex(vec["hex"]))


def test_every_apid_has_a_vector_and_the_sizes_of_docs_packets_md():
    assert {v["apid"] for v in VECTORS["packets"]} == {int(a) for a in Apid}
    assert packets.payload_size(Apid.GNSS) == 56
    assert packets.payload_size(Apid.THRUST_COMMAND) == 127
    assert packets.payload_size(Apid.HOUSEKEEPING) == 401
    assert packets.payload_size(Apid.TC_LOAD_TARGET) == 832
    assert packets.payload_size(Apid.TC_LOAD_CONFIG) == 444


def test_payload_length_is_exact():
    good = packets.encode_payload(Apid.TIME_SYNC, {"t_ns": 5})
    with pytest.raises(ValueError, match="8 octets"):
        packets.decode_payload(Apid.TIME_SYNC, good + b"\0")
