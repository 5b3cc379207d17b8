"""A fault-injecting UDP proxy for MAVLink between a ground station and its vehicles.

The vehicles send to the proxy's listen address (the SITL's ``--gcs-port``); the proxy keeps one
socket per vehicle address towards the ground station (a NAT, so the ground station still sees
every vehicle at an address of its own and answers it there) and carries the replies back. On
the way it applies loss, delay, jitter, duplication, reordering, corruption and partitions, per
direction and per vehicle:

- ``to_gs`` (vehicle to ground station): the vehicle is the system id in each MAVLink header;
- ``to_vehicle``: the message's ``target_system``; messages without one (heartbeats) or addressed
  to everyone belong to the vehicle whose address they are sent to.

A datagram may carry several MAVLink packets (the SITL batches a frame's messages as PX4 does);
it is split into one datagram per vehicle, in order, and each of those is one decision. Every
decision draws the same seven numbers from a generator of its own direction and vehicle, seeded
from the proxy's seed, so the k-th datagram of a stream meets the same fate whatever the other
streams do. The proxy runs on its own thread, stops cleanly (and by itself after
``max_runtime_s``), and counts what it did per direction and vehicle.

    python tools/faultproxy.py --listen 127.0.0.1:14550 --forward 127.0.0.1:14560 --loss 0.3 \\
        --delay 0.1 --vehicle 3:loss=1 --partition 2@10+5 --seed 7 --duration 60 --stats s.json

Faults: ``loss``, ``duplicate``, ``reorder``, ``corrupt`` are probabilities per datagram;
``delay`` and ``jitter`` seconds (each datagram waits ``delay`` plus a uniform draw within
``+-jitter``, never less than nothing; datagrams overtake one another when the jitter exceeds
their spacing). A reordered datagram is held back until the next datagram of its stream has gone
out (at most ``reorder_hold_s``), then sent: one inversion each. A corrupted datagram has one byte
of one packet's payload or checksum flipped, which the receiver's MAVLink CRC rejects (the header
is left alone, so the receiver's framing stays in step). Partitions drop everything of a vehicle
(or of all vehicles) in one or both directions from ``start_s`` for ``duration_s`` after the proxy
started.
"""

from __future__ import annotations

import argparse
import contextlib
import heapq
import itertools
import json
import random
import re
import selectors
import socket
import struct
import sys
import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from groundstation.cliutil import OneLineParser

Address = tuple[str, int]
TO_GS = "to_gs"
TO_VEHICLE = "to_vehicle"
DIRECTIONS = (TO_GS, TO_VEHICLE)
UNKNOWN = 0  # the "vehicle" of bytes no system id can be read from
MAGIC_V1, MAGIC_V2 = 0xFE, 0xFD
SIGNED = 0x01
SIGNATURE_LEN = 13


# ---- MAVLink framing ---------------------------------------------------------------------


def _target_offsets() -> dict[int, int]:
    """Wire offset of ``target_system`` in the payload, for every message that has one."""
    out: dict[int, int] = {}
    for msg_id, cls in mavlink.mavlink_map.items():
        if "target_system" not in cls.ordered_fieldnames:
            continue
        tokens = re.findall(r"\d*[a-zA-Z?]", cls.unpacker.format[1:])
        k = cls.ordered_fieldnames.index("target_system")
        out[msg_id] = struct.calcsize("<" + "".join(tokens[:k]))
    return out


TARGET_OFFSET = _target_offsets()


@dataclass(frozen=True)
class Packet:
    """One MAVLink frame inside a datagram (``sysid`` None: bytes that are not a whole frame)."""

    start: int
    end: int
    sysid: int | None = None
    msg_id: int = -1
    target: int | None = None  # target_system, when the message has one (0 when truncated away)
    body: tuple[int, int] = (0, 0)  # payload and checksum: where corruption may flip a byte


