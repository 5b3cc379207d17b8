"""Link-layer behaviour that needs exact control of the far end: a scripted vehicle."""

from __future__ import annotations

import asyncio
import math
import socket

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from groundstation.link import flavours
from groundstation.link.commands import CommandRejected, CommandTimeout, LinkCommandError, RetryPolicy, Superseded
from groundstation.link.fleet import Fleet, FleetConfig
from groundstation.link.frames import Geodetic, LocalFrame, geodetic_to_enu
from groundstation.link.streamer import TYPE_MASKS, Setpoint
from groundstation.link.telemetry import SequenceTracker

from .fake_vehicle import FakeVehicle

pytestmark = pytest.mark.timeout(60)


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


async def _fleet_and_vehicle(**vehicle_kw) -> tuple[Fleet, FakeVehicle]:  # type: ignore[no-untyped-def]
    port = _free_port()
    fleet = Fleet(FleetConfig(connections=(f"udpin:127.0.0.1:{port}",), tlog=False,
                              policy=RetryPolicy(timeout_s=0.2, retries=3)))  # fmt: skip
    await fleet.start()
    vehicle = FakeVehicle(port, **vehicle_kw)
    vehicle.start()
    await fleet.wait_for_vehicles(1, 5)
    return fleet, vehicle


async def test_stale_setpoint_is_never_repeated_the_vehicle_gets_a_hold():
    fleet, vehicle = await _fleet_and_vehicle(local_ned=(4.0, -2.0, -6.0))
    try:
        fleet.stream(1)
        made = fleet.now()
        fleet.set_setpoint(1, Setpoint("velocity", vel_enu_mps=(1.0, 0.0, 0.0), made_s=made, valid_s=0.3))
        await asyncio.sleep(1.0)
        sps = vehicle.of_type("SET_POSITION_TARGET_LOCAL_NED")
        loop_made = made - fleet.now() + asyncio.get_running_loop().time()  # the same instant, loop clock
        fresh = [m for t, m in sps if m.type_mask == TYPE_MASKS[("velocity", False)]]
        holds = [(t, m) for t, m in sps if m.type_mask == TYPE_MASKS[("position", True)]]
        assert fresh and holds
        assert all(t - loop_made <= 0.3 + 0.05 for t, m in sps if m.type_mask == TYPE_MASKS[("velocity", False)])
        first_hold = holds[0][0] - loop_made
        assert 0.28 <= first_hold <= 0.3 + 0.06  # within the validity window plus one stream period
        # The hold is where the vehicle was, velocity zero, and the old velocity never comes back.
        last = sps[-1][1]
        assert last.type_mask == TYPE_MASKS[("position", True)]
        assert (last.x, last.y, last.z) == pytest.approx((4.0, -2.0, -6.0))
        assert (last.vx, last.vy, last.vz) == (0.0, 0.0, 0.0)
        # East in the shared frame is +y (east) in the vehicle's NED frame.
        assert (fresh[0].vx, fresh[0].vy) == pytest.approx((0.0, 1.0), abs=1e-6)
        rate = len(sps) / 1.0
        assert 45 <= rate <= 52
    finally:
        await vehicle.stop()
        await fleet.close()


async def test_command_retries_with_confirmation_then_times_out():
    fleet, vehicle = await _fleet_and_vehicle(on_command=lambda m: [])
    try:
        with pytest.raises(CommandTimeout):
            await fleet.command(1, 400, 1)
        tries = [m for _, m in vehicle.of_type("COMMAND_LONG") if m.command == 400]
        assert [m.confirmation for m in tries] == [0, 1, 2, 3]
    finally:
        await vehicle.stop()
        await fleet.close()


def test_more_tries_on_a_lossy_link():
    policy = RetryPolicy()
    assert [policy.tries(loss) for loss in (0.0, 0.02, 0.1, 0.3, 0.6, 1.0)] == [4, 4, 6, 13, 13, 13]
    q = 1 - 0.9**2  # 10 % loss each way: six tries all fail with a chance below 1e-4, five do not
    assert q**6 < 1e-4 < q**5
    assert RetryPolicy(retries=5).tries(0.0) == 6 and RetryPolicy(retries=5, max_retries=2).tries(0.9) == 6


