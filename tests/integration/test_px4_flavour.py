"""PX4 flavour over real UDP: modes, arming rules, commands, offboard rules and failsafes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from .harness import NAN, POS_ONLY, VEL_ONLY, Gcs

pytestmark = pytest.mark.integration

HOLD = (4 << 16) | (3 << 24)
OFFBOARD = 6 << 16
ACCEPTED, TEMP_REJECTED, DENIED, UNSUPPORTED = 0, 1, 2, 3


def _heartbeat(g: Gcs, sysid: int = 1):
    g.step(1.0)
    return g.messages("HEARTBEAT", sysid)[-1]


def test_boot_mode_is_hold_and_custom_mode_encoding(px4: Gcs):
    hb = _heartbeat(px4)
    assert hb.custom_mode == HOLD
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.system_status == mavlink.MAV_STATE_STANDBY


def test_arm_disarm_and_denials(px4: Gcs):
    g = px4
    assert g.result(400, 1) == ACCEPTED
    hb = _heartbeat(g)
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED and hb.system_status == mavlink.MAV_STATE_ACTIVE
    assert g.result(400, 0) == ACCEPTED and not g.vehicle().armed
    assert g.result(400, 7) == DENIED
    # Arming is refused in LAND and RTL, also when forced (PX4 runs the checks for MAVLink arming).
    assert g.result(176, 1, 4, 6) == ACCEPTED  # AUTO.LAND selected while disarmed
    assert g.result(400, 1) == TEMP_REJECTED
    assert g.result(400, 1, 21196) == TEMP_REJECTED
    assert any("Mode not suitable" in t for t in g.texts())
    # POSCTL needs manual control input; without it, arming there is refused.
    assert g.result(176, 1, 3, 0) == ACCEPTED
    assert g.result(400, 1) == TEMP_REJECTED
    assert any("No manual control input" in t for t in g.texts())


def test_takeoff_default_altitude_and_amsl_altitude(px4: Gcs):
    g = px4
    g.takeoff_px4(4.0)
    assert g.altitude() == pytest.approx(4.0, abs=0.3)
    # Vehicle 2: takeoff with an AMSL altitude 7 m above its home.
    home_alt = g.sim.home_geo[1, 2]
    assert g.result(400, 1, sysid=2) == ACCEPTED
    assert g.result(22, NAN, 0, 0, NAN, NAN, NAN, home_alt + 7.0, sysid=2) == ACCEPTED
    g.until(lambda: g.mode(2) == "HOLD", 30)
    assert g.altitude(2) == pytest.approx(7.0, abs=0.3)
    # Climb rate limited to MPC_TKO_SPEED.
    assert g.vehicle(2).params["MPC_TKO_SPEED"] == 1.5


def test_takeoff_accepted_while_disarmed_climbs_once_armed(px4: Gcs):
    g = px4
    assert g.result(22, NAN, 0, 0, NAN, NAN, NAN, NAN) == ACCEPTED
    assert g.mode() == "TAKEOFF"
    g.step(2.0)
    assert g.altitude() < 0.01
    assert g.result(400, 1) == ACCEPTED
    g.until(lambda: g.mode() == "HOLD", 20)
    assert g.altitude() == pytest.approx(2.5, abs=0.3)  # MIS_TAKEOFF_ALT default


def test_disarm_in_air_denied_force_disarm_drops(px4: Gcs):
    g = px4
    g.takeoff_px4(5.0)
    assert g.result(400, 0) == TEMP_REJECTED
    assert any("not landed" in t for t in g.texts())
    assert g.vehicle().armed
    assert g.result(400, 0, 21196) == ACCEPTED
    g.step(0.5)
    assert g.vehicle().vel[2] > 2.0  # falling


def test_land_then_auto_disarm_after_com_disarm_land(px4: Gcs):
    g = px4
    g.takeoff_px4(3.0)
    assert g.result(21, 0, 0, 0, NAN, NAN, NAN, NAN) == ACCEPTED
    g.until(lambda: g.vehicle().landed, 30)
    t_landed = g.sim.t_s
    g.until(lambda: not g.vehicle().armed, 10)
    assert g.sim.t_s - t_landed == pytest.approx(2.0, abs=0.35)  # COM_DISARM_LAND
    assert any("Disarmed by landing" in t for t in g.texts())


def test_preflight_auto_disarm(px4: Gcs):
    g = px4
    g.vehicle().params.set("COM_DISARM_PRFLT", 4.0)
    assert g.result(400, 1) == ACCEPTED
    took = g.until(lambda: not g.vehicle().armed, 10)
    assert took == pytest.approx(4.0, abs=0.25)


def test_rtl_climbs_returns_descends_and_lands(px4: Gcs):
    g = px4
    v = g.vehicle()
    v.params.set("RTL_RETURN_ALT", 8.0)
    v.params.set("RTL_DESCEND_ALT", 4.0)
    g.takeoff_px4(3.0)
    g.stream_target(1.2, 10, type_mask=POS_ONLY, pos=(15.0, 5.0, -3.0))
    assert g.result(176, 1, 6, 0) == ACCEPTED
    g.stream_target(12, 10, type_mask=POS_ONLY, pos=(15.0, 5.0, -3.0))
    assert g.result(20) == ACCEPTED
    max_alt = 0.0

    def home_and_down() -> bool:
        nonlocal max_alt
        max_alt = max(max_alt, g.altitude())
        return not v.armed

    g.until(home_and_down, 90)
    assert max_alt == pytest.approx(8.0, abs=0.5)
    assert np.hypot(*(v.pos[:2] - v.home[:2])) < 0.5


def test_offboard_requires_a_stream_faster_than_2hz_for_1s(px4: Gcs):
    g = px4
    g.takeoff_px4(3.0)
    assert g.result(176, 1, 6, 0) == TEMP_REJECTED  # no setpoints at all
    assert any("Offboard is currently not available" in t for t in g.texts())
    g.stream_target(0.5, 10, type_mask=POS_ONLY, pos=(0.0, 0.0, -3.0))
    assert g.result(176, 1, 6, 0) == TEMP_REJECTED  # streamed only 0.5 s
    g.stream_target(3.0, 1.0, type_mask=POS_ONLY, pos=(0.0, 0.0, -3.0))
    assert g.result(176, 1, 6, 0) == TEMP_REJECTED  # 1 Hz is too slow
    g.stream_target(1.2, 5.0, type_mask=POS_ONLY, pos=(0.0, 0.0, -3.0))
    assert g.result(176, 1, 6, 0) == ACCEPTED
    assert _heartbeat(g).custom_mode == OFFBOARD


def test_offboard_velocity_and_position_tracking(px4: Gcs):
    g = px4
    g.takeoff_px4(3.0)
    g.stream_target(1.2, 10, type_mask=POS_ONLY, pos=(0.0, 0.0, -3.0))
    assert g.result(176, 1, 6, 0) == ACCEPTED
    g.stream_target(4.0, 20, type_mask=VEL_ONLY, vel=(2.0, -1.0, 0.0))
    np.testing.assert_allclose(g.vehicle().vel[:2], [2.0, -1.0], atol=0.1)
    g.stream_target(8.0, 20, type_mask=POS_ONLY, pos=(5.0, 5.0, -6.0))
    local = g.sim.world_to_local(0, g.vehicle().pos)
    np.testing.assert_allclose(local, [5.0, 5.0, -6.0], atol=0.15)


def test_body_ned_velocity_is_rotated_by_heading(px4: Gcs):
    g = px4
    g.takeoff_px4(3.0)
    yaw = math.radians(90)
    g.stream_target(1.2, 10, type_mask=POS_ONLY & ~1024, pos=(0.0, 0.0, -3.0), yaw=yaw)
    assert g.result(176, 1, 6, 0) == ACCEPTED
    g.stream_target(4.0, 10, type_mask=POS_ONLY & ~1024, pos=(0.0, 0.0, -3.0), yaw=yaw)
    g.stream_target(4.0, 20, type_mask=VEL_ONLY & ~1024, vel=(1.5, 0.0, 0.0), yaw=yaw, frame=mavlink.MAV_FRAME_BODY_NED)
    vel = g.vehicle().vel
    np.testing.assert_allclose(vel[:2], [0.0, 1.5], atol=0.1)  # body forward = east at heading 90


def test_offboard_loss_holds_then_returns_without_rc(px4: Gcs):
    g = px4
    g.takeoff_px4(3.0)
    g.stream_target(1.2, 10, type_mask=POS_ONLY, pos=(6.0, 0.0, -3.0))
    assert g.result(176, 1, 6, 0) == ACCEPTED
    g.stream_target(5.0, 10, type_mask=POS_ONLY, pos=(6.0, 0.0, -3.0))
    t_last = g.sim.t_s
    g.until(lambda: g.mode() == "HOLD", 3)
    assert g.sim.t_s - t_last == pytest.approx(1.0, abs=0.25)  # COM_OF_LOSS_T
    assert any("Failsafe activated, entering Hold for 5 seconds" in t for t in g.texts())
    g.until(lambda: g.mode() == "RTL", 7)
    assert g.sim.t_s - t_last == pytest.approx(6.0, abs=0.3)  # + COM_FAIL_ACT_T, COM_OBL_RC_ACT 0 -> Return


@pytest.mark.parametrize("action, mode", [(4, "LAND"), (5, "HOLD"), (3, "RTL")])
def test_offboard_loss_action_follows_com_obl_rc_act(px4: Gcs, action: int, mode: str):
    g = px4
    v = g.vehicle()
    v.params.set("COM_OBL_RC_ACT", action)
    v.params.set("COM_FAIL_ACT_T", 0.0)
    v.params.set("COM_OF_LOSS_T", 2.0)
    g.takeoff_px4(3.0)
    g.stream_target(1.2, 10, type_mask=POS_ONLY, pos=(0.0, 0.0, -3.0))
    assert g.result(176, 1, 6, 0) == ACCEPTED
    t_last = g.sim.t_s
    g.until(lambda: g.mode() != "OFFBOARD", 5)
    assert g.sim.t_s - t_last == pytest.approx(2.0, abs=0.25)
    assert g.mode() == mode


def test_gcs_heartbeat_loss_runs_nav_dll_act(px4: Gcs):
    g = px4
    v = g.vehicle()
    v.params.set("NAV_DLL_ACT", 2)  # Return
    v.params.set("COM_FAIL_ACT_T", 0.0)
    g.takeoff_px4(3.0)
    for _ in range(5):
        g.heartbeat()
        g.step(1.0)
    t_last = g.sim.t_s - 1.0
    g.until(lambda: g.mode() == "RTL", 15)
    assert g.sim.t_s - t_last == pytest.approx(10.0, abs=0.3)  # COM_DL_LOSS_T
    assert any("Connection to ground station lost" in t for t in g.texts())
    g.heartbeat()
    g.step(0.2)
    assert any("regained" in t for t in g.texts())


def test_heartbeats_from_non_gcs_do_not_count_and_default_action_is_none(px4: Gcs):
    g = px4
    g.takeoff_px4(3.0)
    for _ in range(3):
        g.heartbeat()
        g.step(1.0)
    g.step(12.0)
    assert g.mode() == "HOLD"  # NAV_DLL_ACT default 0: warn only
    assert any("Connection to ground station lost" in t for t in g.texts())


def test_low_and_critical_battery(px4: Gcs):
    g = px4
    v = g.vehicle()
    v.params.set("COM_LOW_BAT_ACT", 2)  # Land at critical
    v.params.set("COM_FAIL_ACT_T", 0.0)
    g.takeoff_px4(3.0)
    cap = g.sim.airframe.battery_capacity_mah
    g.sim.state.battery_used_mah[0] = cap * (1 - 0.14)
    g.step(0.5)
    assert any("Low battery level" in t for t in g.texts())
    assert g.mode() == "HOLD"
    g.sim.state.battery_used_mah[0] = cap * (1 - 0.065)
    g.step(0.5)
    assert any("Critical battery level" in t for t in g.texts())
    assert g.mode() == "LAND"
    g.step(1.2)
    s = g.messages("SYS_STATUS", 1)[-1]
    assert not s.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_SENSOR_BATTERY


def test_geofence_breach_returns(px4: Gcs):
    g = px4
    v = g.vehicle()
    v.params.set("GF_MAX_HOR_DIST", 8.0)
    v.params.set("GF_ACTION", 3)
    g.takeoff_px4(3.0)
    g.stream_target(1.2, 10, type_mask=POS_ONLY, pos=(0.0, 0.0, -3.0))
    assert g.result(176, 1, 6, 0) == ACCEPTED
    g.stream_target(8.0, 10, type_mask=POS_ONLY, pos=(20.0, 0.0, -3.0))
    assert any("Geofence violation" in t for t in g.texts())
    assert g.mode() == "RTL"


def test_mpc_xy_vel_max_limits_offboard_speed(px4: Gcs):
    g = px4
    g.vehicle().params.set("MPC_XY_VEL_MAX", 3.0)
    g.takeoff_px4(3.0)
    g.stream_target(1.2, 10, type_mask=POS_ONLY, pos=(0.0, 0.0, -3.0))
    assert g.result(176, 1, 6, 0) == ACCEPTED
    speeds = []
    for _ in range(60):
        g.stream_target(0.1, 10, type_mask=POS_ONLY, pos=(40.0, 0.0, -3.0))
        speeds.append(float(np.hypot(*g.vehicle().vel[:2])))
    assert max(speeds) < 3.3 and max(speeds) > 2.7


def test_do_reposition_and_legacy_set_mode(px4: Gcs):
    g = px4
    g.takeoff_px4(3.0)
    lat, lon, alt = g.sim.home_geo[0]
    # 10 m north of home, 6 m above home (AMSL altitude).
    import pymap3d

    tlat, tlon, _ = pymap3d.ned2geodetic(10.0, 0.0, 0.0, lat, lon, alt)
    assert g.result(192, -1, 0, 0, NAN, tlat, tlon, alt + 6.0) == UNSUPPORTED  # flags must be CHANGE_MODE
    assert g.result(192, -1, 1, 0, NAN, tlat, tlon, alt + 6.0) == ACCEPTED
    g.step(15.0)
    local = g.sim.world_to_local(0, g.vehicle().pos)
    np.testing.assert_allclose(local, [10.0, 0.0, -6.0], atol=0.2)
    t0 = g.sim.t_s
    g.send(g.mav.set_mode_encode(1, 1, (4 << 16) | (6 << 24)))
    g.step(0.2)
    assert g.mode() == "LAND"
    assert [a.result for a in g.messages("COMMAND_ACK", 1, since=t0)] == [ACCEPTED]


def test_command_int_reposition(px4: Gcs):
    g = px4
    g.takeoff_px4(3.0)
    lat, lon, alt = g.sim.home_geo[0]
    import pymap3d

    tlat, tlon, _ = pymap3d.ned2geodetic(0.0, -8.0, 0.0, lat, lon, alt)
    assert (
        g.command_int(192, mavlink.MAV_FRAME_GLOBAL, -1, 1, 0, NAN, round(tlat * 1e7), round(tlon * 1e7), alt + 4.0)
        == ACCEPTED
    )
    g.step(12.0)
    np.testing.assert_allclose(g.sim.world_to_local(0, g.vehicle().pos), [0.0, -8.0, -4.0], atol=0.2)


def test_global_int_target_relative_altitude(px4: Gcs):
    g = px4
    g.takeoff_px4(3.0)
    lat, lon, alt = g.sim.home_geo[0]
    import pymap3d

    tlat, tlon, _ = pymap3d.ned2geodetic(4.0, 4.0, 0.0, lat, lon, alt)

    def send() -> None:
        g.send(
            g.mav.set_position_target_global_int_encode(
                0,
                1,
                1,
                mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                POS_ONLY,
                round(tlat * 1e7),
                round(tlon * 1e7),
                5.0,
                0,
                0,
                0,
                0,
                0,
                0,
                0,
                0,
            )
        )

    for _ in range(12):
        send()
        g.step(0.1)
    assert g.result(176, 1, 6, 0) == ACCEPTED
    for _ in range(100):
        send()
        g.step(0.1)
    np.testing.assert_allclose(g.sim.world_to_local(0, g.vehicle().pos), [4.0, 4.0, -5.0], atol=0.15)
