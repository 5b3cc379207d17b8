"""Flights through the fault proxy against the SITL: a follower cut off, the leader cut off, and a
whole course on lossy, slow links. The SITL's summary (its collision ground truth) is read after
it exits; gs's side is measured from its own telemetry."""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from groundstation.flight import sitl_launch
from groundstation.flight.loop import SwarmLoop
from groundstation.flight.sitl_launch import SITL_ORIGIN, SitlLaunch, free_udp_block, launch_sitl
from groundstation.link.fleet import Fleet, FleetConfig
from groundstation.swarm.leader import DofCommand
from tools.faultproxy import TO_GS, TO_VEHICLE, FaultPlan, FaultProxy, Faults

pytestmark = [pytest.mark.integration]


@dataclass
class Rig:
    launch: SitlLaunch
    proxy: FaultProxy
    connection: str

    def summary(self) -> dict[str, Any]:
        """The SITL's ground truth; stops it first."""
        self.launch.stop()
        return json.loads(self.launch.summary_path.read_text())


@contextlib.contextmanager
def sitl_through_proxy(drones: int, autopilot: str, plan: FaultPlan, world: Path | None = None) -> Iterator[Rig]:
    """The SITL on free loopback ports, its vehicles sending to the proxy, the proxy forwarding
    to a port of gs's own."""
    launch = launch_sitl(drones, autopilot, 1.0, world, pin=False)
    try:
        gs_port = free_udp_block(1)
        with FaultProxy(("127.0.0.1", launch.gcs_port), ("127.0.0.1", gs_port), plan, max_runtime_s=400) as proxy:
            yield Rig(launch, proxy, f"udpin:127.0.0.1:{gs_port}")
    finally:
        launch.stop()


def _speeds(fleet: Fleet, ids: list[int]) -> np.ndarray:
    return np.array([np.linalg.norm(fleet.snapshot(s).vel_enu_mps[:2]) for s in ids])


def _pos(fleet: Fleet, s: int) -> np.ndarray:
    return np.array(fleet.snapshot(s).pos_enu_m)


async def _airborne(fleet: Fleet, ids: list[int], altitude_m: float = 4.0) -> None:
    took = await fleet.each(lambda s: fleet.enter_external_control(s, altitude_m), ids)
    assert all(o.ok for o in took.values()), took


def _drone_hits(summary: dict[str, Any]) -> list[dict[str, Any]]:
    return [e for e in summary["collisions"]["events"] if e["kind"] == "drone"]


class Pilot:
    """North at ``north_mps`` (x 2 m/s per DoF unit) while ``moving``; a hover otherwise."""

    def __init__(self) -> None:
        self.north = 0.0

    def __call__(self, now: float) -> DofCommand:
        return DofCommand(y=self.north / 2.0, t_s=now)


