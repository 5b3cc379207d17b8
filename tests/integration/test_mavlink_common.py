"""MAVLink surface shared by both flavours, over real UDP: identity, ACK rules, streams,
parameters, missions, time sync, frames, and bad input."""

from __future__ import annotations

import itertools
import math
import struct

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from .harness import Gcs

pytestmark = pytest.mark.integration


def test_vehicles_send_first_mavlink2_with_own_sysid_and_compid_1(any_flavour: Gcs):
    g = any_flavour
    g.step(2.0)  # the GCS has sent nothing yet
    hbs = g.messages("HEARTBEAT")
    assert {m.get_srcSystem() for m in hbs} == {1, 2}
    assert {m.get_srcComponent() for m in hbs} == {1}
    assert all(r.raw_magic == 0xFD for r in g.inbox)  # MAVLink 2 framing
    autopilot = 12 if g.autopilot == "px4" else 3
    assert all(m.type == mavlink.MAV_TYPE_QUADROTOR and m.autopilot == autopilot for m in hbs)
    # Heartbeat at 1 Hz per vehicle.
    assert 3 <= len([m for m in hbs if m.get_srcSystem() == 1]) <= 4  # 2 s at 1 Hz on the GCS link
    # Sequence numbers of one link rise by one per message (no gaps on a clean link).
    seqs = [r.msg.get_seq() for r in g.inbox if r.msg.get_srcSystem() == 1]
    assert all((b - a) % 256 == 1 for a, b in itertools.pairwise(seqs))


def test_one_ack_per_command_including_retries_addressed_to_sender(any_flavour: Gcs):
    g = any_flavour
    for confirmation in range(3):
        acks = g.command(511, mavlink.MAVLINK_MSG_ID_ATTITUDE, 100000, confirmation=confirmation)
        assert len(acks) == 1
        assert acks[0].result == mavlink.MAV_RESULT_ACCEPTED
        assert (acks[0].target_system, acks[0].target_component) == (255, 190)
    other = mavlink.MAVLink(None, srcSystem=42, srcComponent=7)
    t0 = g.sim.t_s
    g.send(other.command_long_encode(1, 1, 31000, 0, 0, 0, 0, 0, 0, 0, 0), mav=other)
    g.step(0.1)
    acks = [a for a in g.messages("COMMAND_ACK", 1, since=t0) if a.command == 31000]
    assert len(acks) == 1 and acks[0].result == mavlink.MAV_RESULT_UNSUPPORTED
    assert (acks[0].target_system, acks[0].target_component) == (42, 7)


def test_messages_for_another_system_are_ignored_and_counted(any_flavour: Gcs):
    g = any_flavour
    t0 = g.sim.t_s
    g.send(g.mav.command_long_encode(2, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0), sysid=1)  # to vehicle 2, via vehicle 1
    g.step(0.2)
    assert not g.messages("COMMAND_ACK", since=t0)
    assert not g.vehicle(1).armed and not g.vehicle(2).armed
    assert g.fleet.links[0][0].counters.rx_foreign == 1


def test_garbage_and_truncated_datagrams_are_counted_and_ignored(any_flavour: Gcs):
    g = any_flavour
    good = g.mav.command_long_encode(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0).pack(g.mav)
    for junk in [
        b"",
        b"\x00" * 10,
        b"\xfd\xff" + b"\x00" * 3,
        good[:-3],
        bytes(range(256)) * 4,
        b"\xfe" + good[1:],
        good[:5] + b"\xff" + good[6:],
    ]:
        g.send_raw(junk)
    g.step(0.2)
    counters = g.fleet.links[0][0].counters
    assert counters.rx_bad >= 3
    assert g.fleet.handler_errors == 0
    # Still answers a good command afterwards.
    assert g.result(512, 148) == mavlink.MAV_RESULT_ACCEPTED


def test_autopilot_version_unique_uid_and_capabilities(any_flavour: Gcs):
    g = any_flavour
    for sysid in (1, 2):
        assert g.result(512, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, sysid=sysid) == 0
    versions = {m.get_srcSystem(): m for m in g.messages("AUTOPILOT_VERSION")}
    assert versions[1].uid != versions[2].uid and versions[1].uid != 0
    caps = versions[1].capabilities
    assert caps & mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert caps & mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    encoding = (
        mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
        if g.autopilot == "px4"
        else mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    )
    assert caps & encoding
    # Legacy capability request and an unknown message id.
    assert g.result(520, 1) == 0
    assert g.result(512, 9999) == mavlink.MAV_RESULT_DENIED


