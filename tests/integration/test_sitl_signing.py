"""MAVLink 2 signing on the SITL: only holders of the key can command a vehicle."""

from __future__ import annotations

import hashlib
import math
import socket

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl.udp import signing_timestamp

from .harness import Gcs

pytestmark = pytest.mark.integration

KEY = hashlib.sha256(b"correct horse").digest()
NAN = math.nan


def _signer(key: bytes, sysid: int = 255) -> mavlink.MAVLink:
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=190)
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.timestamp = signing_timestamp()
    return mav


@pytest.fixture
def signed():
    g = Gcs(drones=1, autopilot="px4", signing_key=KEY)
    g.parser.signing.secret_key = KEY
    g.parser.signing.timestamp = signing_timestamp()
    g.mav = _signer(KEY)
    yield g
    g.close()


def _arm(g: Gcs, mav: mavlink.MAVLink) -> None:
    g.send(mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0), mav=mav)
    g.step(0.2)


def test_signed_vehicle_telemetry_is_signed(signed: Gcs):
    signed.step(1.5)
    assert signed.messages("HEARTBEAT", 1)
    assert signed.parser.signing.goodsig_count > 10 and signed.parser.signing.badsig_count == 0


def test_key_holder_can_arm(signed: Gcs):
    _arm(signed, signed.mav)
    assert signed.vehicle().armed
    assert [a.result for a in signed.messages("COMMAND_ACK", 1)] == [0]


def test_unsigned_sender_cannot_arm_and_is_counted(signed: Gcs):
    plain = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    _arm(signed, plain)
    assert not signed.vehicle().armed
    assert not signed.messages("COMMAND_ACK", 1)
    assert signed.fleet.links[0][0].counters.rx_unsigned == 1


def test_wrong_key_cannot_arm_or_disarm(signed: Gcs):
    _arm(signed, signed.mav)
    assert signed.vehicle().armed
    intruder = _signer(hashlib.sha256(b"guess").digest(), sysid=254)
    signed.send(intruder.command_long_encode(1, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0), mav=intruder)
    signed.step(0.2)
    assert signed.vehicle().armed
    assert signed.fleet.links[0][0].counters.rx_bad_signature == 1


def test_replayed_packet_is_rejected(signed: Gcs):
    disarm = signed.mav.command_long_encode(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0).pack(signed.mav)
    signed.mav.seq += 1
    _arm(signed, signed.mav)  # a newer timestamp from the same stream
    assert signed.vehicle().armed
    signed.send_raw(bytes(disarm))  # captured earlier, replayed now
    signed.step(0.2)
    assert signed.vehicle().armed
    assert signed.fleet.links[0][0].counters.rx_bad_signature == 1


# ---- hostile senders: nobody without the key arms, moves or disarms a vehicle ---------------
WRONG = hashlib.sha256(b"guess").digest()


@pytest.fixture
def attacker():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    yield sock
    sock.close()


def _received(sock: socket.socket) -> int:
    total = 0
    while True:
        try:
            total += len(sock.recv(65535))
        except BlockingIOError:
            return total


def test_a_packet_replayed_from_another_address_is_rejected(signed: Gcs, attacker: socket.socket):
    """Each sender address had its own parser, so its own replay window: a captured arm
    command sent again from another address within 60 s was obeyed."""
    arm = bytes(signed.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(signed.mav))
    signed.send_raw(arm)
    signed.step(0.2)
    assert signed.vehicle().armed
    signed.send(signed.mav.command_long_encode(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0), mav=signed.mav)
    signed.step(0.2)
    assert not signed.vehicle().armed
    attacker.sendto(arm, signed.address())
    signed.step(0.2)
    c = signed.fleet.links[0][0].counters
    assert not signed.vehicle().armed and (c.rx_replayed, c.rx_bad_signature) == (1, 1)
    assert _received(attacker) == 0  # no ACK, and no telemetry either: not a peer


