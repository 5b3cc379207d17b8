"""ArduCopter flavour over real UDP: modes, arming, GUIDED rules, timeouts and failsafes."""

from __future__ import annotations

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from .harness import NAN, POS_ONLY, VEL_ONLY, Gcs

pytestmark = pytest.mark.integration

ACCEPTED, DENIED, UNSUPPORTED, FAILED = 0, 2, 3, 4
GUIDED, LOITER, RTL, LAND, BRAKE = 4, 5, 6, 9, 17


def test_boot_mode_stabilize_heartbeat_fields(ap: Gcs):
    ap.step(1.0)
    hb = ap.messages("HEARTBEAT", 1)[-1]
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA and hb.custom_mode == 0
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert hb.system_status == mavlink.MAV_STATE_STANDBY


def test_takeoff_rules(ap: Gcs):
    g = ap
    assert g.result(22, 0, 0, 0, 0, 0, 0, 5) == FAILED  # disarmed
    assert g.result(400, 1) == ACCEPTED  # STABILIZE is armable
    assert g.result(22, 0, 0, 0, 0, 0, 0, 5) == FAILED  # STABILIZE has no user takeoff
    assert g.result(176, 1, GUIDED) == ACCEPTED
    assert g.result(22, 0, 0, 0, 0, 0, 0, 0) == FAILED  # not above the current altitude
    assert g.result(22, 0, 0, 0, 0, 0, 0, 6) == ACCEPTED
    g.until(lambda: g.altitude() > 5.8 and abs(g.vehicle().vel[2]) < 0.1, 20)
    assert g.altitude() == pytest.approx(6.0, abs=0.2)  # relative to home
    assert g.result(22, 0, 0, 0, 0, 0, 0, 9) == FAILED  # already flying
    hb = g.messages("HEARTBEAT", 1)[-1]
    assert hb.custom_mode == GUIDED and hb.system_status == mavlink.MAV_STATE_ACTIVE


def test_armed_on_ground_reports_standby_and_auto_disarms(ap: Gcs):
    g = ap
    assert g.result(176, 1, GUIDED) == ACCEPTED
    assert g.result(400, 1) == ACCEPTED
    g.step(1.2)
    assert g.messages("HEARTBEAT", 1)[-1].system_status == mavlink.MAV_STATE_STANDBY
    took = g.until(lambda: not g.vehicle().armed, 15)
    assert took == pytest.approx(10.0 - 1.2, abs=0.3)  # DISARM_DELAY 10 s after arming


def test_arming_refused_in_non_armable_modes_unless_forced(ap: Gcs):
    g = ap
    assert g.result(176, 1, RTL) == ACCEPTED
    assert g.result(400, 1) == FAILED
    assert any("Mode not armable" in t for t in g.texts())
    assert g.result(400, 1, 21196) == FAILED  # 21196 is the disarm magic only
    assert g.result(400, 1, 2989) == ACCEPTED  # ArduPilot's force-arm magic


def test_mode_change_failures(ap: Gcs):
    g = ap
    assert g.result(176, 1, 3) == FAILED  # AUTO without a mission
    assert g.result(176, 1, 99) == FAILED
    assert g.result(176, 0, GUIDED) == UNSUPPORTED  # custom-mode flag missing
    t0 = g.sim.t_s
    g.send(g.mav.set_mode_encode(1, 1, LOITER))
    g.step(0.1)
    assert g.mode() == "LOITER"
    (ack,) = [a for a in g.messages("COMMAND_ACK", 1, since=t0)]
    assert ack.command == 11 and ack.result == ACCEPTED


def test_disarm_in_air_needs_force(ap: Gcs):
    g = ap
    g.takeoff_ap(4.0)
    assert g.result(400, 0) == FAILED
    assert g.result(400, 0, 21196) == ACCEPTED
    assert not g.vehicle().armed