async def test_a_command_on_a_link_losing_30_percent_is_tried_13_times():
    fleet, vehicle = await _fleet_and_vehicle(on_command=lambda m: [], lose_in_10=3)
    try:
        await asyncio.sleep(1.0)  # two windows of the loss measurement
        assert fleet.snapshot(1).packet_loss == pytest.approx(0.3, abs=0.04)
        with pytest.raises(CommandTimeout, match="after 13 tries"):
            await fleet.command(1, 400, 1)
        tries = [m for _, m in vehicle.of_type("COMMAND_LONG") if m.command == 400]
        assert [m.confirmation for m in tries] == list(range(13))
    finally:
        await vehicle.stop()
        await fleet.close()


def _commands(vehicle: FakeVehicle) -> list[tuple[int, float, float]]:
    return [(m.command, m.param1, m.param2) for _, m in vehicle.of_type("COMMAND_LONG") if m.command in (400, 22, 176)]


KILL = (400, 0.0, 21196.0)


async def test_a_kill_during_take_off_drops_the_take_off():
    """The take-off waits for the home position (lost on the link for 1.5 s) when the operator
    kills: it must not arm and climb afterwards."""
    fleet, vehicle = await _fleet_and_vehicle(on_command=lambda m: [0], home_after_s=1.5)
    try:
        take = asyncio.create_task(fleet.takeoff(1, 4.0))
        await asyncio.sleep(0.4)
        await fleet.kill(1)
        with pytest.raises(Superseded):
            await take
        await asyncio.sleep(2.0)  # the home position has come by now
        assert _commands(vehicle) == [KILL]
        assert not fleet.vehicles[1].streaming
        # A take-off the operator asks for after the kill is theirs: it goes ahead.
        await fleet.takeoff(1, 4.0)
        assert [c[0] for c in _commands(vehicle)] == [400, 400, 22]
    finally:
        await vehicle.stop()
        await fleet.close()


async def test_a_kill_does_not_queue_behind_an_arm_still_being_tried():
    def answer(m):  # type: ignore[no-untyped-def]
        return [] if (m.command, m.param1) == (400, 1.0) else [0]  # the arm's ACKs are lost

    fleet, vehicle = await _fleet_and_vehicle(on_command=answer)
    try:
        arm = asyncio.create_task(fleet.arm(1))
        await asyncio.sleep(0.1)
        t0 = asyncio.get_running_loop().time()
        await fleet.kill(1)
        with pytest.raises(Superseded):
            await arm
        sent = [t for t, m in vehicle.of_type("COMMAND_LONG") if (m.command, m.param1, m.param2) == KILL]
        assert sent and sent[0] - t0 < 0.1  # at once, not after the arm's four tries (0.8 s)
        assert len([m for _, m in vehicle.of_type("COMMAND_LONG") if (m.command, m.param1) == (400, 1.0)]) == 1
    finally:
        await vehicle.stop()
        await fleet.close()


async def test_a_kill_is_confirmed_by_the_heartbeat_and_sent_again_until_then():
    fleet, vehicle = await _fleet_and_vehicle(on_command=lambda m: [0], armed=True)  # ACKs, stays armed
    try:
        await fleet.wait_until(lambda: fleet.vehicles[1].state.armed, 2.0)
        with pytest.raises(LinkCommandError, match="still reports armed"):
            await fleet.kill(1, confirm_s=1.5)
        assert len([c for c in _commands(vehicle) if c == KILL]) >= 2
        vehicle.armed = False
        await fleet.kill(1, confirm_s=1.5)  # the heartbeat shows it disarmed: confirmed
    finally:
        await vehicle.stop()
        await fleet.close()


async def test_a_second_kill_while_the_first_is_sent_leaves_both_confirmed():
    fleet, vehicle = await _fleet_and_vehicle(on_command=lambda m: [0])
    try:
        await asyncio.gather(fleet.kill(1), fleet.kill(1))  # the operator's x x, and the gamepad's kill
        assert [c for c in _commands(vehicle) if c == KILL]
    finally:
        await vehicle.stop()
        await fleet.close()


