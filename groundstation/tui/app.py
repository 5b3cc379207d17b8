"""The flight screen: where the swarm is, what every vehicle does, what the operator commands.

Refreshed from a :class:`FlightView` ten times a second; the control loop runs as its own task
on the same event loop and never waits for the screen. Keys (also in the footer): ``t`` arm and
take off all (asks first), ``l`` land all, ``b`` return to launch, space hold, tab hands /
keyboard, arrows or WASD, R/F, Q/E fly from the keyboard (taking over from the hands), ``v``
select the next vehicle, ``c`` calibrate (on the ground: the calibration screen on the session's
hand source, and the new profile flies from then on), ``x`` twice within 1 s kill (force disarm,
with a warning after the first press), ``ctrl+q`` quit (asks first while airborne).
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable
from typing import TYPE_CHECKING, ClassVar, Protocol

from textual.app import App, ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical
from textual.css.query import NoMatches
from textual.screen import ModalScreen
from textual.widgets import Footer, Label

from groundstation.link.ids import label
from groundstation.tui.view import FlightView

if TYPE_CHECKING:
    from groundstation.calibration.profile import Profile
    from groundstation.calibration.run import CalibrationRun
    from groundstation.calibration.session import SessionSource
from groundstation.tui.widgets import AlertLog, DofPanel, KillBanner, Panel, StatusBar, SwarmPlot, VehicleTable

REFRESH_S = 0.1


class Session(Protocol):
    """What the flight screen drives (``groundstation.tui.session.FlightSession``)."""

    @property
    def source(self) -> str: ...

    def view(self) -> FlightView: ...
    def toggle_hold(self) -> bool: ...
    def switch_source(self, to: str | None = None) -> str: ...
    def key(self, key: str, now: float) -> bool: ...
    def alert(self, text: str) -> None: ...
    def calibration_source(self) -> SessionSource | None: ...
    def use_profile(self, profile: Profile) -> bool: ...
    async def takeoff_all(self) -> None: ...
    async def land_all(self) -> None: ...
    async def rtl_all(self) -> None: ...
    async def kill_request(self) -> bool: ...
    async def start(self) -> None: ...
    async def stop(self) -> None: ...


class Confirm(ModalScreen[bool]):
    DEFAULT_CSS = """
    Confirm { align: center middle; }
    Confirm > Vertical { width: 60; height: auto; border: thick $warning; background: $surface; padding: 1 2; }
    """
    BINDINGS: ClassVar[list[BindingType]] = [Binding("y", "answer(True)", "yes"), Binding("n", "answer(False)", "no"),
                Binding("escape", "answer(False)", "no")]  # fmt: skip

    def __init__(self, question: str) -> None:
        super().__init__()
        self.question = question

    def compose(self) -> ComposeResult:
        with Vertical():
            yield Label(self.question)
            yield Label("[b]y[/b] yes    [b]n[/b] no")

    def action_answer(self, yes: bool) -> None:
        self.dismiss(yes)


class FlightApp(App[None]):
    TITLE = "gs"
    CSS = """
    #plots { height: 1fr; }
    #top { width: 2fr; }
    #side { width: 1fr; }
    #bottom { height: 7; }
    #detail { height: 1; text-wrap: nowrap; text-overflow: ellipsis; }
    """
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("t", "takeoff", "take off"),
        Binding("l", "land", "land"),
        Binding("b", "rtl", "RTL"),
        Binding("space", "hold", "hold"),
        Binding("tab", "switch", "hands/keys", priority=True),
        Binding("v", "select", "vehicle"),
        Binding("c", "calibrate", "calibrate"),
        Binding("x", "kill", "KILL x2"),
        Binding("ctrl+q", "quit_safely", "quit", priority=True),
    ]
    FLY_KEYS: ClassVar[frozenset[str]] = frozenset(
        {"up", "down", "left", "right", "w", "a", "s", "d", "r", "f", "q", "e"}
    )

    def __init__(self, setup: Callable[[], Awaitable[Session]] | None, clock: Callable[[], float],
                 teardown: Callable[[], Awaitable[None]] | None = None,
                 calibrator: Callable[[SessionSource], CalibrationRun] | None = None) -> None:  # fmt: skip
        super().__init__()
        self._setup = setup  # None: a subclass starts its sessions itself (the study app, per trial)
        self.calibrator = calibrator  # makes a calibration run of the operator's profile from a hand source
        self._teardown = teardown
        self.clock = clock
        self.session: Session | None = None
        self.last_view: FlightView | None = None
        self.selected = 0

    def compose(self) -> ComposeResult:
        yield KillBanner(id="kill")
        with Horizontal(id="plots"):
            yield SwarmPlot(id="top")
            yield SwarmPlot(side=True, id="side")
        yield VehicleTable(id="vehicles")
        with Horizontal(id="bottom"):
            yield DofPanel(id="dof")
            yield AlertLog(id="alerts", max_lines=500)
        yield Panel(id="detail")
        yield StatusBar(id="status")
        yield Footer()

    async def on_mount(self) -> None:
        self.set_interval(REFRESH_S, self.refresh_view)
        if self._setup is not None:
            self.query_one("#alerts", AlertLog).write("connecting...")
            self.session = await self._setup()
            await self.session.start()

    def refresh_view(self) -> None:
        if self.session is None:
            return
        view = self.session.view()
        self.last_view = view
        # The flight screen's widgets, looked up on the flight screen itself: a confirmation
        # dialog on top must not stop the refresh (nor make it fail).
        screen = self.screen_stack[0] if self.screen_stack else None
        if screen is None:
            return
        try:
            widgets = [screen.query_one(f"#{name}") for name in ("kill", "top", "side", "vehicles", "dof", "alerts",
                                                                  "status")]  # fmt: skip
            detail = screen.query_one("#detail", Panel)
        except NoMatches:
            return  # not composed yet, or shutting down
        for w in widgets:
            w.show(view)  # type: ignore[attr-defined]
        if view.vehicles:
            v = view.vehicles[self.selected % len(view.vehicles)]
            detail.update(
                f"vehicle {label(v.sysid)} ({v.role}): {v.mode}, {'armed' if v.armed else 'disarmed'}, "
                f"position {v.pos_enu_m[0]:.1f} {v.pos_enu_m[1]:.1f} {v.pos_enu_m[2]:.1f} m ENU, "
                f"{v.speed_mps:.1f} m/s, heartbeat {v.heartbeat_age_s:.1f} s ago"
            )

    # ------------------------------------------------------------------ actions

    def _airborne(self) -> bool:
        return self.last_view is not None and self.last_view.airborne

    async def action_takeoff(self) -> None:
        if self.session is None:
            return

        async def answered(yes: bool | None) -> None:
            if yes and self.session is not None:
                self.run_worker(self.session.takeoff_all(), exclusive=False)

        self.push_screen(Confirm("Arm and take off every vehicle?"), answered)

    async def action_land(self) -> None:
        if self.session is not None:
            self.run_worker(self.session.land_all())

    async def action_rtl(self) -> None:
        if self.session is not None:
            self.run_worker(self.session.rtl_all())

    def action_hold(self) -> None:
        if self.session is not None:
            self.session.toggle_hold()

    def action_switch(self) -> None:
        if self.session is not None:
            self.session.switch_source()

    def action_select(self) -> None:
        self.selected += 1

    def action_calibrate(self) -> None:
        """On the ground: the calibration screen on the session's own hand source; once saved, the
        session flies with the new profile."""
        if self.session is None:
            return
        if self._airborne():
            self.session.alert("calibration: land first (the imitation session needs the swarm on the ground)")
            return
        source = self.session.calibration_source()
        if source is None:
            self.session.alert("calibration: needs hand input (gs fly --input ...)")
            return
        if self.calibrator is None:
            self.session.alert("calibration: only for an operator's own profile (gs fly --profile NAME)")
            return
        from groundstation.tui.calibrate import CalibrationScreen

        run = self.calibrator(source)

        def done(code: int | None) -> None:
            if code == 0 and self.session is not None:
                self.session.use_profile(run.profile())

        self.push_screen(CalibrationScreen(run, source.name), done)

    async def action_kill(self) -> None:
        if self.session is not None:
            await self.session.kill_request()
            self.refresh_view()

    async def action_quit_safely(self) -> None:
        if not self._airborne():
            await self._quit()
            return

        async def answered(yes: bool | None) -> None:
            if yes:
                await self._quit()

        self.push_screen(Confirm("Vehicles are airborne. Quit anyway? (they will hold, then fail safe)"), answered)

    async def shutdown(self) -> None:
        """Stop the session and leave (no question asked: for a timed demo or a test)."""
        await self._quit()

    async def _quit(self) -> None:
        if self.session is not None:
            await self.session.stop()
        if self._teardown is not None:
            await self._teardown()
        self.exit()

    async def on_key(self, event: object) -> None:
        key = getattr(event, "key", "")
        if self.session is not None and key in self.FLY_KEYS and not isinstance(self.screen, ModalScreen):
            self.session.key(key, self.clock())
