"""Measure the swarm's packing ratio: mean nearest-neighbour spacing over k_sep / k_coh.

Point-mass agents under the Reynolds rules with all-to-all sensing settle from random starts;
the printed ratio per N is what ``groundstation.swarm.spread.packing_ratio`` models.
Run: ``python tools/spread_ratio.py [--seeds 3]``.
"""

from __future__ import annotations

import argparse

import numpy as np

from groundstation.swarm.reynolds import ReynoldsParams, accelerations, velocity_commands
from groundstation.swarm.spread import mean_spacing_m, packing_ratio


def settle(n: int, spread: float, seed: int, steps: int = 3000, dt: float = 0.02) -> float:
    rng = np.random.default_rng(seed)
    pos = rng.normal(size=(n, 3)) * 2
    vel = np.zeros((n, 3))
    p = ReynoldsParams(k_coh=0.4, k_sep=0.4 * spread, k_ali=0.6, sensing_radius_m=1e6)
    for _ in range(steps):
        acc, _ = accelerations(pos, vel, p)
        vel = velocity_commands(vel, acc, dt, p)
        pos = pos + vel * dt
    return mean_spacing_m(pos) / spread


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    args = ap.parse_args()
    print(f"{'N':>4}  {'measured':>9}  {'spread':>7}  {'model':>6}")
    for n in (2, 3, 4, 6, 8, 12, 16, 32):
        ratios = [settle(n, 3.0, seed) for seed in range(args.seeds)]
        print(f"{n:>4}  {np.mean(ratios):9.3f}  {np.ptp(ratios):7.3f}  {packing_ratio(n):6.3f}")


if __name__ == "__main__":
    main()
