"""One MAVLink connection of the ground station: framing, identity, signing, tlog, counters.

Each source address gets its own parser, so packets from different vehicles never interleave
inside one parser; every packet in and out goes to the session tlog.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

from groundstation.link.mav import Message, Parser, fast_parse, mavlink, new_mav, new_signing
from groundstation.link.tlog import TlogWriter
from groundstation.link.transport import Address, Transport, open_transport

log = logging.getLogger(__name__)

MAX_PARSERS = 1024


@dataclass
class ConnectionCounters:
    rx_bytes: int = 0
    rx_messages: int = 0
    rx_bad: int = 0  # not a MAVLink frame: bad prefix, length, CRC or flags, or truncated
    rx_unknown: int = 0  # a well-framed message id the dialect does not know (CRC unchecked): dropped
    rx_bad_signature: int = 0  # signed with another key, or replayed (old timestamp)
    rx_replayed: int = 0  # of rx_bad_signature: a good signature with a timestamp already seen
    rx_unsigned: int = 0  # unsigned while this station has a signing key
    tx_messages: int = 0

    @property
    def rx_dropped(self) -> int:
        """Every packet refused: bad frames, unknown ids, bad signatures and unsigned."""
        return self.rx_bad + self.rx_unknown + self.rx_bad_signature + self.rx_unsigned


class Connection:
    def __init__(
        self,
        url: str,
        sysid: int = 255,
        compid: int = 190,
        signing_key: bytes | None = None,
        tlog: TlogWriter | None = None,
        transport: Transport | None = None,
    ) -> None:
        self.url = url
        self.transport = transport or open_transport(url)
        self.sysid, self.compid = sysid, compid
        self.signing_key = signing_key
        self.mav = new_mav(sysid, compid, signing_key)
        self.tlog = tlog
        self.counters = ConnectionCounters()
        self._parsers: dict[Address, Parser] = {}
        # One signing state for every sender: replay protection is per (link id, system,
        # component) stream, so a packet captured from a vehicle is old from any address.
        self._signing = new_signing(signing_key)
        self._datagrams = self.transport.datagrams
        self.on_message: Callable[[Connection, Address, Message], None] | None = None
        self.network = 0  # the MAVLink network this connection is on (see ids)

    def fileno(self) -> int:
        return self.transport.fileno()

    def _parser(self, addr: Address) -> Parser:
        parser = self._parsers.get(addr)
        if parser is None:
            if len(self._parsers) >= MAX_PARSERS:
                self._parsers.clear()
            parser = new_mav(self.sysid, self.compid, self.signing_key, signing=self._signing)
            self._parsers[addr] = parser
        return parser

    def poll(self) -> int:
        """Read and dispatch everything waiting; returns the number of messages."""
        return sum(self.feed(data, addr) for data, addr in self.transport.read())

    def feed(self, data: bytes, addr: Address) -> int:
        """Parse and dispatch bytes from ``addr``; returns the number of messages, counts the rest."""
        self.counters.rx_bytes += len(data)
        parser = self._parser(addr)
        if self._datagrams:
            fast = fast_parse(parser, data)
            if fast is not None:
                return self._dispatch(addr, fast)
        signing = parser.signing
        bad_sig, rejected, replayed = signing.badsig_count, signing.reject_count, parser.replayed
        try:
            msgs = parser.parse_buffer(data) or []
        except Exception:  # pymavlink raises on some malformed input even when robust
            self.counters.rx_bad += 1
            self._parsers.pop(addr, None)
            return 0
        if self._datagrams and parser.discard_partial():
            self.counters.rx_bad += 1
        refused = signing.reject_count - rejected  # each one also came back as BAD_DATA
        if refused:
            bad = signing.badsig_count - bad_sig
            self.counters.rx_bad_signature += bad
            self.counters.rx_replayed += parser.replayed - replayed
            self.counters.rx_unsigned += refused - bad
        good: list[Message] = []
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
            good.append(msg)
        return self._dispatch(addr, good)

    def _dispatch(self, addr: Address, msgs: list[Message]) -> int:
        for msg in msgs:
            self.counters.rx_messages += 1
            if self.tlog is not None:
                self.tlog.write(bytes(msg.get_msgbuf()))
            if self.on_message is not None:
                try:
                    self.on_message(self, addr, msg)
                except Exception:
                    log.exception("%s: handling %s failed", self.url, msg.get_type())
        return len(msgs)

    def send(self, msg: Message, addr: Address = None) -> None:
        """Encode with this connection's sequence numbers and send (to every peer if addr is None)."""
        self.send_packed(bytes(msg.pack(self.mav)), addr)

    def send_packed(self, buf: bytes, addr: Address = None) -> None:
        """Send a packet packed with this connection's encoder at its current sequence number."""
        self.mav.seq = (self.mav.seq + 1) % 256  # pack() stamps the sequence, send() would advance it
        self.counters.tx_messages += 1
        self.transport.write(buf, addr)  # on the wire first, then in the log
        if self.tlog is not None:
            self.tlog.write(buf)

    def peers(self) -> list[Address]:
        return self.transport.peers()

    def close(self) -> None:
        self.transport.close()
