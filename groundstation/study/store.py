"""The study folder: one folder per participant, one per trial, and the rule that makes a trial
finished.

```
STUDY_DIR/
  study.yaml                     the study file as last run (the report reads labels and questions here)
  participants/P01/
    order.json                   the participant's trial order, frozen at their first trial
    answers.json                 the questionnaire answers (gs-study-answers v1)
    trials/03-H-2/               third trial, second H run
      trial.json                 bookkeeping (gs-study-trial v1): condition, input, stand-in, paths, times
      report.json                the flight report (gs-flight-report v1, as gs fly writes it)
      *.tlog                     the session tlog (the trial folder is the fleet's sessions dir)
      input.jsonl.gz             the input recording, when the pilot produces one (hand frames)
      input-dof.jsonl.gz         or, for a keyboard or course-pilot trial of the study app, its DoF commands
    trials/03-H-2.aborted-1/     the files of an attempt that stopped before its report
```

A trial is finished exactly when its ``report.json`` exists and reads as a ``gs-flight-report``
version 1. The report is written last, to a temporary file that is then hard-linked into place,
which both makes it appear whole or not at all and fails if a report is already there: a
finished trial is never overwritten. Starting a trial whose folder holds an earlier attempt's
files moves them aside to ``NAME.aborted-K`` first, so nothing recorded is lost.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from groundstation.study.files import write_atomic, write_json
from groundstation.study.order import Trial, trial_order
from groundstation.study.spec import Study, StudyError

REPORT_FORMAT = ("gs-flight-report", 1)
TRIAL_FORMAT = {"format": "gs-study-trial", "version": 1}
ORDER_FORMAT = {"format": "gs-study-order", "version": 1}
ANSWERS_FORMAT = {"format": "gs-study-answers", "version": 1}


class TrialFinishedError(StudyError):
    """Refused: the trial already has its report."""


def utc_now() -> str:
    return datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def write_json_exclusive(path: Path, data: dict[str, Any]) -> None:
    """Write whole-or-nothing and never over an existing file (temporary file, fsync, hard link)."""
    write_json(path, data, exclusive=True)


def read_report(path: Path) -> dict[str, Any] | None:
    """The flight report at ``path``, or None when it is absent, partial or not a v1 report."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or (data.get("format"), data.get("version")) != REPORT_FORMAT:
        return None
    return data