def split_packets(data: bytes) -> list[Packet]:
    """Frame a datagram into MAVLink 1/2 packets; anything else becomes an unattributed chunk."""
    out: list[Packet] = []
    i, n, junk = 0, len(data), -1
    while i < n:
        magic = data[i]
        if magic in (MAGIC_V1, MAGIC_V2) and i + 1 < n:
            plen = data[i + 1]
            if magic == MAGIC_V2:
                hdr = 10
                total = hdr + plen + 2 + (SIGNATURE_LEN if i + 2 < n and data[i + 2] & SIGNED else 0)
            else:
                hdr = 6
                total = hdr + plen + 2
            if i + total <= n:
                if junk >= 0:
                    out.append(Packet(junk, i))
                    junk = -1
                if magic == MAGIC_V2:
                    sysid, msg_id = data[i + 5], int.from_bytes(data[i + 7 : i + 10], "little")
                else:
                    sysid, msg_id = data[i + 3], data[i + 5]
                target = None
                off = TARGET_OFFSET.get(msg_id)
                if off is not None:
                    target = data[i + hdr + off] if off < plen else 0
                out.append(Packet(i, i + total, sysid, msg_id, target, (i + hdr, i + hdr + plen + 2)))
                i += total
                continue
        if junk < 0:
            junk = i
        i += 1
    if junk >= 0:
        out.append(Packet(junk, n))
    return out


# ---- what to do --------------------------------------------------------------------------


