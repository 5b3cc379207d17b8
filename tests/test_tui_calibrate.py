"""The calibration screen driven headless (App.run_test) through a real calibration run: a
synthetic operator imitates the schedule, the screen shows it, and the keys save, repeat or
cancel with the files a user would find afterwards."""

from __future__ import annotations

import asyncio
import time
from pathlib import Path

import numpy as np
import pytest

from groundstation.calibration.profile import load_profile
from groundstation.calibration.run import CalibrationRun
from groundstation.calibration.schedule import Schedule
from groundstation.calibration.session import SyntheticSource
from groundstation.hands.recording import read_recording
from groundstation.hands.sources.synthetic import preset
from groundstation.tui.calibrate import CalibrationApp, formation, result_row, view_bounds

ORDER = ("right", "left", "up", "down", "forward", "back", "expand", "contract")


def _run(tmp: Path, speed: float, subject: str = "common") -> CalibrationRun:
    return CalibrationRun("alice", SyntheticSource(preset(subject, "mild"), 3), Schedule(), tmp / "rec.jsonl.gz",
                          tmp / "profiles" / "alice.yaml", speed=speed, profiles_root=tmp / "profiles")  # fmt: skip


async def _until(pilot, cond, timeout: float = 60.0) -> None:
    t0 = time.monotonic()
    while not cond():
        assert time.monotonic() - t0 < timeout, "timed out"
        await pilot.pause(0.05)


def test_formation_has_the_spread_as_mean_distance_from_its_centre():
    pts = formation(np.array([1.0, -2.0, 3.0, 1.7]))
    assert np.allclose(pts.mean(axis=0), [1.0, -2.0, 3.0])
    assert np.allclose(np.linalg.norm(pts - pts.mean(axis=0), axis=1), 1.7)


def test_view_windows_hold_every_position_the_schedule_shows():
    sched = Schedule()
    t = np.linspace(0, sched.duration_s, 2000)
    pos, _ = sched.target(t)
    for axes in ((0, 2), (0, 1)):
        b = view_bounds(sched, axes)
        for p in pos[::20]:
            f = formation(p)[:, list(axes)]
            assert (f[:, 0] >= b.u_min).all() and (f[:, 0] <= b.u_max).all()
            assert (f[:, 1] >= b.v_min).all() and (f[:, 1] <= b.v_max).all()


def _leader_row(app: CalibrationApp, name: str) -> int:
    lines = str(app.screen.query_one(f"#{name}").content).splitlines()
    return next(k for k, line in enumerate(lines) if "@" in line)


def _drawn(app: CalibrationApp, name: str) -> bool:
    """The plot drawn at its laid-out size (a first draw can come before the layout, at the minimum size)."""
    plot = app.screen.query_one(f"#{name}")
    return plot.size.height > 6 and len(str(plot.content).splitlines()) == plot.size.height - 2


async def test_screen_shows_the_maneuver_then_results_and_saves_the_profile(tmp_path):
    run = _run(tmp_path, speed=12.0)
    app = CalibrationApp(run, "synthetic:common")
    async with app.run_test(size=(80, 24)) as pilot:
        # At rest (the lead-in, or "right", which moves the front view's leader sideways only).
        def at_rest() -> bool:
            m = run.state().maneuver
            return run.state().t_s > 0.5 and (m is None or m.name == "right") and _drawn(app, "front")

        await _until(pilot, at_rest)
        rest_row = _leader_row(app, "front")
        await pilot.press("s")  # save does nothing while recording
        # In the "up" maneuver's hold the formation is 1.5 m higher: the leader is drawn higher up.
        up = run.schedule.maneuvers[2]
        hold = up.start_s + run.schedule.config.rest_s + run.schedule.config.move_s + 0.3
        await _until(pilot, lambda: run.state().t_s > hold)
        await pilot.pause(0.15)
        assert _drawn(app, "front")
        instruction = str(app.screen.query_one("#instruction").content)
        assert "3/8" in instruction and "UP" in instruction
        assert _leader_row(app, "front") <= rest_row - 2
        bar = str(app.screen.query_one("#bar").content)
        assert "✓right" in bar and "✓left" in bar and "[up]" in bar and " contract" in bar
        assert "right ●" in str(app.screen.query_one("#hands").content)
        assert not (tmp_path / "profiles" / "alice.yaml").exists()
        await _until(pilot, lambda: run.state().phase == "results")
        await pilot.pause(0.3)
        table = app.screen.query_one("#table")
        assert table.row_count == 4 and app.screen.query_one("#results").display
        assert "target shown" in str(app.screen.query_one("#trace").border_title)
        await pilot.press("down")  # the plot follows the selected DoF
        await pilot.pause(0.1)
        assert str(app.screen.query_one("#trace").border_title).startswith("y forward")
        await pilot.press("s")
        await pilot.pause(0.2)
    assert app.return_value == 0
    profile = load_profile(tmp_path / "profiles" / "alice.yaml")
    assert set(profile.dofs) == {"x", "y", "z", "s"} and profile.recording == "rec.jsonl.gz"
    rec = read_recording(tmp_path / "rec.jsonl.gz")
    assert [m.name for m in rec.maneuvers] == list(ORDER)
    assert not list(tmp_path.glob("*.partial"))


