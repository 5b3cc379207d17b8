"""Flying with hands against the SITL: a synthetic operator through the example profile, the
clutch engaged with the hand far from its calibration pose, moved, then released."""

from __future__ import annotations

import asyncio
from pathlib import Path

import numpy as np
import pytest

from groundstation.calibration.mapping import ProfileMapper
from groundstation.calibration.profile import find_profile, load_profile
from groundstation.flight.hand_pilot import HandPilot
from groundstation.flight.loop import SwarmLoop
from groundstation.hands.clutch import Clutch
from groundstation.hands.sources.live_synthetic import SyntheticLiveSource
from groundstation.hands.sources.synthetic import preset
from groundstation.link.fleet import Fleet, FleetConfig
from groundstation.link.frames import Geodetic

from .sitl_process import run_sitl

pytestmark = [pytest.mark.integration, pytest.mark.timeout(200)]
ORIGIN = Geodetic(47.397742, 8.545594, 488.0)


def _speeds(fleet: Fleet, ids: list[int]) -> np.ndarray:
    return np.array([np.linalg.norm(fleet.snapshot(s).vel_enu_mps) for s in ids])


async def test_clutch_engage_is_bumpless_and_release_stops_the_swarm_at_the_reference(
    capsys: pytest.CaptureFixture[str],
):
    profile = load_profile(find_profile("example", Path("/nonexistent")))
    mapper = ProfileMapper(profile)
    with run_sitl(4, "px4") as sitl:
        cfg = FleetConfig(connections=(f"udpin:127.0.0.1:{sitl.gcs_port}",), tlog=False, swarm_origin=ORIGIN)
        async with Fleet(cfg) as fleet:
            ids = await fleet.wait_for_vehicles(4, 10)
            took = await fleet.each(lambda s: fleet.enter_external_control(s, 4.0), ids)
            assert all(o.ok for o in took.values()), took
            # The operator's hand rests 80 mm right of and 40 mm above its calibration pose.
            intent = {"disp": np.array([1.0, 0.0, 0.5, 0.0]), "rate": np.zeros(4)}
            t0 = fleet.now()

            def wanted(t: float) -> tuple[np.ndarray, np.ndarray]:
                return intent["disp"].copy(), intent["rate"].copy()

            source = SyntheticLiveSource(preset("common", rate_hz=60.0), wanted, seed=5, clock=fleet.now)
            clutch = Clutch("key")
            pilot = HandPilot(source, mapper, clutch)
            loop = SwarmLoop(fleet, ids, pilot, leader_config=mapper.leader_config())
            pilot.commander = loop.commander
            await source.start()
            task = asyncio.create_task(loop.run(lambda: False, 120))
            start_pos = np.array(fleet.snapshot(ids[0]).pos_enu_m)
            await asyncio.sleep(2.0)  # released on a visible hand: the reference stays where it is
            held = pilot(fleet.now())
            assert held is not None and held.hold and loop.stats.holds < 10  # only before the first frame
            before = np.array([fleet.snapshot(s).pos_enu_m for s in ids])
            assert float(np.linalg.norm(before[0] - start_pos)) < 0.2
            clutch.key_held = True
            await asyncio.sleep(3.0)
            after = np.array([fleet.snapshot(s).pos_enu_m for s in ids])
            # The leader carries the operator's command; the followers start flocking around it
            # once the swarm is released from hold, which moves them whatever the hand does.
            jump = float(np.linalg.norm(after[0] - before[0]))
            assert pilot.engages == 1
            assert jump < 0.2, (before[0], after[0])
            # The hand sweeps right at 60 mm/s for 3 s: the swarm follows at about 0.75 m/s.
            start = fleet.now()
            base = intent["disp"].copy()

            async def sweep() -> None:
                while fleet.now() - start < 3.0:
                    intent["disp"] = base + np.array([0.75 * (fleet.now() - start), 0.0, 0.0, 0.0])
                    await asyncio.sleep(0.02)

            await sweep()
            moving = _speeds(fleet, ids)
            assert moving[0] > 0.4, moving
            clutch.key_held = False
            t_release = fleet.now()
            await asyncio.sleep(0.1)  # the next frame carries the release
            placed = loop.commander.target.copy()  # where the hand left the reference
            at_release = np.array(fleet.snapshot(ids[0]).pos_enu_m)
            # Let go of on a visible hand: the leader completes the move it was given and stops
            # there; the followers finish flocking around it and stop too.
            await fleet.wait_until(lambda: _speeds(fleet, ids)[0] < 0.2, 2.5, "leader stopped after release")
            stopped = fleet.now() - t_release
            await asyncio.sleep(1.0)
            rest = np.array(fleet.snapshot(ids[0]).pos_enu_m)
            assert np.allclose(loop.commander.target, placed)  # the reference stays put while released
            assert float(np.linalg.norm(rest - placed)) < 0.3, (rest, placed)
            await fleet.wait_until(lambda: (_speeds(fleet, ids) < 0.2).all(), 8.0, "swarm settled after release")
            settled = fleet.now() - t_release
            with capsys.disabled():
                print(f"\n  clutch: engage moved the leader {jump:.3f} m; leader at {moving[0]:.2f} m/s when "
                      f"released {np.linalg.norm(placed - at_release):.2f} m short of the reference; leader "
                      f"< 0.2 m/s {stopped:.2f} s later, {np.linalg.norm(rest - placed):.2f} m from it; all "
                      f"< 0.2 m/s after {settled:.2f} s ({fleet.now() - t0:.0f} s flight)")  # fmt: skip
            task.cancel()
            await source.stop()
