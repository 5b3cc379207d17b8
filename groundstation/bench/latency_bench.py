"""``gs bench latency``: input sample to setpoint datagram on the socket, beside the loopback floor.

N scripted vehicles (one UDP socket each, on loopback) are known to a Fleet through telemetry
fed to it each tick (a heartbeat in the external-control mode and a fresh LOCAL_POSITION_NED);
a :class:`SwarmLoop` ticks at 50 Hz on a timer, with the garbage collector run between ticks
as in a flight, and the operator's sample is taken the moment the loop reads it (as the newest
keyboard state or hand frame is). Each vehicle's socket stamps its setpoint's arrival in the
kernel (``SO_TIMESTAMPNS``), so the figure is sample to datagram on the socket: to the first
vehicle's and to the last vehicle's (the whole fleet's burst). The floor, in the same run: a
bare UDP datagram on loopback, from before ``sendto`` to its kernel arrival stamp, and to
``recv`` returning.
"""

from __future__ import annotations

import asyncio
import math
import socket
import struct
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from groundstation.bench.link_bench import vehicle_layout
from groundstation.bench.stats import Figure, table

DEFAULT_SIZES = (4, 256)  # past 254 on two MAVLink networks (one connection each)
RATE_HZ = 50.0
SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)
_TIMESPEC = struct.Struct("@qq")


def _stamped_socket() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    s.bind(("127.0.0.1", 0))
    s.setblocking(False)
    return s


def _arrivals(s: socket.socket) -> list[float]:
    """Kernel arrival times (``time.time()`` clock) of every datagram waiting on ``s``."""
    out: list[float] = []
    while True:
        try:
            _, ancillary, _, _ = s.recvmsg(512, 64)
        except BlockingIOError:
            return out
        for level, kind, data in ancillary:
            if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS:
                sec, nsec = _TIMESPEC.unpack(data[: _TIMESPEC.size])
                out.append(sec + nsec * 1e-9)


def loopback_floor(samples: int) -> tuple[list[float], list[float]]:
    """(send to kernel arrival, send to recv returned), seconds, for a bare 60-byte datagram."""
    rx = _stamped_socket()
    rx.setblocking(True)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    dest = rx.getsockname()
    payload = bytes(60)
    arrive, received = [], []
    try:
        for _ in range(samples):
            t0 = time.time()
            tx.sendto(payload, dest)
            _, ancillary, _, _ = rx.recvmsg(512, 64)
            t1 = time.time()
            for level, kind, data in ancillary:
                if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS:
                    sec, nsec = _TIMESPEC.unpack(data[: _TIMESPEC.size])
                    arrive.append(sec + nsec * 1e-9 - t0)
            received.append(t1 - t0)
            time.sleep(1.0 / RATE_HZ / 10)
    finally:
        rx.close()
        tx.close()
    return arrive, received


