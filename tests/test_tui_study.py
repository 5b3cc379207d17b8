"""The study app (``gs study run`` without ``--headless``) driven headless with the pilot: the
pause screen's order and ticks, a trial's folder once it lands, an abandoned trial, the end key,
the calibration of a missing profile and the questionnaire. The flights here are stand-ins that
leave what a flight leaves in the trial folder (a tlog, an input recording) and land when the
test says; tests/integration/test_tui_study_trial.py flies the real SITL."""

from __future__ import annotations

import gzip
import json
import time
from pathlib import Path
from typing import Any

import pytest
from textual.widgets import Input, Select

from groundstation.study.order import Trial
from groundstation.study.report import write_report
from groundstation.study.spec import load_study
from groundstation.study.store import StudyFolder
from groundstation.tui.app import Confirm
from groundstation.tui.calibrate import CalibrationScreen
from groundstation.tui.questionnaire import QuestionnaireScreen
from groundstation.tui.study_pause import PauseScreen
from groundstation.tui.study_screen import FlightRequest, StudyApp
from groundstation.tui.trial import TrialStatus
from tests.study.fixtures import flight_report
from tests.test_tui_app import StandIn

from .helpers import answer as _answer

STUDY = """\
format: gs-study
version: 1
name: tui
participants:
  - {id: S1, synthetic: common, profile: example}
  - {id: S2, synthetic: common, profile: s2}
conditions:
  - {id: H, input: hand, label: hand interface}
  - {id: R, input: keyboard, label: keyboard}
runs_per_condition: 2
order: {rule: alternating, seed: 1}
course: gates4
drones: 1
"""


class FakeFlight:
    """A flight without a simulator: ``land()`` makes it land with ``report``."""

    def __init__(self, req: FlightRequest, report: dict[str, Any]) -> None:
        self.req = req
        self.report = report
        self.phase = "flying"
        self.ended = False
        self.closed = False
        self.session = StandIn()

    async def setup(self) -> StandIn:
        (self.req.trial_dir / "20260101-120000-session.tlog").write_bytes(b"\xfd" * 300)
        with gzip.open(self.req.recording, "wt") as fh:
            fh.write(json.dumps({"format": "stand-in", "trial": self.req.plan.trial.name}) + "\n")
        return self.session

    def clock(self) -> float:
        return self.session.now

    def land(self) -> None:
        self.phase = "landed"

    def status(self) -> TrialStatus:
        return TrialStatus(self.phase, 12.0, 1, 4, self.report if self.phase == "landed" else None)

    def end(self) -> None:
        self.ended = True
        self.land()

    async def close(self, session: Any) -> dict[str, Any] | None:
        self.closed = True
        if session is not None:
            await session.stop()
        return self.report if self.phase == "landed" else None

    def cleanup(self) -> None:
        pass


class Flights:
    """The app's ``fly``: every flight it was asked for, the newest last."""

    def __init__(self, report: dict[str, Any] | None = None) -> None:
        self.made: list[FakeFlight] = []
        self.report = report or flight_report([10.0, 20.0, 31.5, 44.25], collisions=2)

    def __call__(self, req: FlightRequest) -> FakeFlight:
        self.made.append(FakeFlight(req, self.report))
        return self.made[-1]


def _study(tmp: Path):
    (tmp / "study.yaml").write_text(STUDY)
    return load_study(tmp / "study.yaml")


def _prefill(study, pid: str, n: int) -> list[Trial]:
    """``pid``'s first ``n`` trials finished, as a headless run leaves them."""
    folder = StudyFolder(study.output)
    folder.record_study_file(study)
    order = folder.fix_order(study, pid)
    for t in order[:n]:
        folder.begin_trial(pid, t, {"flown_by": "hands", "condition": t.condition})
        folder.finish_trial(pid, t, flight_report([9.0, 18.0, 27.0, 36.5], 1), {"tlog": None})
    return order


async def _until(pilot, cond, timeout: float = 20.0) -> None:
    t0 = time.monotonic()
    while not cond():
        assert time.monotonic() - t0 < timeout, "timed out"
        await pilot.pause(0.05)


def _pause(app: StudyApp) -> str:
    assert isinstance(app.screen, PauseScreen), type(app.screen)
    return app.screen.text.plain


async def test_pause_screen_lists_the_order_and_ticks_the_finished_trials(tmp_path):
    study = _study(tmp_path)
    order = _prefill(study, "S1", 2)
    app = StudyApp(study, "S1", tmp_path / "profiles", fly=Flights())
    async with app.run_test(size=(100, 30)) as pilot:
        await pilot.pause(0.1)
        text = _pause(app)
        lines = {t.name: next(ln for ln in text.splitlines() if f" {t.slot:2d}  {t.condition}{t.run} " in ln)
                 for t in order}  # fmt: skip
        assert [ln.lstrip()[0] for ln in lines.values()] == ["✓", "✓", "▶", str(order[3].slot)]
        assert "course 36.5 s, 1 collision" in lines[order[0].name]
        assert "trial order (2 of 4 finished)" in text
        nxt = order[2]
        label = study.condition(nxt.condition).label
        assert f"next: trial 3 of 4, {nxt.condition} run {nxt.run}: {label}" in text
        assert "enter: start the trial" in text


