"""Plain reference implementations of the rules and the safety layer: every pair by brute force,
one agent at a time, the formulas written out as the module docstrings state them. Slow (O(N^2)
Python loops) and obvious; the fast, vectorised code is pinned against them."""

from __future__ import annotations

import math

import numpy as np

from groundstation.swarm.reynolds import EPS_M, ReynoldsParams
from groundstation.swarm.safety import SafetyLimits


def sensed_by(pos: np.ndarray, vel: np.ndarray, params: ReynoldsParams, i: int) -> list[int]:
    """Agent i's neighbours: within the radius, then the k nearest, then inside the field of view."""
    n = len(pos)
    near = [(math.dist(pos[i], pos[j]), j) for j in range(n) if j != i]
    near = [(d, j) for d, j in near if d <= params.sensing_radius_m]
    if params.k_nearest is not None:
        near = sorted(near)[: params.k_nearest]
    out = [j for _, j in near]
    if params.fov_deg is not None and params.fov_deg < 360.0:
        h = vel[i] / max(float(np.linalg.norm(vel[i])), 1e-9)
        keep = []
        for j in out:
            rel = pos[j] - pos[i]
            cos = float(rel @ h) / max(float(np.linalg.norm(rel)), 1e-9)
            if cos >= math.cos(math.radians(params.fov_deg / 2)):
                keep.append(j)
        out = keep
    return out


def rule_accelerations(
    pos: np.ndarray, vel: np.ndarray, params: ReynoldsParams, leader: int | None = None, k_sep: object = None
) -> np.ndarray:
    n = len(pos)
    ks = np.broadcast_to(np.asarray(params.k_sep if k_sep is None else k_sep, dtype=float), (n,))
    acc = np.zeros((n, 3))
    for i in range(n):
        nb = sensed_by(pos, vel, params, i)
        if not nb:
            continue
        coh, sep, ali = np.zeros(3), np.zeros(3), np.zeros(3)
        for j in nb:
            r = pos[j] - pos[i]
            dv = vel[j] - vel[i]
            if params.planar:
                r = r * [1.0, 1.0, 0.0]
                dv = dv * [1.0, 1.0, 0.0]
            d = float(np.linalg.norm(r))
            coh += r
            if d > EPS_M:
                sep += -r / d
            ali += dv
        acc[i] = (params.k_coh * coh + ks[i] * sep + params.k_ali * ali) / len(nb)
    if leader is not None:
        for i in range(n):
            if params.k_mig > 0:
                acc[i] += params.k_mig * (pos[leader] - pos[i]) * ([1.0, 1.0, 0.0] if params.planar else 1.0)
        acc[leader] = 0.0
    return acc


def separation(
    pos: np.ndarray,
    vel: np.ndarray,
    cmd: np.ndarray,
    limits: SafetyLimits,
    obstacles: np.ndarray | None = None,
    obstacle_keep_m: np.ndarray | None = None,
) -> tuple[np.ndarray, set[int], int]:
    """The predictive separation over every pair (no KD-tree, no distance cut-off).

    Returns the corrected commands, the vehicles corrected, and the number of pairs that acted.
    """
    n = len(pos)
    obstacles = np.zeros((0, 3)) if obstacles is None else obstacles
    others = np.vstack([pos, obstacles])
    m = len(others)
    keep = [limits.min_separation_m] * n + [
        (limits.min_separation_m if obstacle_keep_m is None else float(obstacle_keep_m[k])) for k in range(m - n)
    ]
    out = np.array(cmd, dtype=float)
    top = max(max(float(np.linalg.norm(c)) for c in out), max(float(np.linalg.norm(v)) for v in vel))
    fastest = min(limits.max_speed_mps, top)
    live = []
    for i in range(n):
        for j in range(i + 1, m):
            static = j >= n
            d_keep = (keep[j] if static else limits.min_separation_m) + limits.margin_m
            r = others[j] - others[i]
            dist = float(np.linalg.norm(r))
            unit = r / max(dist, 1e-9)
            vj = np.zeros(3) if static else vel[j]
            closing_now = -float((vj - vel[i]) @ unit)
            room = max(dist - d_keep - max(closing_now, 0.0) * limits.response_s, 0.0)
            allowed = min(math.sqrt(2 * limits.max_accel_mps2 * room), room / limits.horizon_s * 2)
            too_close = dist < d_keep
            if too_close or allowed < 2 * fastest:
                push = limits.push_gain_per_s * (d_keep - dist) if too_close else 0.0
                live.append([i, j, static, unit, allowed, push])
    acted: set[int] = set()
    touched: set[int] = set()
    for _ in range(8):
        delta = np.zeros((n, 3))
        any_now = False
        for k, (i, j, static, unit, allowed, push) in enumerate(live):
            oj = np.zeros(3) if static else out[j]
            closing = -float((oj - out[i]) @ unit)
            excess = max(max(closing, 0.0) - allowed, 0.0) + push
            live[k][5] = 0.0
            if excess > 1e-9:
                any_now = True
                acted.add(k)
                share = 1.0 if static else 0.5
                delta[i] -= excess * unit * share
                if not static:
                    delta[j] += excess * unit * (1 - share)
                touched.add(i)
                if not static:
                    touched.add(j)
        if not any_now:
            break
        out = out + delta
    return out, touched, len(acted)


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
) -> np.ndarray:
    n = len(pos)
    out = np.array(cmd, dtype=float)
    held = input_age_s > limits.deadman_s or not leader_ok
    if held:
        out[:] = 0.0
    lo = np.array(limits.fence_min_enu_m, dtype=float)
    hi = np.array(limits.fence_max_enu_m, dtype=float)
    lo[2] = max(lo[2], limits.altitude_floor_m)
    hi[2] = min(hi[2], limits.altitude_ceiling_m)
    for i in range(n):
        for ax in range(3):
            fastest = vel[i, ax] if abs(vel[i, ax]) > abs(out[i, ax]) else out[i, ax]
            ahead = pos[i, ax] + abs(fastest) * fastest / (2 * limits.max_accel_mps2)
            c = out[i, ax]
            if ahead > hi[ax] and c > 0:
                c = 0.0
            if ahead < lo[ax] and c < 0:
                c = 0.0
            if pos[i, ax] > hi[ax]:
                c = min(c, -limits.push_gain_per_s * (pos[i, ax] - hi[ax]))
            if pos[i, ax] < lo[ax]:
                c = max(c, limits.push_gain_per_s * (lo[ax] - pos[i, ax]))
            out[i, ax] = c
    touched: set[int] = set()
    if n + (0 if obstacles is None else len(obstacles)) >= 2:
        out, touched, _ = separation(pos, vel, out, limits, obstacles, obstacle_keep_m)
    for i in range(n):
        s = float(np.linalg.norm(out[i]))
        if s > limits.max_speed_mps:
            out[i] *= limits.max_speed_mps / s
        step = out[i] - prev_cmd[i]
        size = float(np.linalg.norm(step))
        max_step = limits.max_accel_mps2 * dt
        if size > max_step and i not in touched and not held:
            out[i] = prev_cmd[i] + step * (max_step / size)
    return out
