"""The questionnaire screen: the study's questions after the last trial, a selection for each
multiple-choice question and a text field for each free-text one.

``ctrl+s`` stores the answers through ``StudyFolder.save_answers`` (which checks them against
the study file); answers already stored are replaced only after a confirmation. ``escape``
leaves without storing anything. Dismissed with True once stored.
"""

from __future__ import annotations

from typing import ClassVar

from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import VerticalScroll
from textual.screen import Screen
from textual.widgets import Footer, Input, Label, Select

from groundstation.study.spec import Study, StudyError
from groundstation.study.store import StudyFolder
from groundstation.tui.app import Confirm


class QuestionnaireScreen(Screen[bool]):
    DEFAULT_CSS = """
    QuestionnaireScreen > VerticalScroll { padding: 0 2; }
    QuestionnaireScreen .question { margin-top: 1; text-style: bold; width: 1fr; }
    QuestionnaireScreen #q-error { color: $error; margin-top: 1; }
    """
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("ctrl+s", "store", "store answers", priority=True),
        Binding("escape", "leave", "back (nothing stored)"),
        Binding("ctrl+q", "quit_study", "quit", show=False),
    ]

    def __init__(self, study: Study, pid: str, folder: StudyFolder) -> None:
        super().__init__()
        self.study = study
        self.pid = pid
        self.folder = folder
        self.stored: dict[str, str] | None = None

    def compose(self) -> ComposeResult:
        before = self.folder.answers(self.pid) or {}
        with VerticalScroll():
            yield Label(f"Questionnaire for {self.pid} (study {self.study.name}): ctrl+s stores the answers")
            for q in self.study.questionnaire:
                yield Label(f"{q.id}. {q.text}", classes="question")
                if q.choices is not None:
                    value = before.get(q.id)
                    yield Select([(c, c) for c in q.choices], prompt="choose one", id=f"answer-{q.id}", compact=True,
                                 value=value if value in q.choices else Select.NULL)  # fmt: skip
                else:
                    yield Input(before.get(q.id, ""), placeholder="your answer", id=f"answer-{q.id}", compact=True)
            yield Label("", id="q-error")
        yield Footer()

    def answers(self) -> dict[str, str]:
        """What the fields hold now; unanswered questions are left out."""
        out: dict[str, str] = {}
        for q in self.study.questionnaire:
            if q.choices is not None:
                value = self.query_one(f"#answer-{q.id}", Select).value
                if isinstance(value, str):
                    out[q.id] = value
            else:
                text = self.query_one(f"#answer-{q.id}", Input).value.strip()
                if text:
                    out[q.id] = text
        return out

    def _say(self, text: str) -> None:
        self.query_one("#q-error", Label).update(text)

    def action_store(self) -> None:
        given = self.answers()
        missing = [q.id for q in self.study.questionnaire if q.id not in given]
        if missing:
            self._say(f"no answer to {', '.join(missing)} yet")
            self.query_one(f"#answer-{missing[0]}").focus()
            return
        if self.folder.answers_path(self.pid).exists():

            def answered(yes: bool | None) -> None:
                if yes:
                    self._store(given, force=True)

            self.app.push_screen(Confirm(f"{self.pid} has answered already. Replace the stored answers?"), answered)
            return
        self._store(given, force=False)

    def _store(self, given: dict[str, str], force: bool) -> None:
        try:
            self.folder.save_answers(self.study, self.pid, given, force=force)
        except (StudyError, OSError) as e:
            self._say(f"not stored: {e}")
            return
        self.stored = given
        self.dismiss(True)

    def action_leave(self) -> None:
        self.dismiss(False)

    def action_quit_study(self) -> None:
        self.app.exit()
