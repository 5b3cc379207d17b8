"""``gs study report``: the tables on a tiny hand-computed study, the CSV's columns, the plots."""

from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path

import pytest

from groundstation.study.cli import main as study_main
from groundstation.study.order import trial_order
from groundstation.study.report import csv_columns, load_results, segments, summarise, write_report
from groundstation.study.spec import load_study
from groundstation.study.store import StudyFolder

from .fixtures import STUDY_YAML, TINY, flight_report, write_study

ANSWERS = {
    "P01": {"Q1": "hand", "Q2": "remote", "Q3": "no preference", "Q4": "perfectly", "Q5": "fun"},
    "P02": {"Q1": "hand", "Q2": "hand", "Q3": "hand", "Q4": "somehow", "Q5": ""},
}


@pytest.fixture
def tiny(tmp_path: Path) -> Path:
    """The fixture study flown: every trial finished with TINY's numbers, answers given, plus
    one trial of a third participant left half-written (it must not count)."""
    study = load_study(write_study(tmp_path, STUDY_YAML.replace("[P01, P02]", "[P01, P02, P03]")))
    folder = StudyFolder(study.output)
    folder.record_study_file(study)
    for pid, trials in TINY.items():
        for t in folder.fix_order(study, pid):
            gates, coll = trials[(t.condition, t.run)]
            folder.begin_trial(pid, t, {"flown_by": "auto", "input": study.condition(t.condition).input})
            folder.finish_trial(pid, t, flight_report(list(gates), coll), {})
        folder.save_answers(study, pid, ANSWERS[pid])
    t = folder.fix_order(study, "P03")[0]
    d = folder.begin_trial("P03", t, {"flown_by": "auto"})
    (d / "report.json").write_text('{"format": "gs-flight-report", "version": 1, "course": {"comp')
    return study.output


def test_segments_from_crossing_times():
    gates = flight_report([10.0, 30.0, None], gates=3)["course"]["gates"]
    assert segments(gates) == (10.0, 20.0, None)
    assert segments([{"passed": False, "time_s": None}, {"passed": True, "time_s": 9.0}]) == (None, None)


def test_tables_match_the_hand_computed_values(tiny: Path):
    folder = StudyFolder(tiny)
    study = folder.load_study()
    results = load_results(folder)
    assert len(results) == 8 and {r.participant for r in results} == {"P01", "P02"}  # P03's half trial left out
    s = summarise(results, study, {p: a for p in ("P01", "P02") if (a := folder.answers(p))})
    r2 = math.sqrt(2)
    expect_time = {("H", 1): (35.0, 5 * r2), ("H", 2): (27.0, 3 * r2), ("R", 1): (22.0, 2 * r2),
                   ("R", 2): (19.5, 1.5 * r2)}  # fmt: skip
    for key, (mean, sd) in expect_time.items():
        assert s.cells[key].time.mean == pytest.approx(mean) and s.cells[key].time.sd == pytest.approx(sd), key
    h1 = s.cells[("H", 1)]
    assert [m.mean for m in h1.segments] == pytest.approx([12.0, 23.0])  # (10, 14) and (20, 26)
    assert [m.sd for m in h1.segments] == pytest.approx([2 * r2, 3 * r2])
    assert (h1.collisions.mean, h1.collisions_total, h1.trials, h1.completed) == (4.0, 8, 2, 2)
    assert [s.cells[k].collisions_total for k in (("H", 2), ("R", 1), ("R", 2))] == [3, 3, 1]
    # Kruskal-Wallis by hand: run 1 times H {30, 40} vs R {20, 24}: H = 2.4, p = erfc(sqrt(1.2))
    assert s.tests[1].time == pytest.approx(math.erfc(math.sqrt(1.2)))
    assert s.tests[1].collisions == pytest.approx(math.erfc(math.sqrt(1.2)))  # {3, 5} vs {1, 2}
    assert s.tests[2].collisions == pytest.approx(math.erfc(math.sqrt(0.75)))  # {1, 2} vs {0, 1}, one tie
    assert s.tests[1].segments[0] == pytest.approx(math.erfc(math.sqrt(1.2)))  # gate 1 {10, 14} vs {5, 7}
    assert s.tests[2].segments[0] == pytest.approx(math.erfc(math.sqrt(1.2)))  # {8, 10} vs {5, 6}
    # learning: H P01 (30 -> 24) 20 %, P02 (40 -> 30) 25 %; R 10 % and 12.5 %
    assert s.learning["H"].per_participant.mean == pytest.approx(22.5)
    assert s.learning["H"].of_means == pytest.approx(100 * (1 - 27 / 35))
    assert s.learning["R"].per_participant.mean == pytest.approx(11.25)
    assert s.learning["R"].of_means == pytest.approx(100 * (1 - 19.5 / 22))
    assert s.questionnaire["Q1"] == {"remote": 0, "hand": 2, "no preference": 0}
    assert s.questionnaire["Q4"] == {"perfectly": 1, "adequately": 0, "somehow": 1, "not at all": 0}
    assert s.free_text["Q5"] == [("P01", "fun")]