async def test_a_trial_flies_and_its_folder_is_finished_with_tlog_and_recording(tmp_path):
    study = _study(tmp_path)
    flights = Flights()
    app = StudyApp(study, "S1", tmp_path / "profiles", fly=flights)
    folder = StudyFolder(study.output)
    async with app.run_test(size=(100, 30)) as pilot:
        await pilot.pause(0.1)
        first = app.order[0]
        await pilot.press("enter")
        await _until(pilot, lambda: app.session is not None)
        assert not isinstance(app.screen, PauseScreen)  # the flight screen
        req = flights.made[0].req
        assert req.plan.trial == first and req.trial_dir == folder.trial_dir("S1", first)
        meta = json.loads((req.trial_dir / "trial.json").read_text())
        assert meta["finished"] is None and meta["flown_by"] == req.plan.flown_by
        assert not folder.is_finished("S1", first)
        await pilot.press("w")  # flying keys reach the trial's session
        assert "key:w" in flights.made[0].session.calls
        flights.made[0].land()
        await _until(pilot, lambda: isinstance(app.screen, PauseScreen))
        assert flights.made[0].closed and folder.is_finished("S1", first)
        assert f"trial {first.name} finished: course 44.2 s, 2 collision(s)" in _pause(app)
        assert f" ✓ {first.slot:2d}  {first.condition}{first.run}  hand interface" in _pause(app)
    meta = folder.trial_meta("S1", first)
    assert meta["tlog"] == f"participants/S1/trials/{first.name}/20260101-120000-session.tlog"
    assert meta["input_recording"] == f"participants/S1/trials/{first.name}/{req.plan.recording}"
    assert meta["finished"] is not None
    assert json.loads(folder.report_path("S1", first).read_text()) == flights.report


async def test_abandoning_a_trial_leaves_it_unfinished_and_the_earlier_ones_intact(tmp_path):
    study = _study(tmp_path)
    order = _prefill(study, "S1", 1)
    folder = StudyFolder(study.output)
    kept = folder.report_path("S1", order[0]).read_bytes()
    flights = Flights()
    app = StudyApp(study, "S1", tmp_path / "profiles", fly=flights)
    async with app.run_test(size=(100, 30)) as pilot:
        await pilot.pause(0.1)
        await pilot.press("enter")
        await _until(pilot, lambda: app.session is not None)
        await pilot.press("ctrl+q")
        await pilot.pause(0.1)
        assert isinstance(app.screen, Confirm)
        await _answer(app, "y")  # the flight screen goes: no waiting on its widgets
        await _until(pilot, lambda: isinstance(app.screen, PauseScreen))
        assert flights.made[0].closed and app.flight is None
        assert f"trial {order[1].name} abandoned by the operator: it is unfinished" in _pause(app)
        assert "▶" in next(ln for ln in _pause(app).splitlines() if f"{order[1].condition}{order[1].run} " in ln)
        # It runs again: the abandoned attempt's files move aside, nothing is lost.
        await pilot.press("enter")
        await _until(pilot, lambda: len(flights.made) == 2 and app.session is not None)
        assert flights.made[1].req.plan.trial == order[1]
        aside = folder.trial_dir("S1", order[1]).with_name(f"{order[1].name}.aborted-1")
        assert (aside / "trial.json").exists() and list(aside.glob("*.tlog"))
        await pilot.press("ctrl+q")
        await pilot.pause(0.1)
        await _answer(app, "y")  # the flight screen goes: no waiting on its widgets
        await _until(pilot, lambda: isinstance(app.screen, PauseScreen))
        await pilot.press("q")
    assert not app.is_running
    assert not folder.is_finished("S1", order[1])
    assert folder.report_path("S1", order[0]).read_bytes() == kept


async def test_the_end_key_asks_then_the_trial_lands_and_counts(tmp_path):
    study = _study(tmp_path)
    report = flight_report([10.0, None, None, None], collisions=0, gates=4)
    flights = Flights(report)
    app = StudyApp(study, "S1", tmp_path / "profiles", fly=flights)
    async with app.run_test(size=(100, 30)) as pilot:
        await pilot.pause(0.1)
        await pilot.press("enter")
        await _until(pilot, lambda: app.session is not None)
        await pilot.press("e")
        await pilot.pause(0.1)
        assert isinstance(app.screen, Confirm) and not flights.made[0].ended
        await _answer(app, "y")  # the flight screen goes: no waiting on its widgets
        await _until(pilot, lambda: isinstance(app.screen, PauseScreen))
        assert flights.made[0].ended
        assert "course not completed, 0 collision(s)" in _pause(app)
    assert StudyFolder(study.output).is_finished("S1", app.order[0])


