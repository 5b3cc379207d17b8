"""ArduPilot Copter flavour: modes, parameters, GUIDED rules and failsafes as ArduCopter has them.

Facts follow ArduCopter 4.5/4.6 (ArduCopter/mode.h, mode_guided.cpp, GCS_MAVLink_Copter.cpp,
events.cpp): custom_mode is the mode number; the boot mode is STABILIZE; NAV_TAKEOFF works only
armed, landed and in a mode with user takeoff, altitude relative to home; SET_POSITION_TARGET
messages are used only in GUIDED (frames LOCAL_NED, LOCAL_OFFSET_NED, BODY_NED, BODY_OFFSET_NED),
velocity and acceleration targets expire after GUID_TIMEOUT and the vehicle brakes and
hovers; the GCS failsafe counts only heartbeats from SYSID_MYGCS; LAND disarms on touchdown.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from sitl.params import MAV_PARAM_TYPE_INT8 as I8
from sitl.params import MAV_PARAM_TYPE_INT16 as I16
from sitl.params import MAV_PARAM_TYPE_INT32 as I32
from sitl.params import MAV_PARAM_TYPE_REAL32 as F32
from sitl.params import ParamDef
from sitl.vehicle import (
    FORCE_MAGIC,
    MAV_FRAME_BODY_NED,
    MAV_FRAME_BODY_OFFSET_NED,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MAV_FRAME_LOCAL_NED,
    MAV_FRAME_LOCAL_OFFSET_NED,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_MODE_FLAG_GUIDED_ENABLED,
    MAV_MODE_FLAG_MANUAL_INPUT_ENABLED,
    MAV_MODE_FLAG_SAFETY_ARMED,
    MAV_MODE_FLAG_STABILIZE_ENABLED,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_FAILED,
    MAV_RESULT_UNSUPPORTED,
    MAV_SEVERITY_CRITICAL,
    MAV_SEVERITY_INFO,
    MAV_SEVERITY_WARNING,
    MAV_STATE_ACTIVE,
    MAV_STATE_CRITICAL,
    MAV_STATE_STANDBY,
    Behaviour,
    RejectedTarget,
    RtlPhase,
    Target,
    Vehicle,
)

if TYPE_CHECKING:
    from sitl.sim import Simulation

MAV_AUTOPILOT_ARDUPILOTMEGA = 3
FORCE_ARM_MAGIC = 2989  # ArduPilot's magic_force_arm_value; disarm uses 21196

STABILIZE, ACRO, ALT_HOLD, AUTO, GUIDED, LOITER, RTL, CIRCLE, LAND = 0, 1, 2, 3, 4, 5, 6, 7, 9
POSHOLD, BRAKE, SMART_RTL = 16, 17, 21
MODE_NAMES = {
    STABILIZE: "STABILIZE",
    ACRO: "ACRO",
    ALT_HOLD: "ALT_HOLD",
    AUTO: "AUTO",
    GUIDED: "GUIDED",
    LOITER: "LOITER",
    RTL: "RTL",
    CIRCLE: "CIRCLE",
    LAND: "LAND",
    POSHOLD: "POSHOLD",
    BRAKE: "BRAKE",
    SMART_RTL: "SMART_RTL",
}
PILOT_MODES = {STABILIZE, ACRO, ALT_HOLD, LOITER, POSHOLD}
ARMABLE_MODES = {STABILIZE, ACRO, ALT_HOLD, LOITER, POSHOLD, GUIDED}
TAKEOFF_MODES = {GUIDED, LOITER, POSHOLD}
NE_CONTROL_MODES = {GUIDED, LOITER, RTL, LAND, POSHOLD, BRAKE, AUTO}

_SRC = "ArduCopter/Parameters.cpp"
_WP = "libraries/AC_WPNav/AC_WPNav.cpp"
_BATT = "libraries/AP_BattMonitor/AP_BattMonitor_Params.cpp"
_FENCE = "libraries/AC_Fence/AC_Fence.cpp"

# fmt: off
AP_PARAMS = [
    ParamDef("WPNAV_SPEED", F32, 1000.0, 20.0, 2000.0, "cm/s", f"horizontal speed in GUIDED and auto; {_WP}"),
    ParamDef("WPNAV_SPEED_UP", F32, 250.0, 10.0, 1000.0, "cm/s", f"climb speed in auto modes; {_WP}"),
    ParamDef("WPNAV_SPEED_DN", F32, 150.0, 10.0, 500.0, "cm/s", f"descent speed in auto modes; {_WP}"),
    ParamDef("WPNAV_ACCEL", F32, 250.0, 50.0, 500.0, "cm/s^2", f"horizontal acceleration; {_WP}"),
    ParamDef("PILOT_SPEED_UP", I16, 250, 50, 500, "cm/s", f"pilot climb rate; {_SRC}"),
    ParamDef("LAND_SPEED", I16, 50, 30, 200, "cm/s", f"final descent speed; {_SRC}"),
    ParamDef("LAND_SPEED_HIGH", I16, 0, 0, 500, "cm/s", f"descent above LAND_ALT_LOW (0: WPNAV_SPEED_DN); {_SRC}"),
    ParamDef("LAND_ALT_LOW", I16, 1000, 100, 10000, "cm", f"altitude of the slow final descent; {_SRC}"),
    ParamDef("RTL_ALT", I32, 1500, 200, 300000, "cm", f"return altitude; {_SRC}"),
    ParamDef("RTL_ALT_FINAL", I16, 0, 0, 1000, "cm", f"final altitude after RTL (0: land); {_SRC}"),
    ParamDef("RTL_LOIT_TIME", I32, 5000, 0, 60000, "ms", f"loiter above home before descending; {_SRC}"),
    ParamDef("RTL_SPEED", I16, 0, 0, 2000, "cm/s", f"return speed (0: WPNAV_SPEED); {_SRC}"),
    ParamDef("FS_GCS_ENABLE", I8, 0, 0, 7, "enum", f"GCS failsafe: 0 off, 1 RTL, 3 SmartRTL/RTL, 4 SmartRTL/Land, 5 Land, 6 RTL, 7 Brake/Land; {_SRC}"),
    ParamDef("FS_GCS_TIMEOUT", F32, 5.0, 2.0, 120.0, "s", f"GCS heartbeat timeout; {_SRC}"),
    ParamDef("FS_OPTIONS", I32, 16, 0, 127, "bitmask", f"bit 4: continue in pilot modes on GCS failsafe; {_SRC}"),
    ParamDef("SYSID_MYGCS", I16, 255, 1, 255, "sysid", f"the GCS whose heartbeats count; {_SRC}"),
    ParamDef("BATT_LOW_VOLT", F32, 10.5, 0.0, 100.0, "V", f"low battery voltage (0 off); {_BATT}"),
    ParamDef("BATT_CRT_VOLT", F32, 0.0, 0.0, 100.0, "V", f"critical battery voltage (0 off); {_BATT}"),
    ParamDef("BATT_LOW_TIMER", I8, 10, 0, 120, "s", f"time below a threshold before the failsafe; {_BATT}"),
    ParamDef("BATT_FS_LOW_ACT", I8, 0, 0, 6, "enum", f"0 none, 1 Land, 2 RTL, 3 SmartRTL/RTL, 4 SmartRTL/Land, 5 Terminate; {_BATT}"),
    ParamDef("BATT_FS_CRT_ACT", I8, 0, 0, 6, "enum", f"as BATT_FS_LOW_ACT; {_BATT}"),
    ParamDef("DISARM_DELAY", I8, 10, 0, 127, "s", f"auto-disarm when landed (0 off); {_SRC}"),
    ParamDef("ANGLE_MAX", I16, 3000, 1000, 8000, "cdeg", f"tilt limit; {_SRC}"),
    ParamDef("GUID_TIMEOUT", F32, 3.0, 0.1, 5.0, "s", "GUIDED velocity/accel target timeout; ArduCopter/mode_guided.cpp"),
    ParamDef("FENCE_ENABLE", I8, 0, 0, 1, "bool", f"geofence on; {_FENCE}"),
    ParamDef("FENCE_ACTION", I8, 1, 0, 5, "enum", f"0 report, 1 RTL or Land, 2 Land, 3 SmartRTL/RTL, 4 Brake/Land, 5 SmartRTL/Land; {_FENCE}"),
    ParamDef("FENCE_RADIUS", F32, 300.0, 30.0, 10000.0, "m", f"circular fence about home; {_FENCE}"),
    ParamDef("FENCE_ALT_MAX", F32, 100.0, 10.0, 1000.0, "m", f"fence ceiling above home; {_FENCE}"),
]
# fmt: on


class ArduCopterVehicle(Vehicle):
    AUTOPILOT = MAV_AUTOPILOT_ARDUPILOTMEGA
    PARAM_BYTEWISE = False
    # GCS_MAVLINK_Copter::capabilities + common bits (MAVLINK2, MISSION_FENCE, C_CAST)
    CAPABILITIES = 1 | 4 | 8 | 64 | 128 | 256 | 2048 | 8192 | 16384 | 131072
    FLIGHT_SW_VERSION = (4 << 24) | (5 << 16) | (7 << 8) | 255  # 4.5.7, FIRMWARE_VERSION_TYPE_OFFICIAL

    def __init__(self, sim: Simulation, i: int) -> None:
        self.mode = STABILIZE
        self.failsafe = ""
        self.gcs_failsafe = False
        self.batt_low_since: float | None = None
        self.batt_crit_since: float | None = None
        self.batt_stage = 0
        self.fence_breached = False
        self.landed_since_s: float | None = None
        super().__init__(sim, i)
        self.enter_mode(STABILIZE, 0.0)

    def param_defs(self) -> list[ParamDef]:
        return AP_PARAMS

    def param_changed(self, name: str, value: float) -> None:
        if name == "ANGLE_MAX":
            self.sim.gains.tilt_max_rad[self.i] = math.radians(value / 100.0)
            self.sim.gains.refresh()
        elif name == "WPNAV_ACCEL":
            self.sim.gains.acc_xy_max[self.i] = value / 100.0
            self.sim.gains.refresh()
        elif name.startswith(("WPNAV_", "PILOT_SPEED", "RTL_SPEED")):
            self.apply_mode_limits()

    def apply_mode_limits(self) -> None:
        p = self.params
        xy = p["WPNAV_SPEED"] / 100.0
        up, dn = p["WPNAV_SPEED_UP"] / 100.0, p["WPNAV_SPEED_DN"] / 100.0
        if self.mode in PILOT_MODES:
            up = p["PILOT_SPEED_UP"] / 100.0
        if self.behaviour == Behaviour.RTL and p["RTL_SPEED"] > 0:
            xy = p["RTL_SPEED"] / 100.0
        if self.behaviour == Behaviour.LAND or (self.behaviour == Behaviour.RTL and self.rtl_phase == RtlPhase.LAND):
            dn = max(dn, self.land_speed_mps())
        self.set_limits(xy, up, dn)

    # ---- modes --------------------------------------------------------------------------
    @property
    def mode_name(self) -> str:
        return MODE_NAMES.get(self.mode, f"MODE{self.mode}")

    def heartbeat(self) -> tuple[int, int, int]:
        base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MAV_MODE_FLAG_STABILIZE_ENABLED | MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if self.mode in NE_CONTROL_MODES:
            base |= MAV_MODE_FLAG_GUIDED_ENABLED
        if self.armed:
            base |= MAV_MODE_FLAG_SAFETY_ARMED
        if self.failsafe:
            status = MAV_STATE_CRITICAL
        elif not self.armed or self.landed:
            status = MAV_STATE_STANDBY
        else:
            status = MAV_STATE_ACTIVE
        return base, self.mode, status

    def request_mode(self, mode: int, now_s: float) -> int:
        if mode not in MODE_NAMES or mode in (AUTO, CIRCLE, SMART_RTL):
            reason = {AUTO: "no mission", SMART_RTL: "no return path"}.get(mode, "not supported")
            self.text(MAV_SEVERITY_WARNING, f"Mode change to {MODE_NAMES.get(mode, str(mode))} failed: {reason}")
            return MAV_RESULT_FAILED
        self.enter_mode(mode, now_s)
        return MAV_RESULT_ACCEPTED

    def enter_mode(self, mode: int, now_s: float) -> None:
        self.mode = mode
        if mode in PILOT_MODES:
            self.behaviour = Behaviour.MANUAL
            self.phase_since_s = now_s
            self.hold_world = self.pos.copy() if self.landed else self.stopping_point()
            self.sim.sp.set(self.i, pos=self.hold_world)
        elif mode in (GUIDED, BRAKE):
            self.target = None
            if self.landed:
                self.behaviour = Behaviour.IDLE if mode == GUIDED else Behaviour.HOLD
                self.sim.sp.set(self.i, pos=self.pos.copy())
            else:
                self.start_hold(now_s)
                if mode == GUIDED:
                    self.behaviour = Behaviour.EXTERNAL
        elif mode == LAND:
            self.start_land(now_s, self.land_speed_mps())
        elif mode == RTL:
            if self.landed:
                self.behaviour = Behaviour.IDLE
            else:
                self.start_rtl(now_s)
        self.apply_mode_limits()

    # ---- MAVLink inputs -----------------------------------------------------------------
    def set_mode_legacy(self, base_mode: int, custom_mode: int) -> int:
        if not base_mode & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return MAV_RESULT_UNSUPPORTED
        return self.request_mode(custom_mode, self.sim.t_s)

    def command(self, command: int, p: list[float], frame: int | None) -> int:
        now = self.sim.t_s
        if command == 400:
            return self._arm_disarm(p, now)
        if command == 176:
            if not int(p[0]) & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return MAV_RESULT_UNSUPPORTED
            return self.request_mode(round(p[1]), now)
        if command == 22:
            if frame is not None and frame not in (MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
                return MAV_RESULT_DENIED
            return self._takeoff(p[6], now)
        if command == 21:
            return self.request_mode(LAND, now)
        if command == 20:
            return self.request_mode(RTL, now)
        if command == 192:
            if frame is None:
                return MAV_RESULT_UNSUPPORTED  # COMMAND_INT only
            return self._reposition(p, frame, now)
        return MAV_RESULT_UNSUPPORTED

    def _arm_disarm(self, p: list[float], now: float) -> int:
        want = round(p[0]) if math.isfinite(p[0]) else -1
        magic = round(p[1]) if math.isfinite(p[1]) else 0
        if want == 1:
            if self.armed:
                return MAV_RESULT_ACCEPTED
            if magic != FORCE_ARM_MAGIC:
                if self.mode not in ARMABLE_MODES:
                    self.text(MAV_SEVERITY_CRITICAL, "Arm: Mode not armable")
                    return MAV_RESULT_FAILED
                if self.battery_failsafe_active():
                    self.text(MAV_SEVERITY_CRITICAL, "PreArm: Battery failsafe")
                    return MAV_RESULT_FAILED
            self.do_arm(now)
            self.text(MAV_SEVERITY_INFO, "Arming motors")
            self.landed_since_s = now
            self.enter_mode(self.mode, now)
            return MAV_RESULT_ACCEPTED
        if want == 0:
            if not self.armed:
                return MAV_RESULT_ACCEPTED
            if not self.landed and magic != FORCE_MAGIC:
                self.text(MAV_SEVERITY_CRITICAL, "Disarm: not landed")
                return MAV_RESULT_FAILED
            self.do_disarm()
            self.text(MAV_SEVERITY_INFO, "Disarming motors")
            return MAV_RESULT_ACCEPTED
        return MAV_RESULT_FAILED

    def _takeoff(self, alt_rel_m: float, now: float) -> int:
        if not self.armed or not self.landed or self.mode not in TAKEOFF_MODES:
            return MAV_RESULT_FAILED
        if not math.isfinite(alt_rel_m) or alt_rel_m <= self.altitude_rel_m:
            return MAV_RESULT_FAILED
        self.start_takeoff(now, self.home[2] - alt_rel_m)
        self.apply_mode_limits()
        return MAV_RESULT_ACCEPTED

    def takeoff_complete(self, now_s: float) -> None:
        super().takeoff_complete(now_s)
        if self.mode == GUIDED:
            self.behaviour = Behaviour.EXTERNAL
        elif self.mode in PILOT_MODES:
            self.behaviour = Behaviour.MANUAL
        self.apply_mode_limits()

    def _reposition(self, p: list[float], frame: int, now: float) -> int:
        flags = round(p[1]) if math.isfinite(p[1]) else 0
        if self.mode != GUIDED and not flags & 1:
            return MAV_RESULT_DENIED
        lat, lon, alt = p[4], p[5], p[6]
        if not (math.isfinite(lat) and math.isfinite(lon)) or abs(lat) > 90 or abs(lon) > 180:
            return MAV_RESULT_DENIED
        world = self._global_to_world(lat, lon, alt, frame)
        if world is None:
            return MAV_RESULT_DENIED
        if not self.armed or self.landed:
            return MAV_RESULT_FAILED
        if self.mode != GUIDED:
            self.enter_mode(GUIDED, now)
        self.position_target(
            Target(
                world, np.full(3, np.nan), np.full(3, np.nan), p[3] if math.isfinite(p[3]) else math.nan, math.nan, now
            ),
            now,
        )
        return MAV_RESULT_ACCEPTED

    def _global_to_world(self, lat: float, lon: float, alt: float, frame: int) -> np.ndarray | None:
        if frame in (MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_INT):
            amsl = alt
        elif frame in (MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            amsl = self.sim.home_geo[self.i, 2] + alt
        else:
            return None
        return self.sim.geodetic_to_world(lat, lon, amsl)

    def position_target(self, target: Target, now_s: float) -> None:
        # Used only in GUIDED, and only once flying (a landed vehicle needs NAV_TAKEOFF).
        if self.mode != GUIDED or self.landed or self.behaviour == Behaviour.TAKEOFF:
            return
        self.target = target
        self.target_times.append(now_s)
        self.behaviour = Behaviour.EXTERNAL
        self.apply_target(target)

    def check_local_frame(self, frame: int) -> None:
        if frame not in (
            MAV_FRAME_LOCAL_NED,
            MAV_FRAME_LOCAL_OFFSET_NED,
            MAV_FRAME_BODY_NED,
            MAV_FRAME_BODY_OFFSET_NED,
        ):
            if self.mode == GUIDED and not self.landed:
                self.start_hold(self.sim.t_s)
                self.behaviour = Behaviour.EXTERNAL
            raise RejectedTarget(f"SET_POSITION_TARGET_LOCAL_NED frame {frame} not supported")

    def reject_target(self) -> None:
        """Unsupported combination or FORCE: GUIDED stops and holds."""
        if self.mode == GUIDED and not self.landed:
            self.start_hold(self.sim.t_s)
            self.behaviour = Behaviour.EXTERNAL
            self.target = None

    def gcs_heartbeat(self, sysid: int, compid: int, mav_type: int, now_s: float) -> None:
        if sysid != round(self.params["SYSID_MYGCS"]):
            return
        self.last_gcs_heartbeat_s = now_s
        if self.gcs_failsafe:
            self.gcs_failsafe = False
            self.failsafe = ""
            self.text(MAV_SEVERITY_INFO, "GCS Failsafe Cleared")

    # ---- periodic logic -----------------------------------------------------------------
    def land_speed_mps(self) -> float:
        p = self.params
        if self.altitude_rel_m > p["LAND_ALT_LOW"] / 100.0:
            high = p["LAND_SPEED_HIGH"] if p["LAND_SPEED_HIGH"] > 0 else p["WPNAV_SPEED_DN"]
            return high / 100.0
        return p["LAND_SPEED"] / 100.0

    def rtl_alt_m(self) -> float:
        return self.params["RTL_ALT"] / 100.0

    def rtl_final_alt_m(self) -> float:
        return self.params["RTL_ALT_FINAL"] / 100.0

    def rtl_loiter_s(self) -> float:
        return self.params["RTL_LOIT_TIME"] / 1000.0

    def rtl_speed_mps(self) -> float:
        p = self.params
        return (p["RTL_SPEED"] if p["RTL_SPEED"] > 0 else p["WPNAV_SPEED"]) / 100.0

    def rtl_sequence(self) -> list[RtlPhase]:
        # ArduCopter RTL: loiter RTL_LOIT_TIME above home, then land, or descend to
        # RTL_ALT_FINAL and hover there when it is set.
        if self.rtl_final_alt_m() > 0:
            return [RtlPhase.LOITER, RtlPhase.DESCEND]
        return [RtlPhase.LOITER, RtlPhase.LAND]

    def set_rtl_limits(self) -> None:
        self.apply_mode_limits()

    def on_landed_in_land_phase(self, now_s: float) -> None:
        # LAND and RTL run with disarm-on-land.
        if self.armed:
            self.do_disarm("landed")
            self.text(MAV_SEVERITY_INFO, "Disarming motors")

    def tick(self, now_s: float) -> None:
        super().tick(now_s)
        if self.behaviour == Behaviour.LAND or (self.behaviour == Behaviour.RTL and self.rtl_phase == RtlPhase.LAND):
            self.sim.sp.vel[self.i, 2] = self.land_speed_mps()
            self.apply_mode_limits()
        if not self.armed:
            return
        if self.behaviour == Behaviour.MANUAL:
            self._manual_tick(now_s)
        self._guided_timeout(now_s)
        if not self.armed:
            return
        # DISARM_DELAY: landed at zero throttle (not taking off) for this long.
        delay = self.params["DISARM_DELAY"]
        if self.landed and self.behaviour != Behaviour.TAKEOFF:
            if self.landed_since_s is None:
                self.landed_since_s = now_s
            if delay > 0 and now_s - self.landed_since_s >= delay:
                self.do_disarm("auto disarm")
                self.text(MAV_SEVERITY_INFO, "Disarming motors")
                return
        else:
            self.landed_since_s = None
        self._gcs_failsafe(now_s)
        self._battery_failsafe(now_s)
        self._fence(now_s)

    def _manual_tick(self, now_s: float) -> None:
        if self.manual is not None and now_s - self.manual[4] < 1.0:
            x, y, z, r, _ = self.manual
            yaw = self.sim.yaw(self.i)
            speed = self.params["WPNAV_SPEED"] / 100.0
            fwd, right = x / 1000.0, y / 1000.0
            vn = (fwd * math.cos(yaw) - right * math.sin(yaw)) * speed
            ve = (fwd * math.sin(yaw) + right * math.cos(yaw)) * speed
            climb = (z - 500.0) / 500.0
            vd = -climb * self.params["PILOT_SPEED_UP"] / 100.0
            self.sim.sp.set(self.i, vel=np.array([vn, ve, vd]), yawrate=r / 1000.0 * math.radians(100.0))
            if climb > 0.1:
                self.sim.set_flying(self.i, True)

    def _guided_timeout(self, now_s: float) -> None:
        t = self.target
        if self.mode != GUIDED or t is None or t.kinematic == "position":
            return
        if now_s - t.t_s > self.params["GUID_TIMEOUT"]:
            # Targets zeroed: brake and hover, still in GUIDED.
            self.target = None
            self.start_hold(now_s)
            self.behaviour = Behaviour.EXTERNAL

    def run_action(self, action: int, now_s: float, source: str) -> None:
        """Battery/GCS action numbers: 1 Land, 2 RTL (FS_GCS: 1 RTL, 5 Land...) mapped by callers."""
        self.failsafe = source
        if self.landed:
            self.do_disarm(source)
            self.text(MAV_SEVERITY_CRITICAL, f"{source} - Disarming")
            return
        if action == 1:
            self.request_mode(RTL, now_s)
        elif action == 2:
            self.request_mode(LAND, now_s)
        elif action == 3:
            self.text(MAV_SEVERITY_CRITICAL, "Flight termination")
            self.do_disarm("terminate")

    def _gcs_failsafe(self, now_s: float) -> None:
        enable = round(self.params["FS_GCS_ENABLE"])
        if enable == 0 or self.last_gcs_heartbeat_s is None or self.gcs_failsafe:
            return
        if now_s - self.last_gcs_heartbeat_s <= self.params["FS_GCS_TIMEOUT"]:
            return
        self.gcs_failsafe = True
        if self.mode in PILOT_MODES and round(self.params["FS_OPTIONS"]) & 16 and not self.landed:
            self.failsafe = "GCS Failsafe"
            self.text(MAV_SEVERITY_CRITICAL, "GCS Failsafe - Continuing Pilot Control")
            return
        self.text(MAV_SEVERITY_CRITICAL, "GCS Failsafe")
        self.run_action({1: 1, 3: 1, 4: 1, 5: 2, 6: 1, 7: 2}.get(enable, 1), now_s, "GCS Failsafe")

    def battery_failsafe_active(self) -> bool:
        return self.batt_stage > 0

    def battery_critical(self) -> bool:
        return self.batt_stage >= 2

    def _battery_failsafe(self, now_s: float) -> None:
        p = self.params
        volts = float(self.sim.state.battery_voltage_v[self.i])
        timer = p["BATT_LOW_TIMER"]
        low = p["BATT_LOW_VOLT"] > 0 and volts < p["BATT_LOW_VOLT"]
        crit = p["BATT_CRT_VOLT"] > 0 and volts < p["BATT_CRT_VOLT"]
        self.batt_low_since = (self.batt_low_since or now_s) if low else None
        self.batt_crit_since = (self.batt_crit_since or now_s) if crit else None
        stage = 0
        if self.batt_crit_since is not None and now_s - self.batt_crit_since >= timer:
            stage = 2
        elif self.batt_low_since is not None and now_s - self.batt_low_since >= timer:
            stage = 1
        if stage <= self.batt_stage:
            return
        self.batt_stage = stage
        self.text(MAV_SEVERITY_CRITICAL, f"Battery 1 is {'critical' if stage == 2 else 'low'} {volts:.2f}V")
        act = round(p["BATT_FS_CRT_ACT"] if stage == 2 else p["BATT_FS_LOW_ACT"])
        mapped = {1: 2, 2: 1, 3: 1, 4: 2, 5: 3, 6: 1}.get(act)
        if mapped is not None:
            self.run_action(mapped, now_s, "Battery Failsafe")

    def _fence(self, now_s: float) -> None:
        p = self.params
        if not round(p["FENCE_ENABLE"]):
            return
        d = self.pos - self.home
        out = math.hypot(d[0], d[1]) > p["FENCE_RADIUS"] or -d[2] > p["FENCE_ALT_MAX"]
        if out and not self.fence_breached:
            self.fence_breached = True
            self.text(MAV_SEVERITY_CRITICAL, "Fence Breached")
            action = round(p["FENCE_ACTION"])
            if action != 0:
                self.run_action({1: 1, 2: 2, 3: 1, 4: 2, 5: 2}.get(action, 1), now_s, "Fence")
        elif not out:
            self.fence_breached = False

    def prearm_ok(self) -> bool:
        return self.mode in ARMABLE_MODES and not self.battery_failsafe_active()
