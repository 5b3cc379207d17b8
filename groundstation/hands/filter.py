"""One-Euro smoothing of live hand geometry (Casiez, Roussel & Vogel, "1€ Filter", CHI 2012).

Palm position and fingertips are filtered per coordinate; the palm quaternion is filtered
component-wise on the hemisphere of the previous output and renormalised (for the small
frame-to-frame rotations of a hand this is indistinguishable from filtering on the sphere). A
hand that disappears resets its filter, so it restarts from its first new sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from groundstation.hands.frame import HANDS, Hand, HandFrame


class OneEuro:
    """Vectorised One-Euro filter over k channels; a NaN sample resets its channel."""

    def __init__(self, k: int, min_cutoff_hz: float, beta: float, d_cutoff_hz: float) -> None:
        self.min_cutoff, self.beta, self.d_cutoff = min_cutoff_hz, beta, d_cutoff_hz
        self.x = np.full(k, np.nan)
        self.dx = np.zeros(k)
        self.t: float | None = None

    @staticmethod
    def _alpha(cutoff: np.ndarray | float, dt: float) -> np.ndarray:
        tau = 1.0 / (2 * math.pi * np.asarray(cutoff))
        return 1.0 / (1.0 + tau / dt)

    def __call__(self, t_s: float, x: np.ndarray) -> np.ndarray:
        dt = (t_s - self.t) if self.t is not None else 0.0
        self.t = t_s
        fresh = np.isnan(self.x) | np.isnan(x)
        if dt <= 0:
            self.x = np.where(fresh, x, self.x)
            self.dx = np.where(fresh, 0.0, self.dx)
            return self.x.copy()
        dx = (x - self.x) / dt
        self.dx = self.dx + self._alpha(self.d_cutoff, dt) * (dx - self.dx)
        cutoff = self.min_cutoff + self.beta * np.abs(self.dx)
        smoothed = self.x + self._alpha(cutoff, dt) * (x - self.x)
        self.x = np.where(fresh, x, smoothed)
        self.dx = np.where(fresh, 0.0, self.dx)
        return self.x.copy()


@dataclass(frozen=True)
class HandFilterSettings:
    min_cutoff_hz: float = 1.5
    beta: float = 0.01  # per mm/s: the cutoff rises by beta Hz for every mm/s of speed
    d_cutoff_hz: float = 1.0


class HandFilter:
    def __init__(self, settings: HandFilterSettings | None = None) -> None:
        self.settings = settings or HandFilterSettings()
        self._f: dict[str, OneEuro] = {}
        self._q: dict[str, np.ndarray] = {}

    def _filter(self, hand_name: str) -> OneEuro:
        s = self.settings
        if hand_name not in self._f:
            self._f[hand_name] = OneEuro(3 + 15 + 4, s.min_cutoff_hz, s.beta, s.d_cutoff_hz)
        return self._f[hand_name]

    def __call__(self, frame: HandFrame) -> HandFrame:
        out: dict[str, Hand | None] = {}
        for h in HANDS:
            hand = frame.hand(h)
            if hand is None:
                self._f.pop(h, None)
                self._q.pop(h, None)
                out[h] = None
                continue
            q = np.asarray(hand.quat_wxyz, dtype=float)
            if h in self._q and float(q @ self._q[h]) < 0:
                q = -q  # same rotation, on the previous output's hemisphere
            x = np.concatenate([hand.palm_mm, np.ravel(hand.tips_mm), q])
            y = self._filter(h)(frame.t_s, x)
            qf = y[18:22] / np.linalg.norm(y[18:22])
            self._q[h] = qf
            out[h] = Hand(tuple(y[0:3]), tuple(qf), tuple(tuple(r) for r in y[3:18].reshape(5, 3)), hand.confidence)
        return HandFrame(frame.t_s, out["right"], out["left"], frame.target)
