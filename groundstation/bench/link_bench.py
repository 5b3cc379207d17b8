"""``gs bench link``: CPU cost of the fleet link per received message and per sent setpoint.

N scripted vehicles (one UDP socket each, on loopback) send a PX4-like telemetry mix — 50 Hz
LOCAL_POSITION_NED, 10 Hz ATTITUDE, 5 Hz GLOBAL_POSITION_INT, 1 Hz HEARTBEAT — to one
``udpin`` connection of a Fleet, which also streams 50 Hz setpoints to all of them. The
figures are process CPU time spent inside the fleet's receive handler (parse, registry,
telemetry, tlog) per message and inside the stream tick per setpoint; beside them, raw
pymavlink parse and encode of the same messages, timed in the same run, as the floor.
"""

from __future__ import annotations

import asyncio
import socket
import tempfile
import time
from pathlib import Path
from typing import Any

from groundstation.bench.stats import Figure, table
from sitl.networks import balanced_network_size, network_of, sysid_of

DEFAULT_SIZES = (4, 64, 256)  # past 254 on two MAVLink networks (one connection each)


def vehicle_layout(n: int) -> list[tuple[int, int]]:
    """(network, system id) of each of ``n`` benchmark vehicles, laid out as the SITL lays them."""
    size = balanced_network_size(n)
    return [(network_of(i, size), sysid_of(i, 1, size)) for i in range(n)]


def _telemetry_frames(mav: Any, sysid: int, k: int) -> list[bytes]:
    """The messages vehicle ``sysid`` sends in 20 ms frame ``k`` (50 Hz frames)."""
    out = [mav.local_position_ned_encode(k * 20, 1.0 + sysid, 2.0, -5.0, 0.1, 0.0, 0.0)]
    if k % 5 == 0:
        out.append(mav.attitude_encode(k * 20, 0.01, 0.02, 0.5, 0.0, 0.0, 0.0))
    if k % 10 == 0:
        out.append(mav.global_position_int_encode(k * 20, 473977420, 85455940, 493000, 5000, 10, 0, 0, 9000))
    if k % 50 == 0:
        out.append(mav.heartbeat_encode(2, 12, 129, 6 << 16, 4, 3))
        out.append(mav.gps_global_origin_encode(473977420, 85455940 + sysid * 400, 488000, 0))
    packed = []
    for m in out:
        packed.append(bytes(m.pack(mav)))
        mav.seq = (mav.seq + 1) % 256
    return packed


