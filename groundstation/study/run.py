"""``gs study run STUDY.yaml --participant P --headless``: fly a participant's unfinished trials
in their order, each through the headless flight of ``gs fly`` (``groundstation.flight.fly``),
each into its own trial folder.

What flies each condition headless (``trial.json``'s ``flown_by``):

- ``hand``, a synthetic participant (``synthetic: PRESET``): ``--pilot hands``, the synthetic
  operator of that strategy through the participant's profile. A missing profile is made first
  by a synthetic calibration session (``record_session``, ``fit``, ``save_profile``; the
  recording saved beside it), and ``trial.json`` says so. Each hand trial's frames are its
  ``input.jsonl.gz``.
- ``hand``, a person: nobody can fly their hands headless, so the auto pilot stands in
  (``flown_by: auto``, a warning), as before.
- ``gamepad`` and ``keyboard``: ``--pilot remote``, the remote-controller model.
- ``auto``: the scripted course pilot.

The simulated person's lag and noise on run k of a condition follow the participant's
``skill`` (``lag_s``, ``noise``, ``learning``); the seed differs per trial.

A failed or interrupted flight leaves its trial unfinished; the run stops there, since the
order matters, and the next run starts again at that trial.
"""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import logging
import os
from collections.abc import Callable, Coroutine
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from groundstation.study.order import Trial
from groundstation.study.spec import Condition, Participant, Study, course_argument
from groundstation.study.store import StudyFolder

log = logging.getLogger(__name__)

FlyFunction = Callable[[argparse.Namespace], Coroutine[Any, Any, dict[str, Any]]]

STAND_IN = {
    "hands": "a synthetic operator's hands through the participant's fitted profile",
    "remote": "the remote-controller model (a simulated person on a gamepad)",
    "auto": "the scripted course pilot",
}


def pilot_for(cond: Condition, participant: Participant) -> str:
    """What flies ``cond`` for ``participant`` headless: hands, remote or auto."""
    if cond.input == "hand":
        return "hands" if participant.synthetic is not None else "auto"
    if cond.input in ("gamepad", "keyboard"):
        return "remote"
    return "auto"


def fly_args(study: Study, trial_dir: Path, pilot: str = "auto", **person: Any) -> argparse.Namespace:
    """The arguments ``gs fly --headless --sitl N --pilot PILOT ...`` would parse, for one trial."""
    return argparse.Namespace(
        headless=True, sitl=study.drones, connect=None, network=None, drones=0, autopilot=study.autopilot,
        sitl_speed=study.sitl_speed, course=course_argument(study), pilot=pilot, duration=None,
        timeout=study.timeout_s, report=None, force=False, no_tlog=False, sessions_dir=trial_dir,
        profile=person.get("profile"), profiles_dir=person.get("profiles_dir"), input=person.get("input"),
        lag=person.get("lag"), noise=person.get("noise"), seed=person.get("seed", 1),
        record_input=person.get("record_input"),
    )  # fmt: skip


def _profile(study: Study, pid: str, pdir: Path) -> str | None:
    from groundstation.calibration.profile import ProfileError, find_profile

    try:
        return str(find_profile(study.participant(pid).profile, pdir))
    except ProfileError:
        return None


def calibrate_synthetic(participant: Participant, pdir: Path, seed: int) -> dict[str, Any]:
    """A synthetic calibration session for ``participant`` (their strategy, their first-run lag
    and noise): the recording beside the profiles folder, then the fitted profile."""
    from datetime import UTC, datetime

    from groundstation.calibration.fit import fit
    from groundstation.calibration.profile import recordings_dir, save_profile
    from groundstation.calibration.run import build_profile
    from groundstation.calibration.schedule import Schedule
    from groundstation.flight.operators import person_subject
    from groundstation.hands.recording import write_recording
    from groundstation.hands.sources.synthetic import preset, record_session

    assert participant.synthetic is not None
    lag, noise = participant.skill.at_run(1)
    subject = person_subject(preset(participant.synthetic), lag, noise)
    rec = record_session(subject, Schedule(), seed)
    rec.meta.update({"participant": participant.id, "made_by": "gs study run"})
    stamp = datetime.now(UTC).strftime("%Y-%m-%dT%H-%M-%S")
    rec_path = write_recording(recordings_dir(pdir) / f"{participant.profile}-{stamp}.jsonl.gz", rec)
    models = fit(rec)
    profile = build_profile(participant.profile, models, "default", rec, rec_path, pdir)
    profile.meta.update({"made_by": "gs study run (synthetic calibration)", "synthetic": participant.synthetic})
    path = save_profile(profile, pdir / f"{participant.profile}.yaml")
    return {"made_by": "gs study run: synthetic calibration (record_session, fit, save_profile)",
            "subject": subject.name, "seed": seed, "profile": str(path), "recording": str(rec_path),
            "modes": {d: m.mode for d, m in models.items()},
            "untrusted": [d for d, m in models.items() if not m.trusted]}  # fmt: skip