async def test_land_during_take_off_drops_the_take_off_and_leaving_on_an_error_lands():
    fleet, vehicle = await _fleet_and_vehicle(on_command=lambda m: [0], home_after_s=1.0)
    try:
        take = asyncio.create_task(fleet.enter_external_control(1, 4.0))
        await asyncio.sleep(0.3)
        await fleet.land(1)
        with pytest.raises(Superseded):
            await take
        assert [c[0] for c in _commands(vehicle)] == [] and not fleet.vehicles[1].streaming
    finally:
        await vehicle.stop()
        await fleet.close()
    # A station that leaves its fleet by an error lands the armed vehicles it flew.
    port = _free_port()
    vehicle = FakeVehicle(port, on_command=lambda m: [0], armed=True)
    with pytest.raises(RuntimeError, match="boom"):
        async with Fleet(FleetConfig(connections=(f"udpin:127.0.0.1:{port}",), tlog=False)) as fleet:
            vehicle.start()
            ids = await fleet.wait_for_vehicles(1, 5)
            await fleet.wait_until(lambda: fleet.vehicles[1].state.armed, 2.0)
            fleet.land_on_error = ids
            raise RuntimeError("boom")
    await vehicle.stop()
    assert [m.command for _, m in vehicle.of_type("COMMAND_LONG")][-1:] == [21]


async def test_in_progress_extends_the_wait_and_denials_raise():
    def script(msg):  # type: ignore[no-untyped-def]
        if msg.command == 22:
            return [5, 5, 0]  # IN_PROGRESS twice, then ACCEPTED
        return [2]  # DENIED

    fleet, vehicle = await _fleet_and_vehicle(on_command=script)
    try:
        assert await fleet.command(1, 22) == 0
        with pytest.raises(CommandRejected) as err:
            await fleet.command(1, 400, 1)
        assert err.value.result == 2 and "DENIED" in str(err.value)
        assert len([m for _, m in vehicle.of_type("COMMAND_LONG") if m.command == 400]) == 1
    finally:
        await vehicle.stop()
        await fleet.close()


async def test_mode_change_is_confirmed_by_the_heartbeat_not_the_ack():
    fleet, vehicle = await _fleet_and_vehicle(on_command=lambda m: [0])  # ACKs, never changes mode
    try:
        from groundstation.link.commands import ModeNotConfirmed

        with pytest.raises(ModeNotConfirmed):
            await fleet.set_mode(1, "LAND", confirm_s=0.5)
        (cmd,) = [m for _, m in vehicle.of_type("COMMAND_LONG") if m.command == 176]
        assert (cmd.param1, cmd.param2, cmd.param3) == (1.0, 4.0, 6.0)  # PX4 AUTO.LAND
    finally:
        await vehicle.stop()
        await fleet.close()


async def test_duplicate_sysid_from_another_address_raises_an_alert_not_a_merge():
    fleet, first = await _fleet_and_vehicle(local_ned=(1.0, 1.0, -1.0))
    second = FakeVehicle(first.port, local_ned=(50.0, 50.0, -9.0))
    second.start()
    try:
        await asyncio.sleep(0.5)
        assert [a.text for a in fleet.alerts if "duplicate system id" in a.text]
        assert len(fleet.alerts) == 1  # once, not per message
        assert fleet.snapshot(1).pos_local_ned_m == pytest.approx((1.0, 1.0, -1.0))
    finally:
        await second.stop()
        await first.stop()
        await fleet.close()


async def test_gcs_heartbeats_and_components_are_not_vehicles():
    port = _free_port()
    async with Fleet(FleetConfig(connections=(f"udpin:127.0.0.1:{port}",), tlog=False)) as fleet:
        gcs = FakeVehicle(port, sysid=200, autopilot=8)  # MAV_AUTOPILOT_INVALID: a GCS or companion
        gcs.start()
        await asyncio.sleep(0.5)
        assert fleet.vehicles == {}
        await gcs.stop()


def test_sequence_gaps_give_packet_loss():
    tracker = SequenceTracker()
    seq = 0
    for k in range(400):
        seq = (seq + (2 if k % 4 == 0 else 1)) % 256  # one in five packets lost
        tracker.update(seq, k * 0.02)
    assert tracker.loss() == pytest.approx(0.2, abs=0.01)


