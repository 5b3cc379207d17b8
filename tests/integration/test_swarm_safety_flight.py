"""Safety in flight against the SITL: dead-man hold, geofence, leader loss, a lost follower, kill."""

from __future__ import annotations

import asyncio
import math

import numpy as np
import pytest

from groundstation.flight.kill import KillSwitch, confirmed_kill
from groundstation.flight.loop import SwarmLoop
from groundstation.link.fleet import Fleet, FleetConfig
from groundstation.link.frames import Geodetic
from groundstation.swarm.leader import DofCommand
from groundstation.swarm.safety import SafetyLimits

from .sitl_process import run_sitl

pytestmark = [pytest.mark.integration, pytest.mark.timeout(200)]
ORIGIN = Geodetic(47.397742, 8.545594, 488.0)
# Speed of the dead-man test, as a DoF command (x 2 m/s, so 0.8 m/s). With a 0.5 s dead-man, a
# vehicle braking at ArduPilot's default WPNAV_ACCEL of 2.5 m/s^2, with its attitude and
# telemetry lag (about 0.2 s measured), is under 0.2 m/s within 1 s of the last sample only from
# about 0.9 m/s or less.
SOUTH = 0.4


def _speeds(fleet: Fleet, ids: list[int]) -> np.ndarray:
    return np.array([np.linalg.norm(fleet.snapshot(s).vel_enu_mps) for s in ids])


async def _airborne(fleet: Fleet, ids: list[int]) -> None:
    took = await fleet.each(lambda s: fleet.enter_external_control(s, 4.0), ids)
    assert all(o.ok for o in took.values()), took


async def test_stale_input_holds_the_swarm_and_the_fence_stops_it(capsys: pytest.CaptureFixture[str]):
    with run_sitl(4, "px4,ardupilot") as sitl:
        cfg = FleetConfig(connections=(f"udpin:127.0.0.1:{sitl.gcs_port}",), tlog=False, swarm_origin=ORIGIN)
        async with Fleet(cfg) as fleet:
            ids = await fleet.wait_for_vehicles(4, 10)
            await _airborne(fleet, ids)
            feeding = {"on": True, "last": None}

            def source(now: float) -> DofCommand | None:
                if feeding["on"]:
                    feeding["last"] = DofCommand(y=0.8, t_s=now)  # north at 1.6 m/s
                return feeding["last"]  # once feeding stops, the last sample just ages

            limits = SafetyLimits(fence_min_enu_m=(-30, -30, 0), fence_max_enu_m=(30, 14, 20), altitude_ceiling_m=15)
            loop = SwarmLoop(fleet, ids, source, limits=limits)
            task = asyncio.create_task(loop.run(lambda: False, 120))
            await asyncio.sleep(12.0)  # long enough to reach the fence at y = 14
            ys = [fleet.snapshot(s).pos_enu_m[1] for s in ids]
            assert max(ys) < 14.5, ys  # held at the fence
            north = [fleet.snapshot(s).vel_enu_mps[1] for s in ids]
            assert max(north) < 0.3, north  # no longer pressing on (it may still slide along it)
            # Back off south, then starve the loop of input.
            feeding["last"] = None

            def south(now: float) -> DofCommand | None:
                if feeding["on"]:
                    feeding["last"] = DofCommand(y=-SOUTH, t_s=now)
                return feeding["last"]

            loop.source = south
            await asyncio.sleep(6.0)
            moving = _speeds(fleet, ids)
            assert moving[0] > 0.5, moving  # the flock is under way
            feeding["on"] = False
            last_sample = feeding["last"]
            assert last_sample is not None
            t_last = last_sample.t_s
            await fleet.wait_until(lambda: loop.stats.holds > 0, 1.0, "dead-man hold")
            t_hold = fleet.now() - t_last
            assert t_hold == pytest.approx(0.5, abs=0.1)  # input older than 0.5 s
            # The criterion: within 1 s of the last input sample every vehicle is
            # below 0.2 m/s (telemetry polled every 10 ms), and stays there.
            slowest = [math.inf] * len(ids)
            while fleet.now() - t_last < 1.6:
                speeds = _speeds(fleet, ids)
                for k, v in enumerate(speeds):
                    if v < 0.2 and slowest[k] == math.inf:
                        slowest[k] = fleet.now() - t_last
                    elif v >= 0.2:
                        slowest[k] = math.inf
                await asyncio.sleep(0.01)
            with capsys.disabled():
                print(
                    f"\n  dead-man from {moving.round(2).tolist()} m/s: hold {t_hold:.2f} s after the last sample, "
                    f"each vehicle below 0.2 m/s for good after {[round(t, 2) for t in slowest]} s"
                )
            assert max(slowest) <= 1.0, slowest
            task.cancel()


