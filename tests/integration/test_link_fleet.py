"""The fleet link against the real SITL over UDP on 127.0.0.1, both flavours.

Discovery on one shared GCS port and on per-vehicle API ports, per-vehicle results of fleet
operations, commands that reach only their target, the shared ENU frame across different
homes, link loss, setpoint rates, tlog and signing.
"""

from __future__ import annotations

import asyncio
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from groundstation.link.fleet import Fleet, FleetConfig
from groundstation.link.frames import Geodetic
from groundstation.link.mav import signing_key
from groundstation.link.streamer import Setpoint

from .sitl_process import run_sitl

pytestmark = [pytest.mark.integration, pytest.mark.timeout(120)]

SITL_ORIGIN = Geodetic(47.397742, 8.545594, 488.0)  # the SITL's default origin = vehicle 1's home


def _config(*urls: str, **kw) -> FleetConfig:  # type: ignore[no-untyped-def]
    kw.setdefault("tlog", False)
    return FleetConfig(connections=urls, **kw)


async def test_eight_vehicles_on_one_gcs_port_and_on_their_own_ports():
    with run_sitl(8, "px4,ardupilot") as sitl:
        async with Fleet(_config(f"udpin:127.0.0.1:{sitl.gcs_port}")) as shared:
            ids = await shared.wait_for_vehicles(8, 10)
            assert ids == list(range(1, 9))
            assert [s.autopilot for s in shared.snapshots()] == ["px4", "ardupilot"] * 4
            assert {s.link for s in shared.snapshots()} == {f"udpin:127.0.0.1:{sitl.gcs_port}"}
        urls = [f"udpin:127.0.0.1:{sitl.api_base_port + i}" for i in range(8)]
        async with Fleet(_config(*urls)) as own:
            assert await own.wait_for_vehicles(8, 10) == list(range(1, 9))
            assert [s.link for s in own.snapshots()] == urls  # vehicle i on port base + i


async def test_fleet_operations_return_a_result_per_vehicle():
    with run_sitl(8, "px4,ardupilot", speed=2.0) as sitl:
        async with Fleet(_config(f"udpin:127.0.0.1:{sitl.gcs_port}")) as fleet:
            await fleet.wait_for_vehicles(8, 10)
            await fleet.set_mode(3, "LAND")  # PX4 refuses to arm in Land
            armed = await fleet.each(fleet.arm)
            assert [armed[s].ok for s in range(1, 9)] == [True, True, False, True, True, True, True, True]
            assert "TEMPORARILY_REJECTED" in armed[3].error
            await fleet.set_mode(3, "HOLD")
            took = await fleet.each(lambda s: fleet.takeoff(s, 3.0))
            assert all(o.ok for o in took.values()), took
            await fleet.wait_until(lambda: all(s.relative_alt_m > 2.7 for s in fleet.snapshots()), 20, "airborne")
            landed = await fleet.each(fleet.land)
            assert all(o.ok for o in landed.values())
            await fleet.wait_until(lambda: all(s.landed_state == "on_ground" for s in fleet.snapshots()), 30,
                                   "on the ground")  # fmt: skip
            killed = await fleet.each(fleet.kill)
            assert all(o.ok for o in killed.values())
            await fleet.wait_until(lambda: not any(s.armed for s in fleet.snapshots()), 5, "disarmed")


async def test_a_command_for_sysid_3_changes_no_other_vehicle():
    with run_sitl(8, "px4,ardupilot") as sitl:
        async with Fleet(_config(f"udpin:127.0.0.1:{sitl.gcs_port}")) as fleet:
            await fleet.wait_for_vehicles(8, 10)
            before = {s.sysid: (s.mode, s.armed) for s in fleet.snapshots()}
            await fleet.set_mode(3, "TAKEOFF")
            await fleet.arm(3)
            await fleet.wait_until(lambda: fleet.snapshot(3).relative_alt_m > 1.0, 10, "vehicle 3 climbing")
            await asyncio.sleep(1.5)
            for s in fleet.snapshots():
                if s.sysid == 3:
                    assert s.armed and s.mode in ("TAKEOFF", "HOLD")
                else:
                    assert (s.mode, s.armed) == before[s.sysid], s.sysid
                    assert abs(s.relative_alt_m) < 0.05


