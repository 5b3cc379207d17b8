"""One interface for every input source: hand trackers, controllers, replays, synthetic operators.

A source runs on the asyncio loop (or feeds it from a device thread), keeps its newest sample
and reports its health: rate, tracked hands, confidence and the age of the newest sample. Hand
sources produce :class:`HandFrame`; controller sources produce :class:`DofCommand`. A
consumer that finds the newest sample too old treats it as no input (the flight loop's
dead-man then holds the swarm): a source never repeats an old sample as if it were new.
"""

from __future__ import annotations

import asyncio
import collections
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

from groundstation import clock as clocks
from groundstation.hands.filter import HandFilter, HandFilterSettings
from groundstation.hands.frame import HandFrame
from groundstation.swarm.leader import DofCommand

RATE_WINDOW_S = 2.0
CATCH_UP_STEPS = 5  # a task source this many periods behind skips to now instead of catching up


@dataclass(frozen=True)
class Availability:
    ok: bool
    reason: str  # why not, or what was found


@dataclass(frozen=True)
class SourceHealth:
    name: str
    running: bool
    rate_hz: float
    tracked: tuple[str, ...]  # hands in the newest frame (controllers: ())
    confidence: float | None  # mean over tracked hands, when the source gives one
    age_s: float | None  # of the newest sample; None before the first
    error: str | None = None


class Source(ABC):
    """Base of every source: newest sample, a rate estimate and health.

    ``clock`` stamps the samples and paces a task source's steps: a :class:`~groundstation.clock.Clock`
    (the fleet's, so a synthetic person keeps the simulator's time) or a bare ``() -> seconds``
    taken to run at wall rate."""

    name = "source"
    kind = "hands"  # "hands" (HandFrame) or "dof" (DofCommand)

    def __init__(self, clock: clocks.Clock | Callable[[], float] = time.monotonic) -> None:
        self.time_base = clocks.as_clock(clock)
        self.clock: Callable[[], float] = self.time_base.now
        self._times: collections.deque[float] = collections.deque(maxlen=512)
        self._latest: HandFrame | DofCommand | None = None
        self.error: str | None = None
        self.running = False
        self.listeners: list[Callable[[HandFrame | DofCommand], None]] = []  # called with every sample

    @classmethod
    @abstractmethod
    def availability(cls) -> Availability:
        """Whether this source can run here, and why not (without opening the device)."""

    async def start(self) -> None:
        self.running = True

    async def stop(self) -> None:
        self.running = False

    def publish(self, sample: HandFrame | DofCommand) -> None:
        """A new sample (stamped with ``t_s`` on this source's clock)."""
        self._latest = sample
        self._times.append(sample.t_s)
        for listener in self.listeners:
            listener(sample)

    def latest(self) -> HandFrame | DofCommand | None:
        return self._latest

    def health(self) -> SourceHealth:
        now = self.clock()
        recent = [t for t in self._times if now - t <= RATE_WINDOW_S]
        rate = (len(recent) - 1) / (recent[-1] - recent[0]) if len(recent) > 1 and recent[-1] > recent[0] else 0.0
        latest = self._latest
        tracked: tuple[str, ...] = ()
        conf = None
        if isinstance(latest, HandFrame):
            hands = [(h, latest.hand(h)) for h in ("right", "left")]
            tracked = tuple(h for h, v in hands if v is not None)
            cs = [v.confidence for _, v in hands if v is not None and v.confidence is not None]
            conf = sum(cs) / len(cs) if cs else None
        age = None if latest is None else max(0.0, now - latest.t_s)
        return SourceHealth(self.name, self.running, rate, tracked, conf, age, self.error)


class TaskSource(Source):
    """A source whose samples come from a task on the asyncio loop (:meth:`_run`)."""

    _task: asyncio.Task[None] | None = None

    async def start(self) -> None:
        await super().start()
        self._task = asyncio.create_task(self._run())

    async def stop(self) -> None:
        await super().stop()
        if self._task is not None:
            self._task.cancel()
            await asyncio.gather(self._task, return_exceptions=True)

    @abstractmethod
    async def _run(self) -> None: ...

    async def _step_at(self, rate_hz: float, step: Callable[[float], object]) -> None:
        """Call ``step(now)`` on absolute deadlines at ``rate_hz`` of the source's clock (no drift)
        while running. A step that is late lets the event loop's other tasks run first: at a fast
        clock's rate a busy moment would otherwise keep the control loop and the setpoint stream
        from running at all. Behind by more than ``CATCH_UP_STEPS`` periods (a stall), it skips
        the missed steps, as a tracker drops frames, rather than rendering them in a burst."""
        period = 1.0 / rate_hz
        t0 = self.clock()
        k = 0
        while self.running:
            k += 1
            delay = t0 + k * period - self.clock()
            if delay > 0:
                await clocks.sleep_until(self.time_base, t0 + k * period)
            else:
                if -delay > CATCH_UP_STEPS * period:
                    k += int(-delay // period)
                await asyncio.sleep(0)
            step(self.clock())


class HandSource(Source):
    """A source of hand frames, with an optional One-Euro filter on the raw geometry."""

    kind = "hands"

    def __init__(self, clock: clocks.Clock | Callable[[], float] = time.monotonic,
                 filter_settings: HandFilterSettings | None = None) -> None:  # fmt: skip
        super().__init__(clock)
        self.filter = HandFilter(filter_settings) if filter_settings is not None else None

    def publish(self, sample: HandFrame | DofCommand) -> None:
        if self.filter is not None and isinstance(sample, HandFrame):
            sample = self.filter(sample)
        super().publish(sample)