def test_set_message_interval_changes_and_stops_a_stream(any_flavour: Gcs):
    g = any_flavour
    assert g.result(511, mavlink.MAVLINK_MSG_ID_ATTITUDE, 1e6 / 10) == 0
    g.step(0.5)
    t0 = g.sim.t_s
    g.step(4.0)
    n = len(g.messages("ATTITUDE", 1, since=t0))
    assert 38 <= n <= 42  # 10 Hz for 4 s
    assert g.result(511, mavlink.MAVLINK_MSG_ID_ATTITUDE, -1) == 0
    t1 = g.sim.t_s
    g.step(2.0)
    assert not g.messages("ATTITUDE", 1, since=t1 + 0.05)
    assert g.result(511, mavlink.MAVLINK_MSG_ID_ATTITUDE, 0) == 0  # back to default (15 Hz)
    t2 = g.sim.t_s
    g.step(2.0)
    assert 28 <= len(g.messages("ATTITUDE", 1, since=t2)) <= 32
    assert g.result(512, mavlink.MAVLINK_MSG_ID_HOME_POSITION) == 0
    assert g.messages("HOME_POSITION", 1, since=t2)


def test_parameter_protocol_list_read_set(any_flavour: Gcs):
    g = any_flavour
    g.send(g.mav.param_request_list_encode(1, 1))
    g.step(0.2)
    values = g.messages("PARAM_VALUE", 1)
    count = values[0].param_count
    assert count == len(g.vehicle(1).params) and len(values) == count
    assert sorted(v.param_index for v in values) == list(range(count))
    name = "MIS_TAKEOFF_ALT" if g.autopilot == "px4" else "WPNAV_SPEED"
    # Read by name and by index.
    t0 = g.sim.t_s
    g.send(g.mav.param_request_read_encode(1, 1, name.encode(), -1))
    g.step(0.1)
    (by_name,) = g.messages("PARAM_VALUE", 1, since=t0)
    assert by_name.param_id == name and by_name.param_type == mavlink.MAV_PARAM_TYPE_REAL32
    g.send(g.mav.param_request_read_encode(1, 1, b"", by_name.param_index))
    g.step(0.1)
    assert g.messages("PARAM_VALUE", 1, since=t0)[-1].param_id == name
    # Set: echo with the new value; out of range: echo with the old one.
    new = 7.5 if g.autopilot == "px4" else 550.0
    t1 = g.sim.t_s
    g.send(g.mav.param_set_encode(1, 1, name.encode(), new, mavlink.MAV_PARAM_TYPE_REAL32))
    g.step(0.1)
    (echo,) = g.messages("PARAM_VALUE", 1, since=t1)
    assert echo.param_value == pytest.approx(new) and g.vehicle(1).params[name] == pytest.approx(new)
    t2 = g.sim.t_s
    g.send(g.mav.param_set_encode(1, 1, name.encode(), 1e9, mavlink.MAV_PARAM_TYPE_REAL32))
    g.step(0.1)
    (echo,) = g.messages("PARAM_VALUE", 1, since=t2)
    assert echo.param_value == pytest.approx(new)
    assert any("outside" in t for t in g.texts(1, since=t2))
    # Vehicle 2 untouched.
    assert g.vehicle(2).params[name] != pytest.approx(new)


def test_integer_parameter_encoding_per_flavour(any_flavour: Gcs):
    g = any_flavour
    name = "NAV_DLL_ACT" if g.autopilot == "px4" else "FS_GCS_ENABLE"
    g.send(g.mav.param_request_read_encode(1, 1, name.encode(), -1))
    g.step(0.1)
    (value,) = g.messages("PARAM_VALUE", 1)
    kind = value.param_type
    if g.autopilot == "px4":
        raw = struct.pack("<i", 2)
        wire = struct.unpack("<f", raw)[0]
        assert kind == mavlink.MAV_PARAM_TYPE_INT32
    else:
        wire = 2.0
        assert kind == mavlink.MAV_PARAM_TYPE_INT8
    t0 = g.sim.t_s
    g.send(g.mav.param_set_encode(1, 1, name.encode(), wire, kind))
    g.step(0.1)
    (echo,) = g.messages("PARAM_VALUE", 1, since=t0)
    assert g.vehicle(1).params[name] == 2
    assert struct.pack("<f", echo.param_value) == struct.pack("<f", wire)  # the same bits back


def test_mission_request_list_answers_empty_count_with_same_type(any_flavour: Gcs):
    g = any_flavour
    for mission_type in (0, 1, 2):
        t0 = g.sim.t_s
        g.send(g.mav.mission_request_list_encode(1, 1, mission_type))
        g.step(0.1)
        (count,) = g.messages("MISSION_COUNT", 1, since=t0)
        assert count.count == 0 and count.mission_type == mission_type
        assert (count.target_system, count.target_component) == (255, 190)


def test_timesync_answered_with_sim_clock(any_flavour: Gcs):
    g = any_flavour
    g.step(1.0)
    g.send(g.mav.timesync_encode(0, 123456789))
    g.step(0.1)
    (reply,) = g.messages("TIMESYNC", 1)
    assert reply.ts1 == 123456789
    assert reply.tc1 == pytest.approx(g.sim.t_s * 1e9, abs=0.2e9)