async def test_vehicles_with_different_homes_on_two_networks_line_up_in_the_shared_frame(tmp_path: Path):
    """Two MAVLink networks of three (system ids 1-3 on each, on GCS ports of their own): six
    vehicles, each flown to its own place, which a setpoint sent on the wrong network or to the
    wrong system id would miss."""
    summary = tmp_path / "summary.json"
    with run_sitl(6, "px4,ardupilot", speed=2.0, extra=["--spacing", "4"], summary=summary, network_size=3) as sitl:
        async with Fleet(_config(*sitl.connections, networks=(0, 1), swarm_origin=SITL_ORIGIN)) as fleet:
            ids = await fleet.wait_for_vehicles(6, 10)
            assert ids == [1, 2, 3, 257, 258, 259]
            homes = {s.home for s in fleet.snapshots()}
            assert len(homes) == 6  # six different homes, six different LOCAL_NED origins
            results = await fleet.each(lambda s: fleet.enter_external_control(s, 4.0))
            assert all(o.ok for o in results.values()), results
            targets = {s: (-5.0 + 2.0 * k, 12.0, 6.0) for k, s in enumerate(ids)}  # a line, 2 m apart
            t_end = fleet.now() + 14.0
            while fleet.now() < t_end:
                for s, target in targets.items():
                    fleet.set_setpoint(s, Setpoint("position", pos_enu_m=target, made_s=fleet.now()))
                await asyncio.sleep(0.1)
            for snap in fleet.snapshots():
                assert math.dist(snap.pos_enu_m, targets[snap.sysid]) < 0.3, snap.sysid
            sitl.proc.terminate()
            sitl.proc.wait(10)
    truth = json.loads(summary.read_text())["vehicles"]
    assert [(v["network"], v["sysid"]) for v in truth] == [(0, 1), (0, 2), (0, 3), (1, 1), (1, 2), (1, 3)]
    for v in truth:  # the simulator's own ground truth, ENU about the same origin
        assert math.dist(v["pos_enu_m"], targets[256 * v["network"] + v["sysid"]]) < 0.3, v


async def test_a_cut_vehicle_is_marked_lost_within_3s_and_the_others_are_not():
    with run_sitl(5, "px4,ardupilot") as main:
        extra = ["--sysid-start", "6", "--gcs-port", str(main.gcs_port)]
        with run_sitl(1, "px4", extra=extra) as lone:
            async with Fleet(_config(f"udpin:127.0.0.1:{main.gcs_port}")) as fleet:
                await fleet.wait_for_vehicles(6, 10)
                lone.proc.kill()
                lone.proc.wait()
                t_cut = fleet.now()
                await fleet.wait_until(lambda: fleet.snapshot(6).lost, 3.0, "vehicle 6 lost")
                took = fleet.now() - t_cut
                await asyncio.sleep(1.0)
                assert [s.lost for s in fleet.snapshots()] == [False] * 5 + [True]
                assert any(a.sysid == 6 and "lost" in a.text for a in fleet.alerts)
                assert took < 3.0
                assert all(s.heartbeat_age_s < 1.5 for s in fleet.snapshots()[:5])


async def test_sixteen_vehicles_get_setpoints_at_48hz_or_more(tmp_path: Path):
    summary = tmp_path / "summary.json"
    with run_sitl(16, "px4,ardupilot", summary=summary) as sitl:
        async with Fleet(_config(f"udpin:127.0.0.1:{sitl.gcs_port}")) as fleet:
            ids = await fleet.wait_for_vehicles(16, 15)
            for s in ids:
                fleet.stream(s)
            await asyncio.sleep(6.0)
            late = fleet.stats.stream_late_s / max(fleet.stats.stream_ticks, 1)
            sitl.proc.terminate()
            sitl.proc.wait(10)
    rates = [v["setpoint_rate_hz"] for v in json.loads(summary.read_text())["vehicles"]]
    assert len(rates) == 16 and min(rates) >= 48.0, rates
    assert late < 0.005  # mean lateness of the 50 Hz stream ticks


