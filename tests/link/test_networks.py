"""Two MAVLink networks on one fleet: the same system id on each is two vehicles, each told
apart by its network, answered on its own connection and logged in its network's tlog."""

from __future__ import annotations

import argparse
import asyncio
import socket
from pathlib import Path

import pytest

from groundstation.link.commands import RetryPolicy
from groundstation.link.config import ConfigError, add_link_arguments, fleet_config
from groundstation.link.fleet import Fleet, FleetConfig
from groundstation.link.ids import label, network_of, sysid_of, vehicle_id
from groundstation.link.streamer import TYPE_MASKS, Setpoint
from groundstation.link.tlog import read_messages

from .fake_vehicle import FakeVehicle

pytestmark = pytest.mark.timeout(60)


def _free_ports(n: int) -> list[int]:
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(n)]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))
        return [int(s.getsockname()[1]) for s in socks]
    finally:
        for s in socks:
            s.close()


def test_vehicle_ids_keep_network_and_system_id():
    assert vehicle_id(0, 17) == 17 and label(17) == "17"
    assert vehicle_id(1, 17) == 273 and (network_of(273), sysid_of(273)) == (1, 17) and label(273) == "1:17"
    assert {vehicle_id(n, s) for n in range(4) for s in range(1, 255)} == set(range(1, 4 * 256)) - {
        n * 256 + k for n in range(4) for k in (0, 255)
    }


async def test_the_same_sysid_on_two_networks_is_two_vehicles(tmp_path: Path):
    p0, p1 = _free_ports(2)
    cfg = FleetConfig(connections=(f"udpin:127.0.0.1:{p0}", f"udpin:127.0.0.1:{p1}"), networks=(0, 1),
                      sessions_dir=tmp_path, policy=RetryPolicy(timeout_s=0.2, retries=3))  # fmt: skip
    acked = {0: [], 1: []}
    a = FakeVehicle(p0, local_ned=(1.0, 0.0, -2.0), on_command=lambda m: acked[0].append(m.command) or [0])
    b = FakeVehicle(p1, local_ned=(7.0, 0.0, -2.0), on_command=lambda m: acked[1].append(m.command) or [0])
    async with Fleet(cfg) as fleet:
        a.start()
        b.start()
        try:
            assert await fleet.wait_for_vehicles(2, 5) == [1, 257]
            assert not [x.text for x in fleet.alerts if "duplicate" in x.text]
            assert fleet.snapshot(1).pos_local_ned_m == pytest.approx((1.0, 0.0, -2.0))
            assert fleet.snapshot(257).pos_local_ned_m == pytest.approx((7.0, 0.0, -2.0))
            await asyncio.sleep(0.3)  # let the discovery set-ups finish
            acked[0].clear()
            acked[1].clear()
            await fleet.arm(257)  # network 1's sysid 1, on network 1's connection only
            assert acked == {0: [], 1: [400]}
            b_long = [m for _, m in b.of_type("COMMAND_LONG") if m.command == 400]
            assert b_long and all(m.target_system == 1 for m in b_long)
            assert not [m for _, m in a.of_type("COMMAND_LONG") if m.command == 400]
            fleet.stream(257)
            fleet.set_setpoint(257, Setpoint("velocity", vel_enu_mps=(0.5, 0.0, 0.0), made_s=fleet.now(), valid_s=5))
            await asyncio.sleep(0.5)
            sps = [m for _, m in b.of_type("SET_POSITION_TARGET_LOCAL_NED")]
            assert len(sps) >= 20 and all(m.target_system == 1 for m in sps)
            assert all(m.type_mask == TYPE_MASKS[("velocity", False)] for m in sps)
            assert not a.of_type("SET_POSITION_TARGET_LOCAL_NED")
        finally:
            await a.stop()
            await b.stop()
    # One tlog per network: each holds its own vehicle's telemetry and nothing of the other's.
    logs = sorted(tmp_path.glob("*.tlog"), key=lambda p: len(p.name))
    assert [p.name.endswith("-net1.tlog") for p in logs] == [False, True]
    for path, x in zip(logs, (1.0, 7.0), strict=True):
        xs = {m.x for m in read_messages(path) if m.get_type() == "LOCAL_POSITION_NED"}
        assert xs == {x}, path


def test_more_networks_from_options_and_fleet_files(tmp_path: Path):
    p = argparse.ArgumentParser()
    add_link_arguments(p)
    cfg = fleet_config(p.parse_args(["--connect", "udpin:0.0.0.0:14550", "--network", "udpin:0.0.0.0:14551",
                                     "--network", "udpin:0.0.0.0:14552"]))  # fmt: skip
    assert cfg.connections == ("udpin:0.0.0.0:14550", "udpin:0.0.0.0:14551", "udpin:0.0.0.0:14552")
    assert cfg.networks == (0, 1, 2)
    path = tmp_path / "fleet.yaml"
    path.write_text("connections: [udpin:0.0.0.0:14550]\nnetworks: [[udpin:0.0.0.0:14560, 'tcp:10.0.0.9:5760']]\n")
    cfg = fleet_config(p.parse_args(["--fleet", str(path)]))
    assert cfg.connections == ("udpin:0.0.0.0:14550", "udpin:0.0.0.0:14560", "tcp:10.0.0.9:5760")
    assert cfg.networks == (0, 1, 1)  # two links to network 1's vehicles
    path.write_text("networks: [udpin:0.0.0.0:14560]\n")
    with pytest.raises(ConfigError) as err:
        fleet_config(p.parse_args(["--fleet", str(path)]))
    assert str(err.value) == f"{path}: 'networks' must be a list of non-empty lists of connection strings"
    with pytest.raises(ValueError, match="networks: 1 given for 2 connections"):
        FleetConfig(connections=("udpin:0.0.0.0:14550", "udpin:0.0.0.0:14551"), networks=(1,))
