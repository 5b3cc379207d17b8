"""What flies each condition of a study in the flight screen (``gs study run`` without
``--headless``), and the ``trial.json`` that says so.

``flown_by`` in the flight screen:

- ``hand``: a person's hands through their profile, from a hand tracker (``--input leap``,
  ``camera`` or ``replay:FILE``); their frames are the trial's ``input.jsonl.gz``.
- ``hands``: a synthetic participant's hands (``synthetic: PRESET``) through their profile, the
  synthetic operator of ``gs demo`` flying the course; recorded the same way.
- ``keyboard``: the keyboard's flying keys, for the ``keyboard`` and the ``gamepad`` conditions
  (the flight screen reads no gamepad); the DoF commands are the trial's ``input-dof.jsonl.gz``.
- ``auto``: the scripted course pilot.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from groundstation.study.order import Trial
from groundstation.study.spec import Condition, Study, StudyError

FLOWN_BY = {
    "hand": "the participant's hands through their profile",
    "hands": "a synthetic operator's hands through the participant's profile",
    "keyboard": "the flight screen's keyboard",
    "auto": "the scripted course pilot",
}
HAND_RECORDING = "input.jsonl.gz"
DOF_RECORDING = "input-dof.jsonl.gz"
TRACKERS = ("leap", "camera", "replay")


@dataclass(frozen=True)
class ScreenTrial:
    """One trial as the flight screen flies it."""

    trial: Trial
    condition: Condition
    flown_by: str  # a key of FLOWN_BY
    input: str  # the flight screen's input: keyboard, synthetic:PRESET, leap, camera, replay:FILE
    profile: str | None  # the hand profile's name, for hand conditions

    @property
    def recording(self) -> str:
        """The input recording's file name in the trial folder."""
        return HAND_RECORDING if self.flown_by in ("hand", "hands") else DOF_RECORDING


def hand_input(study: Study, pid: str, given: str | None) -> str | None:
    """The flight screen's hand input for ``pid``'s hand trials: a synthetic participant's own
    operator, otherwise the tracker given (``--input``); None when the study has no hand condition."""
    if not any(c.input == "hand" for c in study.conditions):
        return None
    participant = study.participant(pid)
    if participant.synthetic is not None:
        return f"synthetic:{participant.synthetic}"
    if given is None or given.partition(":")[0] not in TRACKERS:
        got = "" if given is None else f", got {given!r}"
        raise StudyError(f"argument --input: {pid}'s hand trials need a hand tracker "
                         f"(--input leap, camera or replay:FILE{got})")  # fmt: skip
    return given


def screen_trial(study: Study, pid: str, trial: Trial, hands: str | None) -> ScreenTrial:
    """How ``trial`` flies in the flight screen; ``hands`` from :func:`hand_input`."""
    cond = study.condition(trial.condition)
    participant = study.participant(pid)
    if cond.input == "hand":
        if hands is None:
            raise StudyError(f"trial {trial.name} of {pid}: a hand condition needs a hand input")
        flown_by = "hands" if hands.startswith("synthetic") else "hand"
        return ScreenTrial(trial, cond, flown_by, hands, participant.profile)
    if cond.input == "auto":
        return ScreenTrial(trial, cond, "auto", "keyboard", None)
    return ScreenTrial(trial, cond, "keyboard", "keyboard", None)


def screen_meta(study: Study, pid: str, plan: ScreenTrial, profile_path: Path | None) -> dict[str, Any]:
    """``trial.json`` of a flight-screen trial: the keys of a headless trial's (``study.run.trial_meta``)."""
    cond = plan.condition
    stand_in = plan.flown_by not in ("hand", "hands", cond.input)
    meta: dict[str, Any] = {
        "study": study.name, "participant": pid, "slot": plan.trial.slot, "condition": cond.id,
        "run": plan.trial.run, "input": cond.input, "flown_by": plan.flown_by, "flown_by_text": FLOWN_BY[plan.flown_by],
        "stand_in": f"{FLOWN_BY[plan.flown_by]} stands in for the {cond.input} condition" if stand_in else None,
        "course": study.course, "drones": study.drones, "autopilot": study.autopilot,
        "screen": {"input": plan.input},
    }  # fmt: skip
    if cond.input == "hand":
        meta["profile"] = plan.profile
        meta["profile_path"] = None if profile_path is None else str(profile_path)
    return meta
