"""Who each agent can sense: within a radius, optionally the k nearest, optionally in a field of view.

Neighbour sets come from a KD-tree (scipy) so that large swarms stay O(N log N); the result is
a padded index array ``(N, K)`` with -1 for empty slots, which the rules consume vectorised.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def neighbour_sets(
    pos: np.ndarray,
    radius_m: float,
    k_nearest: int | None = None,
    heading: np.ndarray | None = None,
    fov_deg: float | None = None,
) -> np.ndarray:
    """Indices ``(N, K)`` of each agent's neighbours (excluding itself), -1 padded."""
    n = pos.shape[0]
    if n < 2:
        return np.full((n, 0), -1, dtype=np.int64)
    tree = cKDTree(pos)
    if k_nearest is not None:
        dist, idx = tree.query(pos, k=min(k_nearest + 1, n), distance_upper_bound=radius_m)
        dist = np.asarray(dist).reshape(n, -1)
        idx = np.asarray(idx).reshape(n, -1)
        valid = np.isfinite(dist) & (idx != np.arange(n)[:, None]) & (idx < n)
    else:
        # All pairs within the radius, then a padded (N, K) table, without a Python loop.
        pairs = tree.query_pairs(radius_m, output_type="ndarray")
        rows = np.concatenate([pairs[:, 0], pairs[:, 1]])
        cols = np.concatenate([pairs[:, 1], pairs[:, 0]])
        order = np.argsort(rows, kind="stable")
        rows, cols = rows[order], cols[order]
        counts = np.bincount(rows, minlength=n)
        k = int(counts.max()) if len(rows) else 0
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        slot = np.arange(len(rows)) - starts[rows]
        idx = np.full((n, k), n, dtype=np.int64)
        idx[rows, slot] = cols
        valid = idx < n
    if fov_deg is not None and heading is not None and fov_deg < 360.0:
        rel = pos[np.where(valid, idx, 0)] - pos[:, None, :]
        h = heading / np.maximum(np.linalg.norm(heading, axis=1, keepdims=True), 1e-9)
        cos = np.einsum("nkd,nd->nk", rel, h) / np.maximum(np.linalg.norm(rel, axis=2), 1e-9)
        valid &= cos >= np.cos(np.radians(fov_deg / 2))
    out = np.where(valid, idx, -1)
    # Drop the all-empty columns so K is as small as it can be.
    keep = (out >= 0).any(axis=0)
    return out[:, keep]
