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

import functools
from dataclasses import dataclass

import numpy as np

from groundstation.swarm.neighbours import edges_to_table, kd_tree, neighbour_edges

EPS_M = 1e-6
DENSE_MAX_AGENTS = 48  # up to this many agents, every pair is checked against the sensing radius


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
    """Rule accelerations ``(N, 3)`` for all agents and the neighbour index table used.

    ``k_sep`` may be given per agent (spread control modulates it). Agents with no neighbour
    get zero. Coincident agents get no separation direction from each other (no NaN).
    """
    terms = rule_terms(pos, vel, params, leader)
    a, b = terms.edges
    rows, cols = (np.concatenate([a, b]), np.concatenate([b, a])) if terms.mutual else (a, b)
    return terms.accelerations(k_sep), edges_to_table(rows, cols, pos.shape[0])


def rule_accelerations(
    pos: np.ndarray,
    vel: np.ndarray,
    params: ReynoldsParams,
    leader: int | None = None,
    k_sep: np.ndarray | float | None = None,
) -> np.ndarray:
    """As :func:`accelerations`, without building the neighbour table."""
    return rule_terms(pos, vel, params, leader).accelerations(k_sep)


@dataclass(frozen=True)
class RuleTerms:
    """What each agent's neighbours contribute, summed, before the separation gain is chosen.

    The separation gain multiplies a per-agent sum (agent i's gain applies to every term i
    sees), so with ``steer_i = sum_j (k_coh r_ij + k_ali (v_j - v_i))`` and
    ``away_i = sum_j -r_ij / |r_ij|``, the rules are ``(steer_i + k_sep_i away_i) / |A_i|``. A
    control tick sums these from telemetry and picks the gain, which follows the operator's
    spread command, only once it has read the operator's input.
    """

    params: ReynoldsParams
    steer: np.ndarray  # (N, 3)
    away: np.ndarray  # (N, 3)
    count: np.ndarray  # (N,) neighbours sensed
    pull: np.ndarray | None  # (N, 3) migration toward the leader, if any
    leader: int | None
    edges: tuple[np.ndarray, np.ndarray]  # a[e] senses b[e] (and b[e] senses a[e] if mutual)
    mutual: bool

    def accelerations(self, k_sep: np.ndarray | float | None = None) -> np.ndarray:
        ks = np.asarray(self.params.k_sep if k_sep is None else k_sep, dtype=float)
        away = self.away * ks if ks.ndim == 0 else self.away * np.broadcast_to(ks, self.count.shape)[:, None]
        acc = (self.steer + away) / np.maximum(self.count, 1)[:, None]
        if self.pull is not None:
            acc += self.pull
        if self.leader is not None:
            acc[self.leader] = 0.0
        return acc


@functools.lru_cache(maxsize=64)
def _pairs_of(n: int) -> tuple[np.ndarray, np.ndarray]:
    a, b = (np.asarray(v, dtype=np.intp) for v in np.triu_indices(n, k=1))
    a.flags.writeable = b.flags.writeable = False
    return a, b


def _sensed(pos: np.ndarray, vel: np.ndarray, params: ReynoldsParams) -> tuple[np.ndarray, np.ndarray, bool]:
    """Who senses whom: ``(a, b, mutual)``; a[e] senses b[e], and b[e] senses a[e] too if mutual.

    Within a plain sensing radius sensing is mutual, so each pair is listed once (i < j) and its
    terms are computed once for both agents; k-nearest and field of view are one-way edges.
    """
    if params.k_nearest is None and (params.fov_deg is None or params.fov_deg >= 360.0):
        if pos.shape[0] < 2:
            empty = np.zeros(0, dtype=np.intp)
            return empty, empty, True
        if pos.shape[0] <= DENSE_MAX_AGENTS:  # a handful of agents: every pair, no tree to build
            a, b = _pairs_of(pos.shape[0])
            r = pos.take(b, axis=0) - pos.take(a, axis=0)
            near = np.nonzero(np.einsum("ed,ed->e", r, r) <= params.sensing_radius_m**2)[0]
            return a.take(near), b.take(near), True
        pairs = kd_tree(pos).query_pairs(params.sensing_radius_m, output_type="ndarray")
        a = np.ascontiguousarray(pairs[:, 0], dtype=np.intp)
        b = np.ascontiguousarray(pairs[:, 1], dtype=np.intp)
        return a, b, True
    rows, cols = neighbour_edges(pos, params.sensing_radius_m, params.k_nearest, vel, params.fov_deg)
    return rows, cols, False


def rule_terms(pos: np.ndarray, vel: np.ndarray, params: ReynoldsParams, leader: int | None = None) -> RuleTerms:
    """The three rules' sums over neighbour pairs: per-agent sums are weighted ``bincount``
    calls, so the cost is linear in the number of pairs, with no per-agent loop. Per-pair vectors
    are held axis-major, ``(3, pairs)`` (numpy is slow over a trailing axis of length 3)."""
    n = pos.shape[0]
    a, b, mutual = _sensed(pos, vel, params)
    steer, away = np.zeros((n, 3)), np.zeros((n, 3))
    count = np.zeros(n, dtype=np.intp)
    if len(a):
        pt, vt = np.ascontiguousarray(pos.T), np.ascontiguousarray(vel.T)
        r = pt.take(b, axis=1) - pt.take(a, axis=1)  # r_ab = p_b - p_a
        dv = vt.take(b, axis=1) - vt.take(a, axis=1)
        if params.planar:
            r[2] = 0.0
            dv[2] = 0.0
        dist = np.sqrt(np.einsum("de,de->e", r, r))
        # Separation along -r/|r|: its coefficient on r, zero for coincident agents.
        inv = np.where(dist > EPS_M, -1.0 / np.maximum(dist, EPS_M), 0.0)
        # The term a sees from b; b sees both with r and dv reversed.
        toward = r * params.k_coh + dv * params.k_ali
        apart = r * inv
        steer_t, away_t = np.empty((3, n)), np.empty((3, n))
        for axis in range(3):
            steer_t[axis] = np.bincount(a, toward[axis], minlength=n)
            away_t[axis] = np.bincount(a, apart[axis], minlength=n)
            if mutual:
                steer_t[axis] -= np.bincount(b, toward[axis], minlength=n)
                away_t[axis] -= np.bincount(b, apart[axis], minlength=n)
        steer, away = steer_t.T, away_t.T
        count = np.bincount(a, minlength=n) + np.bincount(b, minlength=n) if mutual else np.bincount(a, minlength=n)
    pull = None
    if leader is not None and params.k_mig > 0:
        pull = params.k_mig * (pos[leader] - pos) * ([1.0, 1.0, 0.0] if params.planar else 1.0)
    return RuleTerms(params, steer, away, count, pull, leader, (a, b), mutual)


def velocity_commands(vel: np.ndarray, acc: np.ndarray, dt: float, params: ReynoldsParams) -> np.ndarray:
    """Integrate clamped accelerations into clamped velocity commands."""
    a_norm = np.sqrt(np.einsum("nd,nd->n", acc, acc))[:, None]
    acc = acc * np.minimum(1.0, params.max_accel_mps2 / np.maximum(a_norm, 1e-12))
    out = vel + acc * dt
    speed = np.sqrt(np.einsum("nd,nd->n", out, out))[:, None]
    return out * np.minimum(1.0, params.max_speed_mps / np.maximum(speed, 1e-12))


def pair_equilibrium_m(k_coh: float, k_sep: float) -> float:
    """Two agents: cohesion k_coh * d balances separation k_sep at d = k_sep / k_coh."""
    return k_sep / k_coh
