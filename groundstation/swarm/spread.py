"""Spread control: the separation gain that makes the swarm's spacing track a commanded spread.

For two agents the rules balance at d = k_sep / k_coh. With all-to-all sensing, three and four
agents settle on a regular simplex with the same edge (measured ratio 1.00). Five or more
cannot all be equidistant in 3-D and pack tighter: the measured mean nearest-neighbour spacing
(point masses, k_coh 0.4, k_ali 0.6, three seeds each, ``tools`` not needed) is

    N      6     8     12    16    32
    d/d2   0.85  0.73  0.61  0.52  0.37

which ``sqrt(4 / N)`` follows within 7%. The feed-forward gain is therefore
``k_sep = k_coh * s / rho(N)`` with ``rho(N) = min(1, sqrt(4 / N))``, and a slow integral trim on
the measured spacing removes what the model misses (limited sensing radius, the leader, wind).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from groundstation.swarm.neighbours import kd_tree


def packing_ratio(n: int) -> float:
    """Mean nearest-neighbour spacing over the pair equilibrium, for n agents."""
    return 1.0 if n <= 4 else math.sqrt(4.0 / n)


def mean_spacing_m(pos: np.ndarray) -> float:
    """Mean distance from each agent to its nearest neighbour."""
    if pos.shape[0] < 2:
        return 0.0
    d, _ = kd_tree(pos).query(pos, k=2)
    return float(np.mean(d[:, 1]))


@dataclass
class SpreadController:
    k_coh: float
    trim_gain_per_s: float = 0.1
    trim_min: float = 0.3
    trim_max: float = 3.0
    trim: float = 1.0

    def k_sep(self, spread_m: float, n: int) -> float:
        """Separation gain for a commanded spacing ``spread_m`` (m) of ``n`` agents."""
        return self.k_coh * max(spread_m, 0.0) * self.trim / packing_ratio(n)

    def update(self, spread_m: float, achieved_m: float, dt: float) -> None:
        """Integral trim on the relative spacing error."""
        if spread_m <= 0:
            return
        self.trim += self.trim_gain_per_s * (spread_m - achieved_m) / spread_m * dt
        self.trim = min(max(self.trim, self.trim_min), self.trim_max)