async def _run_size(n: int, seconds: float, tlog_dir: Path) -> dict[str, float]:
    from groundstation.link.fleet import Fleet, FleetConfig
    from groundstation.link.mav import MAVLink
    from groundstation.link.streamer import Setpoint

    layout = vehicle_layout(n)
    networks = layout[-1][0] + 1
    ports = []
    for _ in range(networks):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            probe.bind(("127.0.0.1", 0))
            ports.append(("127.0.0.1", int(probe.getsockname()[1])))
    cfg = FleetConfig(connections=tuple(f"udpin:{h}:{p}" for h, p in ports), networks=tuple(range(networks)),
                      tlog=True, sessions_dir=tlog_dir, rates_hz={})  # fmt: skip
    senders = []
    for network, sysid in layout:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 16)
        s.bind(("127.0.0.1", 0))
        s.setblocking(False)
        senders.append((s, MAVLink(None, srcSystem=sysid, srcComponent=1), network))
    async with Fleet(cfg) as fleet:
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        k = 0
        sent_bytes: list[bytes] = []
        warm = True
        while loop.time() - t0 < seconds + 2.0:
            for s, mav, network in senders:
                frames = _telemetry_frames(mav, mav.srcSystem, k)
                s.sendto(b"".join(frames), ports[network])
                if not warm and len(sent_bytes) < 20000:
                    sent_bytes.extend(frames)
                with_drain(s)
            k += 1
            if warm and loop.time() - t0 > 2.0:
                warm = False
                for sysid in fleet.sysids():
                    fleet.stream(sysid)
                    fleet.set_setpoint(sysid, Setpoint("position", pos_enu_m=(1.0, 2.0, 5.0), made_s=fleet.now(),
                                                       valid_s=1e9))  # fmt: skip
                rx0 = (fleet.stats.rx_messages, fleet.stats.rx_cpu_s)
                tx0 = (fleet.stats.tx_setpoints, fleet.stats.tx_cpu_s)
            await asyncio.sleep(max(0.0, t0 + k * 0.02 - loop.time()))
        rx_msgs = fleet.stats.rx_messages - rx0[0]
        rx_cpu = fleet.stats.rx_cpu_s - rx0[1]
        tx_msgs = fleet.stats.tx_setpoints - tx0[0]
        tx_cpu = fleet.stats.tx_cpu_s - tx0[1]
        discovered = len(fleet.vehicles)
    for s, _, _ in senders:
        s.close()
    # Floors, same run: raw pymavlink parse of the same bytes, raw encode of the same setpoint.
    parser = MAVLink(None)
    t = time.process_time()
    for buf in sent_bytes:
        parser.parse_buffer(buf)
    parse_us = (time.process_time() - t) / max(len(sent_bytes), 1) * 1e6
    enc = MAVLink(None, srcSystem=255, srcComponent=190)
    t = time.process_time()
    reps = 20000
    for j in range(reps):
        enc.set_position_target_local_ned_encode(j, 1, 1, 1, 2552, 1.0, 2.0, -5.0, 0, 0, 0, 0, 0, 0, 0.5, 0).pack(enc)
    encode_us = (time.process_time() - t) / reps * 1e6
    return {
        "n": n,
        "discovered": discovered,
        "rx_messages_per_s": rx_msgs / seconds,
        "rx_us_per_message": rx_cpu / max(rx_msgs, 1) * 1e6,
        "raw_parse_us": parse_us,
        "setpoints_per_s": tx_msgs / seconds,
        "tx_us_per_setpoint": tx_cpu / max(tx_msgs, 1) * 1e6,
        "raw_encode_us": encode_us,
    }


def with_drain(s: socket.socket) -> None:
    """Empty a scripted vehicle's socket (the setpoints it receives)."""
    while True:
        try:
            s.recv(65535)
        except BlockingIOError:
            return


def run(sizes: tuple[int, ...], seconds: float, repeat: int) -> tuple[str, dict[str, Any]]:
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            runs = [asyncio.run(_run_size(n, seconds, Path(tmp))) for _ in range(repeat)]
            results.append(runs)
    rows, data = [], []
    for runs in results:
        fig = {key: Figure.of([r[key] for r in runs]) for key in runs[0] if key not in ("n", "discovered")}
        size = int(runs[0]["n"])
        rows.append([
            str(size), str(min(r["discovered"] for r in runs)), f"{fig['rx_messages_per_s'].median:,.0f}",
            fig["rx_us_per_message"].text(".1f"), fig["raw_parse_us"].text(".1f"),
            f"{fig['setpoints_per_s'].median:,.0f}", fig["tx_us_per_setpoint"].text(".1f"),
            fig["raw_encode_us"].text(".1f"),
        ])  # fmt: skip
        data.append({"n": size, "discovered": min(int(r["discovered"]) for r in runs),
                     **{k: v.as_dict() for k, v in fig.items()}})  # fmt: skip
    text = "Fleet link CPU cost, loopback UDP, telemetry mix 66 msg/s/vehicle, setpoints 50 Hz/vehicle, tlog on\n"
    text += table(["N", "found", "rx msg/s", "us/rx msg", "raw parse us", "setpoints/s", "us/setpoint",
                   "raw encode us"], rows)  # fmt: skip
    return text, {"sizes": data, "seconds_per_run": seconds, "repeat": repeat}
