"""``gs study run STUDY.yaml --participant P`` in the terminal: the study app.

It is the flight screen's app (:class:`~groundstation.tui.app.FlightApp`, whose own screen is
the flight screen) with the study's screens on top: the pause screen
(:mod:`~groundstation.tui.study_pause`) before and between trials, the calibration screen when
a hand condition's profile is missing, and the questionnaire (:mod:`~groundstation.tui.questionnaire`)
after the last trial. A trial pops the pause screen, flies (:mod:`~groundstation.tui.trial`:
take off, course, land) and writes its folder through ``StudyFolder.finish_trial``, with the
files of a headless trial: ``trial.json``, ``report.json``, the session tlog and the input
recording. ``e`` ends a trial early (it is finished, the course as far as flown); ``ctrl+q``
abandons it: it stays unfinished and runs again, and earlier trials are never touched.

The flight is made by ``fly`` (default :func:`screen_flight`: the bundled SITL), so that a
test can hand in a flight of its own.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Protocol

from textual.binding import Binding, BindingType
from textual.widgets import RichLog

from groundstation.study.order import Trial
from groundstation.study.screen_trial import ScreenTrial, hand_input, screen_meta, screen_trial
from groundstation.study.spec import Study, StudyError
from groundstation.study.store import StudyFolder
from groundstation.tui.app import Confirm, FlightApp, Session
from groundstation.tui.questionnaire import QuestionnaireScreen
from groundstation.tui.study_pause import PauseScreen, pause_text
from groundstation.tui.trial import TrialStatus

WATCH_S = 0.2  # how often the app looks at the trial's phase


class Flight(Protocol):
    """One trial's flight as the study app drives it (``groundstation.tui.trial.TrialFlight``)."""

    async def setup(self) -> Session: ...
    def clock(self) -> float: ...
    def status(self) -> TrialStatus: ...
    def end(self) -> None: ...
    async def close(self, session: Session | None) -> dict[str, Any] | None: ...
    def cleanup(self) -> None: ...


@dataclass(frozen=True)
class FlightRequest:
    """What a flight is asked to fly: the trial, its folder, and the flight screen's pieces."""

    study: Study
    pid: str
    plan: ScreenTrial
    trial_dir: Path
    recording: Path
    mapper: Any  # ProfileMapper for hand trials, else None


FlyFunction = Callable[[FlightRequest], Flight]


class ScreenFlight:
    """The bundled SITL flight of a trial (:func:`groundstation.tui.trial.prepare_trial`)."""

    def __init__(self, req: FlightRequest) -> None:
        from groundstation.course.course import load_course
        from groundstation.study.spec import course_argument
        from groundstation.tui.flyscreen import ScreenOptions
        from groundstation.tui.trial import prepare_trial

        study, plan = req.study, req.plan
        opts = ScreenOptions(drones=study.drones, autopilot=study.autopilot, sitl_speed=study.sitl_speed,
                             course=load_course(course_argument(study)), mapper=req.mapper, input=plan.input,
                             auto_takeoff=True, sessions_dir=req.trial_dir,
                             greeting=[f"trial {plan.trial.name}: {plan.condition.label}; taking off",
                                       "e ends the trial; ctrl+q abandons it (it runs again)"])  # fmt: skip
        pilot = {"kind": plan.flown_by, "input": plan.input, "profile": plan.profile}
        self.trial = prepare_trial(opts, study.timeout_s, pilot, plan.flown_by == "auto", req.recording)

    async def setup(self) -> Session:
        return await self.trial.prepared.setup()

    def clock(self) -> float:
        return self.trial.prepared.fleet.now()

    def status(self) -> TrialStatus:
        return self.trial.status()

    def end(self) -> None:
        self.trial.end()

    async def close(self, session: Session | None) -> dict[str, Any] | None:
        return await self.trial.close(session)

    def cleanup(self) -> None:
        self.trial.prepared.cleanup()


def screen_flight(req: FlightRequest) -> Flight:
    return ScreenFlight(req)


