"""Hostile MAVLink into gs's receive path (Connection.feed -> Fleet._on_message), no sockets.

A vehicle (system 1, PX4, disarmed, HOLD) is known to the fleet; the fuzz then feeds
datagrams from the vehicle's own address. Bounded for CI: each target runs a fixed number of
derandomised examples in well under a minute.
"""

from __future__ import annotations

import hashlib
import time

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

from groundstation.link.connection import Connection
from groundstation.link.fleet import Fleet, FleetConfig, VehicleEntry
from groundstation.link.telemetry import VehicleState
from groundstation.link.transport import Address
from tests.mavlink_fuzz import GS_HANDLED, broken, frame, unknown_id_frames, valid_random

pytestmark = pytest.mark.timeout(120)

VEHICLE: Address = ("127.0.0.1", 18570)
KEY = hashlib.sha256(b"fuzz key").digest()
PX4_HOLD = (4 << 16) | (3 << 24)
FUZZ = settings(max_examples=300, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])


class NullTransport:
    url = "null"
    datagrams = True

    def fileno(self) -> int:
        return -1

    def read(self) -> list[tuple[bytes, Address]]:
        return []

    def write(self, data: bytes, addr: Address) -> None:
        pass

    def peers(self) -> list[Address]:
        return [VEHICLE]

    def close(self) -> None:
        pass


class Station:
    """A fleet with one known vehicle behind one connection; handler exceptions are kept."""

    def __init__(self, key: bytes | None = None) -> None:
        self.fleet = Fleet(FleetConfig(tlog=False, signing_key=key))
        self.conn = Connection("null", signing_key=key, transport=NullTransport())
        self.errors: list[BaseException] = []
        self.dispatched = 0

        def on_message(conn: Connection, addr: Address, msg: mavlink.MAVLink_message) -> None:
            self.dispatched += 1
            try:
                self.fleet._on_message(conn, addr, msg)
            except BaseException as exc:
                self.errors.append(exc)

        self.conn.on_message = on_message
        now = self.fleet.now()
        state = VehicleState(1, mavlink.MAV_AUTOPILOT_PX4, "null", now)
        state.base_mode, state.custom_mode, state.mode = 1, PX4_HOLD, "HOLD"
        self.fleet.vehicles[1] = VehicleEntry(state, self.conn, VEHICLE)
        self.fleet.connections.append(self.conn)

    @property
    def state(self) -> VehicleState:
        return self.fleet.vehicles[1].state


def _armed_offboard_heartbeat() -> bytes:
    mav = mavlink.MAVLink(None)
    hb = mav.heartbeat_encode(2, mavlink.MAV_AUTOPILOT_PX4, 1 | 128, 6 << 16, 4, 3)
    return bytes(hb.pack(mav)[10:-2])


HEARTBEAT_PAYLOAD = _armed_offboard_heartbeat()


def test_the_good_heartbeat_would_change_the_state():
    """The frames the fuzz breaks are ones that, whole, arm the vehicle and change its mode."""
    s = Station()
    assert s.conn.feed(frame(0, HEARTBEAT_PAYLOAD, sysid=1, compid=1), VEHICLE) == 1
    assert s.state.armed and s.state.mode == "OFFBOARD"


@pytest.mark.parametrize("key", [None, KEY], ids=["unsigned", "signing"])
def test_random_bytes_are_accounted_for_and_change_nothing(key: bytes | None):
    s = Station(key)
    seen = {"datagrams": 0}

    @FUZZ
    @given(st.lists(st.binary(min_size=1, max_size=600), min_size=1, max_size=6))
    def run(datagrams: list[bytes]) -> None:
        for data in datagrams:
            c = s.conn.counters
            before = c.rx_messages + c.rx_dropped
            s.conn.feed(data, VEHICLE)
            assert c.rx_messages + c.rx_dropped > before  # every datagram is a message or a refusal
            seen["datagrams"] += 1

    t0 = time.monotonic()
    run()
    assert time.monotonic() - t0 < 60
    c = s.conn.counters
    assert s.errors == [] and c.rx_messages == 0 and s.dispatched == 0
    assert c.rx_dropped >= seen["datagrams"] > 300
    print(f"gs random bytes ({'signing' if key else 'no key'}): {seen['datagrams']} datagrams, {c}")
    assert not s.state.armed and s.state.mode == "HOLD" and list(s.fleet.vehicles) == [1]