@dataclass(frozen=True)
class Faults:
    loss: float = 0.0
    delay_s: float = 0.0
    jitter_s: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    corrupt: float = 0.0

    def __post_init__(self) -> None:
        for name in ("loss", "duplicate", "reorder", "corrupt"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be a probability in [0, 1], got {getattr(self, name)}")
        for name in ("delay_s", "jitter_s"):
            if not 0.0 <= getattr(self, name) < 60.0:
                raise ValueError(f"{name} must be in [0, 60) s, got {getattr(self, name)}")


NO_FAULTS = Faults()


@dataclass(frozen=True)
class Partition:
    """Nothing of ``sysid`` (None: every vehicle) passes in ``direction`` ("both", "to_gs",
    "to_vehicle") from ``start_s`` to ``start_s + duration_s`` (seconds since the proxy started)."""

    start_s: float
    duration_s: float
    sysid: int | None = None
    direction: str = "both"

    def __post_init__(self) -> None:
        if self.direction not in ("both", *DIRECTIONS):
            raise ValueError(f"partition direction must be both, to_gs or to_vehicle, got {self.direction!r}")
        if self.duration_s < 0:
            raise ValueError(f"partition duration must not be negative, got {self.duration_s}")

    def cuts(self, t_s: float, direction: str, sysid: int) -> bool:
        return (
            self.start_s <= t_s < self.start_s + self.duration_s
            and (self.sysid is None or self.sysid == sysid)
            and self.direction in ("both", direction)
        )


@dataclass(frozen=True)
class Decision:
    """The fate of one datagram (before partitions, which override it)."""

    drop: bool
    delay_s: float
    duplicate: bool
    reorder: bool
    corrupt: bool
    corrupt_pick: float  # which byte of the corruptible ones, as a fraction
    corrupt_xor: int  # 1..255


class FaultPlan:
    """Faults per (direction, vehicle), most specific first; partitions; the seeded decisions.

    ``rules`` maps (direction or None, sysid or None) to Faults: (TO_GS, 3) beats (None, 3) beats
    (TO_GS, None) beats (None, None).
    """

    def __init__(
        self,
        seed: int = 0,
        rules: Mapping[tuple[str | None, int | None], Faults] | None = None,
        partitions: Sequence[Partition] = (),
    ) -> None:
        self.seed = seed
        self.rules: dict[tuple[str | None, int | None], Faults] = dict(rules or {})
        for direction, _ in self.rules:
            if direction is not None and direction not in DIRECTIONS:
                raise ValueError(f"direction must be to_gs or to_vehicle, got {direction!r}")
        self.partitions: list[Partition] = list(partitions)
        self._rngs: dict[tuple[str, int], random.Random] = {}

    def set(self, faults: Faults, direction: str | None = None, sysid: int | None = None) -> None:
        if direction is not None and direction not in DIRECTIONS:
            raise ValueError(f"direction must be to_gs or to_vehicle, got {direction!r}")
        self.rules[(direction, sysid)] = faults

    def faults(self, direction: str, sysid: int) -> Faults:
        for key in ((direction, sysid), (None, sysid), (direction, None), (None, None)):
            found = self.rules.get(key)
            if found is not None:
                return found
        return NO_FAULTS

    def partitioned(self, t_s: float, direction: str, sysid: int) -> bool:
        return any(p.cuts(t_s, direction, sysid) for p in self.partitions)

    def rng(self, direction: str, sysid: int) -> random.Random:
        key = (direction, sysid)
        rng = self._rngs.get(key)
        if rng is None:
            rng = self._rngs[key] = random.Random(f"faultproxy/{self.seed}/{direction}/{sysid}")
        return rng

    def decide(self, direction: str, sysid: int) -> Decision:
        f = self.faults(direction, sysid)
        u = [self.rng(direction, sysid).random() for _ in range(7)]  # always seven: streams stay aligned
        delay = max(0.0, f.delay_s + (2.0 * u[1] - 1.0) * f.jitter_s)
        return Decision(
            drop=u[0] < f.loss,
            delay_s=delay,
            duplicate=u[2] < f.duplicate,
            reorder=u[3] < f.reorder,
            corrupt=u[4] < f.corrupt,
            corrupt_pick=u[5],
            corrupt_xor=1 + int(u[6] * 255),
        )


@dataclass
class Counters:
    datagrams: int = 0  # in (after splitting by vehicle)
    packets: int = 0
    bytes: int = 0
    lost: int = 0  # dropped by the loss draw
    partitioned: int = 0  # dropped by a partition
    delayed: int = 0  # held back for any time (delay or jitter)
    duplicated: int = 0
    reordered: int = 0  # overtaken by the next datagram of the stream
    corrupted: int = 0
    sent: int = 0  # datagrams out, duplicates included
    send_errors: int = 0

    def add(self, other: Counters) -> None:
        for f in fields(self):
            setattr(self, f.name, getattr(self, f.name) + getattr(other, f.name))


def corrupt(data: bytes, packets: Sequence[Packet], d: Decision) -> bytes:
    """Flip one byte of the payload or checksum of one packet (of any byte without packets)."""
    spans = [p.body for p in packets if p.sysid is not None and p.body[1] > p.body[0]]
    if not spans:
        spans = [(0, len(data))]
    total = sum(b - a for a, b in spans)
    k = min(int(d.corrupt_pick * total), total - 1)
    for a, b in spans:
        if k < b - a:
            out = bytearray(data)
            out[a + k] ^= d.corrupt_xor
            return bytes(out)
        k -= b - a
    raise AssertionError("unreachable")


# ---- the proxy ---------------------------------------------------------------------------


@dataclass
class _Session:
    vehicle: Address  # where the vehicle sends from
    sock: socket.socket  # our socket towards the ground station
    sysid: int = UNKNOWN  # the vehicle it carries, from its headers


@dataclass(order=True)
class _Out:
    t: float
    order: int
    sock: socket.socket = field(compare=False)
    dest: Address = field(compare=False)
    data: bytes = field(compare=False)
    key: tuple[str, int] = field(compare=False)


class FaultProxy:
    """The proxy between ``forward`` (the ground station) and vehicles sending to ``listen``."""

    def __init__(
        self,
        listen: Address,
        forward: Address,
        plan: FaultPlan | None = None,
        max_runtime_s: float = 3600.0,
        reorder_hold_s: float = 0.2,
        record: bool = False,
    ) -> None:
        self.forward = forward
        self.plan = plan or FaultPlan()
        self.max_runtime_s = max_runtime_s
        self.reorder_hold_s = reorder_hold_s
        self.record = record
        self.decisions: dict[tuple[str, int], list[Decision]] = {}
        self._counters: dict[tuple[str, int], Counters] = {}
        self._lock = threading.Lock()
        self._sock = self._udp(listen)
        self.listen: Address = self._sock.getsockname()
        self._sessions: dict[Address, _Session] = {}
        self._by_sock: dict[int, _Session] = {}
        self._queue: list[_Out] = []
        self._held: dict[tuple[str, int], _Out] = {}  # reordered datagrams waiting to be overtaken
        self._order = itertools.count()
        self._stop = threading.Event()
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._thread: threading.Thread | None = None
        self.t0 = time.monotonic()
        self.error: BaseException | None = None

    @staticmethod
    def _udp(bind: Address) -> socket.socket:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4 << 20)
        s.setblocking(False)
        try:
            s.bind(bind)
        except OSError:
            s.close()
            raise
        return s

    # ---- life cycle ------------------------------------------------------------------------
    def start(self) -> FaultProxy:
        self.t0 = time.monotonic()
        self._thread = threading.Thread(target=self._run, name="faultproxy", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        with contextlib.suppress(OSError):
            self._wake_w.send(b"x")
        if self._thread is not None:
            self._thread.join(5.0)
        for s in (self._sock, self._wake_r, self._wake_w, *(x.sock for x in self._sessions.values())):
            s.close()

    def __enter__(self) -> FaultProxy:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def now_s(self) -> float:
        """Seconds since the proxy started (the clock of partitions)."""
        return time.monotonic() - self.t0

    def partition(self, sysid: int | None, duration_s: float, direction: str = "both",
                  start_s: float | None = None) -> Partition:  # fmt: skip
        """Cut a vehicle (None: all) from now (or ``start_s``) for ``duration_s``."""
        p = Partition(self.now_s() if start_s is None else start_s, duration_s, sysid, direction)
        with self._lock:
            self.plan.partitions = [*self.plan.partitions, p]
        return p

    def heal(self, sysid: int | None = None) -> None:
        """End now every partition of ``sysid`` (None: every partition) that has begun."""
        now = self.now_s()
        with self._lock:
            self.plan.partitions = [
                replace(p, duration_s=max(0.0, now - p.start_s))
                if (sysid is None or p.sysid == sysid) and p.start_s <= now
                else p
                for p in self.plan.partitions
            ]

    def set_faults(self, faults: Faults, direction: str | None = None, sysid: int | None = None) -> None:
        with self._lock:
            self.plan.set(faults, direction, sysid)

    # ---- counters --------------------------------------------------------------------------
    def counters(self, direction: str | None = None, sysid: int | None = None) -> Counters:
        """What was done, summed over the streams that match (None: all)."""
        total = Counters()
        with self._lock:
            for (d, s), c in self._counters.items():
                if (direction is None or d == direction) and (sysid is None or s == sysid):
                    total.add(c)
        return total

    def stats(self) -> dict[str, Any]:
        with self._lock:
            streams = {f"{d}/{s}": asdict(c) for (d, s), c in sorted(self._counters.items())}
        return {
            "listen": list(self.listen),
            "forward": list(self.forward),
            "seed": self.plan.seed,
            "streams": streams,
            "to_gs": asdict(self.counters(TO_GS)),
            "to_vehicle": asdict(self.counters(TO_VEHICLE)),
        }

    def pending(self) -> int:
        """Datagrams taken in and not yet sent (delayed or held back for reordering)."""
        with self._lock:
            return len(self._queue) + len(self._held)

    def vehicles(self) -> dict[Address, int]:
        """Vehicle addresses seen and the system id each carries."""
        with self._lock:
            return {a: s.sysid for a, s in self._sessions.items()}

    # ---- the thread ------------------------------------------------------------------------
    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self._sock, selectors.EVENT_READ, None)
        sel.register(self._wake_r, selectors.EVENT_READ, None)
        self._selector = sel
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                if now - self.t0 > self.max_runtime_s:
                    break
                self._release(now)
                timeout = 0.05
                if self._queue:
                    timeout = min(timeout, max(0.0, self._queue[0].t - now))
                for held in self._held.values():
                    timeout = min(timeout, max(0.0, held.t + self.reorder_hold_s - now))
                for key, _ in sel.select(timeout):
                    if key.fileobj is self._wake_r:
                        with contextlib.suppress(OSError):
                            self._wake_r.recv(64)
                    elif key.fileobj is self._sock:
                        self._from_vehicles()
                    else:
                        session = self._by_sock.get(key.fd)
                        if session is not None:
                            self._from_gs(session)
        except BaseException as exc:  # surfaced to the owner through .error
            self.error = exc
            raise
        finally:
            sel.close()
            self._stop.set()

    @staticmethod
    def _drain(sock: socket.socket) -> Iterator[tuple[bytes, Address]]:
        for _ in range(10_000):
            try:
                data, addr = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # ICMP port unreachable from an earlier send
                continue
            yield data, addr

    def _session(self, addr: Address) -> _Session:
        session = self._sessions.get(addr)
        if session is None:
            sock = self._udp(("127.0.0.1" if self.forward[0] in ("127.0.0.1", "localhost") else "0.0.0.0", 0))
            session = _Session(addr, sock)
            with self._lock:
                self._sessions[addr] = session
            self._by_sock[sock.fileno()] = session
            self._selector.register(sock, selectors.EVENT_READ, None)
        return session

    def _from_vehicles(self) -> None:
        now = time.monotonic()
        for data, addr in self._drain(self._sock):
            session = self._session(addr)
            packets = split_packets(data)
            groups: dict[int, list[Packet]] = {}
            last = session.sysid
            for p in packets:
                if p.sysid is not None:
                    last = p.sysid
                groups.setdefault(last if p.sysid is None else p.sysid, []).append(p)
            if last != UNKNOWN:
                session.sysid = last
            self._dispatch(now, TO_GS, data, groups, session.sock, self.forward)

    def _from_gs(self, session: _Session) -> None:
        now = time.monotonic()
        for data, _ in self._drain(session.sock):
            groups: dict[int, list[Packet]] = {}
            for p in split_packets(data):
                key = p.target if p.target else session.sysid
                groups.setdefault(key, []).append(p)
            self._dispatch(now, TO_VEHICLE, data, groups, self._sock, session.vehicle)

    def _dispatch(self, now: float, direction: str, data: bytes, groups: dict[int, list[Packet]],
                  sock: socket.socket, dest: Address) -> None:  # fmt: skip
        single = len(groups) == 1
        t_s = now - self.t0
        for sysid, packets in groups.items():
            part = data if single else b"".join(data[p.start : p.end] for p in packets)
            if not single:  # offsets into the new datagram
                moved, pos = [], 0
                for p in packets:
                    size = p.end - p.start
                    shift = pos - p.start
                    moved.append(Packet(pos, pos + size, p.sysid, p.msg_id, p.target,
                                        (p.body[0] + shift, p.body[1] + shift)))  # fmt: skip
                    pos += size
                packets = moved
            key = (direction, sysid)
            with self._lock:
                self._decide(now, t_s, key, part, packets, sock, dest)
        self._release(time.monotonic())

    def _decide(self, now: float, t_s: float, key: tuple[str, int], part: bytes, packets: list[Packet],
                sock: socket.socket, dest: Address) -> None:  # fmt: skip
        """One datagram of one vehicle: count it, draw its fate, queue it (under the lock)."""
        direction, sysid = key
        c = self._counters.get(key)
        if c is None:
            c = self._counters[key] = Counters()
        d = self.plan.decide(direction, sysid)
        cut = self.plan.partitioned(t_s, direction, sysid)
        if self.record:
            self.decisions.setdefault(key, []).append(d)
        c.datagrams += 1
        c.packets += sum(1 for p in packets if p.sysid is not None)
        c.bytes += len(part)
        if cut:
            c.partitioned += 1
            return
        if d.drop:
            c.lost += 1
            return
        if d.corrupt:
            part = corrupt(part, packets, d)
            c.corrupted += 1
        if d.delay_s > 0:
            c.delayed += 1
        out = _Out(now + d.delay_s, next(self._order), sock, dest, part, key)
        held = self._held.pop(key, None)
        if d.reorder and held is None:
            self._held[key] = out
        else:
            heapq.heappush(self._queue, out)
            if held is not None:  # the held one goes right after this one
                c.reordered += 1
                heapq.heappush(self._queue, _Out(max(out.t, held.t), next(self._order), held.sock, held.dest,
                                                 held.data, key))  # fmt: skip
        if d.duplicate:
            c.duplicated += 1
            heapq.heappush(self._queue, _Out(out.t, next(self._order), sock, dest, part, key))

    def _release(self, now: float) -> None:
        with self._lock:
            self._release_locked(now)

    def _release_locked(self, now: float) -> None:
        for key in [k for k, h in self._held.items() if now - h.t >= self.reorder_hold_s]:
            held = self._held.pop(key)  # nothing came to overtake it: it goes late, in order
            heapq.heappush(self._queue, _Out(held.t + self.reorder_hold_s, next(self._order), held.sock, held.dest,
                                             held.data, key))  # fmt: skip
        while self._queue and self._queue[0].t <= now:
            out = heapq.heappop(self._queue)
            c = self._counters[out.key]
            try:
                out.sock.sendto(out.data, out.dest)
                c.sent += 1
            except OSError:
                c.send_errors += 1


