"""Seeded wind: a mean vector plus Ornstein-Uhlenbeck gusts shared by the whole air mass."""

from __future__ import annotations

import numpy as np

GUST_TIME_CONSTANT_S = 2.0


class Wind:
    def __init__(self, mean_ned_mps: tuple[float, float, float], gust_std_mps: float, seed: int) -> None:
        self.mean = np.asarray(mean_ned_mps, dtype=float)
        self.std = float(gust_std_mps)
        self.rng = np.random.default_rng(seed)
        self.gust = np.zeros(3)

    def sample(self, dt: float) -> np.ndarray | None:
        """Wind velocity (NED, m/s) for the next ``dt`` seconds; None when there is none."""
        if self.std <= 0.0:
            return None if not self.mean.any() else self.mean
        a = np.exp(-dt / GUST_TIME_CONSTANT_S)
        self.gust = a * self.gust + self.std * np.sqrt(1 - a * a) * self.rng.normal(size=3)
        self.gust[2] *= 0.3  # vertical gusts are weaker near the ground
        return self.mean + self.gust
