"""The imitation session: show the schedule, take the operator's hand frames, record, repeat.

The session clock starts at 0 when the first maneuver's lead-in begins. Each frame is stamped
with the swarm reference shown at that instant and streamed to ``NAME.partial`` as it arrives
(a crash keeps everything up to the last flush); at the end the whole recording, including any
repeated maneuvers, is written atomically under its final name and the partial file removed.
"""

from __future__ import annotations

import asyncio
import queue
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from groundstation.calibration.schedule import Schedule
from groundstation.hands.frame import HandFrame, HandTrack
from groundstation.hands.recording import Maneuver, Recording, RecordingWriter, write_recording
from groundstation.hands.sources.base import HandSource
from groundstation.hands.sources.synthetic import Subject, SyntheticOperator


class SessionSource(Protocol):
    """Something that yields hand frames on the session clock while ``schedule`` is shown."""

    name: str

    def session_frames(self, schedule: Schedule) -> Iterator[HandFrame]: ...


@dataclass
class SyntheticSource:
    """A synthetic operator imitating whatever schedule is shown."""

    subject: Subject
    seed: int = 0
    name: str = "synthetic"

    def session_frames(self, schedule: Schedule) -> Iterator[HandFrame]:
        op = SyntheticOperator(self.subject, self.seed + int(schedule.start_s * 1000))
        t = schedule.start_s + op.times(schedule.duration_s - schedule.start_s)
        track = op.imitate(schedule, t)
        for i in range(len(t)):
            yield track.frame(i)


class LiveSessionSource:
    """A live hand source (a tracker) shown a schedule in real time: its frames are re-stamped
    on the session clock. The source runs on its own asyncio loop in a thread for the session."""

    def __init__(self, source: HandSource) -> None:
        self.source = source
        self.name = source.name

    def session_frames(self, schedule: Schedule) -> Iterator[HandFrame]:
        samples: queue.Queue[object] = queue.Queue()
        self.source.listeners.append(samples.put)
        if self.source.running:  # already running for someone else (a flight session): only listen
            try:
                yield from self._receive(samples, schedule)
            finally:
                self.source.listeners.remove(samples.put)
            return
        loop = asyncio.new_event_loop()

        def runner() -> None:
            asyncio.set_event_loop(loop)
            try:
                loop.run_until_complete(self.source.start())
            except Exception as e:  # reported on the session's side
                samples.put(e)
                return
            loop.run_forever()

        thread = threading.Thread(target=runner, name=f"{self.name}-session", daemon=True)
        thread.start()
        try:
            yield from self._receive(samples, schedule)
        finally:
            self.source.listeners.remove(samples.put)
            if loop.is_running():
                asyncio.run_coroutine_threadsafe(self.source.stop(), loop).result(timeout=3.0)
                loop.call_soon_threadsafe(loop.stop)
            thread.join(timeout=3.0)

    def _receive(self, samples: queue.Queue[object], schedule: Schedule) -> Iterator[HandFrame]:
        """The source's frames while ``schedule`` is shown, re-stamped on the session clock."""
        t0 = time.monotonic() - schedule.start_s
        offset = time.monotonic() - self.source.clock()  # the source's clock to this thread's
        while time.monotonic() - t0 < schedule.duration_s:
            try:
                sample = samples.get(timeout=0.1)
            except queue.Empty:
                continue
            if isinstance(sample, Exception):
                raise RuntimeError(f"input {self.name}: {sample}") from sample
            t = sample.t_s + offset - t0 if isinstance(sample, HandFrame) else -1.0
            if isinstance(sample, HandFrame) and schedule.start_s <= t < schedule.duration_s:
                yield HandFrame(t, sample.right, sample.left)


class SessionCancelled(Exception):
    """The operator cancelled while a schedule was being shown."""


@dataclass(frozen=True)
class Progress:
    index: int  # maneuver number, 0-based, over the whole session
    total: int
    maneuver: Maneuver | None  # None during lead-in and rest
    t_s: float
    remaining_s: float  # until the end of this schedule
    tracked: tuple[str, ...]  # hands tracked in the newest frame


class Session:
    def __init__(self, source: SessionSource, path: Path, meta: dict[str, object], force: bool = False,
                 speed: float = 1.0, on_progress: Callable[[Progress], None] | None = None) -> None:  # fmt: skip
        self.source = source
        self.path = path
        self.meta = dict(meta)
        self.force = force
        self.speed = speed
        self.on_progress = on_progress
        self.frames: list[HandFrame] = []
        self.maneuvers: list[Maneuver] = []
        self.end_s = 0.0
        self.writer: RecordingWriter | None = None
        self._cancel = threading.Event()
        self._partial: Path | None = None  # set once aborted

    def cancel(self) -> None:
        """Make a running :meth:`run` stop at its next frame (raising :class:`SessionCancelled`)."""
        self._cancel.set()

    def run(self, schedule: Schedule) -> None:
        """Show ``schedule`` (starting where the previous one ended) and record the frames."""
        if self.writer is None:
            self.writer = RecordingWriter(self.path, self.source.name, list(schedule.maneuvers), self.meta,
                                          force=self.force)  # fmt: skip
        self.maneuvers += schedule.maneuvers
        wall0 = time.monotonic()
        last_maneuver: Maneuver | None = None
        total = len(self.maneuvers)
        for frame in self.source.session_frames(schedule):
            if self.speed > 0:
                delay = (frame.t_s - schedule.start_s) / self.speed - (time.monotonic() - wall0)
                if delay > 0:
                    self._cancel.wait(delay)
            if self._cancel.is_set():
                raise SessionCancelled("calibration cancelled")
            pos, _ = schedule.target(frame.t_s)
            shown = HandFrame(frame.t_s, frame.right, frame.left, tuple(float(v) for v in pos[0]))  # type: ignore[arg-type]
            self.frames.append(shown)
            self.writer.add(shown)
            man = schedule.maneuver_at(frame.t_s)
            if self.on_progress is not None and man is not last_maneuver:
                idx = self.maneuvers.index(man) if man is not None else -1
                tracked = tuple(h for h in ("right", "left") if frame.hand(h) is not None)
                self.on_progress(Progress(idx, total, man, frame.t_s, schedule.duration_s - frame.t_s, tracked))
                last_maneuver = man
        self.end_s = schedule.duration_s
        self.writer.flush()

    def recording(self) -> Recording:
        track = HandTrack.from_frames(self.frames)
        target = np.array([f.target if f.target is not None else (np.nan,) * 4 for f in self.frames], dtype=float)
        return Recording(track, target.reshape(-1, 4), list(self.maneuvers), self.source.name, self.meta)

    def finish(self) -> Recording:
        """Write the whole recording under its final name; remove the partial stream."""
        rec = self.recording()
        partial = self.abort()
        if partial is not None:
            write_recording(self.path, rec, force=self.force)
            partial.unlink(missing_ok=True)
        return rec

    def abort(self) -> Path | None:
        """Stop; the partial stream stays on disk for recovery (calling it again changes nothing)."""
        if self.writer is not None and self._partial is None:
            self._partial = self.writer.abort()
        return self._partial
