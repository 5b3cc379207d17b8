"""Trial bookkeeping: finished means a whole report; resume; never overwrite; answers."""

from __future__ import annotations

import argparse
import json
import re
import stat
from pathlib import Path
from typing import Any

import pytest

import groundstation.flight.fly as fly_module
import groundstation.flight.operator_flight as operator_flight_module
from groundstation.study.order import trial_order
from groundstation.study.run import fly_args, run_participant
from groundstation.study.spec import StudyError, load_study
from groundstation.study.store import StudyFolder, TrialFinishedError, write_json_exclusive

from .fixtures import STUDY_YAML, flight_report, write_study


class FakeFlight:
    """Stands in for ``groundstation.flight.fly.fly``: writes a tlog where the fleet would and
    returns a report; can be told to be interrupted at its n-th flight."""

    def __init__(self, interrupt_at: int | None = None) -> None:
        self.calls: list[argparse.Namespace] = []
        self.interrupt_at = interrupt_at

    async def __call__(self, args: argparse.Namespace) -> dict[str, Any]:
        self.calls.append(args)
        (args.sessions_dir / "20260101-120000-session.tlog").write_bytes(b"\x00" * 64)
        if self.interrupt_at is not None and len(self.calls) == self.interrupt_at:
            raise KeyboardInterrupt
        k = len(self.calls)
        return flight_report([4.0 + k, 12.0 + k, 20.0 + k, 30.0 + k], collisions=k % 3)


def _study(tmp: Path):  # type: ignore[no-untyped-def]
    return load_study(write_study(tmp))


def test_a_half_written_trial_is_not_finished(tmp_path: Path):
    s = _study(tmp_path)
    folder = StudyFolder(s.output)
    order = folder.fix_order(s, "P01")
    t = order[0]
    folder.begin_trial("P01", t, {"condition": t.condition})
    d = folder.trial_dir("P01", t)
    (d / ".report.json.x1y2").write_text('{"format": "gs-flight-report", "version": 1}')  # a temp file left over
    assert not folder.is_finished("P01", t)
    (d / "report.json").write_text('{"format": "gs-flight-report", "vers')  # cut off
    assert not folder.is_finished("P01", t)
    (d / "report.json").write_text('{"format": "gs-flight-report", "version": 2}')  # not the v1 we read
    assert not folder.is_finished("P01", t)
    assert folder.next_unfinished("P01", order) == t
    (d / "report.json").write_text(json.dumps(flight_report([1.0, 2.0, 3.0, 4.0])))
    assert folder.is_finished("P01", t) and folder.next_unfinished("P01", order) == order[1]


def test_a_finished_trial_is_never_overwritten(tmp_path: Path):
    s = _study(tmp_path)
    folder = StudyFolder(s.output)
    t = folder.fix_order(s, "P01")[0]
    folder.begin_trial("P01", t, {})
    path = folder.finish_trial("P01", t, flight_report([1.0, 2.0, 3.0, 4.0]), {"tlog": None})
    before = path.read_bytes()
    assert stat.S_IMODE(path.stat().st_mode) == 0o644  # readable by the analysis tools, like the CSV
    with pytest.raises(TrialFinishedError, match="not overwritten"):
        folder.finish_trial("P01", t, flight_report([9.0, 9.5, 9.7, 9.9]), {})
    with pytest.raises(TrialFinishedError, match="is finished"):
        folder.begin_trial("P01", t, {})
    assert path.read_bytes() == before
    assert sorted(p.name for p in path.parent.iterdir()) == ["report.json", "trial.json"]  # no temp files
    with pytest.raises(StudyError, match="no gs-flight-report v1"):
        folder.finish_trial("P01", folder.order("P01")[1], {"format": "something"}, {})


def test_exclusive_write_refuses_an_existing_file(tmp_path: Path):
    p = tmp_path / "r.json"
    write_json_exclusive(p, {"a": 1})
    with pytest.raises(FileExistsError):
        write_json_exclusive(p, {"a": 2})
    assert json.loads(p.read_text()) == {"a": 1} and [x.name for x in tmp_path.iterdir()] == ["r.json"]


