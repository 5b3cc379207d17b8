"""gs with a signing key refuses telemetry it cannot authenticate, and counts each kind."""

from __future__ import annotations

import hashlib

import pytest

from groundstation.link.mav import NEW_STREAM_WINDOW
from groundstation.link.transport import Address
from tests.mavlink_fuzz import frame

from .test_fuzz_input import HEARTBEAT_PAYLOAD, VEHICLE, Station

KEY = hashlib.sha256(b"swarm secret").digest()
WRONG = hashlib.sha256(b"guess").digest()
OTHER: Address = ("127.0.0.1", 40000)  # the attacker's address


def _hb(**kw) -> bytes:  # type: ignore[no-untyped-def]
    """An armed OFFBOARD heartbeat from vehicle 1 (the station knows it disarmed in HOLD)."""
    return frame(0, HEARTBEAT_PAYLOAD, sysid=1, compid=1, **kw)


def _untouched(s: Station) -> bool:
    return not s.state.armed and s.state.mode == "HOLD" and s.dispatched == 0


@pytest.fixture
def station() -> Station:
    return Station(KEY)


def test_a_frame_signed_with_the_key_is_accepted(station: Station):
    assert station.conn.feed(_hb(key=KEY), VEHICLE) == 1
    assert station.state.armed and station.conn.counters.rx_dropped == 0


def test_unsigned_v2_and_v1_telemetry_is_refused_and_counted(station: Station):
    assert station.conn.feed(_hb(), VEHICLE) == 0
    assert station.conn.feed(_hb(v1=True), VEHICLE) == 0
    c = station.conn.counters
    assert (c.rx_unsigned, c.rx_bad_signature, c.rx_bad, c.rx_messages) == (2, 0, 0, 0)
    assert _untouched(station)


def test_wrong_key_and_made_up_signatures_are_refused_and_counted(station: Station):
    assert station.conn.feed(_hb(key=WRONG), VEHICLE) == 0
    assert station.conn.feed(_hb(signature=b"\x00" * 6), VEHICLE) == 0
    c = station.conn.counters
    assert (c.rx_bad_signature, c.rx_replayed, c.rx_unsigned, c.rx_bad) == (2, 0, 0, 0)
    assert _untouched(station)


def test_a_replayed_frame_is_refused_from_the_same_and_from_another_address(station: Station):
    captured = _hb(key=KEY, seq=7)
    assert station.conn.feed(captured, VEHICLE) == 1
    station.state.armed = False  # what a later genuine heartbeat would say
    assert station.conn.feed(captured, VEHICLE) == 0
    assert station.conn.feed(captured, OTHER) == 0  # its own parser used to accept it: a fresh stream
    c = station.conn.counters
    assert (c.rx_replayed, c.rx_bad_signature, c.rx_messages) == (2, 2, 1)
    assert not station.state.armed


def test_an_old_timestamp_on_a_stream_never_seen_is_refused(station: Station):
    now = station.conn._signing.timestamp
    assert station.conn.feed(_hb(key=KEY, timestamp=now - NEW_STREAM_WINDOW - 100), VEHICLE) == 0
    assert station.conn.counters.rx_replayed == 1 and _untouched(station)
    assert station.conn.feed(_hb(key=KEY, timestamp=now - NEW_STREAM_WINDOW + 100_000), VEHICLE) == 1


def test_a_forged_far_future_timestamp_does_not_lock_out_the_vehicle(station: Station):
    """pymavlink stored the stream's timestamp before checking the hash: one forged frame with
    timestamp 2**48 - 1 made every genuine frame after it look replayed."""
    assert station.conn.feed(_hb(key=WRONG, timestamp=2**48 - 1), VEHICLE) == 0
    assert station.conn.feed(_hb(signature=b"\xff" * 6, timestamp=2**48 - 2), VEHICLE) == 0
    assert station.conn.feed(_hb(key=KEY), VEHICLE) == 1
    c = station.conn.counters
    assert (c.rx_bad_signature, c.rx_replayed, c.rx_messages) == (2, 0, 1) and station.state.armed


def test_unknown_ids_bypass_pymavlinks_signature_check_so_they_are_dropped(station: Station):
    data = frame(0x123456, b"\x01\x02\x03")
    assert station.conn.feed(data, VEHICLE) == 0
    assert station.conn.counters.rx_unknown == 1 and _untouched(station)


def test_a_truncated_datagram_does_not_swallow_the_next_one(station: Station):
    good = _hb(key=KEY)
    assert station.conn.feed(good[:-3], VEHICLE) == 0
    assert station.conn.feed(good, VEHICLE) == 1  # used to come back as two BAD_DATA
    assert station.conn.counters.rx_bad == 1 and station.state.armed