# ---- command line ------------------------------------------------------------------------


def _address(text: str) -> Address:
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    return host or "127.0.0.1", int(port)


FAULT_NAMES = {"loss": "loss", "delay": "delay_s", "jitter": "jitter_s", "duplicate": "duplicate",
               "reorder": "reorder", "corrupt": "corrupt"}  # fmt: skip


def parse_faults(text: str, base: Faults = NO_FAULTS) -> Faults:
    """``loss=0.3,delay=0.1`` on top of ``base``."""
    values = asdict(base)
    for item in filter(None, text.split(",")):
        name, sep, value = item.partition("=")
        if not sep or name.strip() not in FAULT_NAMES:
            raise ValueError(f"expected NAME=VALUE with NAME one of {', '.join(FAULT_NAMES)}, got {item!r}")
        try:
            values[FAULT_NAMES[name.strip()]] = float(value)
        except ValueError:
            raise ValueError(f"{name}: not a number: {value!r}") from None
    return Faults(**values)


def parse_vehicle(text: str) -> tuple[str | None, int, Faults]:
    """``3:loss=0.5`` or ``3/to_gs:delay=0.2``."""
    head, sep, rest = text.partition(":")
    sysid_text, _, direction = head.partition("/")
    if not sep or not sysid_text.isdigit() or not 1 <= int(sysid_text) <= 255:
        raise ValueError(f"expected SYSID[/DIRECTION]:NAME=VALUE,..., got {text!r}")
    if direction and direction not in DIRECTIONS:
        raise ValueError(f"direction must be to_gs or to_vehicle, got {direction!r}")
    return direction or None, int(sysid_text), parse_faults(rest)