def test_time_boot_ms_is_the_monotonic_sim_clock(any_flavour: Gcs):
    g = any_flavour
    g.step(3.0)
    times = [m.time_boot_ms for m in g.messages("ATTITUDE", 1)]
    assert all(b > a for a, b in itertools.pairwise(times))
    assert times[-1] == pytest.approx(g.sim.t_s * 1000, abs=25)


def test_each_vehicle_has_its_own_home_and_local_origin(any_flavour: Gcs):
    g = any_flavour
    g.step(2.5)
    homes = {m.get_srcSystem(): m for m in g.messages("HOME_POSITION")}
    local = {m.get_srcSystem(): m for m in g.messages("LOCAL_POSITION_NED")}
    glob = {m.get_srcSystem(): m for m in g.messages("GLOBAL_POSITION_INT")}
    assert homes[1].latitude != homes[2].latitude or homes[1].longitude != homes[2].longitude
    for sysid in (1, 2):
        assert abs(local[sysid].x) < 0.01 and abs(local[sysid].y) < 0.01
    # The homes are the spawn spacing apart (3 m east), seen through geodesy.
    import pymap3d

    n, e, _d = pymap3d.geodetic2ned(
        glob[2].lat / 1e7, glob[2].lon / 1e7, glob[2].alt / 1e3, glob[1].lat / 1e7, glob[1].lon / 1e7, glob[1].alt / 1e3
    )
    assert math.hypot(n, e) == pytest.approx(3.0, abs=0.05)


def test_sys_status_health_bits_and_battery(any_flavour: Gcs):
    g = any_flavour
    g.step(1.5)
    s = g.messages("SYS_STATUS", 1)[-1]
    for bit in (
        mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO,
        mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
        mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG,
        mavlink.MAV_SYS_STATUS_SENSOR_GPS,
    ):
        assert s.onboard_control_sensors_present & bit and s.onboard_control_sensors_health & bit
    assert s.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK
    assert not s.onboard_control_sensors_present & mavlink.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
    assert 12000 < s.voltage_battery < 12700 and s.battery_remaining == 100
    b = g.messages("BATTERY_STATUS", 1)[-1]
    assert b.voltages[0] == pytest.approx(s.voltage_battery / 3, abs=2) and b.voltages[3] == 65535


@pytest.mark.parametrize("mask_bits", range(0, 1 << 5))
def test_every_typemask_combination_reaches_the_controller(mask_bits: int):
    """Bits: position, velocity, acceleration, yaw, yaw rate ignored (1) or used (0)."""
    g = Gcs(drones=1, autopilot="px4")
    try:
        mask = 0
        for k, group in enumerate((0b111, 0b111000, 0b111000000, 1024, 2048)):
            if mask_bits >> k & 1:
                mask |= group
        v = g.vehicle()
        g.stream_target(
            1.5,
            10.0,
            type_mask=mask,
            pos=(1.0, 2.0, -3.0),
            vel=(0.5, 0.0, 0.0),
            acc=(0.0, 0.2, 0.0),
            yaw=0.7,
            yaw_rate=0.1,
        )
        kinematic = (mask_bits & 0b111) != 0b111
        if not kinematic:
            assert v.target is None
            assert any("invalid" in t or "ignores" in t for t in g.texts())
            return
        assert g.result(176, 1, 6, 0) == 0  # OFFBOARD
        sp = g.sim.sp
        assert np.isnan(sp.pos[0]).all() == bool(mask_bits & 1)
        assert np.isnan(sp.vel[0]).all() == bool(mask_bits & 2)
        assert np.isnan(sp.acc[0]).all() == bool(mask_bits & 4)
        assert math.isnan(sp.yaw[0]) == bool(mask_bits & 8)
        assert math.isnan(sp.yawrate[0]) == bool(mask_bits & 16)
        if not mask_bits & 1:
            local = g.sim.world_to_local(0, sp.pos[0])
            np.testing.assert_allclose(local, [1.0, 2.0, -3.0], atol=1e-6)
    finally:
        g.close()


def test_force_setpoints_and_unsupported_frames_are_rejected(any_flavour: Gcs):
    g = any_flavour
    g.local_target(type_mask=0b110000111111 | 512, acc=(1.0, 0.0, 0.0))
    g.step(0.1)
    assert g.vehicle().target is None
    assert any("force" in t for t in g.texts())
    t0 = g.sim.t_s
    g.local_target(type_mask=3576, pos=(1.0, 0.0, -2.0), frame=mavlink.MAV_FRAME_GLOBAL)
    g.step(0.1)
    assert g.vehicle().target is None
    assert any("frame" in t for t in g.texts(since=t0))
