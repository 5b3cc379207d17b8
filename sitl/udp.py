"""MAVLink over UDP for one simulated vehicle link, like one PX4 ``mavlink`` instance.

A link owns a non-blocking socket bound to its local port, sends telemetry to its target
address (and to any peer that spoke to it recently, so a GCS using ``udpout:`` to the
vehicle's port is answered), keeps its own MAVLink 2 sequence numbers, and batches the
messages of one simulation frame into as few datagrams as the MTU allows (as PX4 does).
Garbage and truncated datagrams are counted and dropped.
"""

from __future__ import annotations

import hashlib
import hmac
import logging
import socket
import time
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink

from groundstation.link.mav import fast_parse

log = logging.getLogger(__name__)

Address = tuple[str, int]
MAX_DATAGRAM_BYTES = 1472  # Ethernet MTU minus IP and UDP headers
PEER_TIMEOUT_S = 10.0


SIGNING_EPOCH_S = 1420070400  # 2015-01-01T00:00:00Z; MAVLink 2 signing timestamps count 10 us from here


def signing_timestamp() -> int:
    return int((time.time() - SIGNING_EPOCH_S) * 100_000)


def _refuse_unsigned(mav: mavlink.MAVLink, msg_id: int) -> bool:
    return False


NEW_STREAM_WINDOW = 6_000_000  # 60 s in signing ticks: how far behind a first-seen stream may be


class Parser(mavlink.MAVLink):
    """pymavlink's parser with the signature checked before its timestamp is believed.

    pymavlink stores a stream's timestamp before it compares the signature, so one forged packet
    carrying a far-future timestamp makes every later genuine packet of that stream look
    replayed. Here the hash comes first and only a good packet moves the stream's timestamp.
    Replays (a timestamp not newer than the stream's last) are counted in ``replayed``.
    """

    def __init__(self, sysid: int, compid: int) -> None:
        super().__init__(None, srcSystem=sysid, srcComponent=compid)
        self.robust_parsing = True
        self.replayed = 0

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        key = self.signing.secret_key
        assert key is not None
        if not hmac.compare_digest(hashlib.sha256(key + bytes(msgbuf[:-6])).digest()[:6], bytes(msgbuf[-6:])):
            return False
        stamp = int.from_bytes(msgbuf[-12:-6], "little")
        stream = (msgbuf[-13], srcSystem, srcComponent)
        last = self.signing.stream_timestamps.get(stream)
        stale = stamp <= last if last is not None else stamp + NEW_STREAM_WINDOW < self.signing.timestamp
        if stale:
            self.replayed += 1
            return False
        self.signing.stream_timestamps[stream] = stamp
        self.signing.timestamp = max(self.signing.timestamp, stamp)
        return True

    def discard_partial(self) -> bool:
        """Drop a frame left incomplete at the end of a datagram; True if there was one.

        Over UDP a frame never continues in the next datagram: kept, the stub would swallow
        the start of the next (good) datagram.
        """
        if self.buf_len() == 0:
            return False
        self.buf = bytearray()
        self.buf_index = 0
        self.expected_length = mavlink.HEADER_LEN_V1 + 2
        return True


@dataclass
class LinkCounters:
    rx_datagrams: int = 0
    rx_messages: int = 0
    rx_bad: int = 0  # not a MAVLink frame: bad prefix, length, CRC or flags, or truncated
    rx_unknown: int = 0  # a well-framed message id this dialect does not know (its CRC cannot be checked)
    rx_foreign: int = 0  # addressed to another system
    rx_bad_signature: int = 0  # signed with another key, or replayed (old timestamp)
    rx_replayed: int = 0  # of rx_bad_signature: a good signature with a timestamp already seen
    rx_unsigned: int = 0  # unsigned while signing is required
    tx_messages: int = 0
    tx_datagrams: int = 0
    tx_errors: int = 0

    @property
    def rx_dropped(self) -> int:
        """Every packet refused: bad frames, unknown ids, bad signatures and unsigned."""
        return self.rx_bad + self.rx_unknown + self.rx_bad_signature + self.rx_unsigned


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
        self._parsers: dict[Address, Parser] = {}
        # One signing state for every sender: replay protection is per (link id, system,
        # component) stream, so a packet captured from the GCS is old from any address.
        self._signing = mavlink.MAVLinkSigning()
        if self.signing_key is not None:
            self._signing.secret_key = self.signing_key
            self._signing.timestamp = signing_timestamp()
            self._signing.allow_unsigned_callback = _refuse_unsigned
        self.now_s = 0.0  # simulation time of the frame being sent, set by the owner

    def fileno(self) -> int:
        return self.sock.fileno()

    def _parser(self, addr: Address) -> Parser:
        parser = self._parsers.get(addr)
        if parser is None:
            if len(self._parsers) > 64:  # bound memory under address spoofing
                self._parsers.clear()
            parser = Parser(self.sysid, 1)
            parser.signing = self._signing
            self._parsers[addr] = parser
        return parser

    def receive(self) -> list[tuple[mavlink.MAVLink_message, Address]]:
        """Drain the socket; returns the well-formed messages with their sender address."""
        out: list[tuple[mavlink.MAVLink_message, Address]] = []
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                # ICMP port unreachable from an earlier send; nothing to read.
                continue
            out.extend(self.accept(data, addr))
        return out

    def accept(self, data: bytes, addr: Address) -> list[tuple[mavlink.MAVLink_message, Address]]:
        """Parse one datagram from ``addr``: its well-formed messages; everything else is counted."""
        self.counters.rx_datagrams += 1
        parser = self._parser(addr)
        # Setpoints and most commands are plain, unsigned frames: decoded with structs, exactly
        # as pymavlink would (a quarter of the simulator's time at 256 vehicles went to
        # pymavlink's byte-wise parser); anything else takes pymavlink's path below.
        fast = fast_parse(parser, data)
        if fast is not None:
            self.counters.rx_messages += len(fast)
            if fast:
                self.peers[addr] = self.now_s
            return [(msg, addr) for msg in fast]
        signing = parser.signing
        bad_sig, rejected, replayed = signing.badsig_count, signing.reject_count, parser.replayed
        try:
            msgs = parser.parse_buffer(data) or []
        except Exception:  # pymavlink raises on some malformed input even when robust
            self.counters.rx_bad += 1
            self._parsers.pop(addr, None)
            return []
        if parser.discard_partial():
            self.counters.rx_bad += 1
        refused = signing.reject_count - rejected  # each one also came back as BAD_DATA
        if refused:
            bad = signing.badsig_count - bad_sig
            self.counters.rx_bad_signature += bad
            self.counters.rx_replayed += parser.replayed - replayed
            self.counters.rx_unsigned += refused - bad
        out: list[tuple[mavlink.MAVLink_message, Address]] = []
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                if refused:
                    refused -= 1
                else:
                    self.counters.rx_bad += 1
                continue
            if isinstance(msg, mavlink.MAVLink_unknown):
                self.counters.rx_unknown += 1  # neither its CRC nor its signature was checked
                continue
            self.counters.rx_messages += 1
            out.append((msg, addr))
        if out:
            self.peers[addr] = self.now_s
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