def test_interrupted_run_resumes_at_that_trial_and_keeps_earlier_ones(tmp_path: Path):
    s = _study(tmp_path)
    folder = StudyFolder(s.output)
    first = FakeFlight(interrupt_at=3)
    with pytest.raises(KeyboardInterrupt):
        run_participant(s, "P02", first)
    order = trial_order(s, "P02")
    assert [folder.is_finished("P02", t) for t in order] == [True, True, False, False]
    kept = {t.name: folder.report_path("P02", t).read_bytes() for t in order[:2]}
    mtimes = {t.name: folder.report_path("P02", t).stat().st_mtime_ns for t in order[:2]}
    second = FakeFlight()
    out = run_participant(s, "P02", second)
    assert [c.sessions_dir.name for c in second.calls] == [order[2].name, order[3].name]  # resumed at trial 3
    assert out.flown == order[2:] and out.remaining == []
    for t in order[:2]:
        assert folder.report_path("P02", t).read_bytes() == kept[t.name]
        assert folder.report_path("P02", t).stat().st_mtime_ns == mtimes[t.name]
    # the interrupted attempt's files are kept aside, not lost
    aborted = folder.trial_dir("P02", order[2]).with_name(f"{order[2].name}.aborted-1")
    assert sorted(p.name for p in aborted.iterdir()) == ["20260101-120000-session.tlog", "trial.json"]
    meta = folder.trial_meta("P02", order[2])
    assert meta["tlog"] == f"participants/P02/trials/{order[2].name}/20260101-120000-session.tlog"
    # P02 is a person: the auto pilot stands in for their hands, the remote model flies the gamepad
    expected = {"hand": "auto", "gamepad": "remote"}[s.condition(order[2].condition).input]
    assert meta["input_recording"] is None and meta["flown_by"] == expected
    assert meta["input"] == s.condition(order[2].condition).input and meta["finished"] is not None
    # nothing left to fly
    third = FakeFlight()
    assert run_participant(s, "P02", third).flown == [] and third.calls == []


def test_max_trials_and_the_flight_arguments(tmp_path: Path):
    s = _study(tmp_path)
    fake = FakeFlight()
    out = run_participant(s, "P01", fake, max_trials=1)
    assert len(out.flown) == 1 and len(out.remaining) == 3
    a = fake.calls[0]
    pilot = {"H": "auto", "R": "remote"}[out.flown[0].condition]  # P01 is a person: auto stands in for hands
    assert (a.sitl, a.pilot, a.course, a.autopilot, a.headless, a.no_tlog) == (4, pilot, "gates4", "px4", True, False)
    assert a.sessions_dir == StudyFolder(s.output).trial_dir("P01", out.flown[0])
    assert (s.output / "study.yaml").read_text() == STUDY_YAML  # the folder keeps its study file


def test_flight_arguments_cover_everything_fly_reads(tmp_path: Path):
    # fly() is called with a Namespace built here, not parsed by gs fly; every attribute fly()
    # reads must be present (this fails when gs fly grows an option the study does not set).
    src = Path(fly_module.__file__).read_text()
    body = src[src.index("async def fly(") : src.index("\ndef _pct")]
    used = set(re.findall(r"\bargs\.([a-z_]+)", body))
    assert used >= {"sitl", "course", "sessions_dir"}
    # and what the hands and remote pilots read from the same arguments
    person = Path(operator_flight_module.__file__).read_text()
    used_person = set(re.findall(r"\bargs\.([a-z_]+)|(?:_get|getattr)\(args, \"([a-z_]+)\"", person))
    used_person = {a or b for a, b in used_person}
    assert used_person >= {"pilot", "profile", "lag", "noise", "seed", "input"}
    assert used | used_person <= set(vars(fly_args(_study(tmp_path), tmp_path)))


def test_changed_order_is_refused(tmp_path: Path):
    s = _study(tmp_path)
    run_participant(s, "P01", FakeFlight(), max_trials=1)
    changed = load_study(write_study(tmp_path, STUDY_YAML.replace("runs_per_condition: 2", "runs_per_condition: 3")))
    with pytest.raises(StudyError, match="trial order of P01 differs"):
        run_participant(changed, "P01", FakeFlight())


def test_answers_are_validated_and_kept(tmp_path: Path):
    s = _study(tmp_path)
    folder = StudyFolder(s.output)
    good = {"Q1": "hand", "Q2": "remote", "Q3": "no preference", "Q4": "perfectly", "Q5": "fun, but my arm got tired"}
    with pytest.raises(StudyError, match="questionnaire Q1: expected one of remote, hand, no preference"):
        folder.save_answers(s, "P01", {**good, "Q1": "joystick"})
    with pytest.raises(StudyError, match="questionnaire Q4: no answer given"):
        folder.save_answers(s, "P01", {k: v for k, v in good.items() if k != "Q4"})
    with pytest.raises(StudyError, match="no question 'Q9'"):
        folder.save_answers(s, "P01", {**good, "Q9": "x"})
    with pytest.raises(StudyError, match="no participant 'P07'"):
        folder.save_answers(s, "P07", good)
    path = folder.save_answers(s, "P01", good)
    assert folder.answers("P01") == good
    with pytest.raises(StudyError, match="has answered already"):
        folder.save_answers(s, "P01", {**good, "Q1": "remote"})
    assert json.loads(path.read_text())["answers"]["Q1"] == "hand"
    folder.save_answers(s, "P01", {**good, "Q1": "remote"}, force=True)
    assert folder.answers("P01") == {**good, "Q1": "remote"}
