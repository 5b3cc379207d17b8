"""Hostile MAVLink into the simulator's receive path (UdpLink.accept -> Fleet.dispatch), no traffic.

One vehicle of each flavour; the fuzz feeds datagrams as if from the GCS address. Bounded for
CI: a fixed number of derandomised examples per target, each target well under a minute.
"""

from __future__ import annotations

import hashlib
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

from sitl.endpoint import Fleet, Ports
from sitl.sim import SimConfig, Simulation
from sitl.udp import Address
from tests.mavlink_fuzz import SITL_HANDLED, arm_payload, broken, frame, mode_payload, unknown_id_frames, valid_random

pytestmark = pytest.mark.timeout(120)

GCS: Address = ("127.0.0.1", 9)  # replies go to the discard port; nobody reads them
KEY = hashlib.sha256(b"fuzz key").digest()
FUZZ = settings(max_examples=300, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
HOME_MODE = {"px4": "HOLD", "ardupilot": "STABILIZE"}


class Sitl:
    def __init__(self, autopilot: str, key: bytes | None = None) -> None:
        self.sim = Simulation(SimConfig(drones=1, autopilots=(autopilot,)))
        self.fleet = Fleet(self.sim, Ports(gcs_port=9, api_base_port=9, gcs_local_base=0, api_local_base=0,
                                           signing_key=key))  # fmt: skip
        self.link = self.fleet.links[0][0]

    def feed(self, data: bytes) -> int:
        messages = self.link.accept(data, GCS)
        self.fleet.dispatch(self.link, 0, messages)
        return len(messages)

    def close(self) -> None:
        self.fleet.close()


@pytest.fixture(params=["px4", "ardupilot"])
def flavour(request: pytest.FixtureRequest) -> str:
    return str(request.param)


def test_the_good_commands_would_arm_and_change_mode(flavour: str):
    s = Sitl(flavour)
    try:
        assert s.feed(frame(76, mode_payload())) == 1
        assert s.sim.vehicles[0].mode_name != HOME_MODE[flavour]
        s.close()
        s = Sitl(flavour)
        assert s.feed(frame(76, arm_payload())) == 1
        assert s.sim.vehicles[0].armed
    finally:
        s.close()


@pytest.mark.parametrize("key", [None, KEY], ids=["unsigned", "signing"])
def test_garbage_and_broken_commands_are_counted_and_change_nothing(flavour: str, key: bytes | None):
    s = Sitl(flavour, key)
    v = s.sim.vehicles[0]
    c = s.link.counters
    tally = {"datagrams": 0}

    @FUZZ
    @given(st.one_of(
        st.binary(min_size=1, max_size=600),
        broken(arm_payload()).map(lambda b: b.data),
        broken(mode_payload()).map(lambda b: b.data),
    ))  # fmt: skip
    def run(data: bytes) -> None:
        dropped = c.rx_dropped
        accepted = s.feed(data)
        if key is None and accepted:  # only a made-up signature, which a keyless vehicle does not check
            assert data[0] == 0xFD and data[2] == 1
            return
        assert accepted == 0 and c.rx_dropped > dropped
        tally["datagrams"] += 1

    t0 = time.monotonic()
    try:
        run()
        for _ in range(10):
            s.sim.step_frame()
        assert time.monotonic() - t0 < 60
        assert s.fleet.handler_errors == 0 and c.rx_dropped >= tally["datagrams"] >= 250
        print(f"SITL {flavour} garbage ({'signing' if key else 'no key'}): {tally['datagrams']} refused "
              f"datagrams, {c}")  # fmt: skip
        if key is None:
            return  # garbage-signature frames were real commands to this vehicle
        assert not v.armed and v.mode_name == HOME_MODE[flavour] and s.fleet.commands_received == 0
        # Nothing left half-parsed: the next good (signed) arm command is obeyed.
        if flavour == "px4":
            assert s.feed(frame(76, arm_payload(), key=key)) == 1 and v.armed
    finally:
        s.close()


def test_broken_commands_without_signing_never_arm(flavour: str):
    s = Sitl(flavour)
    v = s.sim.vehicles[0]
    seen: dict[str, int] = {}

    @FUZZ
    @given(st.one_of(broken(arm_payload()), broken(mode_payload())))
    def run(b) -> None:  # type: ignore[no-untyped-def]
        if b.fault == "garbage-signature":
            return
        c = s.link.counters
        bad, dropped = c.rx_bad, c.rx_dropped
        assert s.feed(b.data) == 0
        if b.fault in ("truncated", "flags"):
            assert c.rx_bad == bad + 1 and c.rx_dropped == dropped + 1
        else:
            assert c.rx_dropped > dropped
        seen[b.fault] = seen.get(b.fault, 0) + 1

    try:
        run()
        assert set(seen) == {"crc", "length", "magic", "truncated", "flags"}, seen
        print(f"SITL {flavour} broken commands: {seen}, {s.link.counters}")
        assert not v.armed and v.mode_name == HOME_MODE[flavour] and s.fleet.commands_received == 0
        assert s.link.peers == {}  # nobody became a telemetry peer by sending junk
    finally:
        s.close()


def test_unknown_message_ids_are_counted_and_make_no_peer():
    s = Sitl("px4")
    n = {"frames": 0}

    @FUZZ
    @given(unknown_id_frames())
    def run(data: bytes) -> None:
        before = s.link.counters.rx_unknown
        assert s.feed(data) == 0
        assert s.link.counters.rx_unknown == before + 1
        n["frames"] += 1

    try:
        run()
        assert s.link.counters.rx_unknown == n["frames"] >= 300
        print(f"SITL unknown ids: {n['frames']} frames, rx_unknown {s.link.counters.rx_unknown}")
        assert s.link.peers == {} and s.link.counters.rx_messages == 0
    finally:
        s.close()


def test_valid_commands_with_random_fields_never_break_a_handler_or_the_physics(flavour: str):
    s = Sitl(flavour)
    n = {"messages": 0}

    @FUZZ
    @given(st.lists(valid_random(SITL_HANDLED, sysid=255, compid=190), min_size=1, max_size=6))
    def run(frames: list[bytes]) -> None:
        for data in frames:
            assert s.feed(data) == 1
            n["messages"] += 1
        s.sim.step_frame()
        assert s.fleet.handler_errors == 0
        v = s.sim.vehicles[0]
        assert np.isfinite(v.pos).all() and np.isfinite(v.vel).all(), (v.pos, v.vel)

    try:
        run()
        assert s.link.counters.rx_messages == n["messages"] > 300
        print(f"SITL {flavour} valid random fields: {n['messages']} messages, 0 handler errors")
    finally:
        s.close()


ODD = st.floats(allow_nan=True, allow_infinity=True, width=32) | st.sampled_from([0.0, 1.0, -1.0, 21196.0, 1e38])
# What the simulated autopilots act on: arm, mode, takeoff, land, RTL, reposition, intervals, requests...
COMMANDS = [400, 176, 22, 21, 20, 192, 511, 512, 520, 11, 178, 183, 246, 300, 2500, 0, 65535]
MASKS = [0, 3576, 3527, 0b110000111111, 0b100111111111, 0xFFFF, 7]


@st.composite
def odd_commands(draw: st.DrawFn) -> bytes:
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    kind = draw(st.sampled_from(["long", "int", "local", "global", "manual"]))
    if kind == "long":
        msg = mav.command_long_encode(1, 1, draw(st.sampled_from(COMMANDS)), 0, *[draw(ODD) for _ in range(7)])
    elif kind == "int":
        x, y = draw(st.integers(-(2**31), 2**31 - 1)), draw(st.integers(-(2**31), 2**31 - 1))
        msg = mav.command_int_encode(1, 1, draw(st.integers(0, 21)), draw(st.sampled_from(COMMANDS)), 0, 0,
                                     *[draw(ODD) for _ in range(4)], x, y, draw(ODD))  # fmt: skip
    elif kind == "local":
        msg = mav.set_position_target_local_ned_encode(0, 1, 1, draw(st.integers(0, 21)), draw(st.sampled_from(MASKS)),
                                                       *[draw(ODD) for _ in range(11)])  # fmt: skip
    elif kind == "global":
        lat, lon = draw(st.integers(-(2**31), 2**31 - 1)), draw(st.integers(-(2**31), 2**31 - 1))
        msg = mav.set_position_target_global_int_encode(0, 1, 1, draw(st.integers(0, 21)),
                                                        draw(st.sampled_from(MASKS)), lat, lon,
                                                        *[draw(ODD) for _ in range(9)])  # fmt: skip
    else:
        axes = [draw(st.integers(-32768, 32767)) for _ in range(4)]
        msg = mav.manual_control_encode(1, *axes, 0)
    return bytes(msg.pack(mav))


def test_commands_and_setpoints_with_odd_values_keep_the_simulation_finite(flavour: str):
    """Arm, take off, then odd commands and setpoints (NaN, inf, 1e38, any frame and mask)."""
    s = Sitl(flavour)
    v = s.sim.vehicles[0]
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    if flavour == "ardupilot":
        s.feed(bytes(mav.command_long_encode(1, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0).pack(mav)))
    s.feed(bytes(mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(mav)))
    s.feed(bytes(mav.command_long_encode(1, 1, 22, 0, 0, 0, 0, float("nan"), float("nan"), float("nan"),
                                         5.0 if flavour == "ardupilot" else float("nan")).pack(mav)))  # fmt: skip
    for _ in range(200):
        s.sim.step_frame()
    assert v.armed and v.altitude_rel_m > 1.0
    n = {"messages": 0}

    @FUZZ
    @given(st.lists(odd_commands(), min_size=1, max_size=6))
    def run(frames: list[bytes]) -> None:
        for data in frames:
            assert s.feed(data) == 1
            n["messages"] += 1
        for _ in range(3):
            s.sim.step_frame()
        assert s.fleet.handler_errors == 0
        assert np.isfinite(v.pos).all() and np.isfinite(v.vel).all(), (v.pos, v.vel)

    try:
        run()
        assert n["messages"] > 300 and s.fleet.commands_received > 100
        print(f"SITL {flavour} odd commands: {n['messages']} messages, {s.fleet.commands_received} commands, "
              f"armed at the end: {v.armed}")  # fmt: skip
    finally:
        s.close()
