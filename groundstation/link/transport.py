"""Byte transports behind a pymavlink-style connection string.

``udpin:HOST:PORT`` (also ``udp:``) listens and answers every peer at its own address;
``udpout:HOST:PORT`` sends to one address; ``tcp:HOST:PORT``, ``tcpin:HOST:PORT`` and serial
``DEVICE,BAUD`` go through pymavlink's mavutil file objects. Everything is non-blocking so
an asyncio loop can watch the file descriptor.
"""

from __future__ import annotations

import contextlib
import os
import socket
from dataclasses import dataclass
from typing import Any, Protocol

Address = tuple[str, int] | None
READ_LIMIT = 64  # datagrams per read of a UDP transport (64 vehicles' 20 ms telemetry: about 1 ms of work)


class LinkError(Exception):
    """A connection string that cannot be opened; the message says which and why."""


class Transport(Protocol):
    url: str
    datagrams: bool  # True: every read is whole datagrams (a frame never continues in the next)

    def fileno(self) -> int: ...

    def read(self) -> list[tuple[bytes, Address]]: ...

    def write(self, data: bytes, addr: Address) -> None: ...

    def peers(self) -> list[Address]: ...

    def close(self) -> None: ...


def _host_port(url: str, rest: str) -> tuple[str, int]:
    host, sep, port = rest.rpartition(":")
    if not sep or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise LinkError(f"{url}: expected HOST:PORT after the scheme")
    return host or "0.0.0.0", int(port)


@dataclass
class _UdpCounters:
    tx_errors: int = 0


class UdpTransport:
    """A UDP socket; listening (``udpin``) or sending to a fixed address (``udpout``)."""

    datagrams = True

    def __init__(self, url: str, listen: bool, host: str, port: int) -> None:
        self.url = url
        self.listen = listen
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.sock.setblocking(False)
        self._peers: dict[tuple[str, int], None] = {}
        self.counters = _UdpCounters()
        try:
            if listen:
                self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                self.sock.bind((host, port))
                self.target: tuple[str, int] | None = None
            else:
                self.sock.bind(("0.0.0.0", 0))
                self.target = (socket.gethostbyname(host), port)
                self._peers[self.target] = None
        except OSError as exc:
            self.sock.close()
            raise LinkError(f"{url}: cannot open ({exc.strerror})") from None

    def fileno(self) -> int:
        return self.sock.fileno()

    def read(self) -> list[tuple[bytes, Address]]:
        """The datagrams waiting, up to ``READ_LIMIT`` of them: the descriptor stays readable for
        the rest, and the event loop comes back to it after its timers. Draining it whole kept the
        loop here while hundreds of vehicles kept sending (a control tick waited behind it)."""
        out: list[tuple[bytes, Address]] = []
        while len(out) < READ_LIMIT:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:
                continue  # ICMP unreachable from an earlier send
            if self.listen:
                self._peers[addr] = None
            out.append((data, addr))
        return out

    def write(self, data: bytes, addr: Address) -> None:
        dests = [addr] if addr is not None else list(self._peers)
        for dest in dests:
            try:
                self.sock.sendto(data, dest)
            except OSError:
                self.counters.tx_errors += 1

    def peers(self) -> list[Address]:
        return list(self._peers)

    def close(self) -> None:
        self.sock.close()


class MavutilTransport:
    """TCP client/server or serial through pymavlink's mavutil (bytes only; we parse)."""

    datagrams = False

    def __init__(self, url: str, device: str, **kwargs: Any) -> None:
        os.environ.setdefault("MAVLINK20", "1")
        from pymavlink import mavutil

        self.url = url
        try:
            self.file = mavutil.mavlink_connection(device, autoreconnect=True, **kwargs)
        except Exception as exc:  # mavutil raises bare exceptions for bad devices
            raise LinkError(f"{url}: cannot open ({exc})") from None

    def fileno(self) -> int:
        return int(self.file.fd)

    def read(self) -> list[tuple[bytes, Address]]:
        try:
            data = self.file.recv(65535)
        except (BlockingIOError, InterruptedError):
            return []
        except OSError:
            return []
        return [(bytes(data), None)] if data else []

    def write(self, data: bytes, addr: Address) -> None:
        with contextlib.suppress(OSError):
            self.file.write(data)

    def peers(self) -> list[Address]:
        return [None]

    def close(self) -> None:
        self.file.close()


def open_transport(url: str) -> Transport:
    """Open a pymavlink-style connection string."""
    scheme, sep, rest = url.partition(":")
    if sep and scheme in ("udpin", "udp"):
        return UdpTransport(url, True, *_host_port(url, rest))
    if sep and scheme == "udpout":
        return UdpTransport(url, False, *_host_port(url, rest))
    if sep and scheme in ("tcp", "tcpin"):
        _host_port(url, rest)
        return MavutilTransport(url, url)
    device, comma, baud = url.partition(",")
    if comma and baud.isdigit() and device:
        return MavutilTransport(url, device, baud=int(baud))
    if url.startswith("/dev/") or url.upper().startswith("COM"):
        return MavutilTransport(url, url, baud=57600)
    raise LinkError(f"{url}: expected udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT or DEVICE,BAUD")
