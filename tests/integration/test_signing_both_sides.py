"""Signing over real UDP: a SITL process and gs share a key; an attacker on 127.0.0.1 has none.

The attacker sends unsigned, wrong-key and replayed packets (replays are real packets the
two sides exchanged, captured on gs's socket) to the vehicle and to gs. Both refuse them
and count each kind; the vehicle is never armed by the attacker, and gs's picture of it
never changes.
"""

from __future__ import annotations

import asyncio
import hashlib
import json
import socket
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink

from groundstation.link.fleet import Fleet, FleetConfig
from groundstation.link.mav import signing_key
from groundstation.link.transport import Address
from sitl.udp import signing_timestamp

from .sitl_process import run_sitl

pytestmark = [pytest.mark.integration, pytest.mark.timeout(120)]

PASSPHRASE = "swarm secret"


def _wrong_signer(sysid: int, compid: int) -> mavlink.MAVLink:
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.signing.secret_key = hashlib.sha256(b"guess").digest()
    mav.signing.sign_outgoing = True
    mav.signing.timestamp = signing_timestamp()
    return mav


async def test_both_sides_refuse_and_count_unsigned_wrong_key_and_replayed(tmp_path: Path):
    summary = tmp_path / "summary.json"
    attacker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    attacker.bind(("127.0.0.1", 0))
    key = signing_key(PASSPHRASE)
    try:
        with run_sitl(1, "px4", extra=["--signing-key", PASSPHRASE], summary=summary) as sitl:
            config = FleetConfig(connections=(f"udpin:127.0.0.1:{sitl.gcs_port}",), tlog=False, signing_key=key)
            async with Fleet(config) as fleet:
                conn = fleet.connections[0]
                sent: list[bytes] = []  # what gs sends, as a sniffer on the link would see it
                heard: list[bytes] = []  # what the vehicle sends
                write, read = conn.transport.write, conn.transport.read

                def sniff_write(data: bytes, addr: Address) -> None:
                    sent.append(data)
                    write(data, addr)

                def sniff_read() -> list[tuple[bytes, Address]]:
                    got = read()
                    heard.extend(d for d, _ in got)
                    return got

                conn.transport.write = sniff_write  # type: ignore[method-assign]
                conn.transport.read = sniff_read  # type: ignore[method-assign]
                await fleet.wait_for_vehicles(1, 10)
                vehicle = fleet.vehicles[1].addr
                assert vehicle is not None
                mark = len(sent)
                await fleet.arm(1)
                await fleet.wait_until(lambda: fleet.snapshot(1).armed, 3, "armed by the key holder")
                captured_arm = sent[mark:]  # everything gs sent while arming, the arm command among them
                await fleet.disarm(1)
                await fleet.wait_until(lambda: not fleet.snapshot(1).armed, 3, "disarmed")
                armed_heartbeats = [d for d in heard if d[7:10] == b"\x00\x00\x00" and d[16] & 128]
                assert any(d[7:10] == b"\x4c\x00\x00" for d in captured_arm) and armed_heartbeats  # 76: COMMAND_LONG
                await asyncio.sleep(0.3)

                # To the vehicle: arm, three ways.
                plain = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
                wrong = _wrong_signer(255, 190)
                to_vehicle = {
                    "unsigned": [bytes(plain.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(plain))],
                    "wrong key": [bytes(wrong.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(wrong))],
                    "replayed": captured_arm,
                }
                # To gs: vehicle 1 says it is armed, three ways.
                plain_v = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
                wrong_v = _wrong_signer(1, 1)
                hb = (mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 1 | 128, 6 << 16, 4, 3)
                to_gs = {
                    "unsigned": [bytes(plain_v.heartbeat_encode(*hb).pack(plain_v))],
                    "wrong key": [bytes(wrong_v.heartbeat_encode(*hb).pack(wrong_v))],
                    "replayed": armed_heartbeats[:3],
                }
                before = conn.counters.rx_unsigned, conn.counters.rx_bad_signature, conn.counters.rx_replayed
                for packets in to_vehicle.values():
                    for data in packets:
                        attacker.sendto(data, vehicle)
                for packets in to_gs.values():
                    for data in packets:
                        attacker.sendto(data, ("127.0.0.1", sitl.gcs_port))
                await asyncio.sleep(1.0)
                c = conn.counters
                gs_counts = (c.rx_unsigned - before[0], c.rx_bad_signature - before[1], c.rx_replayed - before[2])
                counter = mavlink.MAVLink(None)  # the vehicle batches: a datagram holds several frames
                n_frames = sum(len(counter.parse_buffer(d) or []) for d in to_gs["replayed"])
                assert gs_counts == (1, 1 + n_frames, n_frames)
                assert not fleet.snapshot(1).armed and not fleet.alerts  # nothing reached the vehicle table
        truth = json.loads(summary.read_text())
    finally:
        attacker.close()
    links = truth["links"]
    n_replayed = len(to_vehicle["replayed"])
    assert (links["rx_unsigned"], links["rx_bad_signature"], links["rx_replayed"]) == (1, 1 + n_replayed, n_replayed)
    assert not truth["vehicles"][0]["armed"]
    print(f"signing over UDP: SITL refused unsigned {links['rx_unsigned']}, bad signature "
          f"{links['rx_bad_signature']} (replayed {links['rx_replayed']}); gs refused unsigned {gs_counts[0]}, "
          f"bad signature {gs_counts[1]} (replayed {gs_counts[2]})")  # fmt: skip
