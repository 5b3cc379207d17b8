"""SVG snapshots of the flight and calibration screens at 80x24 and 160x48, and of the study's
pause and questionnaire screens at 80x24, from fixed scenes.

A change in layout shows up as a failed comparison with the stored SVG
(``tests/__snapshots__/``); after a deliberate change, review the report and refresh with
``pytest tests/test_tui_snapshots.py --snapshot-update``. The SVGs depend on Textual's
rendering, so the ``test`` extra pins the Textual release they were made with.
"""

from __future__ import annotations

import numpy as np
import pytest

from groundstation.calibration.fit import fit
from groundstation.calibration.profile import Profile
from groundstation.calibration.run import RunState
from groundstation.calibration.schedule import Schedule
from groundstation.hands.sources.synthetic import preset, record_session
from groundstation.tui.app import FlightApp
from groundstation.tui.calibrate import CalibrationApp
from groundstation.tui.study_screen import StudyApp
from groundstation.tui.view import FlightView, VehicleRow

SIZES = [(80, 24), (160, 48)]


class FixedFlight:
    """A flight session frozen mid-course: four vehicles past the first gate, one lost."""

    source = "hands"

    def __init__(self) -> None:
        self._alerts = ["   12.0  take off all to 3 m", "   18.4  airborne: the control loop flies the swarm",
                        "   41.2  vehicle 4: link LOST"]  # fmt: skip

    def view(self) -> FlightView:
        pos = [(3.1, 17.5, 3.4), (1.6, 16.2, 3.3), (4.4, 16.0, 3.6), (2.9, 14.1, 3.2)]
        rows = [VehicleRow(k + 1, "leader" if k == 0 else "follower", "OFFBOARD", True, p[2], 1.2 if k < 3 else 0.0,
                           81.0 - k, 0.3, 0.01 * k, 50.0 if k < 3 else 0.0, p, (0.4, 1.1, 0.0), lost=k == 3)
                for k, p in enumerate(pos)]  # fmt: skip
        alerts, self._alerts = self._alerts, []
        return FlightView(
            t_s=42.0, vehicles=rows, dof=(0.25, 0.6, -0.1, 0.0), dof_modes=("P", "P", "P", "V"), source="hands",
            tracking="right 60 Hz", confidence=0.94, clutch="engaged", loop_rate_hz=50.0, jitter_p99_ms=0.84,
            latency_p99_ms=1.42, tlog="20261213-120000-session.tlog", alerts=alerts,
            gates=[((1.0, 16.0, 3.5), (5.0, 16.0, 3.5)), ((8.0, 30.0, 5.0), (12.0, 30.0, 5.0))],
            spheres=[(6.0, 24.0, 4.0, 1.0)],
        )  # fmt: skip

    def toggle_hold(self) -> bool:
        return False

    def switch_source(self, to: str | None = None) -> str:
        return self.source

    def key(self, key: str, now: float) -> bool:
        return False

    def calibration_source(self):
        return None

    def use_profile(self, profile) -> bool:
        return False

    def alert(self, text: str) -> None:
        pass

    async def takeoff_all(self) -> None:
        pass

    async def land_all(self) -> None:
        pass

    async def rtl_all(self) -> None:
        pass

    async def kill_request(self) -> bool:
        return False

    async def start(self) -> None:
        pass

    async def stop(self) -> None:
        pass


class FixedRun:
    """A calibration run frozen at one state; the results come from a seeded synthetic session."""

    name = "alice"

    def __init__(self, phase: str) -> None:
        self.schedule = Schedule()
        self.phase = phase
        self.rec = record_session(preset("common", "mild"), self.schedule, seed=3)
        self.models = fit(self.rec) if phase == "results" else None

    def state(self) -> RunState:
        if self.phase == "recording":
            up = self.schedule.maneuvers[2]
            t = up.start_s + 5.3
            pos, _ = self.schedule.target(t)
            return RunState("recording", t, 2, 8, 2, up, up.end_s - t, t / self.schedule.duration_s, pos[0],
                            ("right",), 60.0, int(t * 60), None)  # fmt: skip
        return RunState("results", self.schedule.duration_s, -1, 8, 8, None, 0.0, 1.0, self.schedule.rest(),
                        ("right",), 60.0, len(self.rec), self.models)  # fmt: skip

    def record(self, schedule=None):
        raise AssertionError("a snapshot records nothing")

    def repeat_schedule(self, dofs):
        return self.schedule

    def untrusted(self) -> list[str]:
        return [d for d, m in (self.models or {}).items() if not m.trusted]

    def cancel(self) -> None:
        pass

    def save(self) -> object:
        return None

    def profile(self) -> Profile:
        assert self.models is not None
        return Profile("alice", self.models)

    def current_recording(self):
        return self.rec


async def _settle(pilot) -> None:
    """Until the screen shows its scene, whatever the machine's load: the session is up, a view
    has been drawn from it, and the screen has had time to paint it."""
    app = pilot.app
    for _ in range(100):
        if getattr(app, "session", True) is not None:
            break
        await pilot.pause(0.05)
    if hasattr(app, "refresh_view"):
        app.refresh_view()
    await pilot.pause(0.3)
    await pilot.wait_for_scheduled_animations()


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_flight_screen(snap_compare, size):
    session = FixedFlight()

    async def setup() -> FixedFlight:
        return session

    app = FlightApp(setup, lambda: 42.0)  # type: ignore[arg-type]
    assert snap_compare(app, terminal_size=size, run_before=_settle)


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
@pytest.mark.parametrize("phase", ["recording", "results"])
def test_calibration_screen(snap_compare, size, phase):
    app = CalibrationApp(FixedRun(phase), "synthetic:common", start=False)  # type: ignore[arg-type]
    assert snap_compare(app, terminal_size=size, run_before=_settle)


def test_fixed_results_are_the_ones_the_snapshot_shows():
    """The results scene is only worth snapshotting if its fit is what a user gets: every DoF
    position-mode from the right palm, as the common subject moves."""
    run = FixedRun("results")
    assert run.models is not None
    assert {d: m.mode for d, m in run.models.items()} == dict.fromkeys("xyzs", "position")
    assert all(np.isfinite(m.quality.get("r2_cv", np.nan)) for m in run.models.values())


def _study_app(tmp_path, finished: int) -> StudyApp:
    """The study app of tests/test_tui_study.py's study, ``finished`` trials of S1 done."""
    from tests.test_tui_study import Flights, _prefill, _study

    study = _study(tmp_path)
    _prefill(study, "S1", finished)
    return StudyApp(study, "S1", tmp_path / "profiles", fly=Flights())


def test_study_pause_screen(snap_compare, tmp_path):
    assert snap_compare(_study_app(tmp_path, 2), terminal_size=(80, 24), run_before=_settle)


def test_study_questionnaire_screen(snap_compare, tmp_path):
    async def open_questionnaire(pilot) -> None:
        await _settle(pilot)
        await pilot.press("a")
        await pilot.pause(0.3)
        await pilot.wait_for_scheduled_animations()

    assert snap_compare(_study_app(tmp_path, 4), terminal_size=(80, 24), run_before=open_questionnaire)
