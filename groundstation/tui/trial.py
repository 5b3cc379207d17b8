"""One study trial in the flight screen: take off, fly the course, land, report.

:class:`TrialSession` is a flight session that scores the course on every control tick
(``groundstation.flight.scoring``) and ends the flight by itself once every vehicle is past the
last gate, when the study's time is up, or when the operator ends it; then it lands the fleet,
disarms it and writes the flight report of ``gs fly --headless``. Its input is recorded while
it flies: hand frames (``hands/recording``) or the DoF commands (``flight/dof_recording``).
:func:`prepare_trial` builds one on the bundled SITL, as ``gs fly --sitl N`` does.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from groundstation.flight.scoring import CourseScore, flight_report, sitl_collisions
from groundstation.swarm.leader import DofCommand, LeaderCommander, LeaderConfig
from groundstation.tui.session import FlightSession

if TYPE_CHECKING:
    from groundstation.flight.dof_recording import DofRecordingWriter
    from groundstation.hands.recording import RecordingWriter
    from groundstation.tui.flyscreen import Prepared, ScreenOptions

log = logging.getLogger(__name__)

LANDED_WAIT_S = 60.0  # for every vehicle to touch down after the land command
DISARMED_WAIT_S = 10.0


@dataclass(frozen=True)
class TrialStatus:
    """What the study app needs to know of a trial's flight, ~5 times a second."""

    phase: str  # starting | flying | landing | landed | failed
    t_s: float  # since the control loop first started (0 before)
    gates_passed: int
    gates: int
    report: dict[str, Any] | None = None
    error: str | None = None


class TrialSession(FlightSession):
    """A flight session that is one trial (see the module's docstring). ``auto``: the scripted
    course pilot flies (a key takes over, as in any session); ``record``: the input recording."""

    def __init__(self, *args: Any, timeout_s: float, pilot: dict[str, Any], auto: bool = False,
                 record: Path | None = None, **kwargs: Any) -> None:  # fmt: skip
        self.course_pilot: Any = None
        super().__init__(*args, **kwargs)
        if auto and self.course is not None:
            from groundstation.flight.pilots import CoursePilot

            self.course_pilot = CoursePilot(self.course)
            self.source = "auto"
            self.loop.commander = LeaderCommander(LeaderConfig(), self.loop.commander.target)
        self.timeout_s = timeout_s
        self.pilot = pilot
        self.score = CourseScore(self.course, self.sysids)
        self.phase = "starting"
        self.t_fly: float | None = None
        self.flight_s = 0.0
        self.report: dict[str, Any] | None = None
        self.error: str | None = None
        self.ending = False
        self._t_started = time.monotonic()
        self._landing: asyncio.Task[None] | None = None
        self.hand_writer: RecordingWriter | None = None
        self.dof_writer: DofRecordingWriter | None = None
        if record is not None:
            self._record_to(record)

    # ------------------------------------------------------------------ input and its recording

    def _record_to(self, path: Path) -> None:
        meta = {"flight": "gs study run (flight screen)", "pilot": self.pilot}
        if self.hands is not None and self.hand_source is not None:
            from groundstation.hands.frame import HandFrame
            from groundstation.hands.recording import RecordingWriter

            writer = RecordingWriter(path, self.hand_source.name, [], meta)
            self.hand_writer = writer

            def record(sample: object) -> None:
                if isinstance(sample, HandFrame) and self.hand_writer is not None:
                    self.hand_writer.add(sample)

            self.hand_source.listeners.append(record)
        else:
            from groundstation.flight.dof_recording import DofRecordingWriter

            self.dof_writer = DofRecordingWriter(path, self.source, meta)

    def _config(self) -> LeaderConfig:
        if self.course_pilot is not None and self.source == "auto":
            return LeaderConfig()
        return super()._config()

    def command(self, now: float) -> DofCommand | None:
        if self.source == "auto" and self.course_pilot is not None and not self.held:
            cmd = self.course_pilot.command(self.loop.commander.target, self.loop.commander.spread, now)
            self._last = cmd
        else:
            cmd = super().command(now)
        if self.dof_writer is not None and self.phase == "flying":
            self.dof_writer.add(now, cmd)
        return cmd

    # ------------------------------------------------------------------ the trial's course

    def elapsed_s(self) -> float:
        return 0.0 if self.t_fly is None else self.fleet.now() - self.t_fly

    def _watch(self) -> Any:
        pos, vel, _ = self.fleet.kinematics(self.sysids)
        landed = [self.fleet.vehicles[s].state.landed_state for s in self.sysids]
        gate = self.score.watch(self.fleet.now(), pos, vel, landed)
        if gate is not None and self.course is not None:
            self.alert(f"gate {gate + 1}/{len(self.course.gates)} at {self.score.gate_times_s[-1]:.1f} s")
        return pos

    def _start_loop(self) -> None:
        if self.t_fly is None:
            self.t_fly = self.fleet.now()
            self.score.t0_s = self.t_fly
            self.phase = "flying"
        self._stop = False
        self._task = asyncio.create_task(self.loop.run(self._until, 1e9))

    def _until(self) -> bool:
        """Once per control tick: score, and end the flight when the trial is over."""
        if self._stop:
            return True
        pos = self._watch()
        if self.phase != "flying":
            return False
        if self.ending or self.score.cleared(pos) or self.elapsed_s() > self.timeout_s:
            self._land()
            return True
        return False

    def end(self) -> None:
        """The operator ends the trial: land now and report (the course as far as it was flown)."""
        self.ending = True
        if self.phase == "starting":
            self.t_fly = self.score.t0_s = self.fleet.now()
            self.phase = "flying"
        if self.phase == "flying" and not self.flying:
            self._land()

    def _land(self) -> None:
        if self.phase != "flying":
            return
        self.phase = "landing"
        self.flight_s = self.elapsed_s()
        why = ("course completed" if self.score.completed else
               "ended by the operator" if self.ending else f"time is up ({self.timeout_s:.0f} s)")  # fmt: skip
        self.alert(f"trial over: {why}; landing")
        self._landing = asyncio.get_running_loop().create_task(self._land_and_report())

    async def _land_and_report(self) -> None:
        from groundstation.flight.fly import _each_again

        fleet, ids = self.fleet, self.sysids
        try:
            await self._stop_loop()
            for s in ids:
                fleet.stream(s, False)
            landed = await _each_again(fleet, fleet.land, ids)

            def down() -> bool:
                self._watch()  # contacts while they descend count too
                return all(not fleet.snapshot(s).armed or fleet.snapshot(s).landed_state == "on_ground" for s in ids)

            with contextlib.suppress(TimeoutError):
                await fleet.wait_until(down, LANDED_WAIT_S, "landed")
            await _each_again(fleet, fleet.disarm, [s for s in ids if fleet.snapshot(s).armed
                                                    and fleet.snapshot(s).landed_state == "on_ground"])  # fmt: skip
            with contextlib.suppress(TimeoutError):
                await fleet.wait_until(lambda: not any(fleet.snapshot(s).armed for s in ids
                                                       if fleet.snapshot(s).landed_state == "on_ground"),
                                       DISARMED_WAIT_S, "disarmed")  # fmt: skip
            self.report = flight_report(self.score, fleet, self.loop, time.monotonic() - self._t_started,
                                        self.flight_s, {s: o.ok for s, o in landed.items()}, self.pilot)  # fmt: skip
            self.phase = "landed"
            self.alert("landed: the trial's report is written when the screen closes the flight")
        except Exception as e:  # the trial stays unfinished; the app says why
            log.exception("trial landing failed")
            self.error = f"landing failed: {e}"
            self.phase = "failed"

    def status(self) -> TrialStatus:
        gates = len(self.course.gates) if self.course is not None else 0
        return TrialStatus(self.phase, self.elapsed_s(), len(self.score.gate_times_s), gates, self.report, self.error)

    def view(self) -> Any:
        if self.phase == "flying" and not self.flying:
            # Landed by the operator (l, b) or not yet airborne again: the clock still runs.
            pos = self._watch()
            if self.elapsed_s() > self.timeout_s or self.score.cleared(pos):
                self._land()
        return super().view()

    async def stop(self) -> None:
        await super().stop()
        if self._landing is not None and not self._landing.done():
            self._landing.cancel()
            await asyncio.gather(self._landing, return_exceptions=True)
        if self.hand_writer is not None:
            self.hand_writer.close()
            self.hand_writer = None
        if self.dof_writer is not None:
            self.dof_writer.close()
            self.dof_writer = None