def test_csv_has_one_row_per_finished_trial_and_stable_columns(tiny: Path):
    w = write_report(tiny, plots=False)
    with w.csv.open() as fh:
        rows = list(csv.DictReader(fh))
    with w.csv.open() as fh:
        header = next(csv.reader(fh))
    assert header == ["study", "participant", "slot", "condition", "input", "run", "completed", "time_s",
                      "segment_1_s", "segment_2_s", "collisions_total", "collisions_drone_drone",
                      "collisions_drone_obstacle", "collisions_hard_landing", "flight_s", "flown_by",
                      "report"]  # fmt: skip
    assert header == csv_columns(2)
    assert len(rows) == 8
    study = load_study(tiny / "study.yaml")
    p2 = [r for r in rows if r["participant"] == "P02"]
    assert [int(r["slot"]) for r in p2] == [1, 2, 3, 4]
    assert [r["condition"] for r in p2] == [t.condition for t in trial_order(study, "P02")]
    h1 = next(r for r in p2 if (r["condition"], r["run"]) == ("H", "1"))
    assert (h1["input"], h1["time_s"], h1["segment_1_s"], h1["segment_2_s"], h1["collisions_total"]) == (
        "hand", "40.0", "14.0", "26.0", "5")  # fmt: skip
    h1_trial = next(t for t in trial_order(study, "P02") if (t.condition, t.run) == ("H", 1))
    assert h1["report"] == f"participants/P02/trials/{h1_trial.name}/report.json"
    summary = json.loads(w.summary.read_text())
    assert summary["format"] == "gs-study-summary" and summary["participants"] == 2
    cell = next(c for c in summary["cells"] if (c["condition"], c["run"]) == ("R", 2))
    assert cell["time_s"]["mean"] == 19.5 and cell["collisions_total"] == 1
    assert "| H | 1 | 2 | 2 | 35.0 ± 7.1 | 12.00 ± 2.83 | 23.00 ± 4.24 | 4.0 ± 1.4 | 8 |" in w.text
    assert "stand-in: condition H (hand) was flown by: auto" in w.text


def test_plots_are_written(tiny: Path):
    pytest.importorskip("matplotlib")
    w = write_report(tiny)
    assert w.plot_error is None
    assert sorted(p.name for p in w.plots) == ["collisions_per_run.png", "gate_times.png", "results.png",
                                              "time_per_run.png"]  # fmt: skip
    for p in w.plots:
        data = p.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 15_000, (p.name, len(data))
    assert not [p for p in (tiny / "report").iterdir() if p.name.startswith(".")]  # no temp files


def test_without_matplotlib_the_rest_is_written(tiny: Path, monkeypatch: pytest.MonkeyPatch,
                                                capsys: pytest.CaptureFixture[str]):  # fmt: skip
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib raises ImportError
    monkeypatch.delitem(sys.modules, "groundstation.study.plots", raising=False)
    assert study_main(["report", str(tiny)]) == 0
    out = capsys.readouterr()
    assert out.err.count("\n") == 1 and "matplotlib is not installed" in out.err
    assert (tiny / "report" / "trials.csv").exists() and (tiny / "report" / "summary.json").exists()
    assert "Kruskal–Wallis p between H, R" in out.out


def test_answers_count_even_without_finished_trials(tiny: Path):
    folder = StudyFolder(tiny)
    study = folder.load_study()
    folder.save_answers(study, "P03", {**ANSWERS["P02"], "Q5": "the gates felt far apart"})
    summary = json.loads(write_report(tiny, plots=False).summary.read_text())
    assert summary["participants"] == 2  # P03 has no finished trial
    assert summary["questionnaire"]["Q1"] == {"remote": 0, "hand": 3, "no preference": 0}
    assert summary["free_text"]["Q5"] == [{"participant": "P01", "answer": "fun"},
                                          {"participant": "P03", "answer": "the gates felt far apart"}]  # fmt: skip


def test_report_of_a_folder_that_is_not_a_study(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    assert study_main(["report", str(tmp_path)]) == 2
    assert "not a study folder" in capsys.readouterr().err
