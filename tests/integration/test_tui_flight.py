"""The flight screen against the SITL: take off through its confirmation, fly from the keyboard
(the vehicle moves), hold, and quit only after asking while airborne."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from groundstation.link.fleet import Fleet, FleetConfig
from groundstation.link.frames import Geodetic
from groundstation.tui.app import Confirm, FlightApp
from groundstation.tui.session import FlightSession
from groundstation.tui.threaded import SessionThread, ThreadedSession

from .sitl_process import run_sitl

pytestmark = [pytest.mark.integration, pytest.mark.timeout(200)]
ORIGIN = Geodetic(47.397742, 8.545594, 488.0)


async def test_take_off_fly_with_the_keyboard_hold_and_quit(capsys: pytest.CaptureFixture[str]):
    with run_sitl(2, "px4") as sitl:
        fleet = Fleet(FleetConfig(connections=(f"udpin:127.0.0.1:{sitl.gcs_port}",), tlog=False, swarm_origin=ORIGIN))
        thread = SessionThread()
        holder: dict[str, FlightSession] = {}

        async def build() -> FlightSession:
            await fleet.start()
            ids = await fleet.wait_for_vehicles(2, 20)
            holder["s"] = FlightSession(fleet, ids, takeoff_alt_m=3.0)
            return holder["s"]

        async def close() -> None:
            await fleet.close()

        async def setup() -> ThreadedSession:
            thread.start()
            return ThreadedSession(await thread.call(build()), thread, close)

        app = FlightApp(setup, fleet.now)
        try:
            async with app.run_test(size=(100, 36)) as pilot:
                while "s" not in holder:
                    await pilot.pause(0.1)
                session = holder["s"]
                await pilot.press("t")
                await pilot.pause(0.2)
                assert isinstance(app.screen, Confirm)
                await pilot.press("y")
                for _ in range(300):  # up to 30 s to climb
                    await pilot.pause(0.1)
                    if session.flying:
                        break
                assert session.flying and app.last_view is not None
                await pilot.pause(1.0)
                start = np.array(fleet.snapshot(session.sysids[0]).pos_enu_m)
                t0 = fleet.now()
                for _ in range(12):  # hold "w" (forward), as a terminal's key repeat does
                    await pilot.press("w")
                    await pilot.pause(0.1)
                moved = np.array(fleet.snapshot(session.sysids[0]).pos_enu_m) - start
                held_s = fleet.now() - t0
                assert session.source == "keyboard"
                assert moved[1] > 1.0, moved  # north: the operator's forward
                assert moved[1] / held_s < 2.0  # no faster than the keyboard's 1.5 m/s
                await pilot.press("space")
                await pilot.pause(1.5)  # the swarm brakes
                braked = np.array(fleet.snapshot(session.sysids[0]).pos_enu_m)
                for _ in range(15):  # the operator keeps pressing forward: a held swarm does not follow
                    await pilot.press("w")
                    await pilot.pause(0.1)
                drift = float(np.linalg.norm(np.array(fleet.snapshot(session.sysids[0]).pos_enu_m) - braked))
                speed = float(np.linalg.norm(fleet.snapshot(session.sysids[0]).vel_enu_mps))
                assert session.held and drift < 0.3 and speed < 0.3, (drift, speed)
                await pilot.pause(0.3)
                assert app.last_view is not None and app.last_view.airborne
                await pilot.press("ctrl+q")
                await pilot.pause(0.2)
                assert isinstance(app.screen, Confirm)
                await pilot.press("y")
                await asyncio.sleep(1.0)
            with capsys.disabled():
                jitter = app.last_view.jitter_p99_ms if app.last_view else float("nan")
                print(f"\n  tui: keyboard flew the leader {moved[1]:.1f} m north in {held_s:.1f} s of key repeats; "
                      f"loop jitter p99 with the screen {jitter:.2f} ms (headless)")  # fmt: skip
        finally:
            thread.stop()