@pytest.mark.parametrize("key", [None, KEY], ids=["unsigned", "signing"])
def test_broken_frames_are_refused_and_counted(key: bytes | None):
    s = Station(key)
    faults: dict[str, int] = {}

    @FUZZ
    @given(broken(HEARTBEAT_PAYLOAD, sysid=1, compid=1, msgid=0))
    def run(b) -> None:  # type: ignore[no-untyped-def]
        if b.fault == "garbage-signature" and key is None:
            return  # without a key MAVLink accepts signed frames unchecked (see the test below)
        c = s.conn.counters
        bad, sig, dropped = c.rx_bad, c.rx_bad_signature, c.rx_dropped
        assert s.conn.feed(b.data, VEHICLE) == 0
        assert c.rx_dropped > dropped
        if b.fault in ("truncated", "flags"):
            assert c.rx_bad == bad + 1 and c.rx_dropped == dropped + 1
        elif b.fault == "garbage-signature":
            assert c.rx_bad_signature == sig + 1 and c.rx_dropped == dropped + 1
        faults[b.fault] = faults.get(b.fault, 0) + 1

    run()
    assert s.errors == [] and s.dispatched == 0 and s.conn.counters.rx_messages == 0
    assert not s.state.armed and s.state.mode == "HOLD"
    expected = {"crc", "length", "magic", "truncated", "flags"} | ({"garbage-signature"} if key else set())
    assert set(faults) == expected and all(n >= 5 for n in faults.values()), str(faults)
    print(f"gs broken frames ({'signing' if key else 'no key'}): {faults}, {s.conn.counters}")
    # A good frame still gets through afterwards (nothing left half-parsed).
    good = frame(0, HEARTBEAT_PAYLOAD, sysid=1, compid=1, key=key)
    assert s.conn.feed(good, VEHICLE) == 1 and s.state.armed


def test_without_a_key_a_signed_frame_is_accepted_unchecked():
    """MAVLink 2's rule for a receiver without signing; why gs must be given the key."""
    s = Station()
    forged = frame(0, HEARTBEAT_PAYLOAD, sysid=1, compid=1, signature=bytes(6))
    assert s.conn.feed(forged, VEHICLE) == 1 and s.state.armed


def test_unknown_message_ids_are_counted_and_never_dispatched():
    s = Station()
    n = {"frames": 0}

    @FUZZ
    @given(unknown_id_frames())
    def run(data: bytes) -> None:
        unknown = s.conn.counters.rx_unknown
        assert s.conn.feed(data, VEHICLE) == 0
        assert s.conn.counters.rx_unknown == unknown + 1
        n["frames"] += 1

    run()
    assert s.conn.counters.rx_unknown == n["frames"] >= 300
    print(f"gs unknown ids: {n['frames']} frames, rx_unknown {s.conn.counters.rx_unknown}")
    assert s.dispatched == 0 and s.conn.counters.rx_messages == 0


def test_valid_frames_with_random_fields_never_break_the_station():
    s = Station()
    n = {"messages": 0}

    @FUZZ
    @given(st.lists(valid_random(GS_HANDLED, sysid=1, compid=1), min_size=1, max_size=8))
    def run(frames: list[bytes]) -> None:
        for data in frames:
            assert s.conn.feed(data, VEHICLE) == 1
            n["messages"] += 1
        s.fleet.snapshot(1)
        s.fleet.kinematics([1])
        s.fleet._update_frame(s.state)
        assert s.errors == [], s.errors[:1]

    run()
    assert s.conn.counters.rx_messages == n["messages"] > 300 and s.conn.counters.rx_dropped == 0
    print(f"gs valid random fields: {n['messages']} messages, 0 handler errors")
