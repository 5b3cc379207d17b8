"""The calibration screen: the swarm performing each maneuver, the operator imitating it.

While recording it shows the maneuver being performed (a front view, right / up, and a top
view, right / forward, of a four-drone formation whose size is the spread), the maneuver's name
and countdown, a progress bar over the schedule and whether each hand is tracked. At the end
it shows one row per DoF (mode, R², lag, status, chosen features, warnings) and, for the row
under the cursor, the target that was shown against what the fitted mapping makes of the
operator's hands. Keys: ``s`` save, ``r`` repeat the maneuvers of the selected DoF, ``u`` repeat
those of every untrusted DoF, ``escape`` cancel (the partial recording stays for recovery).

The session records on a worker thread; the screen reads :meth:`CalibrationRun.state` ten
times a second and never waits for it.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import ClassVar, Protocol

import numpy as np
from rich.text import Text
from textual.app import App, ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical
from textual.screen import Screen
from textual.widgets import DataTable, Footer

from groundstation.calibration.model import DofModel
from groundstation.calibration.profile import Profile
from groundstation.calibration.run import RunState
from groundstation.calibration.schedule import DOF_INDEX, Schedule
from groundstation.hands.recording import Recording
from groundstation.tui.app import Confirm
from groundstation.tui.canvas import Bounds, Scene, render, traces
from groundstation.tui.widgets import Panel

REFRESH_S = 0.1
DOFS = ("x", "y", "z", "s")
DOF_NAMES = {"x": "x right", "y": "y forward", "z": "z up", "s": "spread"}
# A regular tetrahedron's corners at unit distance from its centre: every view shows four drones.
FORMATION = np.array([[1.0, 1.0, 1.0], [1.0, -1.0, -1.0], [-1.0, 1.0, -1.0], [-1.0, -1.0, 1.0]]) / math.sqrt(3)
VERBS = {"right": "move the swarm RIGHT", "left": "move the swarm LEFT", "up": "move the swarm UP",
         "down": "move the swarm DOWN", "forward": "move the swarm FORWARD (away)",
         "back": "move the swarm BACK (toward you)", "expand": "EXPAND the swarm",
         "contract": "CONTRACT the swarm"}  # fmt: skip


class Run(Protocol):
    """What the screen drives (``groundstation.calibration.run.CalibrationRun``)."""

    name: str
    schedule: Schedule
    models: dict[str, DofModel] | None

    def state(self) -> RunState: ...
    def record(self, schedule: Schedule | None = None) -> dict[str, DofModel]: ...
    def repeat_schedule(self, dofs: list[str]) -> Schedule: ...
    def untrusted(self) -> list[str]: ...
    def cancel(self) -> None: ...
    def save(self) -> object: ...
    def profile(self) -> Profile: ...
    def current_recording(self) -> Recording: ...


def formation(target: np.ndarray) -> np.ndarray:
    """(4, 3) drone positions of the formation shown for a reference ``[x, y, z, spread]``."""
    return np.asarray(target[:3], dtype=float) + FORMATION * float(target[3])


def view_bounds(schedule: Schedule, axes: tuple[int, int]) -> Bounds:
    """A fixed window holding every position the schedule shows, so motion reads as motion."""
    cfg = schedule.config
    # Moves happen at the rest spread, expansion at the rest position.
    half = [max(cfg.amplitude_m[a] + cfg.spread_rest_m, cfg.spread_expanded_m) + 0.3 for a in axes]
    return Bounds(-half[0], half[0], -half[1], half[1])


class ManeuverPlot(Panel):
    DEFAULT_CSS = "ManeuverPlot { border: round $accent; height: 1fr; width: 1fr; }"

    def __init__(self, axes: tuple[int, int], title: str, **kwargs: object) -> None:
        super().__init__(**kwargs)  # type: ignore[arg-type]
        self.axes = axes
        self.border_title = title

    def show(self, state: RunState, schedule: Schedule) -> None:
        w, h = max(10, self.size.width - 2), max(4, self.size.height - 2)
        pos = formation(state.target)[:, list(self.axes)]
        rest = formation(schedule.rest())[:, list(self.axes)]
        ghosts = Scene(rest, np.zeros_like(rest), leader=-1, lost=[True] * len(rest))
        rows = render(ghosts, view_bounds(schedule, self.axes), w, h)
        live = render(Scene(pos, np.zeros_like(pos), leader=0), view_bounds(schedule, self.axes), w, h)
        out = Text()
        for k, (ghost, now) in enumerate(zip(rows, live, strict=True)):
            # The rest formation faintly behind the moving one: where the maneuver starts and ends.
            merged = Text()
            g, n = ghost.plain, now.plain
            for c in range(w):
                if n[c] != " ":
                    merged.append(n[c], style="bold cyan" if n[c] == "@" else "green")
                elif g[c] != " ":
                    merged.append("·", style="dim")
                else:
                    merged.append(" ")
            out.append_text(merged)
            if k < len(rows) - 1:
                out.append("\n")
        self.update(out)


class Instruction(Panel):
    DEFAULT_CSS = "Instruction { height: 3; content-align: center middle; text-style: bold; border: round $primary; }"

    def show(self, state: RunState) -> None:
        if state.phase == "recording":
            if state.maneuver is None:
                text = "rest your hands where they feel neutral; the next maneuver starts soon"
            else:
                verb = VERBS.get(state.maneuver.name, state.maneuver.name)
                text = f"{state.index + 1}/{state.total}  {verb}  ·  {state.maneuver_left_s:4.1f} s"
        elif state.phase == "fitting":
            text = "fitting your mapping..."
        elif state.phase == "results":
            text = "done: [s] save  [r] repeat selected DoF  [u] repeat untrusted  [esc] cancel"
        elif state.phase == "saved":
            text = "profile saved"
        else:
            text = f"{state.phase}: {state.message}" if state.message else state.phase
        self.update(Text(text))  # plain text: the key names in brackets are not markup


class ScheduleBar(Panel):
    """Progress over the maneuvers: done ones ticked, the current one in brackets."""

    DEFAULT_CSS = "ScheduleBar { height: 2; }"

    def show(self, state: RunState, names: list[str]) -> None:
        width = max(10, self.size.width - 8)
        done = round(state.progress * width)
        out = Text()
        out.append("█" * done, style="cyan")
        out.append("░" * (width - done), style="dim")
        out.append(f" {state.progress:4.0%}\n")
        for k, name in enumerate(names):
            if state.phase == "recording" and k == state.index:
                out.append(f"[{name}]", style="bold reverse")
            elif k < state.done:
                out.append(f"✓{name}", style="green")
            else:
                out.append(f" {name}", style="dim")
            out.append(" ")
        self.update(out)


class HandIndicator(Panel):
    DEFAULT_CSS = "HandIndicator { height: 1; }"

    def show(self, state: RunState, source: str) -> None:
        out = Text(f"input {source}  hands ")
        for hand in ("right", "left"):
            ok = hand in state.tracked
            out.append(f"{hand} {'●' if ok else '○ lost'}", style="green" if ok else "bold red")
            out.append("  ")
        out.append(f"{state.rate_hz:3.0f} Hz  {state.frames} frames  {state.t_s:5.1f} s")
        self.update(out)


class ResultTable(DataTable[str]):
    DEFAULT_CSS = "ResultTable { height: auto; max-height: 8; }"
    COLUMNS = ("DoF", "mode", "R² cv", "lag s", "status", "features")

    def on_mount(self) -> None:
        self.cursor_type = "row"
        self.add_columns(*self.COLUMNS)

    def show_models(self, models: dict[str, DofModel]) -> None:
        self.clear()
        for d in DOFS:
            self.add_row(*result_row(d, models[d]), key=d)


def result_row(dof: str, m: DofModel) -> tuple[str, ...]:
    """One DoF's row of the results: name, mode, cross-validated R², lag, status (with the hands
    that can fly it alone when the other is lost), the first three features."""
    q = m.quality.get("r2_cv", m.quality.get("r2_fit", math.nan))
    status = "ok" if m.trusted else "UNTRUSTED"
    if m.trusted and m.fallback:
        status += f" (1 hand: {' '.join(h[0].upper() for h in sorted(m.fallback))})"
    feats = ", ".join(m.features[:3]) + (" …" if len(m.features) > 3 else "") if m.features else "-"
    return DOF_NAMES[dof], m.mode, f"{q:5.2f}", f"{m.lag_s:4.2f}", status, feats


class TracePlot(Panel):
    DEFAULT_CSS = "TracePlot { border: round $accent; height: 1fr; }"

    def show_trace(self, dof: str, target: np.ndarray, predicted: np.ndarray, model: DofModel) -> None:
        w, h = max(10, self.size.width - 2), max(3, self.size.height - 2)
        self.border_title = f"{DOF_NAMES[dof]}: · target shown   * profile output ({model.mode})"
        lines = traces([(target, "·", "white"), (predicted, "*", "cyan" if model.trusted else "red")], w, h)
        out = Text()
        for k, line in enumerate(lines):
            out.append_text(line)
            if k < len(lines) - 1:
                out.append("\n")
        if model.warnings:
            out.append("\n" + "; ".join(model.warnings), style="yellow")
        self.update(out)


class CalibrationScreen(Screen[int]):
    """Dismissed with 0 once saved, 1 when cancelled or failed."""

    DEFAULT_CSS = """
    CalibrationScreen #recording { height: 1fr; }
    CalibrationScreen #results { height: 1fr; display: none; }
    """
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("s", "save", "save"),
        Binding("r", "repeat_selected", "repeat DoF"),
        Binding("u", "repeat_untrusted", "repeat untrusted"),
        Binding("escape", "cancel", "cancel"),
        Binding("ctrl+q", "cancel", "quit", show=False, priority=True),
    ]
    RESULT_ACTIONS: ClassVar[frozenset[str]] = frozenset({"save", "repeat_selected", "repeat_untrusted"})

    def __init__(self, run: Run, source: str = "", start: bool = True) -> None:
        super().__init__()
        self.run_ = run
        self.source = source
        self.start = start
        self.names: list[str] = list(run.schedule.order)
        self.saved: object = None
        self._shown_models: dict[str, DofModel] | None = None
        self._predicted: np.ndarray | None = None
        self._recording: Recording | None = None
        self._busy = False
        self._phase = ""

    def compose(self) -> ComposeResult:
        yield Instruction(id="instruction")
        with Horizontal(id="recording"):
            yield ManeuverPlot((0, 2), "front: right / up", id="front")
            yield ManeuverPlot((0, 1), "top: right / forward", id="top")
        with Vertical(id="results"):
            yield ResultTable(id="table")
            yield TracePlot(id="trace")
        yield ScheduleBar(id="bar")
        yield HandIndicator(id="hands")
        yield Footer()

    def on_mount(self) -> None:
        self.set_interval(REFRESH_S, self.refresh_view)
        if self.start:
            self._record(None)
        self.refresh_view()

    # ------------------------------------------------------------------ recording on a thread

    def _record(self, schedule: Schedule | None) -> None:
        self._busy = True
        if schedule is not None:
            self.names = list(schedule.order)

        def work() -> None:
            try:
                self.run_.record(schedule)
            except Exception:  # the run's state says what happened (cancelled or failed)
                pass
            finally:
                self._busy = False

        self.run_worker(work, thread=True, exclusive=True, exit_on_error=False)

    def check_action(self, action: str, parameters: tuple[object, ...]) -> bool | None:
        """Save and repeat exist only once there are results (the footer shows only what works)."""
        if action in self.RESULT_ACTIONS:
            return self._can_act()
        return True

    def refresh_view(self) -> None:
        state = self.run_.state()
        if state.phase != self._phase:
            self._phase = state.phase
            self.refresh_bindings()
        self.query_one("#instruction", Instruction).show(state)
        self.query_one("#bar", ScheduleBar).show(state, self.names)
        self.query_one("#hands", HandIndicator).show(state, self.source)
        recording = state.phase in ("recording", "fitting")
        self.query_one("#recording").display = recording
        self.query_one("#results").display = not recording
        if recording:
            for name in ("front", "top"):
                self.query_one(f"#{name}", ManeuverPlot).show(state, self.run_.schedule)
        elif state.models is not None and state.models is not self._shown_models:
            self._shown_models = state.models
            self._predicted = None
            self.query_one("#table", ResultTable).show_models(state.models)
            self.query_one("#table", ResultTable).focus()
            self._show_trace()
        if state.phase in ("cancelled", "failed") and not self._busy:
            self.dismiss(1)

    def _selected(self) -> str:
        table = self.query_one("#table", ResultTable)
        return DOFS[min(max(table.cursor_row, 0), 3)]

    def _show_trace(self) -> None:
        models = self._shown_models
        if models is None:
            return
        from groundstation.calibration.mapping import predict_positions

        if self._predicted is None:
            self._recording = self.run_.current_recording()
            self._predicted = predict_positions(self.run_.profile(), self._recording)
        assert self._recording is not None
        dof = self._selected()
        j = DOF_INDEX[dof]
        self.query_one("#trace", TracePlot).show_trace(dof, self._recording.target[:, j], self._predicted[:, j],
                                                        models[dof])  # fmt: skip

    def on_data_table_row_highlighted(self, _event: object) -> None:
        self._show_trace()

    # ------------------------------------------------------------------ actions

    def _can_act(self) -> bool:
        return not self._busy and self.run_.state().phase == "results"

    def action_save(self) -> None:
        if not self._can_act():
            return
        target = getattr(self.run_, "profile_path", None)
        if isinstance(target, Path) and target.exists() and not getattr(self.run_, "force", True):

            def answered(yes: bool | None) -> None:
                if yes:
                    self.run_.force = True  # type: ignore[attr-defined]
                    self._save()

            self.app.push_screen(Confirm(f"{target} exists. Replace it with this calibration?"), answered)
            return
        self._save()

    def _save(self) -> None:
        try:
            self.saved = self.run_.save()
        except (OSError, ValueError, RuntimeError) as e:
            self.app.notify(f"not saved: {e}", severity="error")
            return
        self.dismiss(0)

    def _repeat(self, dofs: list[str]) -> None:
        if not self._can_act() or not dofs:
            return
        schedule = self.run_.repeat_schedule(dofs)
        self._shown_models = None
        self._record(schedule)

    def action_repeat_selected(self) -> None:
        self._repeat([self._selected()])

    def action_repeat_untrusted(self) -> None:
        bad = self.run_.untrusted()
        if not bad:
            self.app.notify("every DoF has a trustworthy mapping")
            return
        self._repeat(bad)

    def action_cancel(self) -> None:
        def answered(yes: bool | None) -> None:
            if yes:
                self.run_.cancel()
                if not self._busy:
                    self.dismiss(1)

        self.app.push_screen(Confirm("Cancel this calibration? Nothing is saved but the partial recording."), answered)


class CalibrationApp(App[int]):
    """``gs calibrate``'s screen on its own. Exit value: 0 saved, 1 cancelled or failed."""

    TITLE = "gs calibrate"

    def __init__(self, run: Run, source: str = "", start: bool = True) -> None:
        super().__init__()
        self.calibration = CalibrationScreen(run, source, start)

    @property
    def saved(self) -> object:
        return self.calibration.saved

    def on_mount(self) -> None:
        self.push_screen(self.calibration, self.exit)


def run_screen(run: Run, source: str) -> int:
    """``gs calibrate`` in a terminal: the screen, then a one-line summary on stdout."""
    import sys

    app = CalibrationApp(run, source)
    code = app.run()
    if code == 0 and app.saved is not None:
        sys.stdout.write(f"profile: {app.saved}\n")
        untrusted = run.untrusted()
        if untrusted:
            sys.stdout.write(f"warning: no trustworthy mapping for {', '.join(untrusted)}: those DoFs hold in flight\n")
        return 0
    sys.stdout.write("calibration cancelled; nothing saved but the partial recording\n")
    return 1 if code is None else code
