"""Reynolds' three rules, as in the reference paper (section "Acquisition of spontaneous body
motion"), computed for every follower from what it can sense.

With r_ij = p_j - p_i and A_i the neighbours of agent i:

    a_coh = k_coh / |A_i| * sum_j r_ij
    a_sep = k_sep / |A_i| * sum_j (-r_ij / |r_ij|)
    a_ali = k_ali / |A_i| * sum_j (v_j - v_i)

The paper prints the alignment term as v_i - v_j, which would push an agent away from its
neighbours' velocity; alignment toward them is v_j - v_i, used here. The leader counts as a
neighbour of whoever senses it, and an optional migration term pulls followers toward it.
Commands are velocities: the acceleration is clamped, integrated over dt, and the speed
clamped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from groundstation.swarm.neighbours import neighbour_sets

EPS_M = 1e-6


@dataclass(frozen=True)
class ReynoldsParams:
    k_coh: float = 0.4  # 1/s^2
    k_sep: float = 1.2  # m/s^2 (times a unit vector)
    k_ali: float = 0.6  # 1/s
    k_mig: float = 0.0  # 1/s^2, toward the leader
    sensing_radius_m: float = 12.0
    k_nearest: int | None = None
    fov_deg: float | None = None
    max_speed_mps: float = 3.0
    max_accel_mps2: float = 3.0
    planar: bool = False  # rules in the horizontal plane only (no stacking above one another)

    def __post_init__(self) -> None:
        for name in ("k_coh", "k_sep", "k_ali", "k_mig"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0")
        if self.sensing_radius_m <= 0 or self.max_speed_mps <= 0 or self.max_accel_mps2 <= 0:
            raise ValueError("sensing radius, speed and acceleration limits must be positive")


def accelerations(
    pos: np.ndarray,
    vel: np.ndarray,
    params: ReynoldsParams,
    leader: int | None = None,
    k_sep: np.ndarray | float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Rule accelerations ``(N, 3)`` for all agents and the neighbour index array used.

    ``k_sep`` may be given per agent (spread control modulates it). Agents with no neighbour
    get zero. Coincident agents get no separation direction from each other (no NaN).
    """
    n = pos.shape[0]
    nb = neighbour_sets(pos, params.sensing_radius_m, params.k_nearest, vel, params.fov_deg)
    acc = np.zeros((n, 3))
    if nb.shape[1] == 0:
        return acc, nb
    mask = nb >= 0
    count = mask.sum(axis=1)
    safe = np.where(mask, nb, 0)
    r = pos[safe] - pos[:, None, :]  # (N, K, 3): r_ij = p_j - p_i
    r = np.where(mask[..., None], r, 0.0)
    if params.planar:
        r[..., 2] = 0.0
    dist = np.linalg.norm(r, axis=2)
    unit = np.where((dist > EPS_M)[..., None], r / np.maximum(dist, EPS_M)[..., None], 0.0)
    dv = np.where(mask[..., None], vel[safe] - vel[:, None, :], 0.0)
    if params.planar:
        dv[..., 2] = 0.0
    inv = np.where(count > 0, 1.0 / np.maximum(count, 1), 0.0)[:, None]
    ksep = params.k_sep if k_sep is None else np.broadcast_to(np.asarray(k_sep, dtype=float), (n,))[:, None]
    acc = params.k_coh * r.sum(axis=1) * inv - ksep * unit.sum(axis=1) * inv + params.k_ali * dv.sum(axis=1) * inv
    if leader is not None and params.k_mig > 0:
        acc += params.k_mig * (pos[leader] - pos) * ([1.0, 1.0, 0.0] if params.planar else 1.0)
    if leader is not None:
        acc[leader] = 0.0
    return acc, nb


def velocity_commands(vel: np.ndarray, acc: np.ndarray, dt: float, params: ReynoldsParams) -> np.ndarray:
    """Integrate clamped accelerations into clamped velocity commands."""
    a_norm = np.linalg.norm(acc, axis=1, keepdims=True)
    acc = acc * np.minimum(1.0, params.max_accel_mps2 / np.maximum(a_norm, 1e-12))
    out = vel + acc * dt
    speed = np.linalg.norm(out, axis=1, keepdims=True)
    return out * np.minimum(1.0, params.max_speed_mps / np.maximum(speed, 1e-12))


def pair_equilibrium_m(k_coh: float, k_sep: float) -> float:
    """Two agents: cohesion k_coh * d balances separation k_sep at d = k_sep / k_coh."""
    return k_sep / k_coh
