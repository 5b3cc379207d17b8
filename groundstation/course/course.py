"""A gate course: gates in crossing order, other obstacles, gate crossing and collisions.

The file is a SITL world file (``obstacles`` with boxes, spheres and gates, ENU metres about the
origin) with a ``name``; gates are crossed in the order they are listed. Collisions are
counted from telemetry with the simulator's own geometry (``sitl.world``), so gs and the SITL
use one definition of a contact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from sitl.errors import ConfigError
from sitl.world import CollisionMonitor, Gate, World, parse_world
from sitl.yamlfile import parse_yaml, read_yaml

BUILTIN = ("gates4",)


@dataclass(frozen=True)
class Course:
    name: str
    path: Path
    world: World
    start_altitude_m: float

    @property
    def gates(self) -> tuple[Gate, ...]:
        return self.world.gates


def course_path(name_or_path: str) -> Path:
    if name_or_path in BUILTIN:
        return Path(str(resources.files("groundstation.course").joinpath(f"courses/{name_or_path}.yaml")))
    return Path(name_or_path)


def load_course(name_or_path: str) -> Course:
    path = course_path(name_or_path)
    if name_or_path not in BUILTIN and not path.exists():
        raise ConfigError(f"{name_or_path}: no such course file (built in: {', '.join(BUILTIN)})")
    data = read_yaml(path, "course file") if name_or_path not in BUILTIN else parse_yaml(path.read_text(), str(path))
    world = parse_world(data, str(path))
    if not world.gates:
        raise ConfigError(f"{path}: a course needs at least one obstacle of type gate")
    alt = data.get("start_altitude_m", 3.0) if isinstance(data, dict) else 3.0
    if isinstance(alt, bool) or not isinstance(alt, int | float) or not 1.0 <= alt <= 50.0:
        raise ConfigError(f"{path}: 'start_altitude_m' must be a number in [1, 50] m")
    return Course(str(data.get("name", path.stem)), path, world, float(alt))


def gate_frame(gate: Gate) -> tuple[np.ndarray, np.ndarray]:
    """(across, through) unit vectors of a gate in ENU: along its width and its normal."""
    yaw = math.radians(gate.yaw_deg)
    across = np.array([math.cos(yaw), -math.sin(yaw), 0.0])
    through = np.array([math.sin(yaw), math.cos(yaw), 0.0])
    return across, through


@dataclass
class GateProgress:
    """Which gates the swarm has crossed, in order, judged on the swarm's centroid."""

    course: Course
    next_gate: int = 0
    times_s: list[float] = field(default_factory=list)
    _last_side: float | None = None

    @property
    def completed(self) -> bool:
        return self.next_gate >= len(self.course.gates)

    def update(self, centroid_enu: np.ndarray, t_s: float) -> bool:
        """True when the centroid just crossed the next gate through its opening."""
        if self.completed:
            return False
        gate = self.course.gates[self.next_gate]
        across, through = gate_frame(gate)
        rel = centroid_enu - np.array(gate.center_enu_m)
        side = float(rel @ through)
        crossed = self._last_side is not None and self._last_side < 0 <= side
        self._last_side = side
        if crossed and abs(float(rel @ across)) <= gate.width_m / 2 and abs(rel[2]) <= gate.height_m / 2:
            self.times_s.append(t_s)
            self.next_gate += 1
            self._last_side = None
            return True
        return False


def collision_monitor(course: Course, radius_m: float = 0.35, hard_landing_mps: float = 3.0) -> CollisionMonitor:
    """The simulator's contact geometry, fed from telemetry."""
    return CollisionMonitor(course.world, radius_m, hard_landing_mps)
