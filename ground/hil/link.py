"""The lockstep UDP link to ``cubecorr-fsw`` (docs/hil.md "Lockstep").

One request is in flight at a time: :meth:`Link.exchange` sends a packet and waits for the reply
that echoes its APID and sequence count. A lost request, a lost reply or a corrupted packet (the
FSW drops it silently) shows as a timeout; the same packet is sent again (same sequence count,
so the FSW answers a retransmission from its reply cache instead of running the tick twice)
with the timeout doubled, up to ``max_retries`` times. Then :class:`LinkError`: a dead link never
hangs the simulation. Replies to older requests (late duplicates) are counted and skipped.
"""

from __future__ import annotations

import select
import socket
import time
from dataclasses import dataclass, field

from ground.hil import packets
from ground.hil.faults import FaultInjector
from ground.hil.packets import Apid, PacketError


class LinkError(RuntimeError):
    """The FSW did not answer within the retry budget, or answered nonsense."""


@dataclass(frozen=True)
class LinkSettings:
    """Timeouts of the lockstep exchange [s]."""

    #: First reply timeout. A tick answers in tens of microseconds on loopback; a re-plan can
    #: take milliseconds, which only costs a retransmission answered from the FSW's cache.
    timeout_s: float = 0.002
    max_timeout_s: float = 0.25  #: cap of the doubling timeout
    max_retries: int = 30  #: then LinkError (about 6 s of silence with the defaults)


@dataclass
class LinkStats:
    sent: int = 0
    retransmissions: int = 0
    timeouts: int = 0
    replies: int = 0
    stale_replies: int = 0  #: replies to an older request
    bad_replies: int = 0  #: not a valid packet (CRC, length)


@dataclass
class Link:
    """A UDP socket to the FSW at ``address`` with per-APID sequence counts."""

    address: tuple[str, int]
    settings: LinkSettings = field(default_factory=LinkSettings)
    injector: FaultInjector | None = None
    stats: LinkStats = field(default_factory=LinkStats)

    def __post_init__(self) -> None:
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind(("127.0.0.1", 0))
        self._seq: dict[int, int] = {}

    def close(self) -> None:
        self._sock.close()

    def __enter__(self) -> Link:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def next_seq(self, apid: int) -> int:
        seq = self._seq.get(apid, 0)
        self._seq[apid] = (seq + 1) % packets.SEQ_MODULO
        return seq

    def send_raw(self, datagram: bytes) -> None:
        """Put bytes on the wire as they are (hostile-input tests; no fault injection)."""
        self._sock.sendto(datagram, self.address)

    def _send(self, datagram: bytes) -> None:
        wire = self.injector.outgoing(datagram) if self.injector is not None else [datagram]
        for d in wire:
            self._sock.sendto(d, self.address)
        self.stats.sent += 1

    def _receive(self, timeout_s: float) -> bytes | None:
        ready, _, _ = select.select([self._sock], [], [], timeout_s)
        if not ready:
            return None
        data = self._sock.recv(packets.MAX_PACKET_SIZE + 1)
        if self.injector is not None:
            return self.injector.incoming(data)
        return data

    def exchange(self, apid: int, payload: bytes, reply_apid: Apid,
                 seq_flags: int = 3, timeout_s: float | None = None) -> dict:
        """Send one packet and return the decoded payload of its reply."""
        seq = self.next_seq(apid)
        datagram = packets.encode_packet(apid, payload, seq, telecommand=True,
                                         seq_flags=seq_flags)
        return self.exchange_datagram(datagram, apid, seq, reply_apid, timeout_s)

    def exchange_datagram(self, datagram: bytes, apid: int, seq: int, reply_apid: Apid,
                          timeout_s: float | None = None) -> dict:
        timeout = self.settings.timeout_s if timeout_s is None else timeout_s
        for attempt in range(self.settings.max_retries + 1):
            if attempt > 0:
                self.stats.retransmissions += 1
            self._send(datagram)
            reply = self._await(apid, seq, reply_apid, timeout)
            if reply is not None:
                return reply
            self.stats.timeouts += 1
            timeout = min(2.0 * timeout, max(self.settings.max_timeout_s, timeout))
        raise LinkError(f"no reply from the FSW at {self.address[0]}:{self.address[1]} to APID "
                        f"{apid:#x} seq {seq} after {self.settings.max_retries} retries")

    def _await(self, apid: int, seq: int, reply_apid: Apid, timeout_s: float) -> dict | None:
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0.0:
                return None
            data = self._receive(left)
            if data is None:
                continue
            try:
                pkt = packets.decode_packet(data)
                if pkt.telecommand or pkt.apid not in (Apid.THRUST_COMMAND, Apid.HOUSEKEEPING):
                    raise PacketError(f"unexpected packet APID {pkt.apid:#x}")
                fields = packets.decode_payload(Apid(pkt.apid), pkt.payload)
            except (PacketError, ValueError):
                self.stats.bad_replies += 1
                continue
            if fields["echo_apid"] != apid or fields["echo_seq"] != seq:
                self.stats.stale_replies += 1
                continue
            if pkt.apid != reply_apid:
                self.stats.bad_replies += 1
                continue
            self.stats.replies += 1
            return fields
