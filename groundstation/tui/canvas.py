"""Character plots of the swarm: a top view (east-north) and a side view (north-altitude).

Pure functions from positions to rows of Rich text, so the views are testable without a
terminal. Each cell is a glyph, with colour only as an extra (readable without colour):
``@`` the leader, ``o`` a follower, ``x`` a lost vehicle, ``#`` a gate frame, ``O`` an
obstacle sphere, and an arrow beside a moving vehicle pointing where it goes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from rich.text import Text

ARROWS = "→↗↑↖←↙↓↘"  # by heading, counter-clockwise from east in 45 degree steps
CELL_RATIO = 2.0  # a terminal cell's height over its width, nominally


@dataclass(frozen=True)
class Bounds:
    """The world window a view shows: horizontal (u) and vertical (v) axes, metres."""

    u_min: float
    u_max: float
    v_min: float
    v_max: float

    @classmethod
    def around(cls, u: np.ndarray, v: np.ndarray, margin: float = 3.0, min_span: float = 10.0) -> Bounds:
        u0, u1 = float(np.min(u)) - margin, float(np.max(u)) + margin
        v0, v1 = float(np.min(v)) - margin, float(np.max(v)) + margin
        if u1 - u0 < min_span:
            c = (u0 + u1) / 2
            u0, u1 = c - min_span / 2, c + min_span / 2
        if v1 - v0 < min_span:
            c = (v0 + v1) / 2
            v0, v1 = c - min_span / 2, c + min_span / 2
        return cls(u0, u1, v0, v1)

    def true_aspect(self, width: int, height: int, cell_ratio: float = CELL_RATIO) -> Bounds:
        """Widen the narrower axis so a metre spans the same distance across and down the screen
        (a terminal cell is ``cell_ratio`` times as tall as it is wide): circles stay round."""
        per_col = (self.u_max - self.u_min) / width
        per_row = (self.v_max - self.v_min) / height
        if per_row > per_col * cell_ratio:  # too tall: widen u
            half = per_row / cell_ratio * width / 2
            c = (self.u_min + self.u_max) / 2
            return Bounds(c - half, c + half, self.v_min, self.v_max)
        half = per_col * cell_ratio * height / 2
        c = (self.v_min + self.v_max) / 2
        return Bounds(self.u_min, self.u_max, c - half, c + half)

    def cell(self, u: float, v: float, width: int, height: int) -> tuple[int, int] | None:
        """(column, row) of a point, row 0 at the top; None outside."""
        if not (self.u_min <= u <= self.u_max and self.v_min <= v <= self.v_max):
            return None
        col = min(width - 1, int((u - self.u_min) / (self.u_max - self.u_min) * width))
        row = min(height - 1, int((self.v_max - v) / (self.v_max - self.v_min) * height))
        return col, row


@dataclass(frozen=True)
class Scene:
    """What a view draws, in the view's own (u, v) coordinates."""

    vehicles: np.ndarray  # (N, 2)
    velocities: np.ndarray  # (N, 2)
    leader: int = 0
    lost: Sequence[bool] = ()
    segments: Sequence[tuple[tuple[float, float], tuple[float, float]]] = ()  # gate frames
    circles: Sequence[tuple[float, float, float]] = ()  # (u, v, radius) obstacles


def _line_cells(a: tuple[float, float], b: tuple[float, float], bounds: Bounds, width: int,
                height: int) -> list[tuple[int, int]]:  # fmt: skip
    steps = max(2, int(max(width, height) * 2))
    cells = []
    for k in range(steps + 1):
        f = k / steps
        c = bounds.cell(a[0] + (b[0] - a[0]) * f, a[1] + (b[1] - a[1]) * f, width, height)
        if c is not None:
            cells.append(c)
    return cells


