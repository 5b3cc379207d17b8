"""The safety layer: every velocity setpoint passes through it before it leaves.

In order: hold everything when the operator's input is stale (dead-man) or the leader's
telemetry is lost; keep every vehicle inside the geofence box and between the altitude floor
and ceiling; keep pairs apart predictively (remove the approaching part of their relative
velocity before they can come within d_min over the prediction horizon, push apart when
already too close), treating lost vehicles' last known positions as obstacles; then clamp
speed and the change of command (acceleration). Pure: arrays in, arrays and a report out.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from groundstation.swarm.neighbours import kd_tree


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
    invalid: int = 0  # commands that were not finite, sent as a stop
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
    out = np.where((over_hi & (cmd > 0)) | (under_lo & (cmd < 0)), 0.0, cmd)
    # Outside already: come back at least at the push speed (faster if so commanded).
    above, below = pos > hi, pos < lo
    if above.any():
        out = np.where(above, np.minimum(out, -limits.push_gain_per_s * (pos - hi)), out)
    if below.any():
        out = np.where(below, np.maximum(out, limits.push_gain_per_s * (lo - pos)), out)
    return out


@functools.lru_cache(maxsize=16)
def _band(limits: SafetyLimits) -> tuple[np.ndarray, np.ndarray]:
    """The geofence box with the altitude band folded in: its low and high corners."""
    lo = np.array(limits.fence_min_enu_m, dtype=float)
    hi = np.array(limits.fence_max_enu_m, dtype=float)
    lo[2] = max(lo[2], limits.altitude_floor_m)
    hi[2] = min(hi[2], limits.altitude_ceiling_m)
    lo.flags.writeable = hi.flags.writeable = False
    return lo, hi


DENSE_MAX_POINTS = 48  # up to this many vehicles and obstacle points, every pair is checked
SCREEN_MIN_PAIRS = 256  # from this many pairs on, the passes screen out pairs that cannot act


@functools.lru_cache(maxsize=64)
def _all_pairs(n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Every pair (i, j), i < j, of m points whose first is one of the n vehicles."""
    i, j = np.triu_indices(m, k=1)
    keep = i < n
    i, j = i[keep].astype(np.intp), j[keep].astype(np.intp)
    i.flags.writeable = j.flags.writeable = False
    return i, j


def _spread_from_mean(v: np.ndarray, m: int) -> np.ndarray:
    """Distance of each of the ``n`` vehicles' vectors ``v`` from their mean, then of the
    ``m - n`` static points' (zero) from it, with a little slack for rounding: a bound on how
    fast any two of them close, |v_a - v_b| <= spread_a + spread_b."""
    c = v.mean(axis=0) if len(v) else np.zeros(3)
    out = np.empty(m)
    dev = v - c
    out[: len(v)] = np.sqrt(np.einsum("nd,nd->n", dev, dev))
    out[len(v) :] = float(np.sqrt(c @ c))
    return out * (1 + 1e-9) + 1e-9


@dataclass(frozen=True)
class _Pairs:
    """Pair geometry from telemetry alone: which pairs are looked at and how much closing speed
    each can still take (before the commands are known)."""

    i: np.ndarray
    j: np.ndarray
    static_j: np.ndarray  # j is an obstacle: it does not move, and i takes the whole correction
    unit: np.ndarray  # (3, pairs) r / |r|
    allowed: np.ndarray  # closing speed that braking can still absorb
    too_close: np.ndarray
    push: np.ndarray
    share_i: np.ndarray | float
    closest_m: float


@dataclass(frozen=True)
class Scene:
    """What the safety layer needs from telemetry, prepared before the commands are: a control
    tick computes it ahead of reading the operator's input (:func:`prepare`)."""

    pos: np.ndarray
    vel: np.ndarray
    others: np.ndarray  # vehicles, then static obstacle points
    keep_of: np.ndarray  # clearance each point keeps
    fastest_vel: float  # of the vehicles' measured speeds
    pairs: _Pairs | None  # every pair, when there are few points (else found once commands are known)


def prepare(pos: np.ndarray, vel: np.ndarray, limits: SafetyLimits, obstacles: np.ndarray | None = None,
            obstacle_keep_m: np.ndarray | None = None) -> Scene:  # fmt: skip
    """The telemetry half of :func:`apply` (positions, velocities, obstacles)."""
    n = pos.shape[0]
    others = pos if obstacles is None or len(obstacles) == 0 else np.vstack([pos, obstacles])
    m = others.shape[0]
    keep_of = np.full(m, limits.min_separation_m)
    if m > n and obstacle_keep_m is not None:
        keep_of[n:] = obstacle_keep_m
    fastest_vel = float(np.sqrt(np.einsum("nd,nd->n", vel, vel)).max()) if n else 0.0
    pairs = None
    if m <= DENSE_MAX_POINTS and m >= 2 and n >= 1:
        i, j = _all_pairs(n, m)  # a handful of vehicles: every pair, no tree to build
        pairs = _pair_geometry(others, vel, n, keep_of, limits, i, j)
    return Scene(pos, vel, others, keep_of, fastest_vel, pairs)


