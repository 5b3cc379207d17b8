"""``gs study report STUDY_DIR``: the finished trials of a study folder, compared by condition.

Per condition and run index: time to complete the course, time per gate segment (segment 1 is
take-off control to gate 1, segment k gate k-1 to gate k), collisions (all kinds the flight
report counts), as mean ± sd; collisions also as the group's total per run (the paper's
Coll^H_1 = 19 is such a count). Learning rate per condition (see ``stats``). Kruskal–Wallis
p-values between the conditions per run, for the time, each segment and the collisions.
Questionnaire counts. Only finished trials count; a trial that did not complete the course
counts for collisions and for the segments it flew, not for the time to complete.

Writes ``STUDY_DIR/report/``: ``trials.csv`` (one row per finished trial), ``summary.json``
(every table), and with matplotlib the figures (see ``plots``).
"""

from __future__ import annotations

import csv
import io
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from groundstation.study.files import write_atomic, write_json
from groundstation.study.order import Trial
from groundstation.study.spec import Study
from groundstation.study.stats import Learning, MeanSd, choice_counts, group_learning, kruskal_p, mean_sd
from groundstation.study.store import StudyFolder, read_report


@dataclass(frozen=True)
class TrialResult:
    participant: str
    slot: int
    condition: str
    run: int
    completed: bool
    time_s: float | None  # course start to the last gate; None when not completed
    segments_s: tuple[float | None, ...]  # per gate; None for a gate not passed
    collisions: int
    drone_drone: int
    drone_obstacle: int
    hard_landing: int
    flight_s: float | None
    flown_by: str
    report: Path


def segments(gates: list[dict[str, Any]]) -> tuple[float | None, ...]:
    """Gate crossing times (from the start of the course) to per-segment durations."""
    out: list[float | None] = []
    prev: float | None = 0.0
    for g in gates:
        t = g.get("time_s") if g.get("passed") else None
        if t is None or prev is None:
            out.append(None)
            prev = None  # a segment after a missed gate has no start
            continue
        out.append(round(float(t) - prev, 3))
        prev = float(t)
    return tuple(out)


def trial_result(pid: str, trial: Trial, report: dict[str, Any], path: Path, flown_by: str) -> TrialResult:
    course = report.get("course") or {}
    coll = report.get("collisions") or {}
    completed = bool(course.get("completed"))
    t = course.get("time_s")
    return TrialResult(
        pid, trial.slot, trial.condition, trial.run, completed,
        float(t) if completed and t is not None else None,
        segments(list(course.get("gates") or [])),
        int(coll.get("total", 0)), int(coll.get("drone_drone", 0)), int(coll.get("drone_obstacle", 0)),
        int(coll.get("hard_landing", 0)),
        None if report.get("flight_s") is None else float(report["flight_s"]), flown_by, path,
    )  # fmt: skip


def load_results(folder: StudyFolder) -> list[TrialResult]:
    out = []
    for pid in folder.participants():
        for trial in folder.order(pid):
            path = folder.report_path(pid, trial)
            report = read_report(path)
            if report is None:
                continue
            meta = folder.trial_meta(pid, trial)
            out.append(trial_result(pid, trial, report, path, str(meta.get("flown_by", "?"))))
    return out


# ------------------------------------------------------------------------------ summary


@dataclass(frozen=True)
class Cell:
    """One condition at one run index."""

    trials: int
    completed: int
    time: MeanSd
    segments: tuple[MeanSd, ...]
    collisions: MeanSd
    collisions_total: int


@dataclass(frozen=True)
class RunTest:
    """Kruskal–Wallis p-values between the conditions at one run index."""

    time: float | None
    segments: tuple[float | None, ...]
    collisions: float | None


@dataclass(frozen=True)
class Summary:
    conditions: tuple[str, ...]
    runs: int
    gates: int
    cells: dict[tuple[str, int], Cell]
    tests: dict[int, RunTest]
    learning: dict[str, Learning]
    questionnaire: dict[str, dict[str, int]]  # multiple choice: answer -> count
    free_text: dict[str, list[tuple[str, str]]]  # free text: (participant, answer)
    participants: int


