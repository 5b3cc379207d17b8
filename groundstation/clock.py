"""The ground station's time base: the wall clock, or simulated time when gs flies a SITL that
runs faster than real time.

Every time gs reasons about the vehicles' world in seconds — its control loop's period, the
setpoint stream, heartbeat and link-loss timeouts, setpoint validity and the dead-man, gate times,
the synthetic operators' lag — is read from one clock object handed to the fleet, which passes it
on. :class:`WallClock` is ``time.monotonic``. :class:`ScaledClock` runs ``rate`` times faster
than the wall clock. :class:`SitlClock` is a scaled clock that follows the simulator: it is set
from the first ``time_boot_ms`` the vehicles send and then slews (never steps) toward it, so a
simulator that falls behind its speed factor does not leave gs flying ahead of the world.

A clock tells when on the wall clock (``time.monotonic``, which is also asyncio's loop time) it
will read a given time, so a task waits for a clock deadline on the event loop's own timers.
"""

from __future__ import annotations

import asyncio
import collections
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

FOLLOW_WINDOW_S = 0.1  # wall s: one correction per window, from its least delayed time_boot_ms
FOLLOW_HISTORY_S = 1.0  # wall s: the windows whose times bound the simulator's schedule
SLEW_S = 0.5  # wall s: an error is slewed out with this time constant (critically damped, see SitlClock)
MIN_RATE = 0.05  # x the nominal rate: the slowest a following clock runs (it never stops or runs back)
MAX_RATE = 2.0  # x the nominal rate: the fastest, while it catches up
DRIFT_SAMPLES = 100_000  # corrections kept for the drift statistics (hours at 10 per second)


@runtime_checkable
class Clock(Protocol):
    """What gs needs of a time base. ``rate`` is clock seconds per wall second."""

    rate: float
    kind: str

    def now(self) -> float: ...

    def wall_at(self, t: float) -> float:
        """The monotonic wall time at which this clock will read ``t`` (at its present rate)."""
        ...


class WallClock:
    """``time.monotonic``: the clock of a ground station flying real vehicles or a real-time SITL."""

    rate = 1.0
    kind = "wall"

    def now(self) -> float:
        return time.monotonic()

    def wall_at(self, t: float) -> float:
        return t


class CallableClock:
    """A bare ``() -> seconds`` function taken as a clock that runs at wall rate (a test's
    stepped time, or a caller's own timestamps)."""

    rate = 1.0
    kind = "wall"

    def __init__(self, fn: Callable[[], float]) -> None:
        self.fn = fn

    def now(self) -> float:
        return self.fn()

    def wall_at(self, t: float) -> float:
        return time.monotonic() + (t - self.fn())


class ScaledClock:
    """Runs ``rate`` times faster than the wall clock, reading ``start_s`` at ``start_wall``
    (default: now). ``now = start_s + rate x (wall - start_wall)`` until :meth:`reanchor`."""

    kind = "scaled"

    def __init__(self, rate: float, start_s: float = 0.0, start_wall: float | None = None) -> None:
        if not (np.isfinite(rate) and rate > 0):
            raise ValueError(f"clock rate must be a positive number, got {rate!r}")
        self.rate = float(rate)
        self._wall_a = time.monotonic() if start_wall is None else start_wall
        self._clock_a = float(start_s)
        self._rate_now = self.rate  # the rate in effect (a following clock slews it)

    def at_wall(self, wall: float) -> float:
        return self._clock_a + self._rate_now * (wall - self._wall_a)

    def now(self) -> float:
        return self.at_wall(time.monotonic())

    def wall_at(self, t: float) -> float:
        return self._wall_a + (t - self._clock_a) / self._rate_now

    def reanchor(self, wall: float, clock_s: float, rate: float) -> None:
        self._wall_a, self._clock_a, self._rate_now = wall, clock_s, rate


@dataclass(frozen=True)
class Drift:
    """How far gs's clock was from the simulator's time over a run (clock ms; positive: the
    simulator ahead), and how far the simulator ended from its nominal speed."""

    samples: int
    p50_ms: float | None
    p99_ms: float | None
    max_ms: float | None
    sitl_behind_ms: float  # nominal clock (rate x wall since the sync) minus the simulator's time

    def to_dict(self) -> dict[str, float | int | None]:
        return {"samples": self.samples, "p50_ms": self.p50_ms, "p99_ms": self.p99_ms, "max_ms": self.max_ms,
                "sitl_behind_ms": self.sitl_behind_ms}  # fmt: skip


