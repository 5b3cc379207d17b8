"""Two failures the operator does not choose: the hands vanish from the tracker mid-flight, and
the ground station dies mid-flight. Real SITL over loopback UDP; gs's side measured from its own
telemetry, the vehicles' from an observer on their API ports."""

from __future__ import annotations

import asyncio
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from groundstation.calibration.mapping import ProfileMapper
from groundstation.calibration.profile import find_profile, load_profile, profiles_dir
from groundstation.flight.hand_pilot import HandPilot
from groundstation.flight.loop import SwarmLoop
from groundstation.flight.sitl_launch import SITL_ORIGIN
from groundstation.hands.clutch import Clutch
from groundstation.hands.frame import HandFrame
from groundstation.hands.sources.live_synthetic import SyntheticLiveSource
from groundstation.hands.sources.synthetic import preset
from groundstation.link.fleet import Fleet, FleetConfig
from groundstation.tui.session import FlightSession
from tests.integration.sitl_process import run_sitl

pytestmark = [pytest.mark.integration]


def _speeds(fleet: Fleet, ids: list[int]) -> np.ndarray:
    return np.array([np.linalg.norm(fleet.snapshot(s).vel_enu_mps) for s in ids])


@pytest.mark.timeout(120)
async def test_hands_lost_mid_flight_hold_the_swarm_at_once(capsys: pytest.CaptureFixture[str]):
    mapper = ProfileMapper(load_profile(find_profile("example", profiles_dir(None))))
    with run_sitl(4, "px4") as sitl:
        cfg = FleetConfig(connections=(f"udpin:127.0.0.1:{sitl.gcs_port}",), tlog=False, swarm_origin=SITL_ORIGIN)
        async with Fleet(cfg) as fleet:
            ids = await fleet.wait_for_vehicles(4, 15)
            took = await fleet.each(lambda s: fleet.enter_external_control(s, 4.0), ids)
            assert all(o.ok for o in took.values()), took
            start = fleet.now()

            def sweep(t: float) -> tuple[np.ndarray, np.ndarray]:  # the hand moves right, steadily
                return np.array([0.5 * (t - start), 0.0, 0.0, 0.0]), np.array([0.5, 0.0, 0.0, 0.0])

            source = SyntheticLiveSource(preset("common", rate_hz=60.0), sweep, seed=2, clock=fleet.now)
            lost = {"now": False}
            publish = source.publish
            source.publish = lambda f: publish(HandFrame(f.t_s, None, None) if lost["now"] else f)  # type: ignore[method-assign]
            pilot = HandPilot(source, mapper, Clutch("always"))
            loop = SwarmLoop(fleet, ids, pilot, leader_config=mapper.leader_config())
            pilot.commander = loop.commander
            await source.start()
            task = asyncio.create_task(loop.run(lambda: False, 60))
            try:
                await asyncio.sleep(4.0)
                moving = _speeds(fleet, ids)
                assert moving[0] > 0.3, moving
                holds0 = loop.stats.holds
                lost["now"] = True
                t_lost = fleet.now()
                await fleet.wait_until(lambda: loop.stats.holds > holds0, 0.5, "hold after the hands vanished")
                held_after = fleet.now() - t_lost
                await fleet.wait_until(lambda: (_speeds(fleet, ids) < 0.2).all(), 2.0, "swarm stopped")
                stopped_after = fleet.now() - t_lost
                assert pilot(fleet.now()) is None  # no command at all: the dead-man, not a hold command
                still = np.array([fleet.snapshot(s).pos_enu_m for s in ids])
                await asyncio.sleep(1.5)
                drift = np.linalg.norm(np.array([fleet.snapshot(s).pos_enu_m for s in ids]) - still, axis=1)
                assert drift.max() < 0.3, drift
            finally:
                task.cancel()
                await asyncio.gather(task, return_exceptions=True)
                await source.stop()
    with capsys.disabled():
        print(f"\n  hands lost at {moving[0]:.2f} m/s: hold after {held_after * 1000:.0f} ms, every vehicle "
              f"< 0.2 m/s after {stopped_after:.2f} s, drift {drift.max():.2f} m in the next 1.5 s")  # fmt: skip


def _tlog_tail(path) -> tuple[int, int, float]:
    """(messages, bad records, time of the last record) of a tlog."""
    from groundstation.link.tlog import read_messages

    n = bad = 0
    last = 0.0
    for msg in read_messages(path):
        if msg.get_type() == "BAD_DATA":
            bad += 1
        else:
            n += 1
            last = getattr(msg, "_timestamp", last)
    return n, bad, last


def _observer(sitl, n: int) -> Fleet:
    """A second station on the vehicles' API ports (where each also sends, as PX4 SITL does on 14540+i)."""
    urls = tuple(f"udpin:127.0.0.1:{sitl.api_base_port + k}" for k in range(n))
    return Fleet(FleetConfig(connections=urls, tlog=False, swarm_origin=SITL_ORIGIN, sysid=254))


