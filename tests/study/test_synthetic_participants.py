"""Synthetic participants in ``gs study run``: calibrated first when their profile is missing,
hand trials flown by ``--pilot hands`` through that profile with their input recorded, gamepad
trials by the remote model, lag and noise following the participant's learning curve."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import pytest

from groundstation.calibration.profile import load_profile
from groundstation.hands.recording import read_recording
from groundstation.study.order import trial_order
from groundstation.study.run import pilot_for, run_participant
from groundstation.study.spec import StudyError, load_study
from groundstation.study.store import StudyFolder

from .fixtures import STUDY_YAML, flight_report, write_study

SYNTHETIC = STUDY_YAML.replace(
    "participants: [P01, P02]",
    "participants:\n  - {id: S1, synthetic: rotation-velocity,\n"
    "     skill: {lag_s: 0.5, noise: 2.0, learning: 0.2}}\n  - P02",
)


class FakeFlight:
    """Records the arguments; writes an input recording where a hands flight would."""

    def __init__(self) -> None:
        self.calls: list[argparse.Namespace] = []

    async def __call__(self, args: argparse.Namespace) -> dict[str, Any]:
        self.calls.append(args)
        if args.record_input is not None:
            Path(args.record_input).write_bytes(b"")  # a stand-in file: only its presence is recorded
        return flight_report([5.0, 9.0])


def test_synthetic_participant_is_calibrated_then_flies_hands_and_remote(tmp_path: Path):
    s = load_study(write_study(tmp_path, SYNTHETIC))
    pdir = tmp_path / "profiles"
    fake = FakeFlight()
    run_participant(s, "S1", fake, profiles=pdir)
    order = trial_order(s, "S1")
    folder = StudyFolder(s.output)
    assert len(fake.calls) == 4
    # the profile was fitted from a synthetic calibration, its recording saved beside it
    prof = load_profile(pdir / "S1.yaml")
    assert prof.meta["synthetic"] == "rotation-velocity"
    assert {d: m.mode for d, m in prof.dofs.items()} == {"x": "velocity", "y": "velocity", "z": "position",
                                                           "s": "velocity"}  # fmt: skip
    recs = list((tmp_path / "recordings").glob("S1-*.jsonl.gz"))
    assert len(recs) == 1 and len(read_recording(recs[0]).maneuvers) == 8
    hand_trials = [t for t in order if t.condition == "H"]
    metas = {t.name: folder.trial_meta("S1", t) for t in order}
    first_hand = metas[hand_trials[0].name]
    assert first_hand["calibration"]["recording"] == str(recs[0]) and first_hand["calibration"]["untrusted"] == []
    assert "calibration" not in metas[hand_trials[1].name]  # calibrated once
    for t, args in zip(order, fake.calls, strict=True):
        meta = metas[t.name]
        lag, noise = 0.5 * 0.8 ** (t.run - 1), 2.0 * 0.8 ** (t.run - 1)  # the learning curve
        assert args.lag == pytest.approx(lag) and args.noise == pytest.approx(noise)
        assert meta["operator"]["lag_s"] == pytest.approx(lag, abs=1e-4)
        if t.condition == "H":
            assert (args.pilot, args.profile, args.input) == ("hands", "S1", "synthetic:rotation-velocity")
            assert args.profiles_dir == str(pdir) and args.record_input == folder.trial_dir("S1", t) / "input.jsonl.gz"
            assert meta["flown_by"] == "hands" and meta["profile_path"] == str(pdir / "S1.yaml")
            assert meta["input_recording"] == f"participants/S1/trials/{t.name}/input.jsonl.gz"
        else:
            assert (args.pilot, args.profile, args.record_input) == ("remote", None, None)
            assert meta["flown_by"] == "remote" and meta["input_recording"] is None
    assert len({a.seed for a in fake.calls}) == 4  # every trial its own seed


def test_people_keep_the_auto_stand_in_for_hands(tmp_path: Path):
    s = load_study(write_study(tmp_path, SYNTHETIC))
    fake = FakeFlight()
    run_participant(s, "P02", fake, profiles=tmp_path / "profiles")
    assert sorted(a.pilot for a in fake.calls) == ["auto", "auto", "remote", "remote"]
    assert not (tmp_path / "profiles").exists()  # nobody calibrated a person
    p02, s1 = s.participant("P02"), s.participant("S1")
    assert [pilot_for(c, p) for p in (s1, p02) for c in s.conditions] == ["hands", "remote", "auto", "remote"]
    meta = StudyFolder(s.output).trial_meta("P02", next(t for t in trial_order(s, "P02") if t.condition == "H"))
    assert meta["flown_by"] == "auto" and "stands in for the hand condition" in meta["stand_in"]


@pytest.mark.parametrize(("old", "new", "message"), [
    ("synthetic: rotation-velocity", "synthetic: juggler", "participants[0].synthetic: expected a synthetic strategy"),
    ("lag_s: 0.5", "lag_s: 3", "participants[0].skill.lag_s: expected a number in [0, 2]"),
    ("learning: 0.2", "learning: 1.0", "participants[0].skill.learning: expected a number in [0, 0.95]"),
    ("noise: 2.0", "speed: 2.0", "participants[0].skill.speed: unknown key"),
])  # fmt: skip
def test_bad_synthetic_participants_are_refused(tmp_path: Path, old: str, new: str, message: str):
    with pytest.raises(StudyError, match=message.replace("[", r"\[").replace("]", r"\]")):
        load_study(write_study(tmp_path, SYNTHETIC.replace(old, new)))


def test_report_names_what_flew(tmp_path: Path):
    from groundstation.study.report import write_report

    s = load_study(write_study(tmp_path, SYNTHETIC))
    run_participant(s, "S1", FakeFlight(), profiles=tmp_path / "profiles")
    text = write_report(s.output, plots=False).text
    assert "condition H (hand) was flown by: hands (synthetic operators' hands through their fitted profiles)" in text
    assert "condition R (gamepad) was flown by: remote (the remote-controller model)" in text
    rows = (s.output / "report" / "trials.csv").read_text().splitlines()
    assert sorted(r.split(",")[-2] for r in rows[1:]) == ["hands", "hands", "remote", "remote"]
    assert json.loads((s.output / "report" / "summary.json").read_text())["participants"] == 1
