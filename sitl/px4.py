"""PX4 flavour: modes, parameters, commands, offboard rules and failsafes as PX4 has them.

Facts follow PX4-Autopilot v1.14-1.16: custom_mode = main << 16 | sub << 24
(src/modules/commander/px4_custom_mode.h); the boot mode is Hold; arming is refused in
RTL and Land; a forced arm over MAVLink still runs the checks, a forced disarm skips the
"not landed" check; NAV_TAKEOFF is accepted while disarmed, altitude AMSL with NaN meaning
MIS_TAKEOFF_ALT; SET_POSITION_TARGET_LOCAL_NED is accepted in frames LOCAL_NED and BODY_NED
only and every valid one is offboard "proof of life" in any mode; offboard loss after
COM_OF_LOSS_T runs COM_OBL_RC_ACT after COM_FAIL_ACT_T in Hold. Defaults come from the
parameter files named in each entry's description.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from sitl.params import MAV_PARAM_TYPE_INT32 as I32
from sitl.params import MAV_PARAM_TYPE_REAL32 as F32
from sitl.params import ParamDef
from sitl.vehicle import (
    FORCE_MAGIC,
    MAV_FRAME_BODY_NED,
    MAV_FRAME_LOCAL_NED,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_MODE_FLAG_GUIDED_ENABLED,
    MAV_MODE_FLAG_MANUAL_INPUT_ENABLED,
    MAV_MODE_FLAG_SAFETY_ARMED,
    MAV_MODE_FLAG_STABILIZE_ENABLED,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_RESULT_UNSUPPORTED,
    MAV_SEVERITY_CRITICAL,
    MAV_SEVERITY_EMERGENCY,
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

MAV_AUTOPILOT_PX4 = 12
MAV_TYPE_GCS = 6

# (main, sub) -> name; src/modules/commander/px4_custom_mode.h
MANUAL, ALTCTL, POSCTL, AUTO, ACRO, OFFBOARD, STABILIZED = 1, 2, 3, 4, 5, 6, 7
AUTO_READY, AUTO_TAKEOFF, AUTO_LOITER, AUTO_MISSION, AUTO_RTL, AUTO_LAND = 1, 2, 3, 4, 5, 6
MODE_NAMES = {
    (MANUAL, 0): "MANUAL",
    (ALTCTL, 0): "ALTCTL",
    (POSCTL, 0): "POSCTL",
    (AUTO, AUTO_READY): "READY",
    (AUTO, AUTO_TAKEOFF): "TAKEOFF",
    (AUTO, AUTO_LOITER): "HOLD",
    (AUTO, AUTO_MISSION): "MISSION",
    (AUTO, AUTO_RTL): "RTL",
    (AUTO, AUTO_LAND): "LAND",
    (ACRO, 0): "ACRO",
    (OFFBOARD, 0): "OFFBOARD",
    (STABILIZED, 0): "STABILIZED",
}
# Names PX4 uses in its messages (e.g. "Switching to Offboard is currently not available").
HUMAN_NAMES = {
    "MANUAL": "Manual",
    "ALTCTL": "Altitude",
    "POSCTL": "Position",
    "READY": "Ready",
    "TAKEOFF": "Takeoff",
    "HOLD": "Hold",
    "MISSION": "Mission",
    "RTL": "Return",
    "LAND": "Land",
    "ACRO": "Acro",
    "OFFBOARD": "Offboard",
    "STABILIZED": "Stabilized",
}
MANUAL_MODES = {(MANUAL, 0), (ALTCTL, 0), (POSCTL, 0), (ACRO, 0), (STABILIZED, 0)}
NO_ARMING_MODES = {(AUTO, AUTO_RTL), (AUTO, AUTO_LAND)}

# The issue-level rule for entering OFFBOARD: setpoints streamed faster than 2 Hz for 1 s.
OFFBOARD_MIN_RATE_HZ = 2.0
OFFBOARD_MIN_STREAM_S = 1.0

_SRC_MPC = "src/modules/mc_pos_control (PX4 parameter reference)"
_SRC_COM = "src/modules/commander/commander_params.yaml"

# fmt: off
PX4_PARAMS = [
    ParamDef("MIS_TAKEOFF_ALT", F32, 2.5, 0.0, 1000.0, "m", "takeoff altitude above home; navigator/mission_params.yaml"),
    ParamDef("MPC_TKO_SPEED", F32, 1.5, 0.6, 5.0, "m/s", f"takeoff climb rate; {_SRC_MPC}"),
    ParamDef("MPC_LAND_SPEED", F32, 0.7, 0.3, 5.0, "m/s", f"landing descent rate below MPC_LAND_ALT2; {_SRC_MPC}"),
    ParamDef("MPC_LAND_ALT1", F32, 10.0, 0.0, 122.0, "m", f"above: descend at MPC_Z_VEL_MAX_DN; {_SRC_MPC}"),
    ParamDef("MPC_LAND_ALT2", F32, 5.0, 0.0, 122.0, "m", f"below: descend at MPC_LAND_SPEED; {_SRC_MPC}"),
    ParamDef("MPC_XY_VEL_MAX", F32, 12.0, 0.0, 20.0, "m/s", f"horizontal speed limit; {_SRC_MPC}"),
    ParamDef("MPC_XY_CRUISE", F32, 5.0, 3.0, 20.0, "m/s", f"auto-mode horizontal speed; {_SRC_MPC}"),
    ParamDef("MPC_Z_VEL_MAX_UP", F32, 3.0, 0.5, 8.0, "m/s", f"climb rate limit; {_SRC_MPC}"),
    ParamDef("MPC_Z_VEL_MAX_DN", F32, 1.5, 0.5, 4.0, "m/s", f"descent rate limit; {_SRC_MPC}"),
    ParamDef("MPC_TILTMAX_AIR", F32, 45.0, 20.0, 89.0, "deg", f"tilt limit in flight; {_SRC_MPC}"),
    ParamDef("MPC_XY_P", F32, 0.95, 0.0, 2.0, "1/s", f"horizontal position gain; {_SRC_MPC}"),
    ParamDef("MPC_Z_P", F32, 1.0, 0.1, 1.5, "1/s", f"vertical position gain; {_SRC_MPC}"),
    ParamDef("MPC_XY_VEL_P_ACC", F32, 1.8, 1.2, 5.0, "1/s", f"horizontal velocity P; {_SRC_MPC}"),
    ParamDef("MPC_XY_VEL_I_ACC", F32, 0.4, 0.0, 60.0, "1/s^2", f"horizontal velocity I; {_SRC_MPC}"),
    ParamDef("MPC_XY_VEL_D_ACC", F32, 0.2, 0.1, 2.0, "-", f"horizontal velocity D; {_SRC_MPC}"),
    ParamDef("MPC_Z_VEL_P_ACC", F32, 4.0, 2.0, 15.0, "1/s", f"vertical velocity P; {_SRC_MPC}"),
    ParamDef("MPC_Z_VEL_I_ACC", F32, 2.0, 0.2, 3.0, "1/s^2", f"vertical velocity I; {_SRC_MPC}"),
    ParamDef("MPC_Z_VEL_D_ACC", F32, 0.0, 0.0, 2.0, "-", f"vertical velocity D; {_SRC_MPC}"),
    ParamDef("MPC_THR_MIN", F32, 0.12, 0.05, 0.5, "norm", f"minimum collective thrust in flight; {_SRC_MPC}"),
    ParamDef("MPC_THR_MAX", F32, 1.0, 0.0, 1.0, "norm", f"maximum collective thrust; {_SRC_MPC}"),
    ParamDef("MC_ROLL_P", F32, 6.5, 0.0, 12.0, "1/s", "roll attitude gain; mc_att_control_params.c"),
    ParamDef("MC_PITCH_P", F32, 6.5, 0.0, 12.0, "1/s", "pitch attitude gain; mc_att_control_params.c"),
    ParamDef("MC_YAW_P", F32, 2.8, 0.0, 5.0, "1/s", "yaw attitude gain; mc_att_control_params.c"),
    ParamDef("MC_ROLLRATE_MAX", F32, 220.0, 0.0, 1800.0, "deg/s", "roll rate limit; mc_att_control_params.c"),
    ParamDef("MC_PITCHRATE_MAX", F32, 220.0, 0.0, 1800.0, "deg/s", "pitch rate limit; mc_att_control_params.c"),
    ParamDef("MC_YAWRATE_MAX", F32, 200.0, 0.0, 1800.0, "deg/s", "yaw rate limit; mc_att_control_params.c"),
    ParamDef("COM_OF_LOSS_T", F32, 1.0, 0.0, 60.0, "s", f"offboard setpoint loss timeout; {_SRC_COM}"),
    ParamDef("COM_OBL_RC_ACT", I32, 0, 0, 7, "enum", f"offboard loss action: 0 Position, 1 Altitude, 2 Stabilized, 3 Return, 4 Land, 5 Hold, 6 Terminate, 7 Disarm; {_SRC_COM}"),
    ParamDef("COM_FAIL_ACT_T", F32, 5.0, 0.0, 25.0, "s", f"hold before a failsafe action; {_SRC_COM}"),
    ParamDef("NAV_DLL_ACT", I32, 0, 0, 6, "enum", f"GCS link loss action: 0 off, 1 Hold, 2 Return, 3 Land, 5 Terminate, 6 Disarm; {_SRC_COM}"),
    ParamDef("COM_DL_LOSS_T", I32, 10, 5, 300, "s", f"GCS heartbeat loss timeout; {_SRC_COM}"),
    ParamDef("COM_RC_LOSS_T", F32, 0.5, 0.0, 35.0, "s", f"manual control loss timeout; {_SRC_COM}"),
    ParamDef("COM_DISARM_LAND", F32, 2.0, -1.0, 20.0, "s", f"auto-disarm after landing (<=0 off); {_SRC_COM}"),
    ParamDef("COM_DISARM_PRFLT", F32, 10.0, -1.0, 30.0, "s", f"auto-disarm if no takeoff after arming (<=0 off); {_SRC_COM}"),
    ParamDef("COM_LOW_BAT_ACT", I32, 0, 0, 3, "enum", f"battery action: 0 warn, 2 Land at critical, 3 Return at critical and Land at emergency; {_SRC_COM}"),
    ParamDef("BAT_LOW_THR", F32, 0.15, 0.12, 0.5, "norm", "low battery warning; src/lib/battery/battery_params_common.c"),
    ParamDef("BAT_CRIT_THR", F32, 0.07, 0.05, 0.25, "norm", "critical battery; battery_params_common.c"),
    ParamDef("BAT_EMERGEN_THR", F32, 0.05, 0.03, 0.1, "norm", "emergency battery; battery_params_common.c"),
    ParamDef("RTL_RETURN_ALT", F32, 30.0, 0.0, 150.0, "m", "return altitude (multicopter default); ROMFS init.d/rc.mc_defaults"),
    ParamDef("RTL_DESCEND_ALT", F32, 10.0, 2.0, 100.0, "m", "descend to this before landing (multicopter default); rc.mc_defaults"),
    ParamDef("RTL_LAND_DELAY", F32, 0.0, -1.0, 300.0, "s", "hover at RTL_DESCEND_ALT before landing (-1 forever); navigator/rtl_params.yaml"),
    ParamDef("GF_ACTION", I32, 2, 0, 5, "enum", "geofence action: 0 none, 1 warn, 2 Hold, 3 Return, 4 Terminate, 5 Land; navigator/geofence_params.c"),
    ParamDef("GF_MAX_HOR_DIST", F32, 0.0, 0.0, 10000.0, "m", "horizontal fence radius about home (0 off); geofence_params.c"),
    ParamDef("GF_MAX_VER_DIST", F32, 0.0, 0.0, 10000.0, "m", "fence height above home (0 off); geofence_params.c"),
]
# fmt: on


class Px4Vehicle(Vehicle):
    AUTOPILOT = MAV_AUTOPILOT_PX4
    PARAM_BYTEWISE = True
    # mavlink_main.cpp send_autopilot_capabilities (plus BYTEWISE in recent trees)
    CAPABILITIES = 1 | 2 | 4 | 8 | 16 | 64 | 128 | 256 | 8192 | 16384 | 32768
    FLIGHT_SW_VERSION = (1 << 24) | (15 << 16) | (0 << 8) | 255  # v1.15.0, FIRMWARE_VERSION_TYPE_OFFICIAL

    def __init__(self, sim: Simulation, i: int) -> None:
        self.main_sub = (AUTO, AUTO_LOITER)
        self.failsafe_action_at: float | None = None
        self.failsafe_action = 0
        self.gcs_lost = False
        self.battery_level = 0  # 0 ok, 1 low, 2 critical, 3 emergency
        self.fence_breached = False
        super().__init__(sim, i)
        self.start_hold(0.0)

    def param_defs(self) -> list[ParamDef]:
        return PX4_PARAMS

    def do_disarm(self, reason: str = "") -> None:
        super().do_disarm(reason)
        self.text(MAV_SEVERITY_INFO, f"Disarmed by {reason or 'command'}")

    # ---- parameters ---------------------------------------------------------------------
    def param_changed(self, name: str, value: float) -> None:
        g, i = self.sim.gains, self.i
        simple = {
            "MPC_XY_P": g.xy_p,
            "MPC_Z_P": g.z_p,
            "MPC_XY_VEL_P_ACC": g.xy_vel_p,
            "MPC_XY_VEL_I_ACC": g.xy_vel_i,
            "MPC_XY_VEL_D_ACC": g.xy_vel_d,
            "MPC_Z_VEL_P_ACC": g.z_vel_p,
            "MPC_Z_VEL_I_ACC": g.z_vel_i,
            "MPC_Z_VEL_D_ACC": g.z_vel_d,
            "MPC_THR_MIN": g.thr_min,
            "MPC_THR_MAX": g.thr_max,
        }
        if name in simple:
            simple[name][i] = value
        elif name == "MPC_TILTMAX_AIR":
            g.tilt_max_rad[i] = math.radians(value)
        elif name in ("MC_ROLL_P", "MC_PITCH_P", "MC_YAW_P"):
            g.att_p[i, ("MC_ROLL_P", "MC_PITCH_P", "MC_YAW_P").index(name)] = value
        elif name in ("MC_ROLLRATE_MAX", "MC_PITCHRATE_MAX", "MC_YAWRATE_MAX"):
            axis = ("MC_ROLLRATE_MAX", "MC_PITCHRATE_MAX", "MC_YAWRATE_MAX").index(name)
            g.rate_max[i, axis] = math.radians(value)
        elif name.startswith(("MPC_XY_VEL_MAX", "MPC_Z_VEL_MAX", "MPC_XY_CRUISE", "MPC_TKO_SPEED")):
            self.apply_mode_limits()
            return
        else:
            return
        g.refresh()

    def apply_mode_limits(self) -> None:
        p = self.params
        z_up, z_dn = p["MPC_Z_VEL_MAX_UP"], p["MPC_Z_VEL_MAX_DN"]
        xy = p["MPC_XY_VEL_MAX"]
        if self.behaviour == Behaviour.TAKEOFF:
            z_up = min(z_up, p["MPC_TKO_SPEED"])
        elif self.behaviour in (Behaviour.RTL, Behaviour.HOLD):
            xy = min(xy, p["MPC_XY_CRUISE"] if self.reposition_speed is None else self.reposition_speed)
        self.set_limits(xy, z_up, z_dn)

    reposition_speed: float | None = None

    # ---- modes --------------------------------------------------------------------------
    @property
    def mode_name(self) -> str:
        return MODE_NAMES.get(self.main_sub, "UNKNOWN")

    def heartbeat(self) -> tuple[int, int, int]:
        main, sub = self.main_sub
        base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.main_sub in MANUAL_MODES:
            base |= MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | MAV_MODE_FLAG_STABILIZE_ENABLED
        elif main == AUTO:
            base |= 4 | MAV_MODE_FLAG_GUIDED_ENABLED | MAV_MODE_FLAG_STABILIZE_ENABLED
        elif main == OFFBOARD:
            base |= MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.armed:
            base |= MAV_MODE_FLAG_SAFETY_ARMED
        custom = (main << 16) | (sub << 24)
        if not self.armed:
            status = MAV_STATE_STANDBY
        elif self.failsafe_action_at is not None or self.in_failsafe:
            status = MAV_STATE_CRITICAL
        else:
            status = MAV_STATE_ACTIVE
        return base, custom, status

    def manual_ok(self, now_s: float) -> bool:
        return self.manual is not None and now_s - self.manual[4] <= self.params["COM_RC_LOSS_T"]

    def offboard_ok(self, now_s: float) -> bool:
        if not self.target_times or now_s - self.target_times[-1] > self.params["COM_OF_LOSS_T"]:
            return False
        return self.target_stream_ok(now_s, OFFBOARD_MIN_RATE_HZ, OFFBOARD_MIN_STREAM_S)

    def can_run(self, mode: tuple[int, int], now_s: float) -> str | None:
        """Why a mode cannot run now (None if it can)."""
        if mode not in MODE_NAMES or mode == (AUTO, AUTO_READY):
            return "Unsupported mode"
        if mode == (AUTO, AUTO_MISSION):
            return "No valid mission"
        if mode in MANUAL_MODES and not self.manual_ok(now_s):
            return "No manual control input"
        if mode == (OFFBOARD, 0) and not self.offboard_ok(now_s):
            return "No offboard signal"
        return None

    def request_mode(self, mode: tuple[int, int], now_s: float) -> int:
        if mode[0] == AUTO and mode[1] == 0:
            mode = (AUTO, AUTO_MISSION)
        if mode not in MODE_NAMES:
            self.text(MAV_SEVERITY_CRITICAL, "Unsupported auto mode" if mode[0] == AUTO else "Unsupported mode")
            return MAV_RESULT_TEMPORARILY_REJECTED
        reason = self.can_run(mode, now_s)
        # Disarmed, any mode may be selected (UserModeIntention runs the check only when armed),
        # except those PX4 has no implementation of here.
        if reason is not None and (self.armed or reason == "Unsupported mode"):
            self.text(
                MAV_SEVERITY_CRITICAL,
                f"Switching to {HUMAN_NAMES.get(MODE_NAMES.get(mode, ''), 'mode')} is currently not available",
            )
            return MAV_RESULT_TEMPORARILY_REJECTED
        self.enter_mode(mode, now_s)
        return MAV_RESULT_ACCEPTED

    def enter_mode(self, mode: tuple[int, int], now_s: float, takeoff_z: float | None = None) -> None:
        self.main_sub = mode
        self.failsafe_action_at = None
        self.reposition_speed = None
        if mode == (AUTO, AUTO_LOITER) or mode == (AUTO, AUTO_MISSION) or mode in MANUAL_MODES:
            if mode in MANUAL_MODES:
                self.behaviour = Behaviour.MANUAL
                self.phase_since_s = now_s
                self.hold_world = self.stopping_point() if not self.landed else self.pos.copy()
                self.sim.sp.set(self.i, pos=self.hold_world)
            else:
                self.start_hold(now_s)
        elif mode == (AUTO, AUTO_TAKEOFF):
            z = takeoff_z if takeoff_z is not None else self.home[2] - self.params["MIS_TAKEOFF_ALT"]
            if self.armed and not self.landed and z > self.pos[2]:
                self.text(MAV_SEVERITY_INFO, "Already higher than takeoff altitude")
                self.main_sub = (AUTO, AUTO_LOITER)
                self.start_hold(now_s)
            else:
                self.start_takeoff(now_s, z)
        elif mode == (AUTO, AUTO_LAND):
            self.start_land(now_s, self.land_speed_mps())
        elif mode == (AUTO, AUTO_RTL):
            self.start_rtl(now_s)
        elif mode == (OFFBOARD, 0):
            self.start_external(now_s)
        self.apply_mode_limits()

    # ---- MAVLink inputs -----------------------------------------------------------------
    def set_mode_legacy(self, base_mode: int, custom_mode: int) -> int:
        return self.command(
            176,
            [float(base_mode), float((custom_mode >> 16) & 0xFF), float((custom_mode >> 24) & 0xFF), 0, 0, 0, 0],
            None,
        )

    def command(self, command: int, p: list[float], frame: int | None) -> int:
        now = self.sim.t_s
        if command == 400:
            return self._arm_disarm(p, now)
        if command == 176:
            if not int(p[0]) & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                self.text(MAV_SEVERITY_CRITICAL, "Unsupported mode")
                return MAV_RESULT_TEMPORARILY_REJECTED
            return self.request_mode((round(p[1]), round(p[2])), now)
        if command == 22:  # NAV_TAKEOFF: p7 AMSL, NaN = MIS_TAKEOFF_ALT above home
            if math.isnan(p[6]):
                self.text(MAV_SEVERITY_INFO, f"Using default takeoff altitude: {self.params['MIS_TAKEOFF_ALT']:.1f} m")
                z = self.home[2] - self.params["MIS_TAKEOFF_ALT"]
            else:
                z = self.sim.geodetic_to_world(self.sim.home_geo[self.i, 0], self.sim.home_geo[self.i, 1], p[6])[2]
            self.enter_mode((AUTO, AUTO_TAKEOFF), now, takeoff_z=z)
            return MAV_RESULT_ACCEPTED
        if command == 21:
            if self.landed and not self.armed:
                self.main_sub = (AUTO, AUTO_LAND)
                return MAV_RESULT_ACCEPTED
            self.text(MAV_SEVERITY_INFO, "Landing at current position")
            self.enter_mode((AUTO, AUTO_LAND), now)
            return MAV_RESULT_ACCEPTED
        if command == 20:
            self.text(MAV_SEVERITY_INFO, "Returning to launch")
            self.enter_mode((AUTO, AUTO_RTL), now)
            return MAV_RESULT_ACCEPTED
        if command == 192:
            return self._reposition(p, now)
        return MAV_RESULT_UNSUPPORTED

    def _arm_disarm(self, p: list[float], now: float) -> int:
        want = round(p[0]) if math.isfinite(p[0]) else -1
        forced = math.isfinite(p[1]) and round(p[1]) == FORCE_MAGIC
        if want not in (0, 1):
            self.text(MAV_SEVERITY_CRITICAL, "Unsupported ARM_DISARM param")
            return MAV_RESULT_DENIED
        if want == 1:
            if self.armed:
                return MAV_RESULT_ACCEPTED
            # PX4 runs the preflight checks for external arm requests, forced or not.
            if self.main_sub in NO_ARMING_MODES:
                self.text(MAV_SEVERITY_CRITICAL, "Preflight Fail: Mode not suitable for arming")
                return MAV_RESULT_TEMPORARILY_REJECTED
            reason = self.can_run(self.main_sub, now)
            if reason is not None:
                self.text(MAV_SEVERITY_CRITICAL, f"Preflight Fail: {reason}")
                return MAV_RESULT_TEMPORARILY_REJECTED
            if self.sim.soc()[self.i] < self.params["BAT_CRIT_THR"]:
                self.text(MAV_SEVERITY_CRITICAL, "Preflight Fail: low battery")
                return MAV_RESULT_TEMPORARILY_REJECTED
            self.do_arm(now)
            self.text(MAV_SEVERITY_INFO, "Armed by external command")
            self.battery_level = 0
            self.enter_mode(
                self.main_sub, now, takeoff_z=self.takeoff_target_z if self.main_sub == (AUTO, AUTO_TAKEOFF) else None
            )
            return MAV_RESULT_ACCEPTED
        if not self.armed:
            return MAV_RESULT_ACCEPTED
        if not self.landed and not forced:
            self.text(MAV_SEVERITY_CRITICAL, "Disarming denied: not landed")
            return MAV_RESULT_TEMPORARILY_REJECTED
        self.do_disarm("external command")
        return MAV_RESULT_ACCEPTED

    def _reposition(self, p: list[float], now: float) -> int:
        flags = round(p[1]) if math.isfinite(p[1]) else 0
        if flags != 1:
            return MAV_RESULT_UNSUPPORTED
        target = self.pos.copy()
        lat, lon = p[4], p[5]
        if math.isfinite(lat) and math.isfinite(lon):
            geo_alt = self.sim.home_geo[self.i, 2] + self.altitude_rel_m
            target[:2] = self.sim.geodetic_to_world(lat, lon, geo_alt)[:2]
        if math.isfinite(p[6]):
            target[2] = self.sim.geodetic_to_world(self.sim.home_geo[self.i, 0], self.sim.home_geo[self.i, 1], p[6])[2]
        self.main_sub = (AUTO, AUTO_LOITER)
        self.failsafe_action_at = None
        if self.armed and not self.landed:
            self.start_hold(now, target)
            if math.isfinite(p[3]):
                self.sim.sp.yaw[self.i] = p[3]
        self.reposition_speed = p[0] if math.isfinite(p[0]) and p[0] > 0 else None
        self.apply_mode_limits()
        return MAV_RESULT_ACCEPTED

    def position_target(self, target: Target, now_s: float) -> None:
        self.target = target
        self.note_target(now_s, OFFBOARD_MIN_RATE_HZ)
        if self.main_sub == (OFFBOARD, 0) and self.failsafe_action_at is None:
            self.apply_target(target)
            if self.armed and (not self.landed or self._target_climbs(target)):
                self.sim.set_flying(self.i, True)

    def _target_climbs(self, target: Target) -> bool:
        if np.isfinite(target.pos[2]):
            return bool(target.pos[2] < self.pos[2] - 0.1)
        if np.isfinite(target.vel[2]):
            return bool(target.vel[2] < -0.1)
        return bool(np.isfinite(target.acc[2]) and target.acc[2] < -0.1)

    def check_local_frame(self, frame: int) -> None:
        if frame not in (MAV_FRAME_LOCAL_NED, MAV_FRAME_BODY_NED):
            raise RejectedTarget(f"SET_POSITION_TARGET_LOCAL_NED coordinate frame {frame} unsupported")

    def gcs_heartbeat(self, sysid: int, compid: int, mav_type: int, now_s: float) -> None:
        if mav_type != MAV_TYPE_GCS:
            return
        self.last_gcs_heartbeat_s = now_s
        if self.gcs_lost:
            self.gcs_lost = False
            self.text(MAV_SEVERITY_INFO, "GCS connection regained")

    # ---- periodic logic -----------------------------------------------------------------
    def land_speed_mps(self) -> float:
        p = self.params
        alt = self.altitude_rel_m
        slow, fast = p["MPC_LAND_SPEED"], p["MPC_Z_VEL_MAX_DN"]
        hi, lo = p["MPC_LAND_ALT1"], p["MPC_LAND_ALT2"]
        if alt >= hi:
            return fast
        if alt <= lo or hi <= lo:
            return slow
        return slow + (fast - slow) * (alt - lo) / (hi - lo)

    def rtl_alt_m(self) -> float:
        return self.params["RTL_RETURN_ALT"]

    def rtl_final_alt_m(self) -> float:
        return min(self.params["RTL_DESCEND_ALT"], self.rtl_alt_m())

    def rtl_loiter_s(self) -> float:
        delay = self.params["RTL_LAND_DELAY"]
        return math.inf if delay < 0 else delay

    def rtl_speed_mps(self) -> float:
        return self.params["MPC_XY_CRUISE"]

    def rtl_sequence(self) -> list[RtlPhase]:
        # PX4 RTL: descend to RTL_DESCEND_ALT, wait RTL_LAND_DELAY, land.
        return [RtlPhase.DESCEND, RtlPhase.LOITER, RtlPhase.LAND]

    def tick(self, now_s: float) -> None:
        super().tick(now_s)
        if self.behaviour == Behaviour.LAND or (self.behaviour == Behaviour.RTL and self.rtl_phase == RtlPhase.LAND):
            self.sim.sp.vel[self.i, 2] = self.land_speed_mps()
        if self.behaviour == Behaviour.MANUAL:
            self._manual_tick(now_s)
        if not self.armed:
            return
        p = self.params
        # Auto-disarm (Commander): after landing, or when never taking off after arming.
        if self.landed:
            if self.was_flying and p["COM_DISARM_LAND"] > 0:
                if now_s - max(self.landed_since(now_s), self.armed_at_s) >= p["COM_DISARM_LAND"]:
                    self.do_disarm("landing")
                    return
            elif not self.was_flying and p["COM_DISARM_PRFLT"] > 0 and now_s - self.armed_at_s >= p["COM_DISARM_PRFLT"]:
                self.do_disarm("auto preflight disarming")
                return
        self._offboard_loss(now_s)
        self._gcs_loss(now_s)
        self._battery(now_s)
        self._geofence(now_s)
        if self.failsafe_action_at is not None and now_s >= self.failsafe_action_at:
            self.failsafe_action_at = None
            self.run_action(self.failsafe_action, now_s)

    _landed_at: float | None = None

    def landed_since(self, now_s: float) -> float:
        if not self.landed:
            self._landed_at = None
            return now_s
        if self._landed_at is None:
            self._landed_at = now_s
        return self._landed_at

    def _manual_tick(self, now_s: float) -> None:
        if self.manual_ok(now_s) and self.manual is not None:
            x, y, z, r, _ = self.manual
            yaw = self.sim.yaw(self.i)
            fwd, right = x / 1000.0, y / 1000.0
            speed = self.params["MPC_XY_VEL_MAX"] * 0.5
            vn = (fwd * math.cos(yaw) - right * math.sin(yaw)) * speed
            ve = (fwd * math.sin(yaw) + right * math.cos(yaw)) * speed
            climb = (z - 500.0) / 500.0
            vd = -climb * (self.params["MPC_Z_VEL_MAX_UP"] if climb > 0 else self.params["MPC_Z_VEL_MAX_DN"])
            self.sim.sp.set(
                self.i,
                vel=np.array([vn, ve, vd]),
                yawrate=r / 1000.0 * math.radians(self.params["MC_YAWRATE_MAX"]) * 0.5,
            )
            if self.armed and climb > 0.1:
                self.sim.set_flying(self.i, True)
        elif self.armed and not self.landed:
            # Manual control lost in a manual mode: PX4's RC-loss failsafe (NAV_RCL_ACT 2: Return).
            self.in_failsafe = "manual control lost"
            self.text(MAV_SEVERITY_CRITICAL, "Manual control lost")
            self.run_action(3, now_s)

    def start_failsafe(self, action: int, reason_text: str, now_s: float) -> None:
        """Hold for COM_FAIL_ACT_T, then run the action (PX4 failsafe framework)."""
        delay = self.params["COM_FAIL_ACT_T"]
        self.in_failsafe = reason_text
        if action in (6, 7) or delay <= 0 or self.landed:
            self.text(MAV_SEVERITY_CRITICAL, "Failsafe activated")
            self.run_action(action, now_s)
            return
        self.text(MAV_SEVERITY_CRITICAL, f"Failsafe activated, entering Hold for {delay:.0f} seconds")
        self.main_sub = (AUTO, AUTO_LOITER)
        self.start_hold(now_s)
        self.apply_mode_limits()
        self.failsafe_action_at = now_s + delay
        self.failsafe_action = action

    def run_action(self, action: int, now_s: float) -> None:
        """COM_OBL_RC_ACT numbering: 0 Position, 1 Altitude, 2 Stabilized, 3 Return, 4 Land,
        5 Hold, 6 Terminate, 7 Disarm. Modes needing RC fall back to Return without it."""
        if action in (0, 1, 2):
            if self.manual_ok(now_s):
                self.enter_mode(((POSCTL, 0), (ALTCTL, 0), (STABILIZED, 0))[action], now_s)
                return
            action = 3
        if action == 3:
            self.enter_mode((AUTO, AUTO_RTL), now_s)
        elif action == 4:
            self.enter_mode((AUTO, AUTO_LAND), now_s)
        elif action == 5:
            self.enter_mode((AUTO, AUTO_LOITER), now_s)
        elif action == 6:
            self.text(MAV_SEVERITY_EMERGENCY, "Flight termination active")
            self.do_disarm("flight termination")
        elif action == 7:
            self.do_disarm("failsafe")

    def _offboard_loss(self, now_s: float) -> None:
        if self.main_sub != (OFFBOARD, 0) or self.failsafe_action_at is not None:
            return
        last = self.target_times[-1] if self.target_times else -math.inf
        if now_s - last > self.params["COM_OF_LOSS_T"]:
            self.text(MAV_SEVERITY_CRITICAL, "Offboard signal lost")
            self.start_failsafe(int(self.params["COM_OBL_RC_ACT"]), "offboard signal lost", now_s)

    def _gcs_loss(self, now_s: float) -> None:
        action = int(self.params["NAV_DLL_ACT"])
        if self.last_gcs_heartbeat_s is None or self.gcs_lost:
            return
        if now_s - self.last_gcs_heartbeat_s > self.params["COM_DL_LOSS_T"]:
            self.gcs_lost = True
            self.text(MAV_SEVERITY_CRITICAL, "Connection to ground station lost")
            landing = self.behaviour == Behaviour.LAND
            if action != 0 and not landing:
                mapped = {1: 5, 2: 3, 3: 4, 5: 6, 6: 7}.get(action)
                if mapped is not None:
                    self.start_failsafe(mapped, "GCS connection lost", now_s)

    def _battery(self, now_s: float) -> None:
        p = self.params
        soc = float(self.sim.soc()[self.i])
        level = (
            3 if soc < p["BAT_EMERGEN_THR"] else 2 if soc < p["BAT_CRIT_THR"] else 1 if soc < p["BAT_LOW_THR"] else 0
        )
        if level <= self.battery_level:
            return
        self.battery_level = level
        texts = {
            1: (MAV_SEVERITY_WARNING, "Low battery level, return advised"),
            2: (MAV_SEVERITY_CRITICAL, "Critical battery level, land now"),
            3: (MAV_SEVERITY_EMERGENCY, "Emergency battery level, land immediately"),
        }
        self.text(*texts[level])
        act = int(p["COM_LOW_BAT_ACT"])
        if level == 2 and act == 2:
            self.start_failsafe(4, "critical battery", now_s)
        elif level == 2 and act == 3:
            self.start_failsafe(3, "critical battery", now_s)
        elif level == 3 and act in (2, 3):
            self.start_failsafe(4, "emergency battery", now_s)

    def battery_critical(self) -> bool:
        return self.battery_level >= 2

    def _geofence(self, now_s: float) -> None:
        p = self.params
        hor, ver = p["GF_MAX_HOR_DIST"], p["GF_MAX_VER_DIST"]
        if hor <= 0 and ver <= 0:
            return
        d = self.pos - self.home
        out = (hor > 0 and math.hypot(d[0], d[1]) > hor) or (ver > 0 and -d[2] > ver)
        if out and not self.fence_breached:
            self.fence_breached = True
            self.text(MAV_SEVERITY_CRITICAL, "Geofence violation")
            action = int(p["GF_ACTION"])
            mapped = {2: 5, 3: 3, 4: 6, 5: 4}.get(action)
            if mapped is not None:
                self.in_failsafe = "geofence"
                self.run_action(mapped, now_s)
        elif not out:
            self.fence_breached = False

    def prearm_ok(self) -> bool:
        now = self.sim.t_s
        return (
            self.main_sub not in NO_ARMING_MODES
            and self.can_run(self.main_sub, now) is None
            and self.sim.soc()[self.i] >= self.params["BAT_CRIT_THR"]
        )

    def set_rtl_limits(self) -> None:
        self.apply_mode_limits()

    def takeoff_complete(self, now_s: float) -> None:
        self.main_sub = (AUTO, AUTO_LOITER)
        super().takeoff_complete(now_s)
        self.apply_mode_limits()
