"""Scripted vehicles and a scripted ground station on real loopback UDP, with the fault proxy
between them: every datagram carries one numbered message, so what arrives can be checked
against what the proxy says it did."""

from __future__ import annotations

import selectors
import socket
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink

from tools.faultproxy import FaultPlan, FaultProxy

Address = tuple[str, int]


@dataclass
class Arrival:
    t: float
    addr: Address
    msg: mavlink.MAVLink_message


@dataclass
class Rig:
    plan: FaultPlan
    sysids: Iterable[int] = (1, 2, 3)
    reorder_hold_s: float = 0.2
    record: bool = False
    to_gs: list[Arrival] = field(default_factory=list)
    to_vehicle: dict[int, list[Arrival]] = field(default_factory=dict)
    bad: list[tuple[str, str]] = field(default_factory=list)  # (where, reason) of BAD_DATA
    sent_at: dict[tuple[int, int], float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.gs = self._socket()
        self.proxy = FaultProxy(("127.0.0.1", 0), self.gs.getsockname(), self.plan,
                                reorder_hold_s=self.reorder_hold_s, record=self.record)  # fmt: skip
        self.vehicles = {s: self._socket() for s in self.sysids}
        self.to_vehicle = {s: [] for s in self.vehicles}
        self.mavs = {s: mavlink.MAVLink(None, srcSystem=s, srcComponent=1) for s in self.vehicles}
        self.gs_mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self._parsers: dict[tuple[str, Address], mavlink.MAVLink] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._receive, daemon=True)

    @staticmethod
    def _socket() -> socket.socket:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        s.bind(("127.0.0.1", 0))
        s.setblocking(False)
        return s

    def __enter__(self) -> Rig:
        self.proxy.start()
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.proxy.stop()
        for s in (self.gs, *self.vehicles.values()):
            s.close()

    # ---- receiving -------------------------------------------------------------------------
    def _receive(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self.gs, selectors.EVENT_READ, "gs")
        for sysid, s in self.vehicles.items():
            sel.register(s, selectors.EVENT_READ, sysid)
        while not self._stop.is_set():
            for key, _ in sel.select(0.05):
                sock: socket.socket = key.fileobj  # type: ignore[assignment]
                while True:
                    try:
                        data, addr = sock.recvfrom(65535)
                    except BlockingIOError:
                        break
                    now = time.monotonic()
                    where = "gs" if key.data == "gs" else f"vehicle {key.data}"
                    parser = self._parsers.get((where, addr))
                    if parser is None:
                        parser = self._parsers[(where, addr)] = mavlink.MAVLink(None)
                        parser.robust_parsing = True
                    with self._lock:
                        for msg in parser.parse_buffer(data) or []:
                            if msg.get_type() == "BAD_DATA":
                                self.bad.append((where, str(msg.reason)))
                            elif key.data == "gs":
                                self.to_gs.append(Arrival(now, addr, msg))
                            else:
                                self.to_vehicle[key.data].append(Arrival(now, addr, msg))
        sel.close()

    def arrivals(self, sysid: int | None = None) -> list[Arrival]:
        with self._lock:
            return [a for a in self.to_gs if sysid is None or a.msg.get_srcSystem() == sysid]

    def indices(self, sysid: int) -> list[int]:
        """The numbers of the vehicle's messages in the order they reached the ground station."""
        return [a.msg.time_boot_ms for a in self.arrivals(sysid) if a.msg.get_type() == "LOCAL_POSITION_NED"]

    def wait(self, predicate: Callable[[], bool], timeout_s: float = 10.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not predicate():
            if time.monotonic() > deadline:
                raise AssertionError(f"not within {timeout_s} s")
            time.sleep(0.01)

    def settle(self, direction: str, expect_in: dict[int, int], count: Callable[[int], int] | None = None) -> None:
        """Wait until the proxy has taken in what was sent and sent it on, and it has arrived
        (``count(sysid)``: what arrived of a vehicle's, at least what the proxy sent)."""
        for sysid, n in expect_in.items():
            self.wait(lambda s=sysid, n=n: self.proxy.counters(direction, s).datagrams >= n)
        self.wait(lambda: self.proxy.pending() == 0)
        if count is not None:
            for sysid in expect_in:
                self.wait(lambda s=sysid: count(s) >= self.proxy.counters(direction, s).sent)
        time.sleep(0.1)  # nothing more is on its way

    # ---- sending ---------------------------------------------------------------------------
    def vehicle_packet(self, sysid: int, index: int) -> bytes:
        mav = self.mavs[sysid]
        buf = bytes(mav.local_position_ned_encode(index, 1.0, 2.0, -3.0, 0.0, 0.0, 0.0).pack(mav))
        mav.seq = (mav.seq + 1) % 256
        return buf

    def send_from(self, sysid: int, count: int, start: int = 0, gap_s: float = 0.0005) -> None:
        """``count`` datagrams, each one LOCAL_POSITION_NED numbered in time_boot_ms."""
        for k in range(start, start + count):
            self.sent_at[(sysid, k)] = time.monotonic()
            self.vehicles[sysid].sendto(self.vehicle_packet(sysid, k), self.proxy.listen)
            if gap_s:
                time.sleep(gap_s)

    def send_raw_from(self, sysid: int, data: bytes) -> None:
        self.vehicles[sysid].sendto(data, self.proxy.listen)

    def gs_address_of(self, sysid: int) -> Address:
        """Where the ground station hears the vehicle (its proxy session)."""
        for a in self.arrivals(sysid):
            return a.addr
        raise AssertionError(f"vehicle {sysid} never reached the ground station")

    def gs_send(self, addr: Address, msg: mavlink.MAVLink_message) -> None:
        self.gs.sendto(bytes(msg.pack(self.gs_mav)), addr)
        self.gs_mav.seq = (self.gs_mav.seq + 1) % 256
