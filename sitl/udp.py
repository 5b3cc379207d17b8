"""MAVLink over UDP for one simulated vehicle link, like one PX4 ``mavlink`` instance.

A link owns a non-blocking socket bound to its local port, sends telemetry to its target
address (and to any peer that spoke to it recently, so a GCS using ``udpout:`` to the
vehicle's port is answered), keeps its own MAVLink 2 sequence numbers, and batches the
messages of one simulation frame into as few datagrams as the MTU allows (as PX4 does).
Garbage and truncated datagrams are counted and dropped.
"""

from __future__ import annotations

import logging
import socket
import time
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink

log = logging.getLogger(__name__)

Address = tuple[str, int]
MAX_DATAGRAM_BYTES = 1472  # Ethernet MTU minus IP and UDP headers
PEER_TIMEOUT_S = 10.0


SIGNING_EPOCH_S = 1420070400  # 2015-01-01T00:00:00Z; MAVLink 2 signing timestamps count 10 us from here


def signing_timestamp() -> int:
    return int((time.time() - SIGNING_EPOCH_S) * 100_000)


def _refuse_unsigned(mav: mavlink.MAVLink, msg_id: int) -> bool:
    return False


@dataclass
class LinkCounters:
    rx_datagrams: int = 0
    rx_messages: int = 0
    rx_bad: int = 0
    rx_foreign: int = 0  # addressed to another system
    rx_bad_signature: int = 0  # signed with another key, or replayed (old timestamp)
    rx_unsigned: int = 0  # unsigned while signing is required
    tx_messages: int = 0
    tx_datagrams: int = 0
    tx_errors: int = 0


@dataclass
class UdpLink:
    """One vehicle's MAVLink channel on one UDP socket."""

    name: str
    sysid: int
    bind: Address
    target: Address
    counters: LinkCounters = field(default_factory=LinkCounters)
    signing_key: bytes | None = None
    link_id: int = 0

    def __post_init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
        self.sock.setblocking(False)
        self.sock.bind(self.bind)
        self.local_port = int(self.sock.getsockname()[1])
        self.mav = mavlink.MAVLink(None, srcSystem=self.sysid, srcComponent=1)
        if self.signing_key is not None:
            self.mav.signing.secret_key = self.signing_key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = self.link_id
            self.mav.signing.timestamp = signing_timestamp()
        self.peers: dict[Address, float] = {}
        self._out: list[bytes] = []
        self._out_bytes = 0
        self._parsers: dict[Address, mavlink.MAVLink] = {}
        self.now_s = 0.0  # simulation time of the frame being sent, set by the owner

    def fileno(self) -> int:
        return self.sock.fileno()

    def _parser(self, addr: Address) -> mavlink.MAVLink:
        parser = self._parsers.get(addr)
        if parser is None:
            if len(self._parsers) > 64:  # bound memory under address spoofing
                self._parsers.clear()
            parser = mavlink.MAVLink(None, srcSystem=self.sysid, srcComponent=1)
            parser.robust_parsing = True
            if self.signing_key is not None:
                parser.signing.secret_key = self.signing_key
                parser.signing.timestamp = signing_timestamp()
                parser.signing.allow_unsigned_callback = _refuse_unsigned
            self._parsers[addr] = parser
        return parser

    def receive(self) -> list[tuple[mavlink.MAVLink_message, Address]]:
        """Drain the socket; returns the well-formed messages with their sender address."""
        now_s = self.now_s
        out: list[tuple[mavlink.MAVLink_message, Address]] = []
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                # ICMP port unreachable from an earlier send; nothing to read.
                continue
            self.counters.rx_datagrams += 1
            parser = self._parser(addr)
            bad_sig, rejected = parser.signing.badsig_count, parser.signing.reject_count
            try:
                msgs = parser.parse_buffer(data) or []
            except Exception:  # pymavlink raises on some malformed input even when robust
                self.counters.rx_bad += 1
                self._parsers.pop(addr, None)
                continue
            if self.signing_key is not None:
                bad = parser.signing.badsig_count - bad_sig
                self.counters.rx_bad_signature += bad
                self.counters.rx_unsigned += parser.signing.reject_count - rejected - bad
            good = False
            for msg in msgs:
                if msg.get_type() == "BAD_DATA":
                    self.counters.rx_bad += 1
                    continue
                good = True
                self.counters.rx_messages += 1
                out.append((msg, addr))
            if good:
                self.peers[addr] = now_s
        return out

    def _pack(self, msg: mavlink.MAVLink_message) -> bytes:
        # pymavlink's pack() stamps the link's sequence number but only send() advances it.
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return bytes(buf)

    def queue(self, msg: mavlink.MAVLink_message) -> None:
        """Encode now (sequence number of this link) and send with the frame's batch."""
        buf = self._pack(msg)
        if self._out_bytes + len(buf) > MAX_DATAGRAM_BYTES:
            self.flush()
        self._out.append(buf)
        self._out_bytes += len(buf)
        self.counters.tx_messages += 1

    def destinations(self) -> list[Address]:
        now_s = self.now_s
        stale = [a for a, t in self.peers.items() if now_s - t > PEER_TIMEOUT_S]
        for a in stale:
            del self.peers[a]
        dests = [self.target]
        dests.extend(a for a in self.peers if a != self.target)
        return dests

    def flush(self) -> None:
        if not self._out:
            return
        data = b"".join(self._out)
        self._out.clear()
        self._out_bytes = 0
        for dest in self.destinations():
            try:
                self.sock.sendto(data, dest)
                self.counters.tx_datagrams += 1
            except OSError:
                self.counters.tx_errors += 1

    def reply(self, msg: mavlink.MAVLink_message, addr: Address) -> None:
        """Answer a request: with the batch when the requester is a destination, else directly."""
        if addr == self.target or addr in self.peers:
            self.queue(msg)
            return
        try:
            self.sock.sendto(self._pack(msg), addr)
            self.counters.tx_messages += 1
            self.counters.tx_datagrams += 1
        except OSError:
            self.counters.tx_errors += 1

    def close(self) -> None:
        self.sock.close()
