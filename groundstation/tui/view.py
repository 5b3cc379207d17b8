"""What the flight screen shows: one immutable snapshot, made by the session ~10 times a second."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from groundstation.course.course import Course


@dataclass(frozen=True)
class VehicleRow:
    sysid: int
    role: str  # leader | follower
    mode: str
    armed: bool
    altitude_m: float
    speed_mps: float
    battery_pct: float | None
    heartbeat_age_s: float
    packet_loss: float
    setpoint_hz: float
    pos_enu_m: tuple[float, float, float]
    vel_enu_mps: tuple[float, float, float]
    lost: bool = False


@dataclass(frozen=True)
class FlightView:
    t_s: float
    vehicles: list[VehicleRow]
    dof: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)  # commanded, normalised [-1, 1]
    dof_modes: tuple[str, str, str, str] = ("V", "V", "V", "V")
    source: str = "keyboard"  # hands | keyboard
    tracking: str = ""  # e.g. "right left 60 Hz"
    confidence: float | None = None
    clutch: str = ""  # engaged | released | ""
    held: bool = False
    loop_rate_hz: float = 0.0
    jitter_p99_ms: float = 0.0
    latency_p99_ms: float = 0.0
    tlog: str | None = None
    recording: str | None = None
    kill_warning: str = ""
    alerts: list[str] = field(default_factory=list)  # new since the previous view
    gates: list[tuple[tuple[float, float, float], tuple[float, float, float]]] = field(default_factory=list)
    spheres: list[tuple[float, float, float, float]] = field(default_factory=list)  # (e, n, u, radius)

    @property
    def airborne(self) -> bool:
        return any(v.armed and v.altitude_m > 0.3 for v in self.vehicles)

    def positions(self) -> np.ndarray:
        return np.array([v.pos_enu_m for v in self.vehicles]).reshape(-1, 3)

    def velocities(self) -> np.ndarray:
        return np.array([v.vel_enu_mps for v in self.vehicles]).reshape(-1, 3)


Segment = tuple[tuple[float, float, float], tuple[float, float, float]]
Sphere = tuple[float, float, float, float]


def course_shapes(course: Course | None) -> tuple[list[Segment], list[Sphere]]:
    """What the views draw of a course: each gate as the segment across its opening, and the
    world's spheres as (e, n, u, radius)."""
    if course is None:
        return [], []
    from groundstation.course.course import gate_frame

    gates = []
    for g in course.gates:
        across, _ = gate_frame(g)
        c = np.array(g.center_enu_m)
        half = across * g.width_m / 2
        a, b = c - half, c + half
        gates.append(((float(a[0]), float(a[1]), float(a[2])), (float(b[0]), float(b[1]), float(b[2]))))
    return gates, [(*s.center_enu_m, s.radius_m) for s in course.world.spheres]
