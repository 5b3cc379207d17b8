"""Hostile MAVLink over real UDP on 127.0.0.1: into the simulator's ports and into gs's.

Datagrams come from hypothesis (derandomised, a fixed count): random bytes, broken command
frames (bad CRC, lying length, bad magic, unknown flags, stubs) and unknown message ids.
Nothing may crash or hang, every datagram is counted as refused, the vehicles stay disarmed
in their mode, and good traffic still works afterwards.
"""

from __future__ import annotations

import asyncio
import json
import socket
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from groundstation.link.fleet import Fleet, FleetConfig
from tests.mavlink_fuzz import arm_payload, broken, mode_payload, unknown_id_frames

from .harness import Gcs
from .sitl_process import run_sitl

pytestmark = [pytest.mark.integration, pytest.mark.timeout(120)]

HOSTILE = st.one_of(
    st.binary(min_size=1, max_size=600),
    broken(arm_payload()).filter(lambda b: b.fault != "garbage-signature").map(lambda b: b.data),
    broken(mode_payload()).filter(lambda b: b.fault != "garbage-signature").map(lambda b: b.data),
    unknown_id_frames(),
)


def hostile_datagrams(count: int) -> list[bytes]:
    out: list[bytes] = []

    @settings(max_examples=count, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])  # fmt: skip
    @given(HOSTILE)
    def collect(data: bytes) -> None:
        out.append(data)

    collect()
    return out


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_lockstep_sitl_counts_hostile_datagrams_and_stays_put(autopilot: str):
    g = Gcs(drones=1, autopilot=autopilot)
    try:
        g.step(0.5)
        v = g.vehicle()
        mode = v.mode_name
        counters = g.fleet.links[0][0].counters
        datagrams = hostile_datagrams(300)
        t0 = time.monotonic()
        for k in range(0, len(datagrams), 20):  # 20 datagrams per simulation frame
            for data in datagrams[k : k + 20]:
                g.send_raw(data)
            g.step()
        g.step(0.1)
        assert time.monotonic() - t0 < 30
        assert counters.rx_datagrams == len(datagrams) and counters.rx_messages == 0
        assert counters.rx_dropped >= len(datagrams)
        assert g.fleet.handler_errors == 0 and g.fleet.commands_received == 0
        assert not v.armed and v.mode_name == mode
        assert g.result(512, 148) == 0  # and still answers a good command
    finally:
        g.close()


async def test_sitl_process_and_gs_both_refuse_and_count_hostile_datagrams(tmp_path: Path):
    summary = tmp_path / "summary.json"
    datagrams = hostile_datagrams(200)
    attacker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    attacker.bind(("127.0.0.1", 0))
    try:
        with run_sitl(2, "px4,ardupilot", summary=summary) as sitl:
            gs_port = sitl.gcs_port
            async with Fleet(FleetConfig(connections=(f"udpin:127.0.0.1:{gs_port}",), tlog=False)) as fleet:
                await fleet.wait_for_vehicles(2, 10)
                modes = {s.sysid: s.mode for s in fleet.snapshots()}
                conn = fleet.connections[0]
                before = conn.counters.rx_dropped
                t0 = time.monotonic()
                for data in datagrams:  # each one to both vehicles and to gs
                    for sysid in (1, 2):
                        addr = fleet.vehicles[sysid].addr
                        assert addr is not None
                        attacker.sendto(data, addr)
                    attacker.sendto(data, ("127.0.0.1", gs_port))
                    await asyncio.sleep(0.002)
                await asyncio.sleep(0.5)
                elapsed = time.monotonic() - t0
                assert conn.counters.rx_dropped - before >= len(datagrams)
                snaps = {s.sysid: s for s in fleet.snapshots()}
                assert all(not s.armed and not s.lost and s.mode == modes[s.sysid] for s in snaps.values())
                assert list(snaps) == [1, 2] and not fleet.alerts
                await fleet.arm(1)  # good commands still get through
                await fleet.wait_until(lambda: fleet.snapshot(1).armed, 3, "armed")
                await fleet.disarm(1)
                await fleet.wait_until(lambda: not fleet.snapshot(1).armed, 3, "disarmed")
                gs_dropped = conn.counters.rx_dropped - before
        truth = json.loads(summary.read_text())
    finally:
        attacker.close()
    links = truth["links"]
    sitl_dropped = links["rx_bad"] + links["rx_unknown"] + links["rx_bad_signature"] + links["rx_unsigned"]
    assert sitl_dropped >= 2 * len(datagrams)
    assert truth["handler_errors"] == 0 and all(not v["armed"] for v in truth["vehicles"])
    print(f"hostile over UDP: {len(datagrams)} datagrams x 2 vehicles + gs in {elapsed:.2f} s; "
          f"SITL refused {sitl_dropped}, gs refused {gs_dropped}")  # fmt: skip