def summarise(results: list[TrialResult], study: Study, answers: dict[str, dict[str, str]]) -> Summary:
    conds = tuple(c.id for c in study.conditions)
    runs = study.runs_per_condition
    gates = max((len(r.segments_s) for r in results), default=0)

    def of(cid: str, run: int) -> list[TrialResult]:
        return [r for r in results if r.condition == cid and r.run == run]

    def seg(rs: list[TrialResult], g: int) -> list[float | None]:
        return [r.segments_s[g] if g < len(r.segments_s) else None for r in rs]

    cells = {}
    for cid in conds:
        for run in range(1, runs + 1):
            rs = of(cid, run)
            cells[(cid, run)] = Cell(
                trials=len(rs),
                completed=sum(r.completed for r in rs),
                time=mean_sd(r.time_s for r in rs),
                segments=tuple(mean_sd(seg(rs, g)) for g in range(gates)),
                collisions=mean_sd(float(r.collisions) for r in rs),
                collisions_total=sum(r.collisions for r in rs),
            )
    tests = {}
    for run in range(1, runs + 1):
        groups = [of(cid, run) for cid in conds]
        tests[run] = RunTest(kruskal_p([[r.time_s for r in g] for g in groups]),
                             tuple(kruskal_p([seg(g, k) for g in groups]) for k in range(gates)),
                             kruskal_p([[float(r.collisions) for r in g] for g in groups]))  # fmt: skip
    learning = {}
    pids = sorted({r.participant for r in results})
    for cid in conds:
        pairs = []
        for pid in pids:
            first = [r.time_s for r in results if (r.participant, r.condition, r.run) == (pid, cid, 1)]
            last = [r.time_s for r in results if (r.participant, r.condition, r.run) == (pid, cid, runs)]
            if first and last and runs > 1:  # one run: nothing to learn between
                pairs.append((first[0], last[0]))
        learning[cid] = group_learning(pairs)
    counts: dict[str, dict[str, int]] = {}
    free: dict[str, list[tuple[str, str]]] = {}
    for q in study.questionnaire:
        given = {pid: a[q.id] for pid, a in sorted(answers.items()) if q.id in a}
        if q.choices is None:
            free[q.id] = [(pid, text) for pid, text in given.items() if text.strip()]
        else:
            counts[q.id] = choice_counts(given.values(), q.choices)
    return Summary(conds, runs, gates, cells, tests, learning, counts, free, len(pids))


# ------------------------------------------------------------------------------ outputs

CSV_FIXED = ["study", "participant", "slot", "condition", "input", "run", "completed", "time_s"]
CSV_TAIL = ["collisions_total", "collisions_drone_drone", "collisions_drone_obstacle", "collisions_hard_landing",
            "flight_s", "flown_by", "report"]  # fmt: skip


def csv_columns(gates: int) -> list[str]:
    return [*CSV_FIXED, *(f"segment_{k + 1}_s" for k in range(gates)), *CSV_TAIL]


def _cell(v: Any) -> Any:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return ""
    return v


def csv_text(results: list[TrialResult], study: Study, root: Path, gates: int) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(csv_columns(gates))
    inputs = {c.id: c.input for c in study.conditions}
    for r in sorted(results, key=lambda r: (r.participant, r.slot)):
        segs = [r.segments_s[k] if k < len(r.segments_s) else None for k in range(gates)]
        w.writerow([_cell(v) for v in [study.name, r.participant, r.slot, r.condition, inputs.get(r.condition, ""),
                                       r.run, int(r.completed), r.time_s, *segs, r.collisions, r.drone_drone,
                                       r.drone_obstacle, r.hard_landing, r.flight_s, r.flown_by,
                                       os.path.relpath(r.report, root)]])  # fmt: skip
    return buf.getvalue()


def _ms(m: MeanSd) -> dict[str, Any]:
    return {"n": m.n, "mean": _json_num(m.mean), "sd": _json_num(m.sd)}


def _json_num(v: float | None) -> float | None:
    return None if v is None or not math.isfinite(v) else round(v, 6)


def summary_dict(s: Summary, study: Study) -> dict[str, Any]:
    return {
        "format": "gs-study-summary", "version": 1, "study": study.name, "participants": s.participants,
        "conditions": [{"id": c.id, "input": c.input, "label": c.label} for c in study.conditions],
        "runs": s.runs, "gates": s.gates,
        "cells": [{"condition": c, "run": run, "trials": cell.trials, "completed": cell.completed,
                   "time_s": _ms(cell.time), "segments_s": [_ms(m) for m in cell.segments],
                   "collisions": _ms(cell.collisions), "collisions_total": cell.collisions_total}
                  for (c, run), cell in s.cells.items()],
        "kruskal_wallis": [{"run": run, "time_p": _json_num(t.time),
                            "segments_p": [_json_num(p) for p in t.segments],
                            "collisions_p": _json_num(t.collisions)} for run, t in s.tests.items()],
        "learning_rate_pct": {c: {"per_participant": _ms(lr.per_participant), "of_means": _json_num(lr.of_means)}
                              for c, lr in s.learning.items()},
        "questionnaire": s.questionnaire,
        "free_text": {q: [{"participant": p, "answer": a} for p, a in v] for q, v in s.free_text.items()},
    }  # fmt: skip


def _p(p: float | None) -> str:
    return "-" if p is None else f"{p:.3f}"


