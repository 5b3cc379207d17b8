"""The flight screen driven headless (App.run_test) against a stand-in session: keys call the
right actions, risky ones ask first, and what the view says is on the screen."""

from __future__ import annotations

import asyncio

from groundstation.calibration.profile import load_profile
from groundstation.calibration.run import CalibrationRun
from groundstation.calibration.schedule import Schedule
from groundstation.calibration.session import SyntheticSource
from groundstation.flight.kill import KillSwitch
from groundstation.hands.sources.synthetic import preset
from groundstation.tui.app import Confirm, FlightApp
from groundstation.tui.calibrate import CalibrationScreen
from groundstation.tui.view import FlightView, VehicleRow
from groundstation.tui.widgets import KillBanner, VehicleTable


class StandIn:
    def __init__(self, airborne: bool = True) -> None:
        self.calls: list[str] = []
        self.source = "hands"
        self.held = False
        self.now = 0.0
        self.kill = KillSwitch()
        self.killed = False
        self.alt = 4.0 if airborne else 0.0
        self.hands_for_calibration = SyntheticSource(preset("common", "mild"), 3)

    def view(self) -> FlightView:
        rows = [VehicleRow(k + 1, "leader" if k == 0 else "follower", "OFFBOARD", self.alt > 0, self.alt, 1.0, 80.0,
                           0.2, 0.0, 50.0, (2.0 * k, 1.0, self.alt), (1.0, 0.0, 0.0)) for k in range(4)]  # fmt: skip
        return FlightView(self.now, rows, dof=(0.5, 0.0, 0.0, 0.0), dof_modes=("P", "P", "P", "P"),
                          source=self.source, held=self.held, kill_warning=self.kill.warning(self.now),
                          gates=[((0.0, 10.0, 4.0), (4.0, 10.0, 4.0))])  # fmt: skip

    def toggle_hold(self) -> bool:
        self.calls.append("hold")
        self.held = not self.held
        return self.held

    def switch_source(self, to: str | None = None) -> str:
        self.calls.append("switch")
        self.source = "keyboard" if self.source == "hands" else "hands"
        return self.source

    def key(self, key: str, now: float) -> bool:
        self.calls.append(f"key:{key}")
        return True

    def calibration_source(self):
        return self.hands_for_calibration

    def use_profile(self, profile) -> bool:
        self.calls.append(f"profile:{profile.name}:{len(profile.dofs)}")
        return True

    def alert(self, text: str) -> None:
        self.calls.append(f"alert:{text}")

    async def takeoff_all(self) -> None:
        self.calls.append("takeoff")

    async def land_all(self) -> None:
        self.calls.append("land")

    async def rtl_all(self) -> None:
        self.calls.append("rtl")

    async def kill_request(self) -> bool:
        self.calls.append("kill")
        self.killed = self.kill.request(self.now)
        return self.killed

    async def start(self) -> None:
        self.calls.append("start")

    async def stop(self) -> None:
        self.calls.append("stop")


def _app(session: StandIn) -> FlightApp:
    async def setup() -> StandIn:
        return session

    return FlightApp(setup, lambda: session.now)  # type: ignore[arg-type]


async def test_keys_call_their_actions_and_the_view_is_shown():
    s = StandIn()
    app = _app(s)
    async with app.run_test(size=(100, 36)) as pilot:
        await pilot.pause(0.3)
        table = app.query_one("#vehicles", VehicleTable)
        assert table.row_count == 4
        await pilot.press("space", "tab", "w", "l", "b")
        await pilot.pause(0.2)
        assert s.calls[:1] == ["start"]
        assert {"hold", "switch", "key:w", "land", "rtl"} <= set(s.calls)


async def test_takeoff_asks_first():
    s = StandIn(airborne=False)
    app = _app(s)
    async with app.run_test(size=(100, 36)) as pilot:
        await pilot.pause(0.2)
        await pilot.press("t")
        await pilot.pause(0.35)  # the 10 Hz refresh goes on behind the dialog
        assert isinstance(app.screen, Confirm) and "takeoff" not in s.calls
        s.now = 5.0
        await pilot.pause(0.25)
        assert app.last_view is not None and app.last_view.t_s == 5.0
        await pilot.press("n")
        await pilot.pause(0.1)
        assert "takeoff" not in s.calls
        await pilot.press("t")
        await pilot.pause(0.1)
        await pilot.press("y")
        await pilot.pause(0.2)
        assert "takeoff" in s.calls


async def test_kill_needs_two_presses_within_a_second_and_warns_after_the_first():
    s = StandIn()
    app = _app(s)
    async with app.run_test(size=(100, 36)) as pilot:
        await pilot.pause(0.2)
        s.now = 10.0
        await pilot.press("x")
        await pilot.pause(0.2)
        banner = app.query_one("#kill", KillBanner)
        assert not s.killed and banner.display and "KILL armed" in str(banner.render())
        s.now = 11.5  # too late: this press arms again instead of firing
        await pilot.press("x")
        await pilot.pause(0.1)
        assert not s.killed
        s.now = 12.0
        await pilot.press("x")
        await pilot.pause(0.1)
        assert s.killed


async def test_quit_while_airborne_asks_and_quits_only_on_yes():
    s = StandIn(airborne=True)
    app = _app(s)
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.pause(0.3)
        await pilot.press("ctrl+q")
        await pilot.pause(0.1)
        assert isinstance(app.screen, Confirm)
        await pilot.press("n")
        await pilot.pause(0.1)
        assert "stop" not in s.calls and app.is_running
        await pilot.press("ctrl+q")
        await pilot.pause(0.1)
        await pilot.press("y")
        await asyncio.sleep(0.3)
    assert "stop" in s.calls


async def test_calibrate_opens_the_calibration_screen_on_the_ground_and_flies_the_new_profile(tmp_path):
    s = StandIn(airborne=True)
    runs: list[CalibrationRun] = []

    def calibrator(source):
        (tmp_path / "profiles").mkdir(exist_ok=True)
        (tmp_path / "profiles" / "alice.yaml").write_text("old\n")
        runs.append(
            CalibrationRun(
                "alice",
                source,
                Schedule(),
                tmp_path / "rec.jsonl.gz",
                tmp_path / "profiles" / "alice.yaml",
                speed=0,
                profiles_root=tmp_path / "profiles",
            )
        )
        return runs[-1]

    async def setup() -> StandIn:
        return s

    app = FlightApp(setup, lambda: s.now, calibrator=calibrator)  # type: ignore[arg-type]
    async with app.run_test(size=(100, 36)) as pilot:
        await pilot.pause(0.3)
        await pilot.press("c")  # airborne: refused
        await pilot.pause(0.1)
        assert not runs and any("land first" in c for c in s.calls)
        s.alt = 0.0
        await pilot.pause(0.3)
        await pilot.press("c")
        await pilot.pause(0.2)
        assert isinstance(app.screen, CalibrationScreen) and len(runs) == 1
        for _ in range(200):
            if runs[0].state().phase == "results":
                break
            await pilot.pause(0.1)
        await pilot.pause(0.3)
        await pilot.press("s")  # the profile exists: asks before replacing it
        await pilot.pause(0.2)
        assert isinstance(app.screen, Confirm)
        await pilot.press("y")
        await pilot.pause(0.3)
        assert not isinstance(app.screen, (CalibrationScreen, Confirm))
    assert "profile:alice:4" in s.calls
    assert set(load_profile(tmp_path / "profiles" / "alice.yaml").dofs) == {"x", "y", "z", "s"}
