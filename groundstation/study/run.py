"""``gs study run STUDY.yaml --participant P --headless``: fly a participant's unfinished trials
in their order, each through the headless flight of ``gs fly`` (``groundstation.flight.fly``),
each into its own trial folder.

What stands in for what: ``gs fly`` has one pilot so far, the scripted course pilot (``--pilot
auto``), so every condition is flown by it for now; the hand, gamepad and keyboard inputs are
not wired into the headless flight yet. Each trial's ``trial.json`` records the condition's
input and ``flown_by: auto``, and the report names the stand-in. The hand condition's profile
is looked up and recorded (missing is a warning, not an error, while the auto pilot flies).

A failed or interrupted flight leaves its trial unfinished; the run stops there, since the
order matters, and the next run starts again at that trial.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import os
from collections.abc import Callable, Coroutine
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from groundstation.study.order import Trial
from groundstation.study.spec import Condition, Study, course_argument
from groundstation.study.store import StudyFolder

log = logging.getLogger(__name__)

FlyFunction = Callable[[argparse.Namespace], Coroutine[Any, Any, dict[str, Any]]]

STAND_IN = {
    "hand": "the auto pilot stands in for the hand interface (hand flight is not wired into gs fly yet)",
    "gamepad": "the auto pilot stands in for the gamepad (the remote controller)",
    "keyboard": "the auto pilot stands in for the keyboard",
    "auto": "",
}


def fly_args(study: Study, trial_dir: Path) -> argparse.Namespace:
    """The arguments ``gs fly --headless --sitl N --pilot auto`` would parse, for one trial."""
    return argparse.Namespace(
        headless=True, sitl=study.drones, connect=None, drones=0, autopilot=study.autopilot,
        sitl_speed=study.sitl_speed, course=course_argument(study), pilot="auto", duration=None,
        timeout=study.timeout_s, report=None, force=False, no_tlog=False, sessions_dir=trial_dir,
    )  # fmt: skip


def _profile(study: Study, pid: str) -> str | None:
    from groundstation.calibration.profile import ProfileError, find_profile, profiles_dir

    try:
        return str(find_profile(study.participant(pid).profile, profiles_dir(None)))
    except ProfileError:
        return None


def trial_meta(study: Study, pid: str, trial: Trial, cond: Condition, profile: str | None) -> dict[str, Any]:
    meta: dict[str, Any] = {
        "study": study.name, "participant": pid, "slot": trial.slot, "condition": cond.id, "run": trial.run,
        "input": cond.input, "flown_by": "auto", "stand_in": STAND_IN[cond.input] or None,
        "course": study.course, "drones": study.drones, "autopilot": study.autopilot,
    }  # fmt: skip
    if cond.input == "hand":
        meta["profile"] = study.participant(pid).profile
        meta["profile_path"] = profile
    return meta


@dataclass(frozen=True)
class RunOutcome:
    flown: list[Trial]
    remaining: list[Trial]


def run_participant(study: Study, pid: str, fly_fn: FlyFunction | None = None, max_trials: int | None = None,
                    progress: Callable[[str], None] = log.info) -> RunOutcome:  # fmt: skip
    """Fly ``pid``'s unfinished trials in order (at most ``max_trials``); finished ones are skipped."""
    if fly_fn is None:
        from groundstation.flight.fly import fly

        fly_fn = fly
    from groundstation.course.course import load_course

    folder = StudyFolder(study.output)
    study.participant(pid)
    load_course(course_argument(study))  # a bad course is refused before any trial starts
    folder.record_study_file(study)
    order = folder.fix_order(study, pid)
    todo = [t for t in order if not folder.is_finished(pid, t)]
    if len(todo) < len(order):
        progress(f"{pid}: {len(order) - len(todo)} of {len(order)} trials finished already")
    profile = _profile(study, pid) if any(c.input == "hand" for c in study.conditions) else None
    if any(c.input == "hand" for c in study.conditions) and profile is None:
        name = study.participant(pid).profile
        progress(f"{pid}: warning: no hand profile {name!r} (gs calibrate --name {name}); "
                 "the auto pilot flies the hand condition meanwhile")  # fmt: skip
    flown: list[Trial] = []
    for trial in todo:
        if max_trials is not None and len(flown) >= max_trials:
            break
        cond = study.condition(trial.condition)
        d = folder.begin_trial(pid, trial, trial_meta(study, pid, trial, cond, profile))
        progress(f"{pid}: trial {trial.slot}/{len(order)} {trial.name}: {cond.label}"
                 + (f"; {STAND_IN[cond.input]}" if STAND_IN[cond.input] else ""))  # fmt: skip
        report = asyncio.run(fly_fn(fly_args(study, d)))
        tlogs = sorted(d.glob("*.tlog"))
        recording = d / "input.jsonl.gz"
        folder.finish_trial(pid, trial, report, {
            "tlog": os.path.relpath(tlogs[-1], folder.root) if tlogs else None,
            "input_recording": os.path.relpath(recording, folder.root) if recording.exists() else None,
        })  # fmt: skip
        course = report.get("course") or {}
        progress(f"{pid}: trial {trial.name} finished: course {course.get('time_s')} s, "
                 f"collisions {(report.get('collisions') or {}).get('total')}")  # fmt: skip
        flown.append(trial)
    remaining = [t for t in order if not folder.is_finished(pid, t)]
    return RunOutcome(flown, remaining)
