"""One calibration, start to finish, without a user interface: record the schedule, fit, repeat
the maneuvers of untrusted DoFs on request, save or cancel.

``gs calibrate --headless`` drives it from text prompts, the calibration screen from keys; both
read :meth:`CalibrationRun.state` while the session records on its own thread.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from groundstation.calibration.model import DofModel
from groundstation.calibration.profile import FilterSettings, Profile, save_profile
from groundstation.calibration.schedule import Schedule
from groundstation.calibration.session import Progress, Session, SessionCancelled, SessionSource
from groundstation.hands.recording import Maneuver, Recording

DOFS = ("x", "y", "z", "s")


@dataclass(frozen=True)
class RunState:
    """What a screen shows of a calibration at one instant."""

    phase: str  # recording | fitting | results | saved | cancelled | failed
    t_s: float  # session clock of the newest frame
    index: int  # current maneuver, 0-based within the schedule being shown (-1 in lead-in and rests)
    total: int  # maneuvers in the schedule being shown
    done: int  # of those, how many have ended
    maneuver: Maneuver | None
    maneuver_left_s: float  # until the current maneuver ends (0 outside one)
    progress: float  # 0..1 through the schedule being shown
    target: np.ndarray  # (4,) the swarm reference shown now: x, y, z, spread
    tracked: tuple[str, ...]  # hands in the newest frame
    rate_hz: float  # frames per second over the last second
    frames: int
    models: dict[str, DofModel] | None
    message: str = ""


class CalibrationRun:
    """A session, its fits and the profile it saves. ``record`` blocks: run it on a thread."""

    def __init__(self, name: str, source: SessionSource, schedule: Schedule, recording_path: Path,
                 profile_path: Path, method: str = "default", speed: float = 1.0, force: bool = False,
                 profiles_root: Path | None = None,
                 on_progress: Callable[[Progress], None] | None = None) -> None:  # fmt: skip
        self.name = name
        self.schedule = schedule
        self.shown = schedule  # the schedule being shown now (the first, or a repeat)
        self.recording_path = recording_path
        self.profile_path = profile_path
        self.method = method
        self.force = force
        self.profiles_root = profiles_root
        meta: dict[str, object] = {"subject": name, "tool": "gs calibrate"}
        self.session = Session(source, recording_path, meta, force=force, speed=speed, on_progress=self._progress)
        self.models: dict[str, DofModel] | None = None
        self.recording: Recording | None = None
        self.saved: Path | None = None
        self.phase = "recording"
        self.message = ""
        self.on_progress = on_progress
        self._lock = threading.Lock()

    # ------------------------------------------------------------------ steps

    def record(self, schedule: Schedule | None = None) -> dict[str, DofModel]:
        """Show ``schedule`` (default: the whole session's), record, then fit all frames so far."""
        from groundstation.calibration.fit import fit

        self.shown = schedule or self.schedule
        self.phase = "recording"
        try:
            self.session.run(self.shown)
        except SessionCancelled:
            self.phase = "cancelled"
            self.session.abort()
            raise
        except BaseException as e:
            self.phase = "failed"
            self.message = str(e)
            self.session.abort()
            raise
        self.phase = "fitting"
        try:
            models = fit(self.session.recording(), self.method)
        except ValueError as e:
            self.phase = "failed"
            self.message = str(e)
            self.session.abort()
            raise
        self.models = models
        self.phase = "results"
        return models

    def untrusted(self) -> list[str]:
        return [d for d, m in (self.models or {}).items() if not m.trusted]

    def repeat_schedule(self, dofs: list[str]) -> Schedule:
        """The maneuvers of ``dofs``, in the session's order, continuing the session clock."""
        again = self.schedule.repeat(dofs, self.session.end_s)
        if again is None:
            raise ValueError(f"no maneuver moves {', '.join(dofs) or 'nothing'}")
        return again

    def repeat(self, dofs: list[str]) -> dict[str, DofModel]:
        return self.record(self.repeat_schedule(dofs))

    def cancel(self) -> None:
        """Stop recording (the recording thread stops at its next frame) and keep nothing but the
        partial recording, for recovery."""
        self.session.cancel()
        if self.phase != "recording":
            self.phase = "cancelled"
            self.session.abort()

    def profile(self) -> Profile:
        if self.models is None:
            raise RuntimeError("nothing fitted yet")
        rec = self.current_recording()
        return build_profile(self.name, self.models, self.method, rec, self.recording_path, self.profiles_root)

    def save(self) -> Path:
        """Write the recording under its final name, then the profile (both atomically)."""
        if self.models is None:
            raise RuntimeError("nothing fitted yet")
        with self._lock:
            if self.saved is not None:
                return self.saved
            self.recording = self.session.finish()
            self.saved = save_profile(self.profile(), self.profile_path, force=self.force)
            self.phase = "saved"
            return self.saved

    # ------------------------------------------------------------------ what a screen shows

    def _progress(self, pr: Progress) -> None:
        if self.on_progress is not None:
            self.on_progress(pr)

    def state(self) -> RunState:
        frames = self.session.frames
        n = len(frames)
        shown = self.shown
        t = frames[-1].t_s if n else shown.start_s
        newest = frames[-1] if n else None
        tracked = tuple(h for h in ("right", "left") if newest is not None and newest.hand(h) is not None)
        k = n - 1
        while k > 0 and frames[k].t_s > t - 1.0:
            k -= 1
        rate = (n - 1 - k) / max(t - frames[k].t_s, 1e-6) if n > 1 else 0.0
        recording = self.phase == "recording"
        man = shown.maneuver_at(t) if recording else None
        index = shown.maneuvers.index(man) if man is not None else -1
        done = sum(1 for m in shown.maneuvers if m.end_s <= t) if recording else len(shown.maneuvers)
        span = max(shown.duration_s - shown.start_s, 1e-9)
        progress = min(1.0, max(0.0, (t - shown.start_s) / span)) if recording else 1.0
        pos, _ = shown.target(t)
        return RunState(self.phase, t, index, len(shown.maneuvers), done, man,
                        max(0.0, man.end_s - t) if man is not None else 0.0, progress, pos[0], tracked, rate, n,
                        self.models, self.message)  # fmt: skip

    def current_recording(self) -> Recording:
        """Every frame so far (the saved recording once saved)."""
        return self.recording or self.session.recording()


def build_profile(name: str, models: dict[str, DofModel], method: str, rec: Recording, recording_path: Path,
                  profiles_root: Path | None) -> Profile:  # fmt: skip
    """The profile of a fit; its recording is referred to relative to the profiles folder's parent
    when it lies under it (so a project folder can be moved as a whole)."""
    ref = str(recording_path)
    if profiles_root is not None:
        with contextlib.suppress(ValueError):
            ref = str(Path(recording_path).resolve().relative_to(profiles_root.resolve().parent))
    meta = {"source": rec.source, "frames": len(rec), "rate_hz": round(rec.rate_hz, 2)}
    return Profile(name, models, method, recording=ref, filter=FilterSettings.for_method(method), meta=meta)
