"""The imitation session's schedule: eight maneuvers, each out from rest and back.

Each maneuver starts and ends at rest so that every DoF's integral features (reset at each
maneuver's start, as in the reference paper's Method) begin from a neutral hand. A maneuver is
rest, a minimum-jerk move out to its amplitude, a hold, the move back and rest again; the
default takes 10.5 s, so the eight of them and a 2 s lead-in fit in 86 s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from groundstation.hands.recording import Maneuver

DOF_INDEX = {"x": 0, "y": 1, "z": 2, "s": 3}
# name -> (dof, sign); the paper's eight maneuvers (right-left, up-down, front-back, expand-contract).
MANEUVERS = {
    "right": ("x", 1.0), "left": ("x", -1.0), "up": ("z", 1.0), "down": ("z", -1.0),
    "forward": ("y", 1.0), "back": ("y", -1.0), "expand": ("s", 1.0), "contract": ("s", -1.0),
}  # fmt: skip
DEFAULT_ORDER = ("right", "left", "up", "down", "forward", "back", "expand", "contract")


@dataclass(frozen=True)
class ScheduleConfig:
    amplitude_m: tuple[float, float, float] = (2.0, 2.0, 1.5)  # x, y, z displacement at the hold
    spread_rest_m: float = 1.5  # spread (mean distance from the centroid) at rest
    spread_expanded_m: float = 3.0
    spread_contracted_m: float = 0.75
    lead_in_s: float = 2.0
    rest_s: float = 1.0
    move_s: float = 3.5
    hold_s: float = 1.5

    @property
    def maneuver_s(self) -> float:
        return 2 * (self.rest_s + self.move_s) + self.hold_s


def _min_jerk(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10 - 15 * u + 6 * u**2)


def _min_jerk_rate(u: np.ndarray) -> np.ndarray:
    inside = (u > 0) & (u < 1)
    return np.where(inside, 30 * u**2 * (1 - u) ** 2, 0.0)


class Schedule:
    """Maneuvers on the session clock and the swarm reference ``[x, y, z, s]`` they show."""

    def __init__(self, order: tuple[str, ...] = DEFAULT_ORDER, config: ScheduleConfig | None = None,
                 start_s: float = 0.0) -> None:  # fmt: skip
        unknown = [m for m in order if m not in MANEUVERS]
        if unknown:
            raise ValueError(f"unknown maneuver {unknown[0]!r}: expected one of {', '.join(MANEUVERS)}")
        self.config = cfg = config or ScheduleConfig()
        self.order = tuple(order)
        self.maneuvers: list[Maneuver] = []
        self.start_s = start_s
        t = start_s + cfg.lead_in_s
        for name in self.order:
            dof, _ = MANEUVERS[name]
            self.maneuvers.append(Maneuver(name, dof, t, t + cfg.maneuver_s))
            t += cfg.maneuver_s
        self.duration_s = t + cfg.rest_s

    def repeat(self, dofs: list[str], start_s: float) -> Schedule | None:
        """The maneuvers of ``dofs`` in this schedule's order, from ``start_s`` on the same
        clock (None when none of them moves one of ``dofs``)."""
        again = tuple(m for m in self.order if MANEUVERS[m][0] in dofs)
        return Schedule(again, self.config, start_s=start_s) if again else None

    def amplitude(self, name: str) -> float:
        cfg = self.config
        dof, sign = MANEUVERS[name]
        if dof == "s":
            return (cfg.spread_expanded_m if sign > 0 else cfg.spread_contracted_m) - cfg.spread_rest_m
        return sign * cfg.amplitude_m[DOF_INDEX[dof]]

    def rest(self) -> np.ndarray:
        return np.array([0.0, 0.0, 0.0, self.config.spread_rest_m])

    def _profile(self, t: np.ndarray, m: Maneuver) -> tuple[np.ndarray, np.ndarray]:
        """Fraction of the amplitude at ``t`` within maneuver ``m``, and its rate (1/s)."""
        cfg = self.config
        tau = t - m.start_s
        out_u = (tau - cfg.rest_s) / cfg.move_s
        back_u = (tau - cfg.rest_s - cfg.move_s - cfg.hold_s) / cfg.move_s
        frac = _min_jerk(out_u) - _min_jerk(back_u)
        rate = (_min_jerk_rate(out_u) - _min_jerk_rate(back_u)) / cfg.move_s
        inside = (tau >= 0) & (tau <= m.end_s - m.start_s)
        return np.where(inside, frac, 0.0), np.where(inside, rate, 0.0)

    def target(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """(n, 4) reference and (n, 4) its rate at times ``t`` (seconds on the session clock)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        pos = np.tile(self.rest(), (len(t), 1))
        vel = np.zeros((len(t), 4))
        for m in self.maneuvers:
            frac, rate = self._profile(t, m)
            k, amp = DOF_INDEX[m.dof], self.amplitude(m.name)
            pos[:, k] += amp * frac
            vel[:, k] += amp * rate
        return pos, vel

    def maneuver_at(self, t: float) -> Maneuver | None:
        for m in self.maneuvers:
            if m.start_s <= t < m.end_s:
                return m
        return None
