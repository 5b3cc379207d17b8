"""Running the simulation against the clock: real time, a speed factor, or lockstep.

The runner owns the sockets' readiness loop: it wakes for inbound datagrams and for frame
deadlines on absolute times (``t0 + k * frame / speed``), steps a frame, sends its telemetry,
and keeps count of overruns. In lockstep it steps as fast as the CPU allows, draining input
between frames.
"""

from __future__ import annotations

import json
import os
import selectors
import tempfile
import time
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from sitl.endpoint import Fleet
from sitl.sim import FRAME_S, Simulation

MAX_LAG_S = 0.25  # behind schedule by more than this: drop the backlog instead of sprinting


@dataclass
class RunStats:
    frames: int = 0
    overruns: int = 0
    overrun_at_s: list[float] = field(default_factory=list)  # simulated time of each (the first 100)
    wall_s: float = 0.0
    sim_s: float = 0.0
    busy_s: float = 0.0

    @property
    def real_time_factor(self) -> float:
        return self.sim_s / self.wall_s if self.wall_s > 0 else 0.0


@dataclass
class Runner:
    sim: Simulation
    fleet: Fleet
    speed: float | None = 1.0  # None: lockstep, as fast as possible
    status: TextIO | None = None
    status_period_s: float = 1.0
    stats: RunStats = field(default_factory=RunStats)
    stop_requested: bool = False

    def run(self, duration_s: float | None = None) -> RunStats:
        sel = selectors.DefaultSelector()
        for i, pair in enumerate(self.fleet.links):
            for link in pair:
                sel.register(link.sock, selectors.EVENT_READ, (link, i))
        sim0 = self.sim.t_s
        wall0 = start_wall = time.monotonic()
        frames0 = self.sim.frame
        next_status = wall0 + self.status_period_s
        last_status = (wall0, sim0)
        try:
            while not self.stop_requested:
                if duration_s is not None and self.sim.t_s - sim0 >= duration_s - 1e-9:
                    break
                now = time.monotonic()
                if self.speed is None:
                    timeout = 0.0
                    due = True
                else:
                    deadline = wall0 + (self.sim.frame - frames0 + 1) * FRAME_S / self.speed
                    timeout = max(0.0, deadline - now)
                    due = timeout <= 0.0
                for key, _ in sel.select(timeout if not due else 0.0):
                    link, i = key.data
                    self.fleet.receive(link, i)
                if not due:
                    continue
                t_busy = time.monotonic()
                self.sim.step_frame()
                self.fleet.send_frame()
                self.stats.frames += 1
                end = time.monotonic()
                self.stats.busy_s += end - t_busy
                if self.speed is not None:
                    lag = end - (wall0 + (self.sim.frame - frames0) * FRAME_S / self.speed)
                    if lag > MAX_LAG_S:
                        self.stats.overruns += 1
                        if len(self.stats.overrun_at_s) < 100:
                            self.stats.overrun_at_s.append(round(self.sim.t_s, 2))
                        wall0 += lag
                if self.status is not None and end >= next_status:
                    self._print_status(end, last_status)
                    last_status = (end, self.sim.t_s)
                    next_status = end + self.status_period_s
        finally:
            sel.close()
            self.stats.wall_s += time.monotonic() - start_wall
            self.stats.sim_s += self.sim.t_s - sim0
        return self.stats

    def status_line(self, rtf: float) -> str:
        sim = self.sim
        modes = Counter(v.mode_name for v in sim.vehicles)
        armed = int(sim.armed.sum())
        airborne = int((~sim.landed).sum())
        mode_text = " ".join(f"{name}:{count}" for name, count in sorted(modes.items()))
        hits = len(sim.collisions.events)
        return (
            f"t={sim.t_s:7.1f}s x{rtf:4.2f} | {sim.n} drones, {armed} armed, {airborne} airborne"
            f" | {mode_text} | collisions {hits}"
        )

    def _print_status(self, now: float, last: tuple[float, float]) -> None:
        assert self.status is not None
        wall, simt = last
        rtf = (self.sim.t_s - simt) / max(now - wall, 1e-9)
        line = self.status_line(rtf)
        if self.status.isatty():
            width = 118
            self.status.write("\r" + line[:width].ljust(width))
        else:
            self.status.write(line + "\n")
        self.status.flush()


def summary(sim: Simulation, fleet: Fleet, stats: RunStats) -> dict[str, Any]:
    """Ground truth of a run: collisions, final vehicle states, link counters."""
    events = [asdict(e) for e in sim.collisions.events]
    counts = Counter(e["kind"] for e in events)
    pos = sim.state.pos_ned_m
    links: Counter[str] = Counter()
    for pair in fleet.links:
        for link in pair:
            for key, value in asdict(link.counters).items():
                links[key] += value
    return {
        "sim_time_s": round(sim.t_s, 3),
        "drones": sim.n,
        "collisions": {
            "total": len(events),
            "obstacle": counts.get("obstacle", 0),
            "drone": counts.get("drone", 0) // 2,
            "hard_landing": counts.get("hard_landing", 0),
            "events": events,
        },
        "vehicles": [
            {
                "sysid": v.sysid,
                "network": v.network,
                "autopilot": "px4" if v.AUTOPILOT == 12 else "ardupilot",
                "mode": v.mode_name,
                "armed": v.armed,
                "landed": v.landed,
                "pos_enu_m": [
                    round(float(pos[v.i, 1]), 3),
                    round(float(pos[v.i, 0]), 3),
                    round(float(-pos[v.i, 2]), 3),
                ],
                "battery_remaining": round(float(sim.soc()[v.i]), 4),
                "setpoints_received": v.setpoints_received,
                "setpoint_rate_hz": _rate(v.setpoints_received, v.first_setpoint_s, v.last_setpoint_s),
            }
            for v in sim.vehicles
        ],
        "links": dict(links),
        "handler_errors": fleet.handler_errors,
        "frames": stats.frames,
        "overruns": stats.overruns,
        "overrun_at_s": stats.overrun_at_s,
    }


def _rate(count: int, first: float | None, last: float | None) -> float:
    if count < 2 or first is None or last is None or last <= first:
        return 0.0
    return round((count - 1) / (last - first), 2)


def write_json_atomic(path: Path, data: dict[str, Any]) -> None:
    """Write next to the target and rename, so a reader never sees half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(data, fh, indent=2, default=_json_default)
            fh.write("\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _json_default(obj: object) -> object:
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")