def render(scene: Scene, bounds: Bounds, width: int, height: int) -> list[Text]:
    grid = [[" "] * width for _ in range(height)]
    style = [[""] * width for _ in range(height)]

    def put(c: tuple[int, int] | None, glyph: str, st: str) -> None:
        if c is not None:
            grid[c[1]][c[0]] = glyph
            style[c[1]][c[0]] = st

    for a, b in scene.segments:
        for cell in _line_cells(a, b, bounds, width, height):
            put(cell, "#", "yellow")
    for u, v, r in scene.circles:
        for k in range(48):
            ang = 2 * math.pi * k / 48
            put(bounds.cell(u + r * math.cos(ang), v + r * math.sin(ang), width, height), "O", "red")
    lost = list(scene.lost) + [False] * (len(scene.vehicles) - len(scene.lost))
    n = len(scene.vehicles)
    leader = [scene.leader] if 0 <= scene.leader < n else []
    order = [i for i in range(n) if i != scene.leader] + leader  # the leader drawn last, on top
    for i in order:
        u, v = scene.vehicles[i]
        c = bounds.cell(float(u), float(v), width, height)
        if c is None:
            continue
        col, row = c
        vel = scene.velocities[i]
        if not lost[i] and float(np.hypot(*vel)) > 0.3:
            heading = math.atan2(vel[1], vel[0])
            arrow = ARROWS[round(heading / (math.pi / 4)) % 8]
            du = 1 if abs(vel[0]) > 0.38 * np.hypot(*vel) else 0
            dv = 1 if abs(vel[1]) > 0.38 * np.hypot(*vel) else 0
            ac = (col + int(np.sign(vel[0])) * du, row - int(np.sign(vel[1])) * dv)
            if 0 <= ac[0] < width and 0 <= ac[1] < height and grid[ac[1]][ac[0]] == " ":
                put(ac, arrow, "dim")
        if lost[i]:
            put(c, "x", "bold red")
        elif i == scene.leader:
            put(c, "@", "bold cyan")
        else:
            put(c, "o", "green")
    rows = []
    for r in range(height):
        t = Text()
        k = 0
        while k < width:  # one span per run of equally styled cells
            j = k
            while j < width and style[r][j] == style[r][k]:
                j += 1
            t.append("".join(grid[r][k:j]), style=style[r][k] or None)
            k = j
        rows.append(t)
    return rows


def traces(series: Sequence[tuple[np.ndarray, str, str]], width: int, height: int) -> list[Text]:
    """Line traces over a shared index, one glyph (and colour) per series, later ones on top.

    Each series is ``(values, glyph, style)``; values are resampled to ``width`` columns (the
    mean of each column's samples) and scaled together between their joint minimum and maximum.
    NaN samples leave their column empty.
    """
    grid = [[" "] * width for _ in range(height)]
    style = [[""] * width for _ in range(height)]
    cols: list[np.ndarray] = []
    for values, _, _ in series:
        v = np.asarray(values, dtype=float)
        edges = np.linspace(0, len(v), width + 1).astype(int)
        col = np.full(width, np.nan)
        for c in range(width):
            chunk = v[edges[c] : max(edges[c + 1], edges[c] + 1)] if len(v) else v
            chunk = chunk[np.isfinite(chunk)]
            if len(chunk):
                col[c] = chunk.mean()
        cols.append(col)
    finite = np.concatenate([c[np.isfinite(c)] for c in cols]) if cols else np.zeros(0)
    lo, hi = (float(finite.min()), float(finite.max())) if len(finite) else (0.0, 1.0)
    if hi - lo < 1e-9:
        lo, hi = lo - 0.5, hi + 0.5
    for col, (_, glyph, st) in zip(cols, series, strict=True):
        for c in range(width):
            if np.isfinite(col[c]):
                r = min(height - 1, int((hi - col[c]) / (hi - lo) * (height - 1) + 0.5))
                grid[r][c] = glyph
                style[r][c] = st
    rows = []
    for r in range(height):
        t = Text()
        for c in range(width):
            t.append(grid[r][c], style=style[r][c] or None)
        rows.append(t)
    return rows
