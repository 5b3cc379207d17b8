"""The study app flying real trials on the bundled SITL (one drone, one gate, real time): the
first trial takes off, flies the gate, lands and leaves a finished folder with the files of a
headless trial that ``gs study report`` reads; the second, abandoned in flight, stays
unfinished with the first intact and its simulator stopped."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from groundstation.flight.dof_recording import read_dof_recording
from groundstation.study.report import write_report
from groundstation.study.spec import load_study
from groundstation.study.store import StudyFolder
from groundstation.tui.app import Confirm
from groundstation.tui.study_pause import PauseScreen
from groundstation.tui.study_screen import ScreenFlight, StudyApp

from ..helpers import answer as _answer
from .courses import GATE1

pytestmark = [pytest.mark.integration, pytest.mark.timeout(180)]

COURSE = GATE1

STUDY = """\
format: gs-study
version: 1
name: screen
participants:
  - {id: S1, synthetic: common, profile: example}
conditions:
  - {id: A, input: auto, label: course pilot}
  - {id: K, input: keyboard, label: keyboard}
runs_per_condition: 1
order: {rule: alternating, seed: 1}
course: gate1.yaml
drones: 1
timeout_s: 60
"""

# The top-level keys of gs fly --headless's report on the bundled SITL (groundstation/flight/fly.py).
HEADLESS_KEYS = {"format", "version", "duration_s", "flight_s", "vehicles", "course", "collisions",
                 "min_separation_m", "spread", "loop", "pilot", "latency_ms", "sitl_collisions"}  # fmt: skip


async def _until(pilot, cond, timeout: float) -> None:
    t0 = time.monotonic()
    while not cond():
        assert time.monotonic() - t0 < timeout, "timed out"
        await pilot.pause(0.1)


async def test_a_trial_flies_lands_and_is_recorded_then_an_abandoned_one_stays_unfinished(tmp_path: Path):
    (tmp_path / "gate1.yaml").write_text(COURSE)
    (tmp_path / "study.yaml").write_text(STUDY)
    study = load_study(tmp_path / "study.yaml")
    app = StudyApp(study, "S1", tmp_path / "profiles")
    folder = StudyFolder(study.output)
    try:
        async with app.run_test(size=(100, 32)) as pilot:
            await pilot.pause(0.2)
            first, second = app.order
            assert first.condition == "A"
            t0 = time.monotonic()
            await pilot.press("enter")
            await _until(pilot, lambda: app.trial_status is not None and app.trial_status.phase == "flying", 40)
            await _until(pilot, lambda: isinstance(app.screen, PauseScreen), 90)
            flown_s = time.monotonic() - t0
            assert folder.is_finished("S1", first), app.message
            assert f"trial {first.name} finished: course " in app.screen.text.plain

            await pilot.press("enter")
            await _until(pilot, lambda: app.trial_status is not None and app.trial_status.phase == "flying", 40)
            flight = app.flight
            assert isinstance(flight, ScreenFlight)
            launch = flight.trial.prepared.launch
            assert launch is not None and launch.proc.poll() is None
            await pilot.press("ctrl+q")
            await pilot.pause(0.2)
            assert isinstance(app.screen, Confirm)
            await _answer(app, "y")  # the flight screen goes: no waiting on its widgets
            await _until(pilot, lambda: isinstance(app.screen, PauseScreen), 30)
            assert launch.proc.poll() is not None  # the simulator is gone with the trial
    finally:
        app.cleanup()
    print(f"\n[study app] trial {first.name}: {flown_s:.1f} s from enter to the pause screen")

    report = json.loads(folder.report_path("S1", first).read_text())
    assert set(report) == HEADLESS_KEYS
    course = report["course"]
    assert course["completed"] and course["gates"][0]["passed"] and 2.0 < course["time_s"] < 40.0, course
    assert report["collisions"]["total"] == 0 and report["sitl_collisions"]["total"] == 0
    assert [v["landed"] and not v["armed_at_end"] for v in report["vehicles"]] == [True]
    assert report["pilot"]["kind"] == "auto" and report["loop"]["rate_hz"] > 40
    meta = folder.trial_meta("S1", first)
    assert meta["flown_by"] == "auto" and meta["finished"] is not None
    assert (study.output / meta["tlog"]).stat().st_size > 10_000
    header, samples = read_dof_recording(study.output / meta["input_recording"])
    assert header["source"] == "auto" and len(samples) > 50 * 2.0  # the control loop's commands at 50 Hz

    assert not folder.is_finished("S1", second)
    assert (folder.trial_dir("S1", second) / "trial.json").exists()

    written = write_report(study.output, plots=False)
    rows = written.csv.read_text().splitlines()
    assert len(rows) == 2 and rows[1].split(",")[3] == "A", rows
