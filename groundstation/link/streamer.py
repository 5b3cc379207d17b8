"""Setpoint streaming: each vehicle's latest setpoint, sent at a fixed rate, never stale.

A setpoint is valid for ``valid_s`` after it was made. While valid it is re-sent at the
stream rate (PX4 needs > 2 Hz to stay in OFFBOARD, ArduPilot velocity targets expire after
GUID_TIMEOUT); once it is older, the vehicle is sent a hold at the position it had when the
setpoint went stale, never the old command again.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

# POSITION_TARGET_TYPEMASK (set bit = ignore): position 0b111, velocity 0b111000,
# acceleration 0b111000000, yaw 1024, yaw rate 2048.
_ACC = 0b111000000
_YAW_RATE = 2048
_YAW = 1024
TYPE_MASKS = {
    ("position", False): 0b111000 | _ACC | _YAW | _YAW_RATE,  # 3576
    ("position", True): 0b111000 | _ACC | _YAW_RATE,  # 2552
    ("velocity", False): 0b111 | _ACC | _YAW | _YAW_RATE,  # 3527
    ("velocity", True): 0b111 | _ACC | _YAW_RATE,  # 2503
    ("position_velocity", False): _ACC | _YAW | _YAW_RATE,  # 3520
    ("position_velocity", True): _ACC | _YAW_RATE,  # 2496
}
DEFAULT_VALID_S = 0.25
_ZERO = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Setpoint:
    """A target in the shared ENU frame; yaw is a heading in the NED sense (None: keep)."""

    kind: str  # "position", "velocity" or "position_velocity"
    pos_enu_m: tuple[float, float, float] | None = None
    vel_enu_mps: tuple[float, float, float] | None = None
    yaw_ned_rad: float | None = None
    made_s: float = 0.0
    valid_s: float = DEFAULT_VALID_S

    def __post_init__(self) -> None:
        if self.kind not in ("position", "velocity", "position_velocity"):
            raise ValueError(f"setpoint kind {self.kind!r}: expected position, velocity or position_velocity")
        if self.kind != "velocity" and self.pos_enu_m is None:
            raise ValueError(f"a {self.kind} setpoint needs pos_enu_m")
        if self.kind != "position" and self.vel_enu_mps is None:
            raise ValueError(f"a {self.kind} setpoint needs vel_enu_mps")
        if not self.valid_s > 0:
            raise ValueError("valid_s must be positive")

    def stale(self, now: float) -> bool:
        return now - self.made_s > self.valid_s


@dataclass
class StreamSlot:
    """The stream state of one vehicle."""

    setpoint: Setpoint | None = None
    hold_ned: np.ndarray | None = None  # hold point (vehicle LOCAL_NED) once stale
    hold_yaw: float = math.nan
    sent: int = 0
    holds_sent: int = 0

    def next_message(
        self,
        now: float,
        current_ned: np.ndarray | None,
        yaw_ned: float,
        to_ned: Callable[[tuple[float, float, float], bool], Iterable[float]],
    ) -> tuple[int, tuple[float, ...], tuple[float, ...], float] | None:
        """(type_mask, position NED, velocity NED, yaw) to send now, or None if nothing can be sent."""
        sp = self.setpoint
        if sp is not None and not sp.stale(now):
            self.hold_ned = None
            pos = tuple(map(float, to_ned(sp.pos_enu_m, False))) if sp.pos_enu_m is not None else _ZERO
            vel = tuple(map(float, to_ned(sp.vel_enu_mps, True))) if sp.vel_enu_mps is not None else _ZERO
            yaw = sp.yaw_ned_rad
            return TYPE_MASKS[(sp.kind, yaw is not None)], pos, vel, 0.0 if yaw is None else yaw
        # Stale or never set: hold where the vehicle was when the setpoint went stale.
        if self.hold_ned is None:
            if current_ned is None:
                return None
            self.hold_ned = np.array(current_ned, dtype=float)
            self.hold_yaw = yaw_ned
        self.holds_sent += 1
        return TYPE_MASKS[("position", True)], tuple(float(v) for v in self.hold_ned), (0.0, 0.0, 0.0), self.hold_yaw
