"""The study's start and pause screen: who flies, the trial order with the finished trials
ticked, the next trial's condition and what the operator does in it.

Shown before the first trial and between trials; ``enter`` starts the next trial, ``a`` opens
the questionnaire once every trial is finished, ``q`` quits (the study resumes at the next
unfinished trial next time). The text comes from :func:`pause_text`, a plain function of the
study folder.
"""

from __future__ import annotations

from typing import Any, ClassVar

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import VerticalScroll
from textual.message import Message
from textual.screen import Screen
from textual.widgets import Footer, Static

from groundstation.study.order import Trial
from groundstation.study.screen_trial import ScreenTrial
from groundstation.study.spec import Study
from groundstation.study.store import StudyFolder

INSTRUCTIONS = {
    "hand": "Your hands fly the swarm through your profile: pinch to engage, open the hand to let go; "
            "any flying key takes over, tab gives control back to the hands.",
    "hands": "The participant's synthetic operator flies the swarm with its hands through the profile.",
    "keyboard": "Arrows or WASD fly right/left and forward/back, R/F up and down, Q/E shrink and grow the "
                "swarm.",
    "auto": "The scripted course pilot flies the course.",
}  # fmt: skip


def trial_line(folder: StudyFolder, study: Study, pid: str, t: Trial, next_trial: Trial | None) -> Text:
    cond = study.condition(t.condition)
    line = Text()
    done = folder.is_finished(pid, t)
    if done:
        line.append(" ✓ ", style="bold green")
    elif t == next_trial:
        line.append(" ▶ ", style="bold cyan")
    else:
        line.append("   ")
    line.append(f"{t.slot:2d}  {t.condition}{t.run}  ", style="bold" if t == next_trial else "")
    line.append(cond.label, style="dim" if done else "")
    report = folder_report(folder, pid, t) if done else None
    if report is not None:
        course = report.get("course") or {}
        time_s = course.get("time_s")
        hits = (report.get("collisions") or {}).get("total")
        line.append(f"   {'course ' + format(time_s, '.1f') + ' s' if time_s is not None else 'not completed'}, "
                    f"{hits} collision{'s' if hits != 1 else ''}", style="green")  # fmt: skip
    return line


def folder_report(folder: StudyFolder, pid: str, t: Trial) -> dict[str, Any] | None:
    from groundstation.study.store import read_report

    return read_report(folder.report_path(pid, t))


def pause_text(study: Study, pid: str, folder: StudyFolder, order: list[Trial], plan: ScreenTrial | None,
               message: str = "", answered: bool = False) -> Text:  # fmt: skip
    """Everything the pause screen says: ``plan`` is the next trial (None when all are finished)."""
    out = Text()
    out.append(f"study {study.name}", style="bold")
    out.append(f"  ·  participant {pid}\n\n", style="bold")
    finished = sum(folder.is_finished(pid, t) for t in order)
    out.append(f"trial order ({finished} of {len(order)} finished)\n", style="underline")
    for t in order:
        out.append_text(trial_line(folder, study, pid, t, plan.trial if plan else None))
        out.append("\n")
    out.append("\n")
    if plan is not None:
        cond = plan.condition
        out.append(f"next: trial {plan.trial.slot} of {len(order)}, {cond.id} run {plan.trial.run}: {cond.label}\n",
                   style="bold cyan")  # fmt: skip
        out.append(INSTRUCTIONS[plan.flown_by] + "\n")
        out.append(f"The swarm takes off by itself. Fly it through the gates in order; the trial ends once it is "
                   f"past the last gate (or after {study.timeout_s:.0f} s) and the swarm lands. "
                   "e ends the trial early; ctrl+q abandons it (it runs again).\n\n")  # fmt: skip
        out.append("enter: start the trial    q: quit (the study resumes here next time)\n", style="bold")
    elif answered:
        out.append("Every trial is finished and the questionnaire is answered. Thank you!\n", style="bold green")
        out.append("a: change the answers    q: quit\n", style="bold")
    else:
        out.append("Every trial is finished: one last step, the questionnaire.\n", style="bold green")
        out.append("a: answer the questionnaire    q: quit\n", style="bold")
    if message:
        out.append(f"\n{message}\n", style="yellow")
    return out


class PauseScreen(Screen[None]):
    DEFAULT_CSS = """
    PauseScreen > VerticalScroll { padding: 1 2; }
    """
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("enter", "start", "start trial"),
        Binding("a", "answer", "questionnaire"),
        Binding("q", "quit_study", "quit"),
        Binding("ctrl+q", "quit_study", "quit", show=False),
    ]

    class Start(Message):
        """The operator asks for the next trial."""

    class Answer(Message):
        """The operator asks for the questionnaire."""

    def __init__(self, text: Text) -> None:
        super().__init__()
        self.text = text

    def compose(self) -> ComposeResult:
        with VerticalScroll():
            yield Static(self.text, id="pause")
        yield Footer()

    def show(self, text: Text) -> None:
        self.text = text
        self.query_one("#pause", Static).update(text)

    def action_start(self) -> None:
        self.post_message(self.Start())

    def action_answer(self) -> None:
        self.post_message(self.Answer())

    def action_quit_study(self) -> None:
        self.app.exit()
