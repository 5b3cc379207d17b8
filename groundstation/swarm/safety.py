"""The safety layer: every velocity setpoint passes through it before it leaves.

In order: hold everything when the operator's input is stale (dead-man) or the leader's
telemetry is lost; keep every vehicle inside the geofence box and between the altitude floor
and ceiling; keep pairs apart predictively (remove the approaching part of their relative
velocity before they can come within d_min over the prediction horizon, push apart when
already too close), treating lost vehicles' last known positions as obstacles; then clamp
speed and the change of command (acceleration). Pure: arrays in, arrays and a report out.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree


@dataclass(frozen=True)
class SafetyLimits:
    fence_min_enu_m: tuple[float, float, float] = (-50.0, -50.0, 0.0)
    fence_max_enu_m: tuple[float, float, float] = (50.0, 50.0, 30.0)
    altitude_floor_m: float = 1.0
    altitude_ceiling_m: float = 25.0
    max_speed_mps: float = 3.0
    max_accel_mps2: float = 3.0
    min_separation_m: float = 1.5
    horizon_s: float = 1.5
    response_s: float = 0.5  # how long a vehicle takes to follow a new velocity command
    margin_m: float = 0.3  # kept in hand beyond min_separation_m for lag and crowding
    push_gain_per_s: float = 2.0
    deadman_s: float = 0.5

    def __post_init__(self) -> None:
        if not all(lo < hi for lo, hi in zip(self.fence_min_enu_m, self.fence_max_enu_m, strict=True)):
            raise ValueError("fence_min_enu_m must be below fence_max_enu_m on every axis")
        if not self.altitude_floor_m < self.altitude_ceiling_m:
            raise ValueError("altitude_floor_m must be below altitude_ceiling_m")
        for name in ("max_speed_mps", "max_accel_mps2", "min_separation_m", "horizon_s", "deadman_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive")


@dataclass
class SafetyReport:
    held: str = ""  # why everything holds ("" when not)
    fence: int = 0
    altitude: int = 0
    separation: int = 0
    speed: int = 0
    accel: int = 0
    closest_m: float = float("inf")
    reasons: list[str] = field(default_factory=list)


def _bound_box(
    pos: np.ndarray, vel: np.ndarray, cmd: np.ndarray, lo: np.ndarray, hi: np.ndarray, limits: SafetyLimits
) -> np.ndarray:
    """Velocity that keeps the braking point inside [lo, hi]; an overshoot is pushed back."""
    fastest = np.where(np.abs(vel) > np.abs(cmd), vel, cmd)
    brake = np.abs(fastest) * fastest / (2 * limits.max_accel_mps2)  # per-axis stopping distance
    ahead = pos + brake
    over_hi = ahead > hi
    under_lo = ahead < lo
    out = cmd.copy()
    out = np.where(over_hi & (out > 0), 0.0, out)
    out = np.where(under_lo & (out < 0), 0.0, out)
    # Outside already: come back at least at the push speed (faster if so commanded).
    out = np.where(pos > hi, np.minimum(out, -limits.push_gain_per_s * (pos - hi)), out)
    out = np.where(pos < lo, np.maximum(out, limits.push_gain_per_s * (lo - pos)), out)
    return out


def apply(
    pos: np.ndarray,
    vel: np.ndarray,
    cmd: np.ndarray,
    prev_cmd: np.ndarray,
    dt: float,
    limits: SafetyLimits,
    input_age_s: float = 0.0,
    leader_ok: bool = True,
    obstacles: np.ndarray | None = None,
    obstacle_keep_m: np.ndarray | None = None,
) -> tuple[np.ndarray, SafetyReport]:
    """Safe velocity commands ``(N, 3)`` (ENU) for commanded ``cmd``; ``pos``/``vel`` are telemetry.

    ``obstacles`` are static points (lost vehicles' last positions, the nearest points of walls
    and gate frames); each keeps ``obstacle_keep_m`` (default min_separation_m) of clearance.
    """
    report = SafetyReport()
    n = pos.shape[0]
    out = np.array(cmd, dtype=float)
    if input_age_s > limits.deadman_s:
        report.held = f"operator input {input_age_s:.2f} s old"
    elif not leader_ok:
        report.held = "leader telemetry lost"
    if report.held:
        out[:] = 0.0

    # Geofence box and altitude band.
    lo = np.array(limits.fence_min_enu_m, dtype=float)
    hi = np.array(limits.fence_max_enu_m, dtype=float)
    lo[2] = max(lo[2], limits.altitude_floor_m)
    hi[2] = min(hi[2], limits.altitude_ceiling_m)
    bounded = _bound_box(pos, vel, out, lo, hi, limits)
    changed = ~np.isclose(bounded, out)
    report.fence += int(changed[:, :2].any(axis=1).sum())
    report.altitude += int(changed[:, 2].sum())
    out = bounded

    # Separation, predictive: pairs (and lost vehicles' last positions) that could meet.
    touched = np.zeros(n, dtype=bool)
    others = pos if obstacles is None or len(obstacles) == 0 else np.vstack([pos, obstacles])
    m = others.shape[0]
    keep_of = np.full(m, limits.min_separation_m)
    if m > n and obstacle_keep_m is not None:
        keep_of[n:] = obstacle_keep_m
    if m >= 2:
        # No pair can close faster than twice the fastest vehicle (by command or by motion).
        fastest = min(
            limits.max_speed_mps, float(max(np.linalg.norm(out, axis=1).max(), np.linalg.norm(vel, axis=1).max()))
        )
        reach = float(keep_of.max()) + limits.margin_m + 2 * fastest * (limits.horizon_s + limits.response_s)
        pairs = cKDTree(others).query_pairs(reach, output_type="ndarray")
        pairs = pairs[pairs[:, 0] < n] if len(pairs) else pairs
        if len(pairs):
            i, j = pairs[:, 0], pairs[:, 1]
            d_keep = np.where(j >= n, keep_of[j], limits.min_separation_m) + limits.margin_m
            r = others[j] - others[i]
            dist = np.linalg.norm(r, axis=1)
            report.closest_m = float(dist.min())
            unit = r / np.maximum(dist, 1e-9)[:, None]
            other_actual = np.vstack([vel, np.zeros((m - n, 3))])
            closing_now = -((other_actual[j] - other_actual[i]) * unit).sum(axis=1)
            # Distance still free once the vehicles' own response lag has been used up, and the
            # closing speed that braking at the acceleration limit can still absorb in it.
            room = np.maximum(dist - d_keep - np.maximum(closing_now, 0.0) * limits.response_s, 0.0)
            allowed = np.minimum(np.sqrt(2 * limits.max_accel_mps2 * room), room / limits.horizon_s * 2)
            too_close = dist < d_keep
            # Pairs that no command within the speed limit could bring too close drop out here.
            live = too_close | (allowed < 2 * fastest)
            if not live.all():
                i, j, d_keep, dist, unit, allowed, too_close = (
                    a[live] for a in (i, j, d_keep, dist, unit, allowed, too_close)
                )
            push = np.where(too_close, limits.push_gain_per_s * (d_keep - dist), 0.0)
            static_j = j >= n  # an obstacle does not move: agent i takes the whole correction
            share_i = np.where(static_j, 1.0, 0.5)[:, None]
            acted = np.zeros(len(i), dtype=bool)
            # A few Gauss-Seidel passes: one vehicle's correction can close it on a third.
            for _ in range(8):
                other_vel = np.vstack([out, np.zeros((m - n, 3))])
                closing_cmd = -((other_vel[j] - other_vel[i]) * unit).sum(axis=1)
                excess = np.maximum(np.maximum(closing_cmd, 0.0) - allowed, 0.0) + push
                push = np.zeros_like(push)  # the push is applied once
                now = excess > 1e-9
                if not now.any():
                    break
                acted |= now
                fix = excess[:, None] * unit
                delta = np.empty((m, 3))
                for axis in range(3):  # bincount sums per vehicle far faster than np.add.at
                    delta[:, axis] = np.bincount(i, -fix[:, axis] * share_i[:, 0], minlength=m) + np.bincount(
                        j, fix[:, axis] * (1 - share_i[:, 0]), minlength=m
                    )
                out = out + delta[:n]
            report.separation += int(acted.sum())
            touched[i[acted]] = True
            touched[j[acted & ~static_j]] = True

    # Speed, then acceleration (change of command).
    speed = np.linalg.norm(out, axis=1)
    fast = speed > limits.max_speed_mps
    report.speed += int(fast.sum())
    out[fast] *= (limits.max_speed_mps / speed[fast])[:, None]
    step = out - prev_cmd
    step_norm = np.linalg.norm(step, axis=1)
    max_step = limits.max_accel_mps2 * dt
    # Separation corrections and a hold (stop now) are never slowed down by the ramp.
    jerky = (step_norm > max_step) & ~touched & (not report.held)
    if jerky.any():
        report.accel += int(jerky.sum())
        out[jerky] = prev_cmd[jerky] + step[jerky] * (max_step / step_norm[jerky])[:, None]
    return out, report
