"""``gs bench control``: cost of one swarm control tick (neighbours + Reynolds + safety).

N agents on a jittered grid 2 m apart fly a common velocity; one tick is what the control loop
does per vehicle set: KD-tree neighbour sets, the three rules with spread-controlled
separation, velocity integration, and the safety layer (geofence, altitude band, predictive
separation, speed and acceleration clamps).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from groundstation.bench.stats import Figure, table
from groundstation.swarm import reynolds, safety
from groundstation.swarm.spread import SpreadController

DEFAULT_SIZES = (4, 64, 256, 1024)


def _tick_us(n: int, reps: int, rng: np.random.Generator) -> float:
    side = math.ceil(math.sqrt(n))
    grid = np.array([(i % side, i // side, 0) for i in range(n)], dtype=float) * 2.0
    pos = grid + rng.normal(scale=0.2, size=(n, 3)) + [0.0, 0.0, 10.0]
    vel = np.tile([1.0, 0.5, 0.0], (n, 1))
    prev = vel.copy()
    rules = reynolds.ReynoldsParams(k_coh=0.4, k_sep=1.2, k_ali=0.6, k_mig=0.25, sensing_radius_m=6.0, planar=True)
    half = side * 2.0 + 20
    limits = safety.SafetyLimits(fence_min_enu_m=(-20, -20, 0), fence_max_enu_m=(half, half, 40),
                                 altitude_ceiling_m=30.0)  # fmt: skip
    spread = SpreadController(rules.k_coh)
    t0 = time.perf_counter()
    for _ in range(reps):
        acc = reynolds.rule_accelerations(pos, vel, rules, leader=0, k_sep=spread.k_sep(2.0, n))
        cmd = reynolds.velocity_commands(prev, acc, 0.02, rules)
        prev, _ = safety.apply(pos, vel, cmd, prev, 0.02, limits)
    return (time.perf_counter() - t0) / reps * 1e6


def run(sizes: tuple[int, ...], seconds: float, repeat: int) -> tuple[str, dict[str, Any]]:
    rng = np.random.default_rng(0)
    rows, data = [], []
    for n in sizes:
        reps = max(5, int(seconds * 50 / max(1, n // 64)))
        _tick_us(n, max(5, reps // 10), rng)  # warm-up
        fig = Figure.of([_tick_us(n, reps, rng) for _ in range(repeat)])
        rows.append([str(n), fig.text(".0f"), f"{fig.median / 1000:.2f}", f"{fig.median / 20000 * 100:.1f}"])
        data.append({"n": n, "tick_us": fig.as_dict()})
    text = "Swarm control tick (neighbours + Reynolds + safety), one core\n"
    text += table(["N", "us/tick median [min-max]", "ms/tick", "% of a 50 Hz period"], rows)
    return text, {"sizes": data, "repeat": repeat}
