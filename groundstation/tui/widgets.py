"""The flight screen's widgets; each renders from a :class:`FlightView`."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from rich.text import Text
from textual.widget import Widget
from textual.widgets import DataTable, RichLog

from groundstation.link.ids import label
from groundstation.tui.canvas import Bounds, Scene, render
from groundstation.tui.view import FlightView


class Panel(Widget):
    """One piece of text whose size comes from CSS, not from the text: a new text repaints the
    widget without a layout pass, and the same text again repaints nothing. The screens refresh
    ten times a second; most of it does not change between refreshes."""

    def __init__(self, content: str | Text = "", **kwargs: object) -> None:
        super().__init__(**kwargs)  # type: ignore[arg-type]
        self._content = Text(content) if isinstance(content, str) else content

    @property
    def content(self) -> Text:
        return self._content

    def render(self) -> Text:
        return self._content

    def update(self, content: str | Text) -> None:
        text = Text(content) if isinstance(content, str) else content
        if text == self._content:
            return
        self._content = text
        self.refresh()


class SwarmPlot(Panel):
    """Top view (east-north) or side view (north-altitude) of the swarm and the course."""

    DEFAULT_CSS = "SwarmPlot { border: round $accent; height: 1fr; }"

    def __init__(self, side: bool = False, **kwargs: object) -> None:
        super().__init__(**kwargs)  # type: ignore[arg-type]
        self.side = side
        self.border_title = "side: north / altitude" if side else "top: east / north"

    def show(self, view: FlightView) -> None:
        w, h = max(10, self.size.width - 2), max(4, self.size.height - 2)
        pos, vel = view.positions(), view.velocities()
        if self.side:
            uv, vv = pos[:, [1, 2]], vel[:, [1, 2]]
            segs = [((a[1], a[2]), (b[1], b[2])) for a, b in view.gates]
            circles = [(n, u, r) for _, n, u, r in view.spheres]
        else:
            uv, vv = pos[:, :2], vel[:, :2]
            segs = [((a[0], a[1]), (b[0], b[1])) for a, b in view.gates]
            circles = [(e, n, r) for e, n, _, r in view.spheres]
        pts = [uv, np.array([p for seg in segs for p in seg]).reshape(-1, 2)]
        allpts = np.vstack([p for p in pts if len(p)]) if any(len(p) for p in pts) else np.zeros((1, 2))
        bounds = Bounds.around(allpts[:, 0], allpts[:, 1]).true_aspect(w, h)
        leader = next((i for i, v in enumerate(view.vehicles) if v.role == "leader"), 0)
        scene = Scene(uv, vv, leader, [v.lost for v in view.vehicles], segs, circles)
        lines = render(scene, bounds, w, h)
        out = Text()
        for k, line in enumerate(lines):
            out.append_text(line)
            if k < len(lines) - 1:
                out.append("\n")
        self.update(out)


class VehicleTable(DataTable[str]):
    DEFAULT_CSS = "VehicleTable { height: auto; max-height: 12; }"
    COLUMNS = ("id", "role", "mode", "arm", "alt m", "m/s", "bat %", "hb s", "loss", "sp Hz")

    _shown: list[tuple[str, ...]] = []  # noqa: RUF012 - replaced, never mutated

    def on_mount(self) -> None:
        self.cursor_type = "row"
        self.add_columns(*self.COLUMNS)

    def show(self, view: FlightView) -> None:
        rows: list[tuple[str, ...]] = []
        for v in view.vehicles:
            rows.append((label(v.sysid), ("LEAD" if v.role == "leader" else "foll") + (" LOST" if v.lost else ""),
                         v.mode, "yes" if v.armed else "no", f"{v.altitude_m:5.1f}", f"{v.speed_mps:4.1f}",
                         "-" if v.battery_pct is None else f"{v.battery_pct:3.0f}", f"{v.heartbeat_age_s:3.1f}",
                         f"{v.packet_loss:4.0%}", f"{v.setpoint_hz:4.0f}"))  # fmt: skip
        if self.row_count != len(rows) or [r[0] for r in rows] != [r[0] for r in self._shown]:
            self.clear()
            for r in rows:
                self.add_row(*r, key=r[0])
            self._shown = rows
            return
        for r, old in zip(rows, self._shown, strict=True):
            for c, value in enumerate(r):
                if value != old[c]:  # a changed cell repaints; the others stay
                    self.update_cell(r[0], self.ordered_columns[c].key, value)
        self._shown = rows


class DofPanel(Panel):
    """Four bars: the commanded DoFs, their mode (P position / V velocity) and the input state."""

    DEFAULT_CSS = (
        "DofPanel { border: round $accent; width: 1fr; height: 7; text-wrap: nowrap; text-overflow: ellipsis; }"
    )
    NAMES = ("x right", "y fwd", "z up", "spread")

    def show(self, view: FlightView) -> None:
        width = max(6, self.size.width - 22)
        out = Text()
        for k, (name, value, mode) in enumerate(zip(self.NAMES, view.dof, view.dof_modes, strict=True)):
            half = width // 2
            n = round(min(1.0, abs(value)) * half)
            bar = [" "] * width
            for i in range(n):
                bar[half + i if value >= 0 else half - 1 - i] = "█"
            bar[half] = "|" if n == 0 else bar[half]
            out.append(f"{name:8s} {mode} ")
            out.append("".join(bar), style="cyan")
            out.append(f" {value:+.2f}")
            if k < 3:
                out.append("\n")
        conf = "" if view.confidence is None else f" conf {view.confidence:.2f}"  # fits 80 columns with the rest
        clutch = f" clutch {'on' if view.clutch == 'engaged' else 'off'}" if view.clutch else ""
        held = "  HOLD" if view.held else ""
        out.append(f"\n{view.source}: {view.tracking or '-'}{conf}{clutch}{held}")
        self.update(out)


class AlertLog(RichLog):
    DEFAULT_CSS = "AlertLog { border: round $warning; width: 1fr; height: 7; }"

    def show(self, view: FlightView) -> None:
        for a in view.alerts:
            self.write(a)


class StatusBar(Panel):
    DEFAULT_CSS = "StatusBar { height: 1; background: $boost; text-wrap: nowrap; text-overflow: ellipsis; }"

    def show(self, view: FlightView) -> None:
        tlog = Path(view.tlog).name if view.tlog else "-"  # the folder is in the alerts at start
        parts = [f"loop {view.loop_rate_hz:4.1f} Hz", f"jitter p99 {view.jitter_p99_ms:.2f} ms",
                 f"latency p99 {view.latency_p99_ms:.2f} ms", f"rec {view.recording or 'off'}",
                 f"tlog {tlog}"]  # fmt: skip
        self.update("  ".join(parts))


class KillBanner(Panel):
    DEFAULT_CSS = "KillBanner { height: 1; background: red; color: white; text-style: bold; display: none; }"

    def show(self, view: FlightView) -> None:
        self.display = bool(view.kill_warning)
        self.update(view.kill_warning)
