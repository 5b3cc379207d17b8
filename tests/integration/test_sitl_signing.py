"""MAVLink 2 signing on the SITL: only holders of the key can command a vehicle."""

from __future__ import annotations

import hashlib

import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl.udp import signing_timestamp

from .harness import Gcs

pytestmark = pytest.mark.integration

KEY = hashlib.sha256(b"correct horse").digest()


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
