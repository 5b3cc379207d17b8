"""The simulated world: obstacles from a YAML file and ground-truth collision detection.

World files use the simulation's ENU frame (x east, y north, z up, metres about the origin;
the ground is z = 0). Obstacles are axis-aligned boxes (optionally yawed), spheres and
rectangular gate frames; a gate is turned into four boxes (two posts, a top and a bottom
bar) so that flying through the opening is free and touching the frame is a collision.
Collision checks are vectorised over vehicles and obstacles; drone-drone contacts come
from a KD-tree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from sitl.errors import ConfigError
from sitl.yamlfile import read_yaml


@dataclass(frozen=True)
class Box:
    name: str
    center_enu_m: tuple[float, float, float]
    size_m: tuple[float, float, float]
    yaw_deg: float = 0.0


@dataclass(frozen=True)
class Sphere:
    name: str
    center_enu_m: tuple[float, float, float]
    radius_m: float


@dataclass(frozen=True)
class Gate:
    """A rectangular frame around an opening centred at ``center_enu_m``; yaw 0 faces north."""

    name: str
    center_enu_m: tuple[float, float, float]
    width_m: float
    height_m: float
    yaw_deg: float = 0.0
    thickness_m: float = 0.1

    def frame_boxes(self) -> list[Box]:
        cx, cy, cz = self.center_enu_m
        w, h, t = self.width_m, self.height_m, self.thickness_m
        yaw = math.radians(self.yaw_deg)
        # Gate plane spans the local x axis (east when yaw = 0).
        ux, uy = math.cos(yaw), -math.sin(yaw)
        parts = [
            ("left", -(w + t) / 2, 0.0, (t, t, h + 2 * t)),
            ("right", (w + t) / 2, 0.0, (t, t, h + 2 * t)),
            ("top", 0.0, (h + t) / 2, (w, t, t)),
            ("bottom", 0.0, -(h + t) / 2, (w, t, t)),
        ]
        return [
            Box(f"{self.name}.{part}", (cx + ux * dx, cy + uy * dx, cz + dz), size, self.yaw_deg)
            for part, dx, dz, size in parts
        ]


@dataclass(frozen=True)
class World:
    boxes: tuple[Box, ...] = ()
    spheres: tuple[Sphere, ...] = ()
    gates: tuple[Gate, ...] = ()

    def all_boxes(self) -> list[Box]:
        out = list(self.boxes)
        for gate in self.gates:
            out.extend(gate.frame_boxes())
        return out


def _vec3(path: str, where: str, raw: Any) -> tuple[float, float, float]:
    if (
        not isinstance(raw, list)
        or len(raw) != 3
        or not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in raw)
    ):
        raise ConfigError(f"{path}: '{where}' must be a list of three finite numbers, got {raw!r}")
    return (float(raw[0]), float(raw[1]), float(raw[2]))


def _positive(path: str, where: str, raw: Any) -> float:
    if isinstance(raw, bool) or not isinstance(raw, int | float) or not 0 < raw < math.inf:
        raise ConfigError(f"{path}: '{where}' must be a positive number, got {raw!r}")
    return float(raw)


def _number(path: str, where: str, raw: Any) -> float:
    if isinstance(raw, bool) or not isinstance(raw, int | float) or not math.isfinite(raw):
        raise ConfigError(f"{path}: '{where}' must be a number, got {raw!r}")
    return float(raw)


_ALLOWED = {
    "box": {"name", "center", "size", "yaw"},
    "sphere": {"name", "center", "radius"},
    "gate": {"name", "center", "width", "height", "yaw", "thickness"},
}


def parse_world(data: Any, path: str) -> World:
    if data is None:
        return World()
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping with an 'obstacles' list")
    unknown = set(data) - {"obstacles", "name", "description", "start_altitude_m"}
    if unknown:
        raise ConfigError(f"{path}: unknown key '{sorted(unknown)[0]}' (expected 'obstacles')")
    items = data.get("obstacles")
    if items is None:
        items = []
    if not isinstance(items, list):
        raise ConfigError(f"{path}: 'obstacles' must be a list")
    boxes: list[Box] = []
    spheres: list[Sphere] = []
    gates: list[Gate] = []
    for k, item in enumerate(items):
        where = f"obstacles[{k}]"
        if not isinstance(item, dict) or item.get("type") not in _ALLOWED:
            raise ConfigError(f"{path}: '{where}.type' must be one of box, sphere, gate")
        kind = item["type"]
        extra = set(item) - _ALLOWED[kind] - {"type"}
        if extra:
            raise ConfigError(f"{path}: unknown key '{where}.{sorted(extra)[0]}' for a {kind}")
        name = str(item.get("name", f"{kind}{k}"))
        if "center" not in item:
            raise ConfigError(f"{path}: missing key '{where}.center'")
        center = _vec3(path, f"{where}.center", item["center"])
        if kind == "box":
            size = _vec3(path, f"{where}.size", item.get("size"))
            if min(size) <= 0:
                raise ConfigError(f"{path}: '{where}.size' must be positive, got {list(size)}")
            yaw = _number(path, f"{where}.yaw", item.get("yaw", 0.0))
            boxes.append(Box(name, center, size, yaw))
        elif kind == "sphere":
            spheres.append(Sphere(name, center, _positive(path, f"{where}.radius", item.get("radius"))))
        else:
            gates.append(
                Gate(
                    name,
                    center,
                    _positive(path, f"{where}.width", item.get("width")),
                    _positive(path, f"{where}.height", item.get("height")),
                    _number(path, f"{where}.yaw", item.get("yaw", 0.0)),
                    _positive(path, f"{where}.thickness", item.get("thickness", 0.1)),
                )
            )
    return World(tuple(boxes), tuple(spheres), tuple(gates))


def load_world(path: str | Path) -> World:
    return parse_world(read_yaml(path, "world file"), str(path))


@dataclass(frozen=True)
class Collision:
    """One ground-truth collision event."""

    t_s: float
    kind: str  # "obstacle", "drone", "hard_landing"
    vehicle: int  # index
    other: str  # obstacle name, other vehicle index, or "ground"
    speed_mps: float


@dataclass
class CollisionMonitor:
    """Detects the start of each contact (not every step of it) so events are counted once."""

    world: World
    radius_m: float
    hard_landing_speed_mps: float
    events: list[Collision] = field(default_factory=list)

    def __post_init__(self) -> None:
        boxes = self.world.all_boxes()
        self._box_names = [b.name for b in boxes]
        self._box_c = np.array([b.center_enu_m for b in boxes]).reshape(-1, 3)
        self._box_h = np.array([b.size_m for b in boxes]).reshape(-1, 3) / 2
        yaw = np.radians([b.yaw_deg for b in boxes])
        self._box_cos, self._box_sin = np.cos(yaw), np.sin(yaw)
        self._sph_names = [s.name for s in self.world.spheres]
        self._sph_c = np.array([s.center_enu_m for s in self.world.spheres]).reshape(-1, 3)
        self._sph_r = np.array([s.radius_m for s in self.world.spheres])
        self._in_obstacle: set[tuple[int, str]] = set()
        self._in_pair: set[tuple[int, int]] = set()

    def check(
        self,
        t_s: float,
        pos_enu_m: np.ndarray,
        vel_enu_mps: np.ndarray,
        touchdown_speed_mps: np.ndarray | None = None,
    ) -> list[Collision]:
        new: list[Collision] = []
        speed = np.sqrt((vel_enu_mps**2).sum(axis=1))
        touching: set[tuple[int, str]] = set()
        if len(self._box_names):
            d = pos_enu_m[:, None, :] - self._box_c[None, :, :]
            # Into each box's yawed frame (yaw about up, measured like a heading: clockwise).
            lx = d[..., 0] * self._box_cos - d[..., 1] * self._box_sin
            ly = d[..., 0] * self._box_sin + d[..., 1] * self._box_cos
            local = np.stack([lx, ly, d[..., 2]], axis=-1)
            outside = np.maximum(np.abs(local) - self._box_h[None], 0.0)
            hit = (outside**2).sum(axis=-1) < self.radius_m**2
            for i, j in zip(*np.nonzero(hit), strict=True):
                touching.add((int(i), self._box_names[j]))
        if len(self._sph_names):
            dist = np.sqrt(((pos_enu_m[:, None, :] - self._sph_c[None]) ** 2).sum(axis=-1))
            hit = dist < self._sph_r[None] + self.radius_m
            for i, j in zip(*np.nonzero(hit), strict=True):
                touching.add((int(i), self._sph_names[j]))
        for i, name in sorted(touching - self._in_obstacle):
            new.append(Collision(t_s, "obstacle", i, name, float(speed[i])))
        self._in_obstacle = touching

        pairs = cKDTree(pos_enu_m).query_pairs(2 * self.radius_m, output_type="set")
        for i, j in sorted(pairs - self._in_pair):
            rel = float(np.linalg.norm(vel_enu_mps[i] - vel_enu_mps[j]))
            new.append(Collision(t_s, "drone", i, str(j), rel))
            new.append(Collision(t_s, "drone", j, str(i), rel))
        self._in_pair = pairs

        if touchdown_speed_mps is not None:
            for i in np.nonzero(touchdown_speed_mps > self.hard_landing_speed_mps)[0]:
                new.append(Collision(t_s, "hard_landing", int(i), "ground", float(touchdown_speed_mps[i])))
        self.events.extend(new)
        return new
