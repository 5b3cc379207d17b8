"""Longer scenarios in lockstep over UDP: a 60 s four-vehicle flight and ground-truth collisions."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from sitl.world import parse_world

from .harness import POS_ONLY, Gcs

POS_VEL_ACC = 0b110000000000  # position, velocity and acceleration; yaw and yaw rate ignored

pytestmark = pytest.mark.integration


def test_sixty_seconds_of_four_vehicles_in_lockstep(capsys):
    g = Gcs(drones=4, autopilot="px4,ardupilot", spacing_m=4.0)
    try:
        wall0 = time.perf_counter()
        for sysid in (1, 3):
            g.vehicle(sysid).params.set("MIS_TAKEOFF_ALT", 5.0)
            assert g.result(400, 1, sysid=sysid) == 0
            assert g.result(22, math.nan, 0, 0, math.nan, math.nan, math.nan, math.nan, sysid=sysid) == 0
        for sysid in (2, 4):
            assert g.result(176, 1, 4, sysid=sysid) == 0
            assert g.result(400, 1, sysid=sysid) == 0
            assert g.result(22, 0, 0, 0, 0, 0, 0, 5.0, sysid=sysid) == 0
        g.step(8.0)
        # Each vehicle flies a 6 m circle about its own home for the rest of the minute.
        started = {1: False, 3: False}
        errors = []
        while g.sim.t_s < 60.0:
            t = g.sim.t_s
            for sysid in (1, 2, 3, 4):
                a = 0.5 * (t - 8.0)
                pos = (6.0 * math.cos(a) - 6.0, 6.0 * math.sin(a), -5.0)
                vel = (-3.0 * math.sin(a), 3.0 * math.cos(a), 0.0)  # feed-forward along the circle
                acc = (-1.5 * math.cos(a), -1.5 * math.sin(a), 0.0)  # centripetal, v^2 / r
                g.local_target(type_mask=POS_VEL_ACC, pos=pos, vel=vel, acc=acc, sysid=sysid)
            g.step(0.02)  # 50 Hz setpoints, as the ground station streams them
            for sysid in (1, 3):
                if not started[sysid] and g.sim.t_s > 9.5:
                    started[sysid] = g.result(176, 1, 6, 0, sysid=sysid) == 0
            if g.sim.t_s > 20.0:
                a = 0.5 * (g.sim.t_s - 8.0)
                now_target = np.array([6.0 * math.cos(a) - 6.0, 6.0 * math.sin(a), -5.0])
                for sysid in (1, 2, 3, 4):
                    local = g.sim.world_to_local(sysid - 1, g.vehicle(sysid).pos)
                    errors.append(float(np.linalg.norm(local - now_target)))
        wall = time.perf_counter() - wall0
        assert all(started.values())
        # Against the moving point itself. Aerodynamic drag (1.2 N at 3 m/s) is not fed forward,
        # so the position loop trails by about drag / (m * Kp_vel * Kp_pos) = 0.7 m.
        assert max(errors) < 0.8
        assert float(np.mean(errors)) < 0.7
        assert not g.sim.collisions.events
        with capsys.disabled():
            print(f"\n  60 s simulated, 4 vehicles, lockstep over UDP: {wall:.2f} s wall")
    finally:
        g.close()


def test_collisions_are_ground_truth_reported_by_statustext():
    g = Gcs(drones=2, autopilot="px4", spacing_m=6.0)
    g.sim.collisions = type(g.sim.collisions)(
        parse_world(
            {"obstacles": [{"type": "box", "name": "pillar", "center": [0, 6, 2], "size": [1, 1, 6]}]}, "w.yaml"
        ),
        g.sim.airframe.collision_radius_m,
        g.sim.airframe.hard_landing_speed_mps,
    )
    try:
        for sysid in (1, 2):
            g.takeoff_px4(3.0, sysid=sysid)
        # Vehicle 1 (home 0,0) flies north into the pillar 6 m ahead; vehicle 2 (home 0 N, 6 E) comes west.
        g.stream_target(1.2, 10, type_mask=POS_ONLY, pos=(0.0, 0.0, -3.0), sysid=1)
        assert g.result(176, 1, 6, 0, sysid=1) == 0
        g.stream_target(6.0, 10, type_mask=POS_ONLY, pos=(10.0, 0.0, -3.0), sysid=1)
        texts = g.texts(1)
        assert any(t.startswith("Collision with pillar") for t in texts), texts
        kinds = [(e.kind, e.vehicle, e.other) for e in g.sim.collisions.events]
        assert ("obstacle", 0, "pillar") in kinds
        # Force-disarm vehicle 2 at altitude: it falls and lands hard.
        assert g.result(400, 0, 21196, sysid=2) == 0
        g.step(3.0)
        assert any(e.kind == "hard_landing" and e.vehicle == 1 for e in g.sim.collisions.events)
        assert any(t.startswith("Hard landing") for t in g.texts(2))
    finally:
        g.close()