class StudyApp(FlightApp):
    TITLE = "gs study"
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("e", "end_trial", "end trial"),
        Binding("ctrl+q", "quit_safely", "abandon trial", priority=True),
    ]
    # Keys of the flight screen: off (and out of the footer) while no trial flies, so that the
    # study's own screens get them (ctrl+q quits there, tab moves between questions).
    FLIGHT_ACTIONS: ClassVar[frozenset[str]] = frozenset(
        {"takeoff", "land", "rtl", "hold", "switch", "select", "calibrate", "kill", "end_trial", "quit_safely"}
    )

    def __init__(self, study: Study, pid: str, profiles: Path, hands: str | None = None,
                 fly: FlyFunction = screen_flight) -> None:  # fmt: skip
        super().__init__(None, lambda: 0.0)
        self.study = study
        self.pid = pid
        self.folder = StudyFolder(study.output)
        self.profiles = profiles
        self.hands = hand_input(study, pid, hands)
        self.fly = fly
        self.order: list[Trial] = []
        self.flight: Flight | None = None
        self.current: ScreenTrial | None = None
        self.trial_status: TrialStatus | None = None
        self.message = ""
        self._closing = False
        self._calibration: dict[str, Any] | None = None

    # ------------------------------------------------------------------ study state

    def next_trial(self) -> ScreenTrial | None:
        t = self.folder.next_unfinished(self.pid, self.order)
        return None if t is None else screen_trial(self.study, self.pid, t, self.hands)

    def profile_path(self) -> Path | None:
        from groundstation.calibration.profile import ProfileError, find_profile

        try:
            return find_profile(self.study.participant(self.pid).profile, self.profiles)
        except ProfileError:
            return None

    def _pause_text(self) -> Any:
        return pause_text(self.study, self.pid, self.folder, self.order, self.next_trial(), self.message,
                          self.folder.answers(self.pid) is not None)  # fmt: skip

    def show_pause(self) -> None:
        """The pause screen on top (made afresh, or refreshed if it is already there)."""
        if isinstance(self.screen, PauseScreen):
            self.screen.show(self._pause_text())
        else:
            self.push_screen(PauseScreen(self._pause_text()))

    async def on_mount(self) -> None:
        self.folder.record_study_file(self.study)
        self.order = self.folder.fix_order(self.study, self.pid)
        self.set_interval(WATCH_S, self._watch_trial)
        self.show_pause()

    # ------------------------------------------------------------------ the pause screen's keys

    def on_pause_screen_start(self, _msg: PauseScreen.Start) -> None:
        plan = self.next_trial()
        if plan is None:
            self.on_pause_screen_answer(PauseScreen.Answer())
            return
        if plan.condition.input == "hand" and self.profile_path() is None:
            self._calibrate(plan)
            return
        self.run_worker(self._fly(plan), exclusive=True, group="trial")

    def on_pause_screen_answer(self, _msg: PauseScreen.Answer) -> None:
        if self.next_trial() is not None:
            self.message = "the questionnaire comes after the last trial"
            self.show_pause()
            return
        self.push_screen(QuestionnaireScreen(self.study, self.pid, self.folder), self._answered)

    def _answered(self, stored: bool | None) -> None:
        self.message = f"answers stored in {self.folder.answers_path(self.pid)}" if stored else "no answers stored"
        self.show_pause()

    # ------------------------------------------------------------------ calibration

    def _calibrate(self, plan: ScreenTrial) -> None:
        """The participant's calibration, on their own hands (or their synthetic operator's)."""
        from datetime import UTC, datetime

        from groundstation.calibration.profile import recordings_dir
        from groundstation.calibration.run import CalibrationRun
        from groundstation.calibration.schedule import Schedule
        from groundstation.tui.calibrate import CalibrationScreen

        participant = self.study.participant(self.pid)
        name = participant.profile
        try:
            source, speed = self._calibration_source()
        except ValueError as e:
            self.message = f"calibration: {e}"
            self.show_pause()
            return
        stamp = datetime.now(UTC).strftime("%Y-%m-%dT%H-%M-%S")
        rec_path = recordings_dir(self.profiles) / f"{name}-{stamp}.jsonl.gz"
        run = CalibrationRun(name, source, Schedule(), rec_path, self.profiles / f"{name}.yaml", speed=speed,
                             profiles_root=self.profiles)  # fmt: skip

        def done(code: int | None) -> None:
            if code != 0 or run.saved is None or run.models is None:
                self.message = f"calibration of {name} cancelled: the hand trials need it first"
                self.show_pause()
                return
            self._calibration = {"made_by": "gs study run: calibration screen", "source": self.hands,
                                 "profile": str(run.saved), "recording": str(rec_path),
                                 "modes": {d: m.mode for d, m in run.models.items()},
                                 "untrusted": [d for d, m in run.models.items() if not m.trusted]}  # fmt: skip
            self.run_worker(self._fly(plan), exclusive=True, group="trial")

        self.push_screen(CalibrationScreen(run, self.hands or ""), done)

    def _calibration_source(self) -> tuple[Any, float]:
        """The session source and speed: a synthetic participant's operator (their first-run lag
        and noise) records as fast as it can; a person's tracker, in real time."""
        participant = self.study.participant(self.pid)
        if participant.synthetic is not None:
            from groundstation.calibration.session import SyntheticSource
            from groundstation.flight.operators import person_subject
            from groundstation.hands.sources.synthetic import preset

            lag, noise = participant.skill.at_run(1)
            return SyntheticSource(person_subject(preset(participant.synthetic), lag, noise), seed=7), 0.0
        from groundstation.calibration.cli import session_source

        return session_source(self.hands or ""), 1.0

    # ------------------------------------------------------------------ one trial

    async def _fly(self, plan: ScreenTrial) -> None:
        mapper = None
        profile = self.profile_path() if plan.condition.input == "hand" else None
        if plan.condition.input == "hand":
            from groundstation.calibration.mapping import ProfileMapper
            from groundstation.calibration.profile import ProfileError, load_profile

            try:
                mapper = ProfileMapper(load_profile(profile)) if profile is not None else None
            except ProfileError as e:
                self.message = str(e)
                self.show_pause()
                return
            if mapper is None:
                self.message = f"no profile for {self.pid}'s hand trials"
                self.show_pause()
                return
        meta = screen_meta(self.study, self.pid, plan, profile)
        if self._calibration is not None:
            meta["calibration"], self._calibration = self._calibration, None
        try:
            d = self.folder.begin_trial(self.pid, plan.trial, meta)
            flight = self.fly(FlightRequest(self.study, self.pid, plan, d, d / plan.recording, mapper))
        except (StudyError, OSError, ValueError) as e:
            self.message = f"trial {plan.trial.name} not started: {e}"
            self.show_pause()
            return
        self.flight, self.current, self.trial_status, self._closing = flight, plan, None, False
        self.clock = flight.clock
        self.message = ""
        if isinstance(self.screen, PauseScreen):
            self.pop_screen()
        self.screen_stack[0].query_one("#alerts", RichLog).clear()
        try:
            self.session = await flight.setup()
            await self.session.start()
        except (RuntimeError, TimeoutError, OSError) as e:
            await self._close_trial(f"could not start ({e})")

    def _watch_trial(self) -> None:
        if self.flight is None or self.session is None or self._closing:
            return
        try:
            st = self.flight.status()
        except TimeoutError:
            return
        self.trial_status = st
        if st.phase == "landed":
            self._closing = True
            self.run_worker(self._close_trial(None), group="trial")
        elif st.phase == "failed":
            self._closing = True
            self.run_worker(self._close_trial(st.error or "failed"), group="trial")

    async def _close_trial(self, abandoned: str | None) -> None:
        """Stop the flight; a landed one (``abandoned`` None) becomes the trial's finished folder."""
        flight, plan, session = self.flight, self.current, self.session
        if flight is None or plan is None:
            return
        self._closing = True
        report = await flight.close(session)
        self.session, self.flight, self.current = None, None, None
        self.clock = lambda: 0.0
        if abandoned is None and report is not None:
            self.message = self._finish(plan, report)
        else:
            self.message = (f"trial {plan.trial.name} {abandoned or 'stopped before its report'}: it is unfinished "
                            "and runs again next")  # fmt: skip
        self._closing = False
        if self.next_trial() is None and self.folder.answers(self.pid) is None:
            self.show_pause()
            self.push_screen(QuestionnaireScreen(self.study, self.pid, self.folder), self._answered)
        else:
            self.show_pause()

    def _finish(self, plan: ScreenTrial, report: dict[str, Any]) -> str:
        d = self.folder.trial_dir(self.pid, plan.trial)
        tlogs = sorted(d.glob("*.tlog"))
        recording = d / plan.recording
        try:
            self.folder.finish_trial(self.pid, plan.trial, report, {
                "tlog": os.path.relpath(tlogs[-1], self.folder.root) if tlogs else None,
                "input_recording": os.path.relpath(recording, self.folder.root) if recording.exists() else None,
            })  # fmt: skip
        except (StudyError, OSError) as e:
            return f"trial {plan.trial.name}: not recorded: {e}"
        course = report.get("course") or {}
        hits = (report.get("collisions") or {}).get("total")
        flown = f"course {course['time_s']:.1f} s" if course.get("time_s") is not None else "course not completed"
        return f"trial {plan.trial.name} finished: {flown}, {hits} collision(s)"

    # ------------------------------------------------------------------ keys in flight

    def action_end_trial(self) -> None:
        if self.flight is None or self._closing:
            return
        flight = self.flight

        def answered(yes: bool | None) -> None:
            if yes and self.flight is flight:
                flight.end()

        self.push_screen(Confirm("End this trial now? The swarm lands; the course counts as far as flown."),
                         answered)  # fmt: skip

    def action_calibrate(self) -> None:
        if self.session is not None:
            self.session.alert("calibration: between trials only (the pause screen calibrates a missing profile)")

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        if action in self.FLIGHT_ACTIONS:
            return self.flight is not None
        return True

    async def action_quit_safely(self) -> None:
        if self.flight is None or self._closing:
            return

        async def answered(yes: bool | None) -> None:
            if yes and self.flight is not None and not self._closing:
                await self._close_trial("abandoned by the operator")

        self.push_screen(Confirm("Abandon this trial? It stays unfinished and runs again next time."), answered)

    def cleanup(self) -> None:
        """After the app has ended: nothing of a trial's flight (its SITL) outlives it."""
        if self.flight is not None:
            self.flight.cleanup()
            self.flight = None


def run_study(study: Study, pid: str, profiles: Path, hands: str | None) -> StudyApp:
    """Run the study app in the terminal until the operator quits; the app, for its last message."""
    app = StudyApp(study, pid, profiles, hands)
    try:
        app.run()
    finally:
        app.cleanup()
    return app