@dataclass
class TrialFlight:
    """A trial's flight as the study app drives it: ``prepared.setup`` gives the screen its
    session; :meth:`status` and :meth:`end` reach the trial on the session's thread;
    :meth:`close` stops it all and hands back the report (None unless it landed)."""

    prepared: Prepared
    recording: Path | None

    def _trial(self) -> TrialSession | None:
        s = self.prepared.sessions.get("session")
        return s if isinstance(s, TrialSession) else None

    def status(self) -> TrialStatus:
        trial = self._trial()
        if trial is None:
            return TrialStatus("starting", 0.0, 0, 0)
        st: TrialStatus = self.prepared.thread.run_sync(trial.status)
        return st

    def end(self) -> None:
        trial = self._trial()
        if trial is not None:
            self.prepared.thread.run_sync(trial.end)

    async def close(self, session: Any) -> dict[str, Any] | None:
        """Stop the session (``session``: the screen's, if it got one), the fleet and the SITL;
        the landed trial's report gets the simulator's own collision count, as headless."""
        if session is not None:
            await session.stop()
        elif self.prepared.thread.loop.is_running():  # the session never came up: its fleet may have
            with contextlib.suppress(Exception):
                await self.prepared.thread.call(self.prepared.fleet.close())
        await self.prepared.teardown()
        self.prepared.cleanup()
        trial = self._trial()
        report = trial.report if trial is not None and trial.phase == "landed" else None
        launch = self.prepared.launch
        if report is not None and launch is not None and launch.summary_path.exists():
            with contextlib.suppress(OSError, ValueError, KeyError):
                report = {**report, "sitl_collisions": sitl_collisions(json.loads(launch.summary_path.read_text()))}
        return report


def prepare_trial(opts: ScreenOptions, timeout_s: float, pilot: dict[str, Any], auto: bool,
                  record: Path | None) -> TrialFlight:  # fmt: skip
    """The SITL and the trial's session, made when the screen calls ``setup``."""
    from groundstation.tui.flyscreen import prepare

    def make(*args: Any, **kwargs: Any) -> TrialSession:
        return TrialSession(*args, timeout_s=timeout_s, pilot=pilot, auto=auto, record=record, **kwargs)

    return TrialFlight(prepare(opts, make), record)
