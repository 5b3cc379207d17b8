"""Who each agent can sense: within a radius, optionally the k nearest, optionally in a field of view.

Neighbour sets come from a KD-tree (scipy) so that large swarms stay O(N log N), as a directed
edge list ``(rows, cols)`` (agent ``rows[e]`` senses ``cols[e]``); :func:`neighbour_sets` gives
the same sets as a padded ``(N, K)`` table with -1 for empty slots.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def kd_tree(points: np.ndarray) -> cKDTree:
    """A KD-tree for one tick's queries: unbalanced, uncompacted nodes build about twice as fast
    and answer the radius queries of a swarm no slower."""
    return cKDTree(points, balanced_tree=False, compact_nodes=False)


def _sort_rows(rows: np.ndarray, cols: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    # A stable sort on 16-bit keys is a radix sort in numpy, several times faster than on int64.
    key = rows.astype(np.int16) if n <= np.iinfo(np.int16).max else rows
    order = np.argsort(key, kind="stable")
    return rows[order], cols[order]


def neighbour_edges(
    pos: np.ndarray,
    radius_m: float,
    k_nearest: int | None = None,
    heading: np.ndarray | None = None,
    fov_deg: float | None = None,
    tree: cKDTree | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Directed edges ``(rows, cols)``: agent ``rows[e]`` senses agent ``cols[e]`` (never itself).

    Rows are ascending with ``k_nearest``, in the KD-tree's order otherwise. ``tree`` may be a
    KD-tree already built on ``pos``.
    """
    n = pos.shape[0]
    if n < 2:
        empty = np.zeros(0, dtype=np.intp)
        return empty, empty
    tree = tree if tree is not None else kd_tree(pos)
    if k_nearest is not None:
        dist, idx = tree.query(pos, k=min(k_nearest + 1, n), distance_upper_bound=radius_m)
        dist = np.asarray(dist).reshape(n, -1)
        idx = np.asarray(idx).reshape(n, -1)
        valid = np.isfinite(dist) & (idx != np.arange(n)[:, None]) & (idx < n)
        rows, slot = np.nonzero(valid)  # row-major: rows ascending
        cols = idx[rows, slot].astype(np.intp)
    else:
        pairs = tree.query_pairs(radius_m, output_type="ndarray")
        rows = np.concatenate([pairs[:, 0], pairs[:, 1]]).astype(np.intp)
        cols = np.concatenate([pairs[:, 1], pairs[:, 0]]).astype(np.intp)
    if fov_deg is not None and heading is not None and fov_deg < 360.0 and len(rows):
        rel = pos[cols] - pos[rows]
        h = heading[rows]
        dot = np.einsum("ed,ed->e", rel, h)
        norms = np.maximum(np.sqrt(np.einsum("ed,ed->e", rel, rel)), 1e-9) * np.maximum(
            np.sqrt(np.einsum("ed,ed->e", h, h)), 1e-9
        )
        seen = dot / norms >= np.cos(np.radians(fov_deg / 2))
        rows, cols = rows[seen], cols[seen]
    return rows, cols


def edges_to_table(rows: np.ndarray, cols: np.ndarray, n: int) -> np.ndarray:
    """Padded ``(N, K)`` index table (-1 for empty slots) from directed edges."""
    if len(rows) == 0:
        return np.full((n, 0), -1, dtype=np.int64)
    if len(rows) > 1 and (np.diff(rows) < 0).any():
        rows, cols = _sort_rows(rows, cols, n)
    counts = np.bincount(rows, minlength=n)
    starts = np.cumsum(counts) - counts
    slot = np.arange(len(rows)) - starts[rows]
    table = np.full((n, int(counts.max())), -1, dtype=np.int64)
    table[rows, slot] = cols
    return table


def neighbour_sets(
    pos: np.ndarray,
    radius_m: float,
    k_nearest: int | None = None,
    heading: np.ndarray | None = None,
    fov_deg: float | None = None,
) -> np.ndarray:
    """Indices ``(N, K)`` of each agent's neighbours (excluding itself), -1 padded."""
    rows, cols = neighbour_edges(pos, radius_m, k_nearest, heading, fov_deg)
    return edges_to_table(rows, cols, pos.shape[0])