def test_a_forged_future_timestamp_does_not_lock_out_the_key_holder(signed: Gcs):
    """pymavlink stored the stream's timestamp before checking the hash: one forged packet on
    the GCS's stream (255/190, link 0) with timestamp 2**48-1 made every genuine one 'old'."""
    forger = _signer(WRONG)
    forger.signing.timestamp = 2**48 - 10
    signed.send(forger.command_long_encode(1, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0), mav=forger)  # spoofed source
    signed.step(0.2)
    _arm(signed, signed.mav)
    c = signed.fleet.links[0][0].counters
    assert signed.vehicle().armed and (c.rx_bad_signature, c.rx_replayed) == (1, 0)


def _attacks(holder: mavlink.MAVLink, captured: list[bytes]) -> dict[str, list[bytes]]:
    """Disarm, land, RTL, mode change and a setpoint 50 m away, from each kind of sender."""

    def msgs(mav: mavlink.MAVLink) -> list[mavlink.MAVLink_message]:
        return [mav.command_long_encode(1, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0),
                mav.command_long_encode(1, 1, 21, 0, 0, 0, 0, NAN, NAN, NAN, NAN),
                mav.command_long_encode(1, 1, 20, 0, 0, 0, 0, 0, 0, 0, 0),
                mav.command_long_encode(1, 1, 176, 0, 1, 4 << 16 | 6 << 24, 0, 0, 0, 0, 0),
                mav.set_position_target_local_ned_encode(0, 1, 1, 1, 3576, 50, 50, -20, *[0] * 8)]  # fmt: skip

    plain = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    wrong = _signer(WRONG)
    made_up = [bytes(m.pack(_signer(KEY)))[:-6] + b"\x00" * 6 for m in msgs(_signer(KEY))]
    stale = _signer(KEY)
    stale.signing.link_id = 7  # a stream the vehicle has not seen, 2 minutes old
    stale.signing.timestamp = signing_timestamp() - 12_000_000
    return {
        "unsigned": [bytes(m.pack(plain)) for m in msgs(plain)],
        "mavlink1": [bytes(m.pack(plain, force_mavlink1=True)) for m in msgs(plain)],
        "wrong key": [bytes(m.pack(wrong)) for m in msgs(wrong)],
        "made-up signature": made_up,
        "replayed": captured,
        "old timestamp": [bytes(m.pack(stale)) for m in msgs(stale)],
    }


def test_nobody_without_the_key_can_arm_move_or_disarm(signed: Gcs, attacker: socket.socket):
    g, v = signed, signed.vehicle()
    mav = g.mav
    captured = [bytes(mav.command_long_encode(1, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0).pack(mav)),
                bytes(mav.command_long_encode(1, 1, 21, 0, 0, 0, 0, NAN, NAN, NAN, NAN).pack(mav))]  # fmt: skip
    mav.seq = 0
    v.params.set("MIS_TAKEOFF_ALT", 5.0)
    for msg in (mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),
                mav.command_long_encode(1, 1, 22, 0, NAN, 0, 0, NAN, NAN, NAN, NAN)):  # fmt: skip
        g.send(msg, mav=mav)
        g.step(0.2)
    g.until(lambda: v.mode_name == "HOLD" and abs(v.altitude_rel_m - 5.0) < 0.3, 30)
    where = v.pos.copy()
    attacks = _attacks(mav, captured)
    for packets in attacks.values():
        for data in packets:
            attacker.sendto(data, g.address())
        g.step(1.0)
    c = g.fleet.links[0][0].counters
    assert v.armed and v.mode_name == "HOLD"
    assert float(np.linalg.norm(v.pos - where)) < 0.3
    sent = {kind: len(p) for kind, p in attacks.items()}
    assert c.rx_unsigned == sent["unsigned"] + sent["mavlink1"] == 10
    assert (
        c.rx_bad_signature == sent["wrong key"] + sent["made-up signature"] + sent["replayed"] + sent["old timestamp"]
    )
    assert c.rx_replayed == sent["replayed"] + sent["old timestamp"] == 7
    assert c.rx_bad == 0 and _received(attacker) == 0
    # The key holder still can: land.
    g.send(mav.command_long_encode(1, 1, 21, 0, 0, 0, 0, NAN, NAN, NAN, NAN), mav=mav)
    g.step(0.2)
    assert v.mode_name == "LAND"