@dataclass(frozen=True)
class StudyFolder:
    root: Path

    def participant_dir(self, pid: str) -> Path:
        return self.root / "participants" / pid

    def trial_dir(self, pid: str, trial: Trial) -> Path:
        return self.participant_dir(pid) / "trials" / trial.name

    def report_path(self, pid: str, trial: Trial) -> Path:
        return self.trial_dir(pid, trial) / "report.json"

    def answered(self) -> list[str]:
        """Participants with stored answers (whether or not they have flown)."""
        base = self.root / "participants"
        return sorted(p.name for p in base.iterdir() if (p / "answers.json").is_file()) if base.is_dir() else []

    def answers_path(self, pid: str) -> Path:
        return self.participant_dir(pid) / "answers.json"

    def participants(self) -> list[str]:
        base = self.root / "participants"
        return sorted(p.name for p in base.iterdir() if (p / "order.json").is_file()) if base.is_dir() else []

    def record_study_file(self, study: Study) -> None:
        """Keep the study file beside its data (atomically), so the folder reads on its own."""
        write_atomic(self.root / "study.yaml", study.path.read_bytes())

    def load_study(self) -> Study:
        from groundstation.study.spec import load_study

        path = self.root / "study.yaml"
        if not path.is_file():
            raise StudyError(f"{self.root}: not a study folder (no study.yaml; 'gs study run' makes one)")
        return load_study(path)

    # ------------------------------------------------------------------ order and progress

    def order(self, pid: str) -> list[Trial]:
        path = self.participant_dir(pid) / "order.json"
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            return [Trial(int(t["slot"]), str(t["condition"]), int(t["run"])) for t in data["trials"]]
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise StudyError(f"{path}: cannot read the trial order ({e})") from None

    def fix_order(self, study: Study, pid: str) -> list[Trial]:
        """The participant's order: written at their first trial, then checked against the study
        file on every later start (a changed study file must not reshuffle a running study)."""
        planned = trial_order(study, pid)
        path = self.participant_dir(pid) / "order.json"
        if not path.exists():
            write_json(path, {**ORDER_FORMAT, "participant": pid, "rule": study.order.rule,
                                     "seed": study.order.seed, "created": utc_now(),
                                     "trials": [{"slot": t.slot, "condition": t.condition, "run": t.run}
                                                for t in planned]})  # fmt: skip
            return planned
        fixed = self.order(pid)
        if fixed != planned:
            raise StudyError(f"{study.path}: the trial order of {pid} differs from {path}, written at their "
                             "first trial (participants, conditions, runs or order changed); restore the study "
                             "file or use a new output folder")  # fmt: skip
        return fixed

    def is_finished(self, pid: str, trial: Trial) -> bool:
        return read_report(self.report_path(pid, trial)) is not None

    def next_unfinished(self, pid: str, order: list[Trial]) -> Trial | None:
        return next((t for t in order if not self.is_finished(pid, t)), None)

    # ------------------------------------------------------------------ one trial

    def begin_trial(self, pid: str, trial: Trial, meta: dict[str, Any]) -> Path:
        """Make the trial's folder ready (earlier attempt moved aside) and write ``trial.json``."""
        if self.is_finished(pid, trial):
            raise TrialFinishedError(f"{self.report_path(pid, trial)}: trial {trial.name} of {pid} is finished")
        d = self.trial_dir(pid, trial)
        if d.exists() and any(d.iterdir()):
            k = 1
            while d.with_name(f"{d.name}.aborted-{k}").exists():
                k += 1
            shutil.move(str(d), str(d.with_name(f"{d.name}.aborted-{k}")))
        d.mkdir(parents=True, exist_ok=True)
        write_json(d / "trial.json", {**TRIAL_FORMAT, **meta, "started": utc_now(), "finished": None})
        return d

    def finish_trial(self, pid: str, trial: Trial, report: dict[str, Any], extra: dict[str, Any]) -> Path:
        """Record the trial's paths in ``trial.json``, then write its report (the finished mark)."""
        if (report.get("format"), report.get("version")) != REPORT_FORMAT:
            raise StudyError(f"trial {trial.name} of {pid}: the flight gave no gs-flight-report v1")
        d = self.trial_dir(pid, trial)
        meta = json.loads((d / "trial.json").read_text(encoding="utf-8"))
        write_json(d / "trial.json", {**meta, **extra, "finished": utc_now()})
        path = self.report_path(pid, trial)
        try:
            write_json_exclusive(path, report)
        except FileExistsError:
            raise TrialFinishedError(f"{path}: trial {trial.name} of {pid} is finished; not overwritten") from None
        return path

    def trial_meta(self, pid: str, trial: Trial) -> dict[str, Any]:
        try:
            data = json.loads((self.trial_dir(pid, trial) / "trial.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return {}
        return data if isinstance(data, dict) else {}

    # ------------------------------------------------------------------ questionnaire

    def save_answers(self, study: Study, pid: str, answers: dict[str, str], force: bool = False) -> Path:
        """Validate against the study's questions and write atomically; refuse to replace answers
        already given unless ``force``."""
        study.participant(pid)
        by_id = {q.id: q for q in study.questionnaire}
        for qid, value in answers.items():
            q = by_id.get(qid)
            if q is None:
                raise StudyError(f"{study.path}: questionnaire: no question {qid!r} (the study asks "
                                 f"{', '.join(by_id) or 'nothing'})")  # fmt: skip
            if q.choices is not None and value not in q.choices:
                raise StudyError(f"{study.path}: questionnaire {qid}: expected one of {', '.join(q.choices)}, "
                                 f"got {value!r}")  # fmt: skip
        missing = [q for q in by_id if q not in answers]
        if missing:
            raise StudyError(f"{study.path}: questionnaire {missing[0]}: no answer given")
        path = self.answers_path(pid)
        if path.exists() and not force:
            raise StudyError(f"{path}: {pid} has answered already (use --force to replace)")
        write_json(path, {**ANSWERS_FORMAT, "participant": pid, "answered": utc_now(),
                                 "answers": {q: answers[q] for q in by_id}})  # fmt: skip
        return path

    def answers(self, pid: str) -> dict[str, str] | None:
        path = self.answers_path(pid)
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        if not isinstance(data, dict) or data.get("format") != ANSWERS_FORMAT["format"]:
            return None
        ans = data.get("answers")
        return {str(k): str(v) for k, v in ans.items()} if isinstance(ans, dict) else None