@pytest.mark.timeout(120)
@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
async def test_a_partitioned_follower_fails_safe_is_avoided_and_rejoins(
    autopilot: str, capsys: pytest.CaptureFixture[str]
):
    with sitl_through_proxy(4, autopilot, FaultPlan(21)) as rig:
        cfg = FleetConfig(connections=(rig.connection,), tlog=False, swarm_origin=SITL_ORIGIN)
        async with Fleet(cfg) as fleet:
            ids = await fleet.wait_for_vehicles(4, 15)
            await _airborne(fleet, ids)
            pilot = Pilot()
            loop = SwarmLoop(fleet, ids, pilot)
            task = asyncio.create_task(loop.run(lambda: False, 100))
            await asyncio.sleep(4.0)  # the flock forms about the leader
            # Cut the follower furthest north, then fly the swarm north across where it was.
            lead = _pos(fleet, ids[0])
            cut = max(ids[1:], key=lambda s: _pos(fleet, s)[1] - lead[1])
            k_cut = ids.index(cut)
            others = [s for s in ids if s != cut]
            alerts_at = len(fleet.alerts)
            t_cut = fleet.now()
            rig.proxy.partition(cut, 5.0)
            pilot.north = 0.5
            t_out = t_lost = math.nan
            closest = closest_pair = math.inf
            modes: list[tuple[float, str]] = []
            trace = []
            while fleet.now() - t_cut < 14.0:
                await asyncio.sleep(0.05)
                t = fleet.now() - t_cut
                snap = fleet.snapshot(cut)
                out = bool(loop._positions()[2][k_cut])
                if out and math.isnan(t_out):
                    t_out = t
                if snap.lost and math.isnan(t_lost):
                    t_lost = t
                if t > 5.0 and not snap.lost and (not modes or modes[-1][1] != snap.mode):
                    modes.append((round(t, 2), snap.mode))
                p = {s: _pos(fleet, s) for s in ids}  # the cut one: where it was last heard of
                closest = min(closest, *(float(np.linalg.norm(p[s] - p[cut])) for s in others))
                closest_pair = min(closest_pair, *(float(np.linalg.norm(p[a] - p[b]))
                                                   for a in others for b in others if a < b))  # fmt: skip
                trace.append((round(t, 2), snap.lost, out, snap.mode, np.round(p[cut], 1).tolist()))
                assert not any(fleet.snapshot(s).lost for s in others)
            texts = [(round(a.t_s - t_cut, 2), a.text) for a in fleet.alerts[alerts_at:] if a.sysid == cut]
            still_out = bool(loop._positions()[2][k_cut])
            pilot.north = 0.0
            task.cancel()
            counts = rig.proxy.counters(None, cut)
            summary = rig.summary()
            with capsys.disabled():
                print(f"\n  {autopilot} follower {cut} cut for 5 s: out of the swarm after {t_out:.2f} s, marked lost "
                      f"after {t_lost:.2f} s; modes after the cut {modes}; still out at 14 s: {still_out}; "
                      f"others' closest approach to it {closest:.2f} m, to each other {closest_pair:.2f} m; "
                      f"drone hits {len(_drone_hits(summary))}; proxy dropped {counts.partitioned}; "
                      f"alerts {texts}")  # fmt: skip
            # gs: out of the swarm at once (stale position), marked lost on the heartbeat timeout,
            # and regained when the link heals.
            assert t_out <= 1.5 and t_lost <= 4.0, (t_out, t_lost)
            assert texts and texts[0][1].startswith("link lost"), texts
            assert any(t.startswith("link regained") and 5.0 <= at <= 8.0 for at, t in texts), texts
            # The vehicle: its own failsafe. PX4 holds after COM_OF_LOSS_T (1 s) and returns after
            # COM_FAIL_ACT_T (5 s) in Hold (COM_OBL_RC_ACT 0 is Position, Return without RC); gs never
            # switches it back to offboard, so it stays out. ArduPilot flies its last velocity for
            # GUID_TIMEOUT (3 s), brakes and hovers in GUIDED: it is still under external control
            # and rejoins the flock once its telemetry is back.
            if autopilot == "px4":
                assert modes[0][1] == "HOLD" and "RTL" in [m for _, m in modes], modes
                assert "OFFBOARD" not in [m for _, m in modes] and still_out
            else:
                assert [m for _, m in modes] == ["GUIDED"] and not still_out
            assert closest >= 1.5 and closest_pair >= 1.5, (closest, closest_pair)
            assert _drone_hits(summary) == []
            both = [rig.proxy.counters(d, cut).partitioned for d in (TO_GS, TO_VEHICLE)]
            assert min(both) > 0 and all(rig.proxy.counters(None, s).partitioned == 0 for s in others)


@pytest.mark.timeout(90)
async def test_a_partitioned_leader_holds_the_swarm(capsys: pytest.CaptureFixture[str]):
    with sitl_through_proxy(4, "px4", FaultPlan(22)) as rig:
        cfg = FleetConfig(connections=(rig.connection,), tlog=False, swarm_origin=SITL_ORIGIN)
        async with Fleet(cfg) as fleet:
            ids = await fleet.wait_for_vehicles(4, 15)
            await _airborne(fleet, ids)
            pilot = Pilot()
            loop = SwarmLoop(fleet, ids, pilot)
            task = asyncio.create_task(loop.run(lambda: False, 100))
            pilot.north = 1.0
            await asyncio.sleep(6.0)  # the flock is under way
            followers = ids[1:]
            moving = _speeds(fleet, followers)
            assert moving.min() > 0.5, moving
            holds_before = loop.stats.holds
            t_cut = fleet.now()
            rig.proxy.partition(ids[0], 5.0)
            t_out = t_hold = math.nan
            worst_after_hold = drift = 0.0
            held_at = np.zeros((len(followers), 3))
            modes: list[tuple[float, str]] = []
            while fleet.now() - t_cut < 12.0:
                await asyncio.sleep(0.02)
                t = fleet.now() - t_cut
                if math.isnan(t_out) and loop._positions()[2][0]:
                    t_out = t
                speeds = _speeds(fleet, followers)
                where = np.array([_pos(fleet, s) for s in followers])
                if math.isnan(t_hold):
                    if (speeds < 0.2).all():
                        t_hold, held_at = t, where
                else:
                    worst_after_hold = max(worst_after_hold, float(speeds.max()))
                    drift = max(drift, float(np.linalg.norm((where - held_at)[:, :2], axis=1).max()))
                snap = fleet.snapshot(ids[0])
                if t > 5.0 and not snap.lost and (not modes or modes[-1][1] != snap.mode):
                    modes.append((round(t, 2), snap.mode))
            task.cancel()
            summary = rig.summary()
            with capsys.disabled():
                print(f"\n  leader cut for 5 s at {moving.round(2).tolist()} m/s: out after {t_out:.2f} s, followers "
                      f"under 0.2 m/s after {t_hold:.2f} s, then at most {worst_after_hold:.2f} m/s and "
                      f"{drift:.2f} m from there until 12 s; "
                      f"leader modes after the cut {modes}; holds {loop.stats.holds - holds_before}; "
                      f"drone hits {len(_drone_hits(summary))}")  # fmt: skip
            assert t_out <= 1.0, t_out  # a stale position, not the 2.5 s heartbeat timeout
            assert t_hold - t_out <= 1.0, (t_out, t_hold)
            # Held through the cut, and after it: the leader's own failsafe (Hold, then Return) is not
            # external control, so the swarm does not follow it home.
            assert worst_after_hold < 0.5 and drift < 1.0, (worst_after_hold, drift)
            assert "RTL" in [m for _, m in modes], modes
            assert loop.stats.holds - holds_before > 0.8 * 50 * (12.0 - t_out)
            assert _drone_hits(summary) == []