async def test_a_lost_follower_is_avoided_and_a_lost_leader_holds_the_swarm():
    # Three SITL processes on one GCS port: the leader, two followers 6 m north, one follower
    # 6 m east; cutting a process cuts exactly those vehicles' links.
    with run_sitl(1, "px4") as lead:
        share = ["--gcs-port", str(lead.gcs_port)]
        north = ["--sysid-start", "2", "--origin", "47.397796,8.545594,488", *share]
        east = ["--sysid-start", "4", "--origin", "47.397742,8.545674,488", *share]
        with run_sitl(2, "ardupilot", extra=north), run_sitl(1, "px4", extra=east) as lone:
            cfg = FleetConfig(connections=(f"udpin:127.0.0.1:{lead.gcs_port}",), tlog=False, swarm_origin=ORIGIN)
            async with Fleet(cfg) as fleet:
                ids = await fleet.wait_for_vehicles(4, 10)
                assert ids == [1, 2, 3, 4]
                await _airborne(fleet, ids)
                loop = SwarmLoop(fleet, ids, lambda now: DofCommand(t_s=now))
                task = asyncio.create_task(loop.run(lambda: False, 120))
                await asyncio.sleep(4.0)
                lone.proc.kill()
                lone.proc.wait()
                await fleet.wait_until(lambda: fleet.snapshot(4).lost, 3.0, "follower 4 lost")
                last_known = np.array(fleet.snapshot(4).pos_enu_m)
                closest = math.inf
                for _ in range(60):  # 6 s with a vehicle missing
                    await asyncio.sleep(0.1)
                    for s in (1, 2, 3):
                        closest = min(
                            closest, float(np.linalg.norm(np.array(fleet.snapshot(s).pos_enu_m) - last_known))
                        )
                    assert not any(fleet.snapshot(s).lost for s in (1, 2, 3))
                assert closest >= 1.5
                assert all(fleet.snapshot(s).armed and fleet.snapshot(s).relative_alt_m > 3.0 for s in (1, 2, 3))
                holds_before = loop.stats.holds
                lead.proc.kill()
                lead.proc.wait()
                await fleet.wait_until(lambda: fleet.snapshot(1).lost, 3.0, "leader lost")
                await fleet.wait_until(lambda: (_speeds(fleet, [2, 3]) < 0.2).all(), 1.0, "followers hold")
                await asyncio.sleep(1.0)
                assert (_speeds(fleet, [2, 3]) < 0.2).all()
                assert loop.stats.holds > holds_before
                task.cancel()


async def test_kill_needs_confirmation_then_disarms_every_vehicle_in_the_air(capsys: pytest.CaptureFixture[str]):
    with run_sitl(2, "px4,ardupilot") as sitl:
        cfg = FleetConfig(connections=(f"udpin:127.0.0.1:{sitl.gcs_port}",), tlog=False, swarm_origin=ORIGIN)
        async with Fleet(cfg) as fleet:
            ids = await fleet.wait_for_vehicles(2, 10)
            await _airborne(fleet, ids)
            switch = KillSwitch(window_s=1.0)
            # One request: a warning, nothing else, and it lapses.
            assert await confirmed_kill(switch, fleet, fleet.now()) is None
            assert switch.warning(fleet.now())
            await asyncio.sleep(1.5)
            assert not switch.warning(fleet.now())
            assert all(fleet.snapshot(s).armed and fleet.snapshot(s).relative_alt_m > 3.0 for s in ids)
            # A confirmed request: every vehicle force-disarmed in the air, motors off, falling.
            assert await confirmed_kill(switch, fleet, fleet.now()) is None
            await asyncio.sleep(0.3)
            t_kill = fleet.now()
            outcome = await confirmed_kill(switch, fleet, t_kill)
            assert outcome is not None and all(o.ok for o in outcome.values()), outcome
            await fleet.wait_until(lambda: not any(fleet.snapshot(s).armed for s in ids), 2.0, "all disarmed")
            t_disarmed = fleet.now() - t_kill
            await asyncio.sleep(0.5)
            falling = [round(fleet.snapshot(s).vel_enu_mps[2], 2) for s in ids]
            with capsys.disabled():
                print(f"\n  kill: all disarmed {t_disarmed:.2f} s after the confirmation, then {falling} m/s up")
            assert max(falling) < -2.0, falling  # about 0.5 s of free fall, not a controlled descent
