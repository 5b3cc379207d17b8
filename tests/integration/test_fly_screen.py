"""``gs demo`` and ``gs fly`` in the flight screen, against the bundled SITL they start: the
demo takes off by itself and its synthetic operator's hands fly the swarm toward the first gate;
``gs fly --input replay:FILE`` flies the swarm from a recording's hands through a profile."""

from __future__ import annotations

import argparse
import time

import numpy as np
import pytest

from groundstation.calibration.fit import fit
from groundstation.calibration.mapping import ProfileMapper
from groundstation.calibration.profile import Profile, find_profile, load_profile, profiles_dir
from groundstation.calibration.schedule import Schedule
from groundstation.course.course import load_course
from groundstation.hands.recording import write_recording
from groundstation.hands.sources.synthetic import preset, record_session
from groundstation.tui import demo
from groundstation.tui.app import Confirm
from groundstation.tui.flyscreen import ScreenOptions, build

pytestmark = [pytest.mark.integration, pytest.mark.timeout(240)]


async def _until(pilot, cond, timeout: float) -> bool:
    t0 = time.monotonic()
    while not cond():
        if time.monotonic() - t0 > timeout:
            return False
        await pilot.pause(0.1)
    return True


async def test_demo_takes_off_by_itself_and_the_hands_fly_toward_the_first_gate(capsys):
    course = load_course("gates4")
    mapper = ProfileMapper(load_profile(find_profile("example", profiles_dir(None))))
    args = argparse.Namespace(drones=4, autopilot="px4", seconds=0.0)
    opts = demo.options(args, mapper, course)
    opts.tlog = False
    built = build(opts)
    app = built.app
    try:
        async with app.run_test(size=(120, 40)) as pilot:
            assert await _until(pilot, lambda: "session" in built.sessions and built.sessions["session"].flying, 60)
            session = built.sessions["session"]
            assert session.source == "hands"
            leader = session.sysids[0]
            start = np.array(session.fleet.snapshot(leader).pos_enu_m)
            gate = np.array(course.gates[0].center_enu_m)
            await pilot.pause(20.0)
            now = np.array(session.fleet.snapshot(leader).pos_enu_m)
            view = app.last_view
            assert view is not None and len(view.vehicles) == 4 and all(v.armed for v in view.vehicles)
            # Closer to the first gate by metres, horizontally: the hands flew it there.
            before, after = np.linalg.norm((gate - start)[:2]), np.linalg.norm((gate - now)[:2])
            assert after < before - 4.0, (start, now, gate)
            assert view.tracking.startswith("right") and view.clutch in ("engaged", "released")
            await app.shutdown()
        with capsys.disabled():
            print(f"\n[demo] leader {before:.1f} m -> {after:.1f} m from gate 1 in 20 s; "
                  f"jitter p99 {view.jitter_p99_ms:.2f} ms")  # fmt: skip
    finally:
        built.cleanup()


async def test_fly_with_a_replayed_recording_moves_the_swarm_through_the_profile(tmp_path):
    subject = preset("common", "mild")
    schedule = Schedule(("right", "left"))
    rec = record_session(subject, schedule, seed=4)
    path = write_recording(tmp_path / "hands.jsonl.gz", rec)
    profile = Profile("t", fit(record_session(subject, Schedule(), seed=5)))
    opts = ScreenOptions(drones=2, mapper=ProfileMapper(profile), input=f"replay:{path}", tlog=False)
    built = build(opts)
    app = built.app
    try:
        async with app.run_test(size=(80, 24)) as pilot:
            assert await _until(pilot, lambda: "session" in built.sessions, 30)
            session = built.sessions["session"]
            await pilot.press("t")
            await pilot.pause(0.2)
            assert isinstance(app.screen, Confirm)
            await pilot.press("y")
            assert await _until(pilot, lambda: session.flying, 40)
            leader = session.sysids[0]
            xs = []
            for _ in range(int(schedule.duration_s * 10)):  # the replay's "right" then "left", once
                await pilot.pause(0.1)
                xs.append(session.fleet.snapshot(leader).pos_enu_m[0])
            assert session.source == "hands"
            # The recorded hand went right by the maneuver's 2 m and back: so does the leader (east).
            assert max(xs) - xs[0] > 1.0, (min(xs), max(xs))
            assert app.last_view is not None and app.last_view.airborne
            await pilot.press("ctrl+q")
            await pilot.pause(0.2)
            assert isinstance(app.screen, Confirm)  # airborne: asks first
            await pilot.press("y")
    finally:
        built.cleanup()