class SitlClock(ScaledClock):
    """Simulated time of a SITL running at ``rate`` x real time, followed from the vehicles'
    ``time_boot_ms`` (all vehicles of the bundled simulator share one simulation time).

    The simulator steps its frames on a schedule, ``rate`` x the wall time since its start; a
    busy moment puts it behind (it catches up by stepping frames back to back), and a quarter of
    a wall second behind it drops the backlog (an overrun: the schedule itself moves back). It is
    never ahead of its schedule, and a message only arrives late, so every time heard, projected
    forward at the simulator's rate, is a lower bound of the schedule: the clock follows the
    highest bound of the last ``FOLLOW_HISTORY_S`` (each window of ``FOLLOW_WINDOW_S`` keeps its
    least delayed time). A lag the simulator catches up on, or a message held up, then moves
    the clock not at all; an overrun does, once it is older than the history.

    Before the first time heard the clock runs at ``rate`` from its creation; the first sets it
    (the simulator starts its clock once its process has started). Later ones only trim its
    rate, so it never runs backwards and every deadline already set still comes: the rate is
    the simulator's estimated rate plus the error over ``SLEW_S``, and the estimate integrates
    the error (``1 / (4 SLEW_S**2)``, critically damped without the history's delay), so a
    simulator that cannot keep its speed factor (too many vehicles for the CPU) is followed at
    the speed it does keep.
    """

    kind = "sitl"
    follows_vehicles = True

    def __init__(self, rate: float, start_wall: float | None = None) -> None:
        super().__init__(rate, 0.0, start_wall)
        self.synced = False
        self.sim_rate = self.rate  # the simulator's rate as estimated (clock s per wall s)
        self._win_start = 0.0
        self._win_best: tuple[float, float] | None = None  # (wall, sim s) of the window's least delayed time
        self._bounds: collections.deque[tuple[float, float]] = collections.deque()
        self._sync: tuple[float, float] | None = None  # (wall, clock) at the first observation
        self._errors: list[float] = []

    def observe(self, sim_s: float, wall: float | None = None) -> None:
        """A vehicle's ``time_boot_ms`` / 1000, just received."""
        w = time.monotonic() if wall is None else wall
        if not self.synced:
            self.reanchor(w, sim_s, self.rate)
            self.synced = True
            self._sync = (w, sim_s)
            self._win_start, self._win_best = w, (w, sim_s)
            return
        best = self._win_best
        if best is None or sim_s - self.sim_rate * w > best[1] - self.sim_rate * best[0]:
            self._win_best = best = (w, sim_s)
        dt = w - self._win_start
        if dt < FOLLOW_WINDOW_S:
            return
        if len(self._errors) < DRIFT_SAMPLES:
            self._errors.append(best[1] - self.at_wall(best[0]))  # the simulator's time less gs's, as heard
        self._bounds.append(best)
        while self._bounds[0][0] < w - FOLLOW_HISTORY_S:
            self._bounds.popleft()
        schedule = max(s + self.sim_rate * (w - wi) for wi, s in self._bounds)
        err = schedule - self.at_wall(w)
        lo, hi = MIN_RATE * self.rate, MAX_RATE * self.rate
        self.sim_rate = float(np.clip(self.sim_rate + err * dt / (4 * SLEW_S**2), lo, self.rate))
        self.reanchor(w, self.at_wall(w), float(np.clip(self.sim_rate + err / SLEW_S, lo, hi)))
        self._win_start, self._win_best = w, None

    def drift(self) -> Drift:
        e = np.abs(np.array(self._errors)) * 1000
        behind = 0.0
        if self._sync is not None:
            w0, s0 = self._sync
            behind = (s0 + self.rate * (time.monotonic() - w0) - self.now()) * 1000

        def r(v: float) -> float:
            return round(float(v), 2)

        if not len(e):
            return Drift(0, None, None, None, r(behind))
        return Drift(len(e), r(np.percentile(e, 50)), r(np.percentile(e, 99)), r(e.max()), r(behind))


def as_clock(clock: Clock | Callable[[], float]) -> Clock:
    """A clock object for a clock or a bare ``() -> seconds`` (``time.monotonic`` is the wall clock)."""
    if isinstance(clock, Clock):
        return clock
    if clock is time.monotonic:
        return WallClock()
    return CallableClock(clock)


async def sleep_until(clock: Clock, t: float) -> None:
    """Wait on the event loop until ``clock`` reads ``t`` (at once if it already does)."""
    while True:
        left = clock.wall_at(t) - time.monotonic()
        if left <= 0 or clock.now() >= t:
            return
        await asyncio.sleep(left)


async def sleep(clock: Clock, seconds: float) -> None:
    """Wait ``seconds`` of ``clock`` time."""
    await sleep_until(clock, clock.now() + seconds)


def describe(clock: Clock) -> dict[str, object]:
    """What a report says about the time base of its figures."""
    out: dict[str, object] = {"kind": clock.kind, "rate": clock.rate}
    if isinstance(clock, SitlClock):
        out["drift"] = clock.drift().to_dict()
    return out