def trial_meta(study: Study, pid: str, trial: Trial, cond: Condition, profile: str | None,
               pilot: str = "auto") -> dict[str, Any]:  # fmt: skip
    participant = study.participant(pid)
    stand_in = pilot == "auto" and cond.input != "auto"
    meta: dict[str, Any] = {
        "study": study.name, "participant": pid, "slot": trial.slot, "condition": cond.id, "run": trial.run,
        "input": cond.input, "flown_by": pilot, "flown_by_text": STAND_IN[pilot],
        "stand_in": f"{STAND_IN[pilot]} stands in for the {cond.input} condition" if stand_in else None,
        "course": study.course, "drones": study.drones, "autopilot": study.autopilot,
    }  # fmt: skip
    if cond.input == "hand":
        meta["profile"] = participant.profile
        meta["profile_path"] = profile
    if pilot in ("hands", "remote"):
        lag, noise = participant.skill.at_run(trial.run)
        meta["operator"] = {"synthetic": participant.synthetic if pilot == "hands" else None,
                            "lag_s": round(lag, 4), "noise": round(noise, 4),
                            "skill": dataclasses.asdict(participant.skill)}  # fmt: skip
    return meta


def trial_seed(study: Study, pid: str, trial: Trial) -> int:
    index = next(i for i, p in enumerate(study.participants) if p.id == pid)
    return int(np.random.default_rng([study.order.seed, index, trial.slot]).integers(1, 2**31 - 1))


@dataclass(frozen=True)
class RunOutcome:
    flown: list[Trial]
    remaining: list[Trial]


def run_participant(study: Study, pid: str, fly_fn: FlyFunction | None = None, max_trials: int | None = None,
                    progress: Callable[[str], None] = log.info,
                    profiles: Path | None = None) -> RunOutcome:  # fmt: skip
    """Fly ``pid``'s unfinished trials in order (at most ``max_trials``); finished ones are skipped.
    ``profiles``: the hand profiles folder (default: gs's usual one)."""
    if fly_fn is None:
        from groundstation.flight.fly import fly

        fly_fn = fly
    from groundstation.calibration.profile import profiles_dir
    from groundstation.course.course import load_course

    folder = StudyFolder(study.output)
    participant = study.participant(pid)
    load_course(course_argument(study))  # a bad course is refused before any trial starts
    folder.record_study_file(study)
    order = folder.fix_order(study, pid)
    todo = [t for t in order if not folder.is_finished(pid, t)]
    if len(todo) < len(order):
        progress(f"{pid}: {len(order) - len(todo)} of {len(order)} trials finished already")
    pdir = profiles if profiles is not None else profiles_dir(None)
    hand = any(c.input == "hand" for c in study.conditions)
    profile = _profile(study, pid, pdir) if hand else None
    if hand and profile is None and participant.synthetic is None:
        name = participant.profile
        progress(f"{pid}: warning: no hand profile {name!r} (gs calibrate --name {name}); "
                 "the auto pilot flies the hand condition meanwhile")  # fmt: skip
    elif hand and participant.synthetic is None:
        progress(f"{pid}: a person's hand trials cannot be flown headless; the auto pilot stands in")
    flown: list[Trial] = []
    for trial in todo:
        if max_trials is not None and len(flown) >= max_trials:
            break
        cond = study.condition(trial.condition)
        pilot = pilot_for(cond, participant)
        calibration = None
        if pilot == "hands" and profile is None:
            progress(f"{pid}: no profile {participant.profile!r}: synthetic calibration ({participant.synthetic})")
            calibration = calibrate_synthetic(participant, pdir, trial_seed(study, pid, Trial(0, "calibration", 0)))
            profile = calibration["profile"]
        meta = trial_meta(study, pid, trial, cond, profile, pilot)
        if calibration is not None:
            meta["calibration"] = calibration
        d = folder.begin_trial(pid, trial, meta)
        progress(f"{pid}: trial {trial.slot}/{len(order)} {trial.name}: {cond.label}, flown by {STAND_IN[pilot]}")
        person: dict[str, Any] = {}
        if pilot in ("hands", "remote"):
            lag, noise = participant.skill.at_run(trial.run)
            person = {"lag": lag, "noise": noise, "seed": trial_seed(study, pid, trial)}
        if pilot == "hands":
            person.update(profile=participant.profile, profiles_dir=str(pdir),
                          input=f"synthetic:{participant.synthetic}", record_input=d / "input.jsonl.gz")  # fmt: skip
        report = asyncio.run(fly_fn(fly_args(study, d, pilot, **person)))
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