def _pair_geometry(others: np.ndarray, vel: np.ndarray, n: int, keep_of: np.ndarray, limits: SafetyLimits,
                   i: np.ndarray, j: np.ndarray) -> _Pairs:  # fmt: skip
    """Per-pair vectors are held axis-major, ``(3, pairs)``, so every numpy operation runs over a
    long contiguous row (a trailing axis of length 3 makes numpy crawl)."""
    m = others.shape[0]
    static_j = j >= n
    at = np.ascontiguousarray(others.T)
    r = at.take(j, axis=1) - at.take(i, axis=1)
    dist = np.sqrt(np.einsum("de,de->e", r, r))
    inv_dist = 1.0 / np.maximum(dist, 1e-9)
    moving = np.zeros((3, m))  # velocities of vehicles, then static points (zero)
    moving[:, :n] = vel.T
    closing_now = np.einsum("de,de->e", moving.take(i, axis=1) - moving.take(j, axis=1), r) * inv_dist
    if m > n:
        d_keep: np.ndarray | float = np.where(static_j, keep_of.take(j), limits.min_separation_m) + limits.margin_m
        share_i: np.ndarray | float = np.where(static_j, 1.0, 0.5)
    else:
        d_keep, share_i = limits.min_separation_m + limits.margin_m, 0.5
    # Distance still free once the vehicles' own response lag has been used up, and the
    # closing speed that braking at the acceleration limit can still absorb in it.
    room = np.maximum(dist - d_keep - np.maximum(closing_now, 0.0) * limits.response_s, 0.0)
    allowed = np.minimum(np.sqrt(2 * limits.max_accel_mps2 * room), room / limits.horizon_s * 2)
    too_close = dist < d_keep
    push = np.where(too_close, limits.push_gain_per_s * (d_keep - dist), 0.0)
    closest = float(dist.min()) if len(dist) else float("inf")
    return _Pairs(i, j, static_j, r * inv_dist, allowed, too_close, push, share_i, closest)


