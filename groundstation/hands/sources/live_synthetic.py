"""The synthetic operator as a live source: it renders hands for whatever it is asked to intend.

``intent(t)`` returns the DoF displacement ``[x, y, z, s]`` (m, from rest) and rate (m/s) the
simulated person wants at time ``t`` on this source's clock; they see it ``lag_s`` late, as in
calibration. A scripted pilot (``gs demo``, tests) supplies the intent; the frames then go
through the same profile and flight pipeline as a real tracker's.
"""

from __future__ import annotations

import bisect
import time
from collections.abc import Callable

import numpy as np

from groundstation.clock import Clock
from groundstation.hands.filter import HandFilterSettings
from groundstation.hands.sources.base import Availability, HandSource, TaskSource
from groundstation.hands.sources.synthetic import Subject, SyntheticOperator

Intent = Callable[[float], tuple[np.ndarray, np.ndarray]]


class SyntheticLiveSource(HandSource, TaskSource):
    name = "synthetic"

    def __init__(self, subject: Subject, intent: Intent, seed: int = 0,
                 clock: Clock | Callable[[], float] = time.monotonic,
                 filter_settings: HandFilterSettings | None = None) -> None:  # fmt: skip
        super().__init__(clock, filter_settings)
        self.subject = subject
        self.intent = intent
        self.operator = SyntheticOperator(subject, seed)
        self._hist_t: list[float] = []
        self._hist: list[tuple[np.ndarray, np.ndarray]] = []

    @classmethod
    def availability(cls) -> Availability:
        return Availability(True, "simulated operator (--input synthetic[:PRESET])")

    def _intent_at(self, tt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """What the operator intended at each of ``tt`` (the past: they react with a lag)."""
        disp = np.zeros((len(tt), 4))
        rate = np.zeros((len(tt), 4))
        for k, t in enumerate(tt):
            i = bisect.bisect_right(self._hist_t, float(t)) - 1
            if i >= 0:
                disp[k], rate[k] = self._hist[i]
        return disp, rate

    def step(self, t: float) -> None:
        """Render and publish one frame at ``t`` (used by the task, and by tests in lockstep)."""
        d, r = self.intent(t)
        self._hist_t.append(t)
        self._hist.append((np.asarray(d, dtype=float), np.asarray(r, dtype=float)))
        horizon = t - self.subject.lag_s - 1.0
        while len(self._hist_t) > 2 and self._hist_t[1] < horizon:
            self._hist_t.pop(0)
            self._hist.pop(0)
        track = self.operator.render(np.array([t]), self._intent_at)
        self.publish(track.frame(0))

    async def _run(self) -> None:
        await self._step_at(self.subject.rate_hz, self.step)
