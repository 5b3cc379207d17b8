"""Soak: gs flying a swarm against the bundled SITL for a long simulated time, sped up.

The SITL runs ``--speed`` times faster than real time in its own process; gs's control loop
keeps its 50 Hz on the wall clock (so the vehicles see 50/speed Hz of setpoints, well above the
autopilots' offboard timeouts) and the leader flies a slow circle the swarm follows. Measured:

- gs's resident memory (VmRSS) from a fifth of the way in to the end, and the SITL's;
- stalls: the control loop's longest tick gap and the oldest position any vehicle had;
- the session tlog: every record written reads back (no bad data), spanning the whole flight;
- collisions from the SITL's own summary.

``python tools/soak.py --drones 16 --minutes 30 --speed 4`` is the long run (30 simulated
minutes); ``tests/reliability/test_soak.py`` runs a short one.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np


def rss_mb(pid: int | None = None) -> float:
    """Resident set size of a process (this one by default), from /proc."""
    path = f"/proc/{pid or 'self'}/status"
    with open(path) as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return math.nan


def read_tlog(path: Path) -> tuple[int, int, float]:
    """(messages, bad records, time span in s) of a tlog."""
    from groundstation.link.tlog import read_messages

    n = bad = 0
    first = last = None
    for msg in read_messages(path):
        if msg.get_type() == "BAD_DATA":
            bad += 1
            continue
        n += 1
        t = getattr(msg, "_timestamp", None)
        if t is not None:
            first = t if first is None else first
            last = t
    return n, bad, (last - first) if first is not None and last is not None else 0.0


async def soak(drones: int = 16, minutes: float = 30.0, speed: float = 4.0, autopilot: str = "px4",
               sessions_dir: Path | None = None, sample_every_s: float = 5.0) -> dict[str, Any]:  # fmt: skip
    from groundstation.flight.loop import SwarmLoop
    from groundstation.flight.sitl_launch import SITL_ORIGIN, launch_sitl
    from groundstation.link.fleet import Fleet, FleetConfig
    from groundstation.swarm.leader import DofCommand

    wall_s = minutes * 60.0 / speed
    sessions = sessions_dir or Path(tempfile.mkdtemp(prefix="gs-soak-"))
    launch = launch_sitl(drones, autopilot, speed, None)
    result: dict[str, Any] = {"drones": drones, "simulated_min": minutes, "speed": speed}
    try:
        cfg = FleetConfig(connections=launch.connections, networks=launch.connection_networks,
                          swarm_origin=SITL_ORIGIN, tlog=True, sessions_dir=sessions)  # fmt: skip
        async with Fleet(cfg) as fleet:
            ids = await fleet.wait_for_vehicles(drones, 60)
            took = await fleet.each(lambda s: fleet.enter_external_control(s, 4.0), ids)
            failed = {s: o.error for s, o in took.items() if not o.ok}
            if failed:
                raise RuntimeError(f"take-off failed: {failed}")
            t0 = fleet.now()
            sent0 = {s: fleet.vehicles[s].stream.sent for s in ids}

            def pattern(now: float) -> DofCommand:  # a slow circle, in velocity mode
                a = 0.05 * (now - t0) * speed
                return DofCommand(x=0.3 * math.cos(a), y=0.3 * math.sin(a), t_s=now)

            loop = SwarmLoop(fleet, ids, pattern)
            rss: list[tuple[float, float, float]] = []  # (wall s, gs MB, SITL MB)
            oldest = 0.0

            async def watch() -> None:
                nonlocal oldest
                while True:
                    await asyncio.sleep(sample_every_s)
                    rss.append((fleet.now() - t0, rss_mb(), rss_mb(launch.proc.pid)))
                    ages = [fleet.now() - fleet.vehicles[s].state.local_t for s in ids]
                    oldest = max(oldest, max(ages))

            watcher = asyncio.create_task(watch())
            await loop.run(lambda: fleet.now() - t0 >= wall_s, wall_s + 60)
            watcher.cancel()
            flown = fleet.now() - t0
            tlog = fleet.tlog
            jitter = np.array(loop.stats.jitter_s) * 1000
            rates = [(fleet.vehicles[s].stream.sent - sent0[s]) / flown for s in ids]
            await fleet.each(fleet.land, ids)
        records = tlog.records if tlog is not None else 0  # the log is closed with the fleet
        base = next((r for r in rss if r[0] >= 0.2 * flown), rss[0] if rss else (0.0, math.nan, math.nan))
        end = rss[-1] if rss else base
        result.update({
            "wall_s": round(flown, 1),
            "ticks": loop.stats.ticks,
            "loop_rate_hz": round(loop.stats.ticks / flown, 2),
            "setpoint_rate_hz_min": round(min(rates), 1),
            "jitter_p99_ms": round(float(np.percentile(jitter, 99)), 3),
            "jitter_max_ms": round(float(jitter.max()), 3),
            "ticks_late_over_20ms": int((jitter > 20).sum()),
            "oldest_position_s": round(oldest, 3),
            "gs_rss_mb": {"at_20pct": round(base[1], 1), "end": round(end[1], 1),
                          "growth_pct": round(100 * (end[1] - base[1]) / base[1], 2)},
            "sitl_rss_mb": {"at_20pct": round(base[2], 1), "end": round(end[2], 1),
                            "growth_pct": round(100 * (end[2] - base[2]) / base[2], 2)},
            "holds": loop.stats.holds,
            "min_separation_m": round(loop.stats.min_separation_m, 3),
        })  # fmt: skip
    finally:
        launch.stop()
    if tlog is not None:
        n, bad, span = read_tlog(tlog.path)
        result["tlog"] = {"path": str(tlog.path), "records_written": records, "messages_read": n, "bad": bad,
                          "span_s": round(span, 1)}  # fmt: skip
    if launch.summary_path.exists():
        truth = json.loads(launch.summary_path.read_text())["collisions"]
        result["sitl_collisions"] = {"drone": truth["drone"], "obstacle": truth["obstacle"], "total": truth["total"]}
    return result


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--drones", type=int, default=16)
    p.add_argument("--minutes", type=float, default=30.0, help="simulated minutes")
    p.add_argument("--speed", type=float, default=4.0, help="SITL speed factor")
    p.add_argument("--autopilot", default="px4")
    p.add_argument("--json", type=Path, help="also write the figures here")
    args = p.parse_args(argv)
    t = time.monotonic()
    result = asyncio.run(soak(args.drones, args.minutes, args.speed, args.autopilot))
    result["tool_wall_s"] = round(time.monotonic() - t, 1)
    text = json.dumps(result, indent=2)
    sys.stdout.write(text + "\n")
    if args.json is not None:
        args.json.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