def _separate(out: np.ndarray, scene: Scene, n: int, limits: SafetyLimits, report: SafetyReport,
              touched: np.ndarray) -> np.ndarray:  # fmt: skip
    """Remove the closing speed between vehicles (rows < n of ``scene.others``) and static points
    (rows >= n) that braking could no longer absorb before d_keep, and push apart pairs already
    inside it. Marks the vehicles it corrected in ``touched``.
    """
    others, vel, keep_of = scene.others, scene.vel, scene.keep_of
    m = others.shape[0]
    speed_cmd = np.sqrt(np.einsum("nd,nd->n", out, out))
    # No pair can close faster by command than twice the fastest vehicle (by command or motion).
    fastest = min(limits.max_speed_mps, max(float(speed_cmd.max()), scene.fastest_vel))
    # A pair needs attention when it is too close or when the closing speed that braking can
    # still absorb in its free distance (``allowed`` below) is under 2 * fastest, i.e. when the
    # free distance is under ``free_max``. The free distance is the gap less d_keep less what the
    # closing motion now covers in the response time, and two velocities close at most at the
    # sum of their distances from any common velocity (the mean here; static points have zero
    # velocity), so no pair beyond ``reach`` can need attention and the KD-tree query stops there.
    pairs = scene.pairs
    if pairs is None:
        free_max = max((2 * fastest) ** 2 / (2 * limits.max_accel_mps2), fastest * limits.horizon_s)
        spread_vel = _spread_from_mean(vel, m)
        reach = float(keep_of.max()) + limits.margin_m + 2 * float(spread_vel.max()) * limits.response_s + free_max
        found = kd_tree(others).query_pairs(reach * (1 + 1e-9) + 1e-9, output_type="ndarray")
        if len(found) and m > n:
            found = found.take(np.nonzero(found[:, 0] < n)[0], axis=0)  # i < j: obstacle pairs have i >= n
        i = np.ascontiguousarray(found[:, 0], dtype=np.intp)
        j = np.ascontiguousarray(found[:, 1], dtype=np.intp)
        if len(i) == 0:
            return out
        pairs = _pair_geometry(others, vel, n, keep_of, limits, i, j)
    i, j, static_j, share_i, push = pairs.i, pairs.j, pairs.static_j, pairs.share_i, pairs.push
    if len(i) == 0:
        return out
    report.closest_m = pairs.closest_m
    # Pairs that no command within the speed limit could bring too close drop out here (they
    # may close at any speed).
    allowed = np.where(~pairs.too_close & (pairs.allowed >= 2 * fastest), np.inf, pairs.allowed)
    acted = np.zeros(len(i), dtype=bool)
    moving = np.zeros((3, m))  # commands of vehicles, then static points (zero)
    moving[:, :n] = out.T
    # A few Jacobi passes: one vehicle's correction can close it on a third.
    #
    # A pair cannot close faster than the sum of its two commands' distances from any common
    # velocity c. Pairs whose sum, plus ``slack``, stays under the allowed closing speed are left
    # out of the passes for as long as no command has moved more than slack / 2 since c and the
    # distances were taken; then they are taken afresh. Pairs pushed apart always take part.
    slack = 0.25 * limits.max_speed_mps
    base = moving[:, :n]
    rebase = screen = len(i) >= SCREEN_MIN_PAIRS
    if not screen:  # few pairs: every pass looks at all of them
        cand, ic, jc, ac, share_ic = np.arange(len(i)), i, j, allowed, share_i
        uc = pairs.unit
    for k in range(8):
        if rebase:
            base = moving[:, :n].copy()
            c = base.mean(axis=1)
            dev = np.empty(m)
            off = base - c[:, None]
            dev[:n] = np.sqrt(np.einsum("dn,dn->n", off, off))
            dev[n:] = np.sqrt(c @ c)
            can = dev.take(i) + dev.take(j) + (slack + 1e-9) > allowed
            if k == 0:
                can |= push > 0.0
            cand = np.nonzero(can)[0]
            ic, jc, ac = i.take(cand), j.take(cand), allowed.take(cand)
            uc = pairs.unit.take(cand, axis=1)
            share_ic = share_i if isinstance(share_i, float) else share_i.take(cand)
            rebase = False
        closing_cmd = np.einsum("de,de->e", moving.take(ic, axis=1) - moving.take(jc, axis=1), uc)
        excess = np.maximum(np.maximum(closing_cmd, 0.0) - ac, 0.0)
        if k == 0:
            excess += push.take(cand)  # the push is applied once
        hit = np.nonzero(excess > 1e-9)[0]
        if len(hit) == 0:
            break
        acted[cand.take(hit)] = True
        ia, ja, ex = ic.take(hit), jc.take(hit), excess.take(hit)
        sh = share_ic if isinstance(share_ic, float) else share_ic.take(hit)
        wi, wj = -ex * sh, ex * (1.0 - sh)
        fix = uc.take(hit, axis=1)
        for axis in range(3):  # bincount sums per vehicle far faster than np.add.at
            moving[axis, :n] += (
                np.bincount(ia, wi * fix[axis], minlength=m) + np.bincount(ja, wj * fix[axis], minlength=m)
            )[:n]
        if screen:
            moved = moving[:, :n] - base
            rebase = 2.0 * float(np.sqrt(np.einsum("dn,dn->n", moved, moved).max())) >= slack
    if acted.any():
        report.separation += int(acted.sum())
        touched[i[acted]] = True
        touched[j[acted & ~static_j]] = True
    return np.ascontiguousarray(moving[:, :n].T)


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
    scene: Scene | None = None,
) -> tuple[np.ndarray, SafetyReport]:
    """Safe velocity commands ``(N, 3)`` (ENU) for commanded ``cmd``; ``pos``/``vel`` are telemetry.

    ``obstacles`` are static points (lost vehicles' last positions, the nearest points of walls
    and gate frames); each keeps ``obstacle_keep_m`` (default min_separation_m) of clearance.
    ``scene``: :func:`prepare` of the same telemetry and obstacles, made ahead (else made here).
    """
    if scene is None:
        scene = prepare(pos, vel, limits, obstacles, obstacle_keep_m)
    report = SafetyReport()
    n = pos.shape[0]
    out = np.array(cmd, dtype=float)
    if input_age_s > limits.deadman_s:
        report.held = f"operator input {input_age_s:.2f} s old" if math.isfinite(input_age_s) else "no operator input"
    elif not leader_ok:
        report.held = "leader telemetry lost"
    if report.held:
        out[:] = 0.0

    # Geofence box and altitude band.
    lo, hi = _band(limits)
    bounded = _bound_box(pos, vel, out, lo, hi, limits)
    changed = np.abs(bounded - out) > 1e-8 + 1e-5 * np.abs(out)  # not np.isclose (same test, a tenth the cost)
    report.fence += int(changed[:, :2].any(axis=1).sum())
    report.altitude += int(changed[:, 2].sum())
    out = bounded

    # Separation, predictive: pairs (and lost vehicles' last positions) that could meet.
    touched = np.zeros(n, dtype=bool)
    if scene.others.shape[0] >= 2 and n >= 1:
        out = _separate(out, scene, n, limits, report, touched)

    # Speed, then acceleration (change of command).
    speed = np.sqrt(np.einsum("nd,nd->n", out, out))
    fast = speed > limits.max_speed_mps
    if fast.any():
        report.speed += int(fast.sum())
        out[fast] *= (limits.max_speed_mps / speed[fast])[:, None]
    step = out - prev_cmd
    step_norm = np.sqrt(np.einsum("nd,nd->n", step, step))
    max_step = limits.max_accel_mps2 * dt
    # Separation corrections and a hold (stop now) are never slowed down by the ramp.
    jerky = (step_norm > max_step) & ~touched & (not report.held)
    if jerky.any():
        report.accel += int(jerky.sum())
        out[jerky] = prev_cmd[jerky] + step[jerky] * (max_step / step_norm[jerky])[:, None]
    # Every clamp above compares, and a comparison with NaN is false: a command that is not finite
    # (from a bad input or telemetry) would pass them all. It becomes a stop.
    bad = ~np.isfinite(out).all(axis=1)
    if bad.any():
        report.invalid += int(bad.sum())
        out[bad] = 0.0
    return out, report