async def test_repeating_a_dof_adds_its_maneuvers_and_refits(tmp_path):
    run = _run(tmp_path, speed=0)
    app = CalibrationApp(run, "synthetic:common")
    async with app.run_test(size=(100, 30)) as pilot:
        await _until(pilot, lambda: run.state().phase == "results")
        first = run.models
        await pilot.pause(0.2)
        await pilot.press("down", "down")  # z
        await pilot.press("r")
        await _until(pilot, lambda: run.state().phase == "results" and run.models is not first)
        assert [m.name for m in run.session.maneuvers] == [*ORDER, "up", "down"]
        await pilot.pause(0.2)
        await pilot.press("s")
        await pilot.pause(0.2)
    assert app.return_value == 0
    rec = read_recording(tmp_path / "rec.jsonl.gz")
    assert [m.name for m in rec.maneuvers][-2:] == ["up", "down"]
    assert rec.maneuvers[8].start_s >= rec.maneuvers[7].end_s  # the repeat continues the session clock


async def test_cancel_asks_then_keeps_only_the_partial_recording(tmp_path):
    run = _run(tmp_path, speed=5.0)
    app = CalibrationApp(run, "synthetic:common")
    async with app.run_test(size=(80, 24)) as pilot:
        await _until(pilot, lambda: run.state().t_s > 3.0)
        await pilot.press("escape")
        await pilot.pause(0.1)
        await pilot.press("n")  # not cancelled: still recording
        await pilot.pause(0.3)
        assert run.state().phase == "recording"
        await pilot.press("escape")
        await pilot.pause(0.1)
        await pilot.press("y")
        await _until(pilot, lambda: not app.is_running, timeout=10)
    assert app.return_value == 1 and run.state().phase == "cancelled"
    assert not (tmp_path / "profiles" / "alice.yaml").exists() and not (tmp_path / "rec.jsonl.gz").exists()
    partial = tmp_path / "rec.jsonl.gz.partial"
    rec = read_recording(partial, partial=True)
    assert len(rec) > 100  # every frame up to the last flush survives


@pytest.mark.parametrize("size", [(80, 24), (160, 48)])
async def test_every_part_fits_at_both_terminal_sizes(tmp_path, size):
    run = _run(tmp_path, speed=0)
    app = CalibrationApp(run, "synthetic:common")
    async with app.run_test(size=size) as pilot:
        await _until(pilot, lambda: run.state().phase == "results")
        await pilot.pause(0.3)
        for name in ("instruction", "table", "trace", "bar", "hands"):
            region = app.screen.query_one(f"#{name}").region
            assert region.height > 0 and region.right <= size[0] and region.bottom <= size[1], name
        await asyncio.sleep(0)


def test_a_result_row_says_which_hands_can_fly_a_dof_alone():
    from groundstation.calibration.fit import fit
    from groundstation.hands.sources.synthetic import record_session

    models = fit(record_session(preset("rotation-velocity").with_(dropout_per_s=0.0), Schedule(), seed=4))
    row = result_row("y", models["y"])
    assert row[:2] == ("y forward", "velocity") and row[4] == "ok (1 hand: L R)" and row[5] == "int:both.palm.pitch"
    one = fit(record_session(preset("common"), Schedule(), seed=1))
    assert result_row("x", one["x"])[4] == "ok"  # a one-handed operator: nothing to fall back on
