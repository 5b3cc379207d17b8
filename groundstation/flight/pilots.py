"""Pilots that issue DoF commands: the scripted operator that flies a course."""

from __future__ import annotations

import numpy as np

from groundstation.course.course import Course, gate_frame
from groundstation.swarm.leader import DofCommand


class CoursePilot:
    """Steers the leader's reference through the gates in order, velocity-style, and widens the
    swarm where a gate holds an obstacle it must split around."""

    def __init__(self, course: Course, speed_gain: float = 0.8, lead_m: float = 4.0,
                 spread_m: float = 2.2, split_spread_m: float = 3.2) -> None:  # fmt: skip
        self.course = course
        self.gain = speed_gain
        self.lead_m = lead_m
        self.spread_m = spread_m
        self.split_spread_m = split_spread_m
        self.waypoints: list[tuple[np.ndarray, float]] = []
        spheres = [np.array(s.center_enu_m) for s in course.world.spheres]
        for k, gate in enumerate(course.gates):
            centre = np.array(gate.center_enu_m)
            across, through = gate_frame(gate)
            blocked = any(np.linalg.norm(c - centre) < min(gate.width_m, gate.height_m) / 2 for c in spheres)
            # Aim beside an obstacle inside the gate; the followers split around it.
            aim = centre + across * (gate.width_m / 4 if blocked else 0.0)
            spread = self.split_spread_m if blocked else self.spread_m
            self.waypoints.append((aim - through * lead_m, spread))
            beyond = lead_m * (3.0 if k == len(course.gates) - 1 else 1.0)  # clear the last gate well
            self.waypoints.append((aim + through * beyond, spread))
        self.index = 0

    def command(self, reference_enu: np.ndarray, spread_now_m: float, t_s: float) -> DofCommand:
        while (
            self.index < len(self.waypoints) - 1 and np.linalg.norm(self.waypoints[self.index][0] - reference_enu) < 1.0
        ):
            self.index += 1
        target, spread = self.waypoints[self.index]
        err = target - reference_enu
        dist = float(np.linalg.norm(err))
        v = err / dist * min(1.0, dist * 0.5) if dist > 1e-6 else np.zeros(3)
        v = v * (self.gain if dist > 0.5 else 0.0)
        return DofCommand(x=float(v[0]), y=float(v[1]), z=float(v[2]),
                          spread=float(np.clip((spread - spread_now_m) * 0.5, -1, 1)), t_s=t_s)  # fmt: skip

    @property
    def done(self) -> bool:
        return self.index >= len(self.waypoints) - 1
