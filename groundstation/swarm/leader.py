"""DoF commands to the leader's reference.

The operator commands four DoFs in their view frame (x right, y forward, z up, spread). Each
DoF is in position mode (the target is origin + gain * command) or velocity mode (the target
moves at gain * command); an operator heading rotates the view frame into the world's ENU.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class DofCommand:
    """One operator sample; values are nominally in [-1, 1]; ``t_s`` is when it was sampled.

    ``hold``: the operator, tracked and present, holds the reference where it is (a clutch let go
    of on a visible hand, like lifting a mouse): the swarm completes the move it was given and
    stops there. It is live input, not stale input (which holds the swarm where it is now).
    """

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    spread: float = 0.0
    t_s: float = 0.0
    hold: bool = False

    def vector(self) -> np.ndarray:
        return np.array([self.x, self.y, self.z, self.spread], dtype=float)


@dataclass(frozen=True)
class DofAxis:
    mode: str = "velocity"  # "position" or "velocity"
    gain: float = 2.0  # m per unit (position) or m/s per unit (velocity)

    def __post_init__(self) -> None:
        if self.mode not in ("position", "velocity"):
            raise ValueError(f"DoF mode {self.mode!r}: expected position or velocity")
        if not self.gain > 0:
            raise ValueError("DoF gain must be positive")


@dataclass(frozen=True)
class LeaderConfig:
    x: DofAxis = field(default_factory=DofAxis)
    y: DofAxis = field(default_factory=DofAxis)
    z: DofAxis = field(default_factory=lambda: DofAxis("velocity", 1.0))
    spread: DofAxis = field(default_factory=lambda: DofAxis("velocity", 1.0))
    heading_rad: float = 0.0  # operator view frame's forward axis, counter-clockwise from north
    spread_nominal_m: float = 3.0
    spread_min_m: float = 1.5
    spread_max_m: float = 8.0


@dataclass(frozen=True)
class LeaderReference:
    pos_enu_m: np.ndarray
    vel_enu_mps: np.ndarray
    spread_m: float


class LeaderCommander:
    def __init__(self, config: LeaderConfig, origin_enu_m: np.ndarray) -> None:
        self.config = config
        self.origin = np.asarray(origin_enu_m, dtype=float).copy()
        self.target = self.origin.copy()
        self.spread = config.spread_nominal_m
        self.spread_origin = config.spread_nominal_m  # what a position-mode spread command of 0 means
        c, s = math.cos(config.heading_rad), math.sin(config.heading_rad)
        # View (right, forward, up) -> ENU, for an operator facing heading_rad from north.
        self.view_to_enu = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def update(self, cmd: DofCommand, dt: float) -> LeaderReference:
        cfg = self.config
        v = np.clip(cmd.vector(), -1.0, 1.0)
        axes = (cfg.x, cfg.y, cfg.z)
        vel = np.zeros(3)
        for k, axis in enumerate(axes):
            world_dir = self.view_to_enu[:, k]
            if axis.mode == "position":
                # Position mode: the target sits at origin + gain * command along the axis.
                along = float(world_dir @ (self.target - self.origin))
                self.target = self.target + world_dir * (axis.gain * v[k] - along)
            else:
                vel += world_dir * axis.gain * v[k]
        self.target = self.target + vel * dt
        if cfg.spread.mode == "position":
            self.spread = self.spread_origin + cfg.spread.gain * v[3]
        else:
            self.spread += cfg.spread.gain * v[3] * dt
        self.spread = min(max(self.spread, cfg.spread_min_m), cfg.spread_max_m)
        return LeaderReference(self.target.copy(), vel, self.spread)

    def reference(self) -> LeaderReference:
        """The reference as it stands, not moving (what a hold flies to)."""
        return LeaderReference(self.target.copy(), np.zeros(3), self.spread)

    def rereference(self, cmd: DofCommand) -> None:
        """Bumpless engage: move the origin of every position-mode DoF so that ``cmd`` maps to
        where the reference is now (the swarm does not jump to wherever the command points)."""
        cfg = self.config
        v = np.clip(cmd.vector(), -1.0, 1.0)
        for k, axis in enumerate((cfg.x, cfg.y, cfg.z)):
            if axis.mode == "position":
                world_dir = self.view_to_enu[:, k]
                along = float(world_dir @ (self.target - self.origin))
                self.origin = self.origin + world_dir * (along - axis.gain * v[k])
        if cfg.spread.mode == "position":
            self.spread_origin = self.spread - cfg.spread.gain * v[3]

    def hold_at(self, pos_enu_m: np.ndarray) -> None:
        """Stale input: the reference stops where the leader is."""
        self.target = np.asarray(pos_enu_m, dtype=float).copy()
