"""A course flight's score and its report, for a flight the operator flies in the flight screen.

:class:`CourseScore` watches a flight from telemetry, one call per control tick: gate crossings
in order (judged on the swarm's centroid, ``GateProgress``), contacts with the course and
between drones (the simulator's geometry, ``collision_monitor``) and touchdowns faster than the
airframe's hard-landing speed. :func:`flight_report` turns it and the control loop's statistics
into a ``gs-flight-report`` version 1 with the keys and meanings of ``gs fly --headless``'s
(``groundstation.flight.fly``), so a study reads a screen trial and a headless one alike.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from groundstation.course.course import Course, GateProgress, collision_monitor, gate_frame
from groundstation.flight.fly import HARD_LANDING_MPS, collisions_drone
from groundstation.link.ids import label, network_of, sysid_of

CLEAR_OF_LAST_GATE_M = 3.0  # every vehicle this far past the last gate before the flight ends
MAV_LANDED_STATE_ON_GROUND = 1


@dataclass
class CourseScore:
    """Gates, collisions and hard landings of one flight; times are seconds since ``t0_s``."""

    course: Course | None
    sysids: list[int]
    t0_s: float = 0.0
    gate_times_s: list[float] = field(default_factory=list)
    collisions: list[Any] = field(default_factory=list)
    hard_landings: list[int] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.progress = GateProgress(self.course) if self.course is not None else None
        self.monitor = collision_monitor(self.course) if self.course is not None else None
        self._sink_mps = dict.fromkeys(self.sysids, 0.0)
        self._airborne = dict.fromkeys(self.sysids, True)

    @property
    def completed(self) -> bool:
        return self.progress is not None and self.progress.completed

    def watch(self, now_s: float, pos: np.ndarray, vel: np.ndarray, landed: Sequence[int | None]) -> int | None:
        """One sample of every vehicle's position and velocity (ENU) and MAVLink landed state;
        returns the index of a gate the swarm has just crossed, or None."""
        t = now_s - self.t0_s
        if self.monitor is not None and not np.isnan(pos).any():
            self.collisions.extend(self.monitor.check(t, pos, vel))
        for sysid, v, state in zip(self.sysids, vel, landed, strict=True):
            on_ground = state == MAV_LANDED_STATE_ON_GROUND
            if self._airborne[sysid] and on_ground and self._sink_mps[sysid] > HARD_LANDING_MPS:
                self.hard_landings.append(sysid)
            self._airborne[sysid] = not on_ground
            if not on_ground:
                self._sink_mps[sysid] = max(0.0, -float(v[2]))
        if self.progress is None or np.isnan(pos).any():
            return None
        if self.progress.update(pos.mean(axis=0), t):
            self.gate_times_s.append(t)
            return len(self.gate_times_s) - 1
        return None

    def cleared(self, pos: np.ndarray) -> bool:
        """The course is completed and every vehicle is well past the last gate."""
        if self.course is None or not self.completed or np.isnan(pos).any():
            return False
        last = self.course.gates[-1]
        _, through = gate_frame(last)
        return bool(((pos - np.array(last.center_enu_m)) @ through).min() > CLEAR_OF_LAST_GATE_M)

    def course_dict(self) -> dict[str, Any] | None:
        if self.course is None:
            return None
        times = self.gate_times_s
        return {"name": self.course.name, "completed": self.completed,
                "time_s": round(times[-1], 2) if self.completed else None,
                "gates": [{"index": k, "passed": k < len(times),
                           "time_s": round(times[k], 2) if k < len(times) else None}
                          for k in range(len(self.course.gates))]}  # fmt: skip

    def collisions_dict(self) -> dict[str, int]:
        drones = len(collisions_drone(self.collisions))
        obstacle = sum(1 for c in self.collisions if c.kind == "obstacle")
        return {"total": obstacle + drones + len(self.hard_landings), "drone_drone": drones,
                "drone_obstacle": obstacle, "hard_landing": len(self.hard_landings)}  # fmt: skip


def pct(values_ms: np.ndarray, q: float) -> float | None:
    return round(float(np.percentile(values_ms, q)), 3) if len(values_ms) else None


def flight_report(score: CourseScore, fleet: Any, loop: Any, duration_s: float, flight_s: float,
                  landed: dict[int, bool], pilot: dict[str, Any]) -> dict[str, Any]:  # fmt: skip
    """The ``gs-flight-report`` v1 of a flight that has landed: ``loop`` is its SwarmLoop,
    ``landed`` whether each vehicle's land command succeeded, ``pilot`` who flew it."""
    ids = score.sysids
    stats = loop.stats
    jitter, latency = np.array(stats.jitter_s) * 1000, np.array(stats.latency_s) * 1000
    sending, late = np.array(stats.send_s) * 1000, np.array(stats.timer_late_s) * 1000
    samples = stats.spread_samples
    spread = np.array(samples[len(samples) // 2 :]) if samples else np.zeros((0, 2))
    return {
        "format": "gs-flight-report", "version": 1,
        "duration_s": round(duration_s, 2), "flight_s": round(flight_s, 2),
        "vehicles": vehicle_rows(fleet, ids, flight_s, landed),
        "course": score.course_dict(),
        "collisions": score.collisions_dict(),
        "min_separation_m": round(stats.min_separation_m, 3),
        "spread": {"commanded_m": round(float(spread[:, 0].mean()), 3) if len(spread) else None,
                   "achieved_m": round(float(spread[:, 1].mean()), 3) if len(spread) else None},
        "loop": {"rate_hz": round(stats.ticks / max(flight_s, 1e-9), 2), "jitter_p99_ms": pct(jitter, 99),
                 "timer_late_p99_ms": pct(late, 99), "holds": stats.holds},
        "pilot": pilot,
        "latency_ms": {"p50": pct(latency, 50), "p99": pct(latency, 99),
                       "send_p50": pct(sending, 50), "send_p99": pct(sending, 99)},
    }  # fmt: skip


def vehicle_rows(fleet: Any, ids: Sequence[int], flight_s: float, landed: dict[int, bool]) -> list[dict[str, Any]]:
    """A report's ``vehicles``: each vehicle's name (``network:sysid`` past network 0), role,
    setpoint rate, link losses and how it ended; the first of ``ids`` is the leader."""
    rows = []
    for s in ids:
        snap = fleet.snapshot(s)
        rows.append({
            "vehicle": label(s), "network": network_of(s), "sysid": sysid_of(s),
            "role": "leader" if s == ids[0] else "follower",
            "setpoint_rate_hz": round(fleet.vehicles[s].stream.sent / max(flight_s, 1e-9), 1),
            "link_lost_events": sum(1 for a in fleet.alerts if a.sysid == s and "link lost" in a.text),
            "packet_loss": round(snap.packet_loss, 3), "final_mode": snap.mode, "armed_at_end": snap.armed,
            "landed": landed.get(s, False),
        })  # fmt: skip
    return rows


def sitl_collisions(summary: dict[str, Any]) -> dict[str, int]:
    """The simulator's ground-truth collision count, from its summary file, as ``gs fly`` reports it."""
    truth = summary["collisions"]
    return {"total": truth["total"] - truth["drone"],  # drone-drone events are listed once per vehicle
            "drone_drone": truth["drone"], "drone_obstacle": truth["obstacle"],
            "hard_landing": truth["hard_landing"]}  # fmt: skip