async def test_session_tlog_is_readable_by_mavlogdump(tmp_path: Path):
    with run_sitl(2, "px4,ardupilot") as sitl:
        cfg = _config(f"udpin:127.0.0.1:{sitl.gcs_port}", tlog=True, sessions_dir=tmp_path)
        async with Fleet(cfg) as fleet:
            await fleet.wait_for_vehicles(2, 10)
            fleet.stream(1)
            await asyncio.sleep(2.0)
            path = fleet.tlog.path if fleet.tlog else None
    assert path is not None and path.parent == tmp_path and path.suffix == ".tlog"
    tool = Path(sys.executable).parent / "mavlogdump.py"
    out = subprocess.run([sys.executable, str(tool), "--show-source", "--types",
                          "HEARTBEAT,SET_POSITION_TARGET_LOCAL_NED", str(path)],
                         capture_output=True, text=True, timeout=60)  # fmt: skip
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    received = [ln for ln in lines if "HEARTBEAT" in ln and "srcSystem=1 " in ln]
    sent_hb = [ln for ln in lines if "HEARTBEAT" in ln and "srcSystem=255" in ln]
    sent_sp = [ln for ln in lines if "SET_POSITION_TARGET_LOCAL_NED" in ln and "srcSystem=255" in ln]
    assert received and sent_hb and len(sent_sp) > 50


async def test_signing_only_the_key_holder_commands():
    key = "swarm secret"
    with run_sitl(2, "px4,ardupilot", extra=["--signing-key", key]) as sitl:
        url = f"udpin:127.0.0.1:{sitl.gcs_port}"
        async with Fleet(_config(url, signing_key=signing_key(key))) as fleet:
            await fleet.wait_for_vehicles(2, 10)
            await fleet.arm(1)
            await fleet.wait_until(lambda: fleet.snapshot(1).armed, 3, "armed by the key holder")
            await fleet.disarm(1)
            await fleet.wait_until(lambda: not fleet.snapshot(1).armed, 3, "disarmed")
        async with Fleet(_config(url)) as unsigned:  # sees the vehicles, cannot command them
            await unsigned.wait_for_vehicles(2, 10)
            outcome = await unsigned.each(unsigned.arm)
            assert not outcome[1].ok and not outcome[2].ok
            assert all("no COMMAND_ACK" in o.error for o in outcome.values())
            assert not any(s.armed for s in unsigned.snapshots())
        async with Fleet(_config(url, signing_key=signing_key("wrong"))) as intruder:
            await asyncio.sleep(2.0)
            assert intruder.vehicles == {}  # every vehicle message fails the signature check
            assert intruder.connections[0].counters.rx_bad_signature > 5


async def test_parameters_read_and_set_with_each_flavours_encoding():
    with run_sitl(2, "px4,ardupilot") as sitl:
        async with Fleet(_config(f"udpin:127.0.0.1:{sitl.gcs_port}")) as fleet:
            await fleet.wait_for_vehicles(2, 10)
            assert await fleet.get_param(1, "NAV_DLL_ACT") == (0.0, 6)  # PX4 INT32, byte-wise
            assert await fleet.set_param(1, "NAV_DLL_ACT", 2) == 2.0
            assert await fleet.get_param(2, "FS_GCS_ENABLE") == (0.0, 2)  # ArduPilot INT8, cast
            assert await fleet.set_param(2, "FS_GCS_ENABLE", 5) == 5.0
            assert await fleet.set_param(1, "MIS_TAKEOFF_ALT", 7.5) == 7.5
            from groundstation.link.commands import LinkCommandError

            with pytest.raises(LinkCommandError, match=r"kept 7\.5"):
                await fleet.set_param(1, "MIS_TAKEOFF_ALT", 5000.0)  # out of range: refused
            with pytest.raises(LinkCommandError, match="no PARAM_VALUE"):
                await fleet.get_param(1, "NO_SUCH_PARAM")
