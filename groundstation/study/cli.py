"""``gs study``: run a study's trials, show its orders, store a participant's answers, report."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from groundstation.cliutil import OneLineParser

if TYPE_CHECKING:
    from groundstation.study.spec import Study


def _parser() -> OneLineParser:
    p = OneLineParser(prog="gs study", description="Experiment sessions: the paper's protocol as a study file.")
    sub = p.add_subparsers(dest="action", required=True, parser_class=OneLineParser)
    run = sub.add_parser("run", help="fly a participant's unfinished trials in their order")
    run.add_argument("study", type=Path, metavar="STUDY.yaml")
    run.add_argument("--participant", required=True, metavar="P")
    run.add_argument("--headless", action="store_true",
                     help="no screen: models fly every condition (default: the study app in the terminal)")  # fmt: skip
    run.add_argument("--input", metavar="SPEC",
                     help="the study app's hand tracker for a person's hands: leap, camera, replay:FILE")  # fmt: skip
    run.add_argument("--trials", type=int, metavar="N", help="stop after N trials (the rest wait for the next run)")
    run.add_argument("--output", type=Path, metavar="DIR", help="the study folder (default: the study file's output)")
    run.add_argument("--profiles-dir", type=Path, metavar="DIR",
                     help="the participants' hand profiles; recordings go beside (default: gs's usual)")  # fmt: skip
    order = sub.add_parser("order", help="print the participants' trial orders")
    order.add_argument("study", type=Path, metavar="STUDY.yaml")
    order.add_argument("--participant", metavar="P")
    ans = sub.add_parser("answer", help="store a participant's questionnaire answers (Q1=hand Q5='...')")
    ans.add_argument("study", type=Path, metavar="STUDY.yaml")
    ans.add_argument("--participant", required=True, metavar="P")
    ans.add_argument("answers", nargs="+", metavar="QID=ANSWER")
    ans.add_argument("--output", type=Path, metavar="DIR")
    ans.add_argument("--force", action="store_true", help="replace answers already stored")
    rep = sub.add_parser("report", help="tables, CSV and plots of a study folder")
    rep.add_argument("folder", type=Path, metavar="STUDY_DIR")
    rep.add_argument("--no-plots", action="store_true")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    p = _parser()
    args = p.parse_args(argv)
    from groundstation.study.spec import StudyError, load_study
    from sitl.errors import ConfigError  # a bad course file

    try:
        if args.action == "report":
            from groundstation.study.report import write_report

            w = write_report(args.folder, plots=not args.no_plots)
            sys.stdout.write(w.text)
            sys.stdout.write(f"\nwrote {w.csv}, {w.summary}" + "".join(f", {x}" for x in w.plots) + "\n")
            if w.plot_error:
                sys.stderr.write(f"gs study report: {w.plot_error}\n")
            return 0
        study = load_study(args.study)
        if getattr(args, "output", None) is not None:
            study = dataclasses.replace(study, output=args.output)
        if args.action == "order":
            from groundstation.study.order import trial_order

            pids = [study.participant(args.participant).id] if args.participant else [x.id for x in study.participants]
            for pid in pids:
                sys.stdout.write(f"{pid}: {' '.join(t.condition + str(t.run) for t in trial_order(study, pid))}\n")
            return 0
        if args.action == "answer":
            from groundstation.study.store import StudyFolder

            given = {}
            for item in args.answers:
                qid, eq, value = item.partition("=")
                if not eq:
                    p.error(f"argument QID=ANSWER: expected Q1=hand, got {item!r}")
                given[qid.strip()] = value.strip()
            path = StudyFolder(study.output).save_answers(study, args.participant, given, force=args.force)
            sys.stdout.write(f"wrote {path}\n")
            return 0
        # run
        if not args.headless:
            return _screen(study, args, p)
        if args.input is not None:
            p.error("argument --input: for the study app (headless runs fly models)")
        if args.trials is not None and args.trials < 1:
            p.error(f"argument --trials: expected at least 1, got {args.trials}")
        from groundstation.study.run import run_participant

        def say(text: str) -> None:
            sys.stderr.write(f"gs study: {text}\n")

        try:
            out = run_participant(
                study, args.participant, max_trials=args.trials, progress=say, profiles=args.profiles_dir
            )
        except KeyboardInterrupt:
            say("interrupted: the current trial is unfinished and runs again next time")
            return 130
        except (RuntimeError, TimeoutError) as exc:
            say(f"error: {exc}; the trial is unfinished and runs again next time")
            return 1
        left = ", ".join(t.name for t in out.remaining) or "none"
        sys.stdout.write(f"{args.participant}: flew {len(out.flown)} trial(s); unfinished: {left}\n")
        return 0
    except (StudyError, ConfigError) as exc:
        sys.stderr.write(f"gs study: error: {exc}\n")
        return 2


def _screen(study: Study, args: argparse.Namespace, p: OneLineParser) -> int:
    """The study app: pause screen, calibration, trials in the flight screen, questionnaire."""
    from groundstation.calibration.profile import profiles_dir
    from groundstation.course.course import load_course
    from groundstation.study.screen_trial import hand_input
    from groundstation.study.spec import course_argument
    from groundstation.tui.flyscreen import check_input

    if args.trials is not None:
        p.error("argument --trials: for --headless runs (the study app stops whenever the operator quits)")
    study.participant(args.participant)
    load_course(course_argument(study))  # a bad course is refused before the screen opens
    hands = hand_input(study, args.participant, args.input)
    if hands is not None:
        problem = check_input(hands, True)
        if problem is not None:
            p.error(problem)
    if not (sys.stdin.isatty() and sys.stdout.isatty()):
        p.error("the study app needs a terminal (--headless flies the trials with models)")
    from groundstation.tui.study_screen import run_study

    app = run_study(study, args.participant, profiles_dir(str(args.profiles_dir) if args.profiles_dir else None),
                    args.input)  # fmt: skip
    left = [t.name for t in app.order if not app.folder.is_finished(args.participant, t)]
    sys.stdout.write(f"{args.participant}: unfinished: {', '.join(left) or 'none'}"
                     f"{'' if app.folder.answers(args.participant) is None else '; answers stored'}\n")  # fmt: skip
    return 0