def parse_partition(text: str) -> Partition:
    """``3@10+5`` (sysid 3 from 10 s for 5 s), ``all@20+3``, ``2@0+4/to_gs``."""
    m = re.fullmatch(r"(\d+|all)@([0-9.]+)\+([0-9.]+)(?:/(both|to_gs|to_vehicle))?", text)
    if m is None:
        raise ValueError(f"expected SYSID|all@START+DURATION[/DIRECTION], got {text!r}")
    sysid = None if m[1] == "all" else int(m[1])
    try:
        return Partition(float(m[2]), float(m[3]), sysid, m[4] or "both")
    except ValueError as exc:
        raise ValueError(f"{text}: {exc}") from None


def main(argv: Sequence[str] | None = None) -> int:
    p = OneLineParser(prog="faultproxy", description=(__doc__ or "").split("\n\n")[0])
    p.add_argument("--listen", type=_address, required=True, help="where the vehicles send (HOST:PORT)")
    p.add_argument("--forward", type=_address, required=True, help="the ground station (HOST:PORT)")
    p.add_argument("--seed", type=int, default=0)
    for name in ("loss", "delay", "jitter", "duplicate", "reorder", "corrupt"):
        unit = " (s)" if name in ("delay", "jitter") else " (probability)"
        p.add_argument(f"--{name}", type=float, default=0.0, help=f"{name} on every link{unit}")
    p.add_argument("--to-gs", default="", metavar="NAME=VALUE,...", help="faults vehicle to ground station")
    p.add_argument("--to-vehicle", default="", metavar="NAME=VALUE,...", help="faults ground station to vehicle")
    p.add_argument("--vehicle", action="append", default=[], metavar="SYSID[/DIR]:NAME=VALUE,...")
    p.add_argument("--partition", action="append", default=[], metavar="SYSID|all@START+DURATION[/DIR]")
    p.add_argument("--duration", type=float, default=3600.0, help="stop after this many seconds")
    p.add_argument("--stats", type=Path, help="write the counters here (JSON) on exit")
    args = p.parse_args(argv)
    try:
        base = Faults(args.loss, args.delay, args.jitter, args.duplicate, args.reorder, args.corrupt)
        rules: dict[tuple[str | None, int | None], Faults] = {(None, None): base}
        if args.to_gs:
            rules[(TO_GS, None)] = parse_faults(args.to_gs, base)
        if args.to_vehicle:
            rules[(TO_VEHICLE, None)] = parse_faults(args.to_vehicle, base)
        for text in args.vehicle:
            direction, sysid, faults = parse_vehicle(text)
            rules[(direction, sysid)] = faults
        plan = FaultPlan(args.seed, rules, [parse_partition(t) for t in args.partition])
        proxy = FaultProxy(args.listen, args.forward, plan, max_runtime_s=args.duration)
    except (ValueError, OSError) as exc:
        p.error(str(exc))
    proxy.start()
    try:
        while proxy.running:
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    finally:
        proxy.stop()
    stats = proxy.stats()
    text = json.dumps(stats, indent=2)
    if args.stats is not None:
        args.stats.write_text(text + "\n")
    sys.stdout.write(json.dumps({"to_gs": stats["to_gs"], "to_vehicle": stats["to_vehicle"]}) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
