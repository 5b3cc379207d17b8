"""Replay: any recording v1 played back as a live hand source, at real speed or faster, looping.

The recorded times are played on the source's clock (a simulator's time, when gs flies one faster
than real time).
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable, Iterator
from pathlib import Path

from groundstation.calibration.schedule import Schedule
from groundstation.clock import Clock, sleep, sleep_until
from groundstation.hands.filter import HandFilterSettings
from groundstation.hands.frame import HandFrame
from groundstation.hands.recording import Recording, read_recording
from groundstation.hands.sources.base import Availability, HandSource, TaskSource


class ReplaySource(HandSource, TaskSource):
    name = "replay"

    def __init__(self, recording: Recording | str | Path, speed: float = 1.0, loop: bool = False,
                 clock: Clock | Callable[[], float] = time.monotonic,
                 filter_settings: HandFilterSettings | None = None) -> None:  # fmt: skip
        super().__init__(clock, filter_settings)
        if speed <= 0:
            raise ValueError(f"replay speed {speed}: expected a positive number")
        self.recording = recording if isinstance(recording, Recording) else read_recording(recording)
        self.speed = speed
        self.loop = loop
        self.finished = asyncio.Event()

    @classmethod
    def availability(cls) -> Availability:
        return Availability(True, "plays any recording v1 (--input replay:FILE)")

    def session_frames(self, schedule: Schedule) -> Iterator[HandFrame]:
        """The recorded hands on their own clock, for a calibration session showing ``schedule``
        (which must be the recording's own: replaying hands against another schedule would
        pair them with motions their operator never saw)."""
        rec = self.recording
        mine = [(m.name, m.dof, round(m.start_s, 6), round(m.end_s, 6)) for m in rec.maneuvers
                if schedule.start_s <= m.start_s < schedule.duration_s]  # fmt: skip
        shown = [(m.name, m.dof, round(m.start_s, 6), round(m.end_s, 6)) for m in schedule.maneuvers]
        if mine != shown:
            raise ValueError("replay: the recording's maneuvers are not this session's schedule "
                             "(refit it with --from-recording instead)")  # fmt: skip
        for i in range(len(rec)):
            if schedule.start_s <= rec.track.t_s[i] < schedule.duration_s:
                yield rec.track.frame(i, None)

    def frames(self) -> list[HandFrame]:
        rec = self.recording
        return [rec.track.frame(i, None) for i in range(len(rec))]

    async def start(self) -> None:
        self.finished.clear()
        await super().start()

    async def _run(self) -> None:
        frames = self.frames()
        if not frames:
            self.finished.set()
            return
        t_first = frames[0].t_s
        span = frames[-1].t_s - t_first
        while self.running:
            wall0 = self.clock()
            for f in frames:
                due = wall0 + (f.t_s - t_first) / self.speed
                delay = due - self.clock()
                if delay > 0:
                    await sleep_until(self.time_base, due)
                else:
                    await asyncio.sleep(0)  # behind: still let the control loop run in between
                # Re-stamped on this source's clock: a consumer measures age against it.
                self.publish(HandFrame(self.clock(), f.right, f.left, None))
            if not self.loop:
                break
            await sleep(self.time_base, max(span / max(len(frames) - 1, 1), 0.0) / self.speed)
        self.finished.set()