async def _run_size(n: int, seconds: float, tlog_dir: Path) -> dict[str, float]:
    from groundstation.flight.loop import SwarmLoop, collect_garbage, collector_between_ticks
    from groundstation.link.fleet import Fleet, FleetConfig
    from groundstation.link.frames import Geodetic
    from groundstation.link.mav import MAVLink
    from groundstation.swarm.leader import DofCommand

    origin = Geodetic(47.397742, 8.545594, 488.0)
    layout = vehicle_layout(n)
    networks = layout[-1][0] + 1
    cfg = FleetConfig(connections=("udpin:127.0.0.1:0",) * networks, networks=tuple(range(networks)), tlog=True,
                      sessions_dir=tlog_dir, rates_hz={}, swarm_origin=origin)  # fmt: skip
    socks = [_stamped_socket() for _ in range(n)]
    mavs = [MAVLink(None, srcSystem=sysid, srcComponent=1) for _, sysid in layout]
    side = math.ceil(math.sqrt(n))
    try:
        async with Fleet(cfg) as fleet:
            conns = [fleet.connections[network] for network, _ in layout]

            def packed(k: int, msg: Any) -> bytes:
                buf = bytes(msg.pack(mavs[k]))
                mavs[k].seq = (mavs[k].seq + 1) % 256
                return buf

            def telemetry(step: int) -> None:  # what each vehicle would have sent since the last tick
                for k, (mav, s) in enumerate(zip(mavs, socks, strict=True)):
                    hb = mav.heartbeat_encode(2, 12, 129 | 128, 6 << 16, 4, 3)  # PX4 OFFBOARD, armed
                    pos = mav.local_position_ned_encode(step * 20, (k // side) * 3.0, (k % side) * 3.0, -5.0, 0, 0, 0)
                    conns[k].feed(packed(k, hb) + packed(k, pos), s.getsockname())

            for k, mav in enumerate(mavs):
                addr = socks[k].getsockname()
                conns[k].feed(packed(k, mav.heartbeat_encode(2, 12, 129 | 128, 6 << 16, 4, 3)), addr)
                conns[k].feed(packed(k, mav.gps_global_origin_encode(473977420, 85455940, 488000, 0)), addr)
            telemetry(0)
            ids = fleet.sysids()
            assert len(ids) == n and all(fleet.vehicles[v].state.frame is not None for v in ids)
            for sysid in ids:
                fleet.stream(sysid)
            sampled_at: list[float] = [0.0]  # time.time() of the sample, the clock of the arrival stamps

            def source(now: float) -> DofCommand:
                sampled_at[0] = time.time()
                return DofCommand(x=0.3, y=0.1, t_s=now)

            loop = SwarmLoop(fleet, ids, source)
            first, last = [], []
            ticks = round(seconds * RATE_HZ)
            warm = round(RATE_HZ)  # a second of ticks first: the warm-up, not in the figures
            t_next = time.monotonic()
            with collector_between_ticks():  # as a flight runs: collections between ticks, not in them
                for step in range(1, warm + ticks + 1):
                    telemetry(step)
                    for sock in socks:
                        _arrivals(sock)  # drop what the periodic stream sent meanwhile
                    t_next += 1.0 / RATE_HZ
                    await asyncio.sleep(max(0.0, t_next - time.monotonic()))
                    loop.tick()
                    got = [a for sock in socks for a in _arrivals(sock)]
                    if step > warm and len(got) >= n:
                        first.append(min(got) - sampled_at[0])
                        last.append(max(got) - sampled_at[0])
                    collect_garbage()
            assert loop.stats.holds == 0, "the loop held: a vehicle looked lost"
    finally:
        for sock in socks:
            sock.close()
    f, la = np.array(first) * 1e3, np.array(last) * 1e3
    return {
        "n": n,
        "ticks": len(first),
        "first_p50_ms": float(np.percentile(f, 50)),
        "first_p99_ms": float(np.percentile(f, 99)),
        "last_p50_ms": float(np.percentile(la, 50)),
        "last_p99_ms": float(np.percentile(la, 99)),
    }


def run(sizes: tuple[int, ...], seconds: float, repeat: int) -> tuple[str, dict[str, Any]]:
    runs: list[list[dict[str, float]]] = []
    floors: list[dict[str, float]] = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            runs.append([asyncio.run(_run_size(n, seconds, Path(tmp))) for _ in range(repeat)])
    for _ in range(repeat):
        arrive, received = loopback_floor(max(50, round(seconds * RATE_HZ)))
        a, r = np.array(arrive) * 1e3, np.array(received) * 1e3
        floors.append({
            "arrive_p50_ms": float(np.percentile(a, 50)), "arrive_p99_ms": float(np.percentile(a, 99)),
            "recv_p50_ms": float(np.percentile(r, 50)), "recv_p99_ms": float(np.percentile(r, 99)),
        })  # fmt: skip
    floor = {k: Figure.of([f[k] for f in floors]) for k in floors[0]}
    rows, data = [], []
    for per in runs:
        fig = {k: Figure.of([r[k] for r in per]) for k in per[0] if k not in ("n", "ticks")}
        n = int(per[0]["n"])
        rows.append([str(n), fig["first_p50_ms"].text(".3f"), fig["first_p99_ms"].text(".3f"),
                     fig["last_p50_ms"].text(".3f"), fig["last_p99_ms"].text(".3f"),
                     f"{fig['last_p99_ms'].median / max(floor['arrive_p99_ms'].median, 1e-9):.0f}x"])  # fmt: skip
        data.append({"n": n, **{k: v.as_dict() for k, v in fig.items()}})
    rows.append(["floor", floor["arrive_p50_ms"].text(".3f"), floor["arrive_p99_ms"].text(".3f"),
                 floor["recv_p50_ms"].text(".3f"), floor["recv_p99_ms"].text(".3f"), "1x"])  # fmt: skip
    text = (
        "Input sample to setpoint datagram on the socket (ms, median [min-max] over runs), 50 Hz ticks, tlog on;\n"
        "floor: a bare loopback UDP datagram (first columns: to its arrival; last: to recv returning)\n"
    )
    text += table(["N", "first p50", "first p99", "last p50", "last p99", "last p99 / floor"], rows)
    return text, {"sizes": data, "floor": {k: v.as_dict() for k, v in floor.items()}, "seconds_per_run": seconds,
                  "repeat": repeat}  # fmt: skip