def render(s: Summary, study: Study, stand_ins: list[str]) -> str:
    """The report as text tables (Markdown)."""
    lines = [f"study {study.name}: {s.participants} participant(s), conditions "
             f"{', '.join(f'{c.id} = {c.label}' for c in study.conditions)}, {s.runs} run(s) each", ""]  # fmt: skip
    lines += [f"stand-in: {t}" for t in stand_ins]
    if stand_ins:
        lines.append("")
    seg_heads = [f"gate {k + 1} (s)" for k in range(s.gates)]
    lines.append("| condition | run | trials | completed | time (s) | " + " | ".join(seg_heads)
                 + (" | " if seg_heads else "") + "collisions | collisions, total |")  # fmt: skip
    lines.append("|" + " --- |" * (7 + s.gates))
    for (c, run), cell in s.cells.items():
        segs = "".join(f"{m.text(2)} | " for m in cell.segments)
        lines.append(f"| {c} | {run} | {cell.trials} | {cell.completed} | {cell.time.text()} | {segs}"
                     f"{cell.collisions.text()} | {cell.collisions_total} |")  # fmt: skip
    lines += ["", f"Kruskal–Wallis p between {', '.join(s.conditions)} (- : no test possible)", ""]
    lines.append("| run | time | " + " | ".join(f"gate {k + 1}" for k in range(s.gates))
                 + (" | " if s.gates else "") + "collisions |")  # fmt: skip
    lines.append("|" + " --- |" * (3 + s.gates))
    for run, t in s.tests.items():
        segs = " | ".join(_p(p) for p in t.segments)
        lines.append(f"| {run} | {_p(t.time)} | " + (f"{segs} | " if segs else "") + f"{_p(t.collisions)} |")
    lines += ["", f"learning rate, run 1 to run {s.runs}: 100 (t_first - t_last) / t_first, %", "",
              "| condition | per participant, mean ± sd (n) | of the group means |", "| --- | --- | --- |"]  # fmt: skip
    for c, lr in s.learning.items():
        of_means = "-" if not math.isfinite(lr.of_means) else f"{lr.of_means:.1f}"
        lines.append(f"| {c} | {lr.per_participant.text()} ({lr.per_participant.n}) | {of_means} |")
    if study.questionnaire:
        lines += ["", "questionnaire", ""]
        for q in study.questionnaire:
            if q.id in s.questionnaire:
                counts = ", ".join(f"{a}: {n}" for a, n in s.questionnaire[q.id].items())
                lines.append(f"- {q.id} {q.text} {counts}")
            else:
                texts = s.free_text.get(q.id, [])
                lines.append(f"- {q.id} {q.text} ({len(texts)} answer(s))")
                lines += [f"  - {p}: {a}" for p, a in texts]
    return "\n".join(lines) + "\n"


FLOWN_BY = {
    "auto": "the scripted course pilot",
    "hands": "synthetic operators' hands through their fitted profiles",
    "remote": "the remote-controller model",
    "keyboard": "the flight screen's keyboard",
}


def stand_in_notes(results: list[TrialResult], study: Study) -> list[str]:
    """What flew each condition, when it was not the condition's own input (a headless study's
    trials are all flown by models: ``auto``, ``hands``, ``remote``; the study app's by ``hand``,
    ``hands``, ``keyboard`` or ``auto``, see ``study.screen_trial``)."""
    notes = []
    for c in study.conditions:
        flown = sorted({r.flown_by for r in results if r.condition == c.id})
        others = [f + (f" ({FLOWN_BY[f]})" if f in FLOWN_BY else "") for f in flown if f != c.input]
        if others:
            notes.append(f"condition {c.id} ({c.input}) was flown by: {', '.join(others)}")
    return notes


@dataclass(frozen=True)
class Written:
    text: str
    csv: Path
    summary: Path
    plots: list[Path]
    plot_error: str | None


def write_report(root: Path, plots: bool = True) -> Written:
    folder = StudyFolder(root)
    study = folder.load_study()
    results = load_results(folder)
    answers = {pid: a for pid in folder.answered() if (a := folder.answers(pid)) is not None}
    s = summarise(results, study, answers)
    out = root / "report"
    csv_path = out / "trials.csv"
    write_atomic(csv_path, csv_text(results, study, root, s.gates))
    summary_path = out / "summary.json"
    write_json(summary_path, summary_dict(s, study))
    text = render(s, study, stand_in_notes(results, study))
    written: list[Path] = []
    error = None
    if plots:
        try:
            from groundstation.study.plots import plot_all
        except ImportError as e:  # matplotlib is the optional 'plot' extra
            error = f"no plots: matplotlib is not installed (pip install 'gs[plot]'): {e}"
        else:
            written = plot_all(s, results, study, out)
    return Written(text, csv_path, summary_path, written, error)