def test_targets_only_in_guided_and_velocity_times_out(ap: Gcs):
    g = ap
    g.takeoff_ap(4.0)
    assert g.result(176, 1, LOITER) == ACCEPTED
    g.stream_target(2.0, 10, type_mask=VEL_ONLY, vel=(2.0, 0.0, 0.0))
    assert np.hypot(*g.vehicle().vel[:2]) < 0.2  # ignored outside GUIDED
    assert g.result(176, 1, GUIDED) == ACCEPTED
    g.stream_target(6.0, 10, type_mask=VEL_ONLY, vel=(2.0, 0.0, 0.0))
    assert g.vehicle().vel[0] == pytest.approx(2.0, abs=0.15)
    t_last = g.sim.t_s
    g.until(lambda: np.hypot(*g.vehicle().vel[:2]) < 0.3, 10)
    assert g.sim.t_s - t_last == pytest.approx(3.0 + 0.8, abs=0.8)  # GUID_TIMEOUT then braking
    assert g.mode() == "GUIDED"
    # Position targets do not time out.
    g.stream_target(0.2, 10, type_mask=POS_ONLY, pos=(3.0, 3.0, -4.0))
    g.step(12.0)
    np.testing.assert_allclose(g.sim.world_to_local(0, g.vehicle().pos), [3.0, 3.0, -4.0], atol=0.15)


def test_offset_and_body_frames(ap: Gcs):
    g = ap
    g.takeoff_ap(4.0)
    start = g.vehicle().pos.copy()
    g.local_target(type_mask=POS_ONLY, pos=(2.0, -1.0, 0.0), frame=mavlink.MAV_FRAME_LOCAL_OFFSET_NED)
    g.step(8.0)
    np.testing.assert_allclose(g.vehicle().pos - start, [2.0, -1.0, 0.0], atol=0.15)
    g.local_target(type_mask=POS_ONLY, frame=mavlink.MAV_FRAME_GLOBAL)  # unsupported: stop and hold
    g.step(0.2)
    assert any("frame" in t for t in g.texts())


def test_guided_speed_limited_by_wpnav_speed(ap: Gcs):
    g = ap
    g.vehicle().params.set("WPNAV_SPEED", 400.0)
    g.takeoff_ap(4.0)
    g.local_target(type_mask=POS_ONLY, pos=(40.0, 0.0, -4.0))
    peak = 0.0
    for _ in range(80):
        g.step(0.1)
        peak = max(peak, float(np.hypot(*g.vehicle().vel[:2])))
    assert 3.6 < peak < 4.4


def test_land_disarms_on_touchdown(ap: Gcs):
    g = ap
    g.takeoff_ap(4.0)
    assert g.result(21) == ACCEPTED
    g.until(lambda: g.vehicle().landed, 30)
    g.until(lambda: not g.vehicle().armed, 1.0)
    assert g.mode() == "LAND"


def test_rtl_loiters_then_lands_at_home(ap: Gcs):
    g = ap
    v = g.vehicle()
    v.params.set("RTL_ALT", 800)
    v.params.set("RTL_LOIT_TIME", 2000)
    g.takeoff_ap(4.0)
    g.local_target(type_mask=POS_ONLY, pos=(12.0, -6.0, -4.0))
    g.step(10.0)
    assert g.result(20) == ACCEPTED
    max_alt = 0.0

    def done() -> bool:
        nonlocal max_alt
        max_alt = max(max_alt, g.altitude())
        return not v.armed

    g.until(done, 90)
    assert max_alt == pytest.approx(8.0, abs=0.4)
    assert np.hypot(*(v.pos[:2] - v.home[:2])) < 0.5


def test_gcs_failsafe_counts_only_sysid_mygcs(ap: Gcs):
    g = ap
    v = g.vehicle()
    v.params.set("FS_GCS_ENABLE", 1)  # RTL
    g.takeoff_ap(4.0)
    mavsdk_like = mavlink.MAVLink(None, srcSystem=245, srcComponent=190)
    for _ in range(3):
        g.heartbeat()
        g.step(1.0)
    t_last = g.sim.t_s - 1.0
    for _ in range(10):  # heartbeats from sysid 245 do not count
        g.send(mavsdk_like.heartbeat_encode(6, 8, 0, 0, 0, 3), mav=mavsdk_like)
        g.step(0.5)
        if g.mode() == "RTL":
            break
    assert g.mode() == "RTL"
    assert g.sim.t_s - t_last == pytest.approx(5.0, abs=0.6)  # FS_GCS_TIMEOUT
    assert any("GCS Failsafe" in t for t in g.texts())