async def test_a_missing_profile_is_calibrated_first_then_the_trial_flies_with_it(tmp_path):
    (tmp_path / "study.yaml").write_text(STUDY.replace("profile: example", "profile: s1cal"))
    study = load_study(tmp_path / "study.yaml")
    pdir = tmp_path / "profiles"
    flights = Flights()
    app = StudyApp(study, "S1", pdir, fly=flights)
    async with app.run_test(size=(100, 30)) as pilot:
        await pilot.pause(0.1)
        assert study.condition(app.order[0].condition).input == "hand", app.order
        await pilot.press("enter")
        await pilot.pause(0.2)
        assert isinstance(app.screen, CalibrationScreen) and not flights.made
        await _until(pilot, lambda: app.screen.run_.state().phase == "results", 60)
        await pilot.pause(0.3)
        await pilot.press("s")
        await _until(pilot, lambda: app.session is not None)
        assert (pdir / "s1cal.yaml").exists()
        assert flights.made[0].req.mapper is not None and flights.made[0].req.mapper.profile.name == "s1cal"
    meta = StudyFolder(study.output).trial_meta("S1", app.order[0])
    saved = str(pdir / "s1cal.yaml")
    assert meta["calibration"]["profile"] == saved and meta["profile_path"] == saved
    assert set(meta["calibration"]["modes"]) == {"x", "y", "z", "s"}


async def test_questionnaire_after_the_last_trial_stores_answers_the_report_counts(tmp_path):
    study = _study(tmp_path)
    _prefill(study, "S1", 3)
    flights = Flights()
    app = StudyApp(study, "S1", tmp_path / "profiles", fly=flights)
    folder = StudyFolder(study.output)
    async with app.run_test(size=(100, 40)) as pilot:
        await pilot.pause(0.1)
        await pilot.press("a")  # not yet: one trial is left
        await pilot.pause(0.1)
        assert "the questionnaire comes after the last trial" in _pause(app)
        await pilot.press("enter")
        await _until(pilot, lambda: app.session is not None)
        flights.made[0].land()
        await _until(pilot, lambda: isinstance(app.screen, QuestionnaireScreen))
        screen = app.screen
        await pilot.press("ctrl+s")  # nothing answered: nothing stored
        await pilot.pause(0.1)
        assert "no answer to Q1, Q2, Q3, Q4, Q5 yet" in str(screen.query_one("#q-error").content)
        # Q1 through the keys: the selection opens, moves to its second choice, takes it.
        screen.query_one("#answer-Q1", Select).focus()
        await pilot.press("enter")
        await pilot.pause(0.1)
        await pilot.press("down", "down", "enter")
        await pilot.pause(0.1)
        assert screen.query_one("#answer-Q1", Select).value == "hand"
        screen.query_one("#answer-Q2", Select).value = "remote"
        screen.query_one("#answer-Q3", Select).value = "hand"
        screen.query_one("#answer-Q4", Select).value = "adequately"
        screen.query_one("#answer-Q5", Input).focus()
        await pilot.press(*"lag at gate 2")
        await pilot.press("ctrl+s")
        await _until(pilot, lambda: isinstance(app.screen, PauseScreen))
        assert "answers stored in" in _pause(app) and "questionnaire is answered" in _pause(app)
        # Answering again asks before replacing what is stored.
        await pilot.press("a")
        await pilot.pause(0.2)
        assert isinstance(app.screen, QuestionnaireScreen)
        assert app.screen.query_one("#answer-Q5", Input).value == "lag at gate 2"
        app.screen.query_one("#answer-Q5", Input).value = "fine after all"
        await pilot.press("ctrl+s")
        await pilot.pause(0.1)
        assert isinstance(app.screen, Confirm)
        await pilot.press("n")
        await pilot.pause(0.1)
        assert folder.answers("S1") is not None and folder.answers("S1")["Q5"] == "lag at gate 2"
        await pilot.press("ctrl+s")
        await pilot.pause(0.1)
        await _answer(app, "y")  # the flight screen goes: no waiting on its widgets
        await _until(pilot, lambda: isinstance(app.screen, PauseScreen))
    assert folder.answers("S1") == {"Q1": "hand", "Q2": "remote", "Q3": "hand", "Q4": "adequately",
                                    "Q5": "fine after all"}  # fmt: skip
    written = write_report(study.output, plots=False)
    q = json.loads(written.summary.read_text())["questionnaire"]
    assert q["Q1"]["hand"] == 1 and q["Q4"]["adequately"] == 1, q


@pytest.mark.parametrize("pid", ["S1"])
def test_the_app_refuses_a_person_without_a_tracker(tmp_path, pid):
    text = STUDY.replace("  - {id: S2, synthetic: common, profile: s2}\n", "  - {id: P3}\n")
    (tmp_path / "study.yaml").write_text(text)
    study = load_study(tmp_path / "study.yaml")
    with pytest.raises(ValueError, match="P3's hand trials need a hand tracker"):
        StudyApp(study, "P3", tmp_path / "profiles")
    assert StudyApp(study, pid, tmp_path / "profiles").hands == "synthetic:common"