@dataclass
class ProxiedLaunch(SitlLaunch):
    """The SITL's launch as gs fly sees it: its connection is the proxy's far side."""

    proxy: FaultProxy | None = None

    def stop(self) -> None:
        super().stop()
        if self.proxy is not None:
            self.proxy.stop()


@pytest.mark.timeout(240)
async def test_a_course_on_lossy_slow_links(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]):
    """gs fly (the whole flight: discovery, take-off, the course, landing) with 30% loss and
    100 ms delay on every link in both directions."""
    from groundstation.flight import fly as fly_module

    plan = FaultPlan(23, {(None, None): Faults(loss=0.3, delay_s=0.1)})
    launched: list[ProxiedLaunch] = []

    def through_proxy(drones: int, autopilot: str = "px4", speed: float = 1.0, world: Path | None = None,
                      extra: list[str] | None = None, summary: Path | None = None,
                      pin: bool = True, api_streams: bool = True) -> SitlLaunch:  # fmt: skip
        real = launch_sitl(drones, autopilot, speed, world, extra, summary, pin=False, api_streams=api_streams)
        gs_port = free_udp_block(1)
        proxy = FaultProxy(("127.0.0.1", real.gcs_port), ("127.0.0.1", gs_port), plan, max_runtime_s=300).start()
        launch = ProxiedLaunch(real.proc, gs_port, real.api_base_port, real.summary_path, proxy)
        launched.append(launch)
        return launch

    monkeypatch.setattr(sitl_launch, "launch_sitl", through_proxy)
    args = argparse.Namespace(sitl=4, autopilot="px4", sitl_speed=1.0, course="gates4", duration=None, timeout=150.0,
                              no_tlog=True, sessions_dir=None, connect=None, drones=0)  # fmt: skip
    try:
        report = await fly_module.fly(args)
    finally:
        for launch in launched:
            launch.stop()
    proxy = launched[0].proxy
    assert proxy is not None
    up, down = proxy.counters(TO_GS), proxy.counters(TO_VEHICLE)
    with capsys.disabled():
        print(f"\n  course at 30% loss, 100 ms: completed {report['course']['completed']} in "
              f"{report['course']['time_s']} s (flight {report['flight_s']} s, run {report['duration_s']} s); "
              f"gs collisions {report['collisions']}; SITL {report['sitl_collisions']}; min separation "
              f"{report['min_separation_m']} m; holds {report['loop']['holds']}; link lost events "
              f"{[v['link_lost_events'] for v in report['vehicles']]}; packet loss seen by gs "
              f"{[v.get('packet_loss') for v in report['vehicles']]}; proxy to gs {up.lost}/{up.datagrams} lost, "
              f"to vehicles {down.lost}/{down.datagrams} lost")  # fmt: skip
    assert report["sitl_collisions"]["drone_drone"] == 0 and report["collisions"]["drone_drone"] == 0
    assert report["course"]["completed"], report["course"]
    assert report["min_separation_m"] >= 1.2  # d_min 1.5 m; gs sees positions 100 ms late and commands land 100 ms late
    assert all(v["landed"] and not v["armed_at_end"] for v in report["vehicles"])
    # The proxy did what it was told, and the report shows the degraded links as gs measured them.
    for c in (up, down):
        assert abs(c.lost / c.datagrams - 0.3) < 4.5 * math.sqrt(0.21 / c.datagrams), c
        assert c.delayed == c.datagrams - c.lost
    assert all(0.18 <= v["packet_loss"] <= 0.42 for v in report["vehicles"]), report["vehicles"]