def test_battery_failsafe_after_low_timer(ap: Gcs):
    g = ap
    v = g.vehicle()
    v.params.set("BATT_FS_LOW_ACT", 1)  # Land
    g.takeoff_ap(4.0)
    g.sim.state.battery_used_mah[0] = g.sim.airframe.battery_capacity_mah * 0.97
    took = g.until(lambda: g.mode() == "LAND", 20)
    assert took == pytest.approx(10.0, abs=0.5)  # BATT_LOW_TIMER
    assert any("Battery 1 is low" in t for t in g.texts())


def test_do_reposition_needs_command_int_and_guided(ap: Gcs):
    g = ap
    g.takeoff_ap(4.0)
    assert g.result(176, 1, LOITER) == ACCEPTED
    lat, lon, alt = g.sim.home_geo[0]
    import pymap3d

    tlat, tlon, _ = pymap3d.ned2geodetic(6.0, 2.0, 0.0, lat, lon, alt)
    assert g.result(192, -1, 1, 0, NAN, tlat, tlon, 5.0) == UNSUPPORTED  # COMMAND_LONG
    frame = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    x, y = round(tlat * 1e7), round(tlon * 1e7)
    assert g.command_int(192, frame, -1, 0, 0, NAN, x, y, 5.0) == DENIED  # not GUIDED, no flag
    assert g.command_int(192, frame, -1, 1, 0, NAN, x, y, 5.0) == ACCEPTED
    assert g.mode() == "GUIDED"
    g.step(10.0)
    np.testing.assert_allclose(g.sim.world_to_local(0, g.vehicle().pos), [6.0, 2.0, -5.0], atol=0.15)


def test_brake_stops_and_holds(ap: Gcs):
    g = ap
    g.takeoff_ap(4.0)
    g.stream_target(2.0, 10, type_mask=VEL_ONLY, vel=(3.0, 0.0, 0.0))
    assert g.result(176, 1, BRAKE) == ACCEPTED
    g.step(4.0)
    assert np.hypot(*g.vehicle().vel[:2]) < 0.1
    assert g.messages("HEARTBEAT", 1)[-1].custom_mode == BRAKE


def test_wpnav_accel_limits_horizontal_acceleration(ap: Gcs):
    g = ap
    g.vehicle().params.set("WPNAV_ACCEL", 100.0)  # 1 m/s^2
    g.takeoff_ap(4.0)
    g.local_target(type_mask=POS_ONLY, pos=(30.0, 0.0, -4.0))
    speeds = []
    for _ in range(20):
        g.step(0.1)
        speeds.append(float(np.hypot(*g.vehicle().vel[:2])))
    accel = np.diff(speeds) / 0.1
    assert accel.max() < 1.1  # the limit is 1 m/s^2
    # Commanded 1 m/s^2 against linear drag c/m = 0.4 1/s: v(2 s) = 2.5 (1 - exp(-0.8)) = 1.38 m/s.
    assert speeds[-1] == pytest.approx(1.38, abs=0.15)


def test_fence_breach_returns(ap: Gcs):
    g = ap
    v = g.vehicle()
    v.params.set("FENCE_ENABLE", 1)
    v.params.set("FENCE_RADIUS", 30.0)
    g.takeoff_ap(4.0)
    g.local_target(type_mask=POS_ONLY, pos=(60.0, 0.0, -4.0))
    g.until(lambda: g.mode() == "RTL", 30)
    assert any("Fence Breached" in t for t in g.texts())
    assert float(np.hypot(*(v.pos[:2] - v.home[:2]))) == pytest.approx(30.0, abs=3.0)