@pytest.mark.timeout(180)
@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
async def test_gs_killed_mid_flight_the_failsafes_act_and_a_restart_moves_nothing(autopilot, capsys, tmp_path):
    with run_sitl(2, autopilot) as sitl:
        env = {**os.environ, "XDG_DATA_HOME": str(tmp_path)}
        gs = subprocess.Popen([sys.executable, "-m", "groundstation.cli", "fly", "--headless", "--connect",
                               f"udpin:127.0.0.1:{sitl.gcs_port}", "--drones", "2", "--course", "",
                               "--duration", "120", "--sessions-dir", str(tmp_path / "sessions")],
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)  # fmt: skip
        try:
            async with _observer(sitl, 2) as obs:
                ids = await obs.wait_for_vehicles(2, 20)
                external = "OFFBOARD" if autopilot == "px4" else "GUIDED"

                def flying() -> bool:
                    return all(obs.snapshot(s).mode == external and obs.snapshot(s).relative_alt_m is not None
                               and obs.snapshot(s).relative_alt_m > 2.0 for s in ids)  # fmt: skip

                await obs.wait_until(flying, 60, "gs flying the pattern")
                await asyncio.sleep(3.0)
                speed_before = _speeds(obs, ids)
                gs.send_signal(signal.SIGKILL)
                gs.wait(timeout=10)
                t_kill = obs.now()
                killed_at = time.time()
                # Its session log survives, readable to within a flush period of the kill.
                (tlog,) = (tmp_path / "sessions").glob("*.tlog")
                messages, bad, last = _tlog_tail(tlog)
                assert bad == 0 and messages > 1000 and killed_at - last < 1.5, (messages, bad, killed_at - last)
                # The vehicles' own failsafes: PX4 leaves offboard (COM_OF_LOSS_T, then its
                # failsafe action); ArduPilot stops after GUID_TIMEOUT and holds in GUIDED.
                await obs.wait_until(lambda: all(obs.snapshot(s).mode != external for s in ids)
                                     or (_speeds(obs, ids) < 0.3).all(), 10, "the vehicles' failsafe")  # fmt: skip
                reacted_after = obs.now() - t_kill
                if autopilot == "px4":
                    # Offboard lost: Hold for COM_FAIL_ACT_T (5 s), then the failsafe action (RTL).
                    await obs.wait_until(lambda: all(obs.snapshot(s).mode == "RTL" for s in ids), 15, "RTL")
                else:
                    # GUID_TIMEOUT (3 s) without a setpoint: brake and hover, still in GUIDED.
                    await obs.wait_until(lambda: (_speeds(obs, ids) < 0.2).all(), 10, "stopped in GUIDED")
                    await asyncio.sleep(1.0)
                modes = [obs.snapshot(s).mode for s in ids]
                armed = [obs.snapshot(s).armed for s in ids]
                assert all(m == ("RTL" if autopilot == "px4" else "GUIDED") for m in modes), modes
                before = np.array([obs.snapshot(s).pos_enu_m for s in ids])

                # A restarted gs: discovers the fleet from telemetry and sends nothing that moves it.
                cfg = FleetConfig(connections=(f"udpin:127.0.0.1:{sitl.gcs_port}",), tlog=False,
                                  swarm_origin=SITL_ORIGIN)  # fmt: skip
                async with Fleet(cfg) as again:
                    found = await again.wait_for_vehicles(2, 15)
                    session = FlightSession(again, found)
                    await session.start()
                    seen_modes: set[str] = set()
                    gap = 0.0
                    for _ in range(40):  # 4 s
                        await asyncio.sleep(0.1)
                        view = session.view()
                        seen_modes |= {v.mode for v in view.vehicles}
                        for v in view.vehicles:  # resumes from telemetry: sees the vehicles where they are
                            there = np.array(obs.snapshot(v.sysid).pos_enu_m)
                            gap = max(gap, float(np.linalg.norm(np.array(v.pos_enu_m) - there)))
                    sent = {s: again.vehicles[s].stream.sent for s in found}
                    assert sorted(found) == sorted(ids) and not session.flying
                    assert {v.sysid: v.armed for v in view.vehicles} == dict(zip(ids, armed, strict=True))
                    assert gap < 0.5, gap
                    assert sent == dict.fromkeys(found, 0)  # no setpoint without operator action
                    assert external not in seen_modes or autopilot == "ardupilot", seen_modes
                    await session.stop()
                after = np.array([obs.snapshot(s).pos_enu_m for s in ids])
                moved = np.linalg.norm(after - before, axis=1)
                if autopilot == "ardupilot":  # hovering in GUIDED: only gs could move it, and it did not
                    assert [obs.snapshot(s).mode for s in ids] == modes and moved.max() < 0.5, moved
                else:  # returning home on its own, never back in offboard
                    assert all(obs.snapshot(s).mode != "OFFBOARD" for s in ids)
        finally:
            if gs.poll() is None:
                gs.kill()
                gs.wait(timeout=10)
    with capsys.disabled():
        print(f"\n  {autopilot}: gs killed at {speed_before.max():.2f} m/s; failsafe {reacted_after:.1f} s later, "
              f"then modes {modes}, armed {armed}; the restarted gs found {len(found)} vehicles within "
              f"{gap:.2f} m of where they were, sent 0 setpoints; vehicles moved {moved.max():.2f} m "
              f"(their own failsafe); the killed gs's tlog: {messages} messages, 0 bad, the last "
              f"{killed_at - last:.2f} s before the kill")  # fmt: skip