@pytest.mark.parametrize(
    "flavour, base, custom, name",
    [("px4", 1, (4 << 16) | (3 << 24), "HOLD"), ("px4", 129, 6 << 16, "OFFBOARD"),
     ("ardupilot", 89, 4, "GUIDED"), ("ardupilot", 81, 17, "BRAKE"), ("px4", 0, 6 << 16, "UNKNOWN")],
)  # fmt: skip
def test_mode_names_per_flavour(flavour, base, custom, name):
    assert flavours.mode_name(flavour, base, custom) == name


def test_mode_params_and_intentions():
    assert flavours.mode_params("px4", "external") == (1.0, 6.0, 0.0)
    assert flavours.mode_params("ardupilot", "external") == (1.0, 4.0, 0.0)
    assert flavours.mode_params("ardupilot", "hold") == (1.0, 17.0, 0.0)
    with pytest.raises(ValueError, match="not a px4 mode"):
        flavours.mode_params("px4", "GUIDED")


@given(st.integers(-(2**22), 2**22))
def test_integer_parameter_encodings_round_trip(value):
    # Beyond +-2**22 some int32 bit patterns are signalling NaNs that a float conversion quiets.
    for flavour in ("px4", "ardupilot"):
        wire = flavours.encode_param(flavour, 6, value)
        assert flavours.decode_param(flavour, 6, wire) == value


lat = st.floats(-60, 60)
lon = st.floats(-179, 179)
offset = st.floats(-2000, 2000)


@given(lat, lon, offset, offset, st.floats(-50, 50), st.lists(st.floats(-300, 300), min_size=3, max_size=3))
@settings(max_examples=100, deadline=None)
def test_local_frames_agree_with_geodesy(lat0, lon0, dn, de, du, local):
    """Vehicle LOCAL_NED -> shared ENU equals going through geodetic coordinates exactly."""
    import pymap3d

    swarm = Geodetic(lat0, lon0, 100.0)
    olat, olon, oalt = pymap3d.enu2geodetic(de, dn, du, lat0, lon0, 100.0)
    origin = Geodetic(float(olat), float(olon), float(oalt))
    frame = LocalFrame.between(origin, swarm)
    plat, plon, palt = pymap3d.ned2geodetic(*local, origin.lat_deg, origin.lon_deg, origin.alt_m)
    expected = geodetic_to_enu(Geodetic(float(plat), float(plon), float(palt)), swarm)
    np.testing.assert_allclose(frame.ned_to_enu(np.array(local)), expected, atol=2e-3)
    np.testing.assert_allclose(frame.enu_to_ned(frame.ned_to_enu(np.array(local))), local, atol=1e-6)
    # A rotation (both frames right-handed), to the precision of 1 m differences of ECEF coordinates
    # some 6.4e6 m from the centre (float64: about 1e-9).
    assert math.isclose(np.linalg.det(frame.a), 1.0, abs_tol=1e-8)


async def test_tcp_server_connection_accepts_a_vehicle():
    port = _free_port()
    from pymavlink.dialects.v20 import common as mavlink

    async with Fleet(FleetConfig(connections=(f"tcpin:127.0.0.1:{port}",), tlog=False)) as fleet:
        await asyncio.sleep(0.2)
        reader, writer = await asyncio.open_connection("127.0.0.1", port)
        mav = mavlink.MAVLink(None, srcSystem=7, srcComponent=1)
        parser = mavlink.MAVLink(None)
        got: list[str] = []
        for _ in range(30):
            writer.write(mav.heartbeat_encode(2, 3, 1, 4, 3, 3).pack(mav))
            await writer.drain()
            mav.seq = (mav.seq + 1) % 256
            try:
                data = await asyncio.wait_for(reader.read(4096), 0.1)
                got += [m.get_type() for m in parser.parse_buffer(data) or []]
            except TimeoutError:
                pass
        assert fleet.sysids() == [7] and fleet.snapshot(7).autopilot == "ardupilot"
        assert fleet.snapshot(7).mode == "GUIDED"
        assert "HEARTBEAT" in got  # the station's own heartbeat comes back over the same stream
        writer.close()
