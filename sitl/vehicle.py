"""Autopilot logic shared by the simulated flavours: arming, guidance behaviours, targets.

A vehicle's flight mode maps onto one *behaviour* that writes the controller setpoints of
that vehicle (world NED): hold a point, take off, land, return, follow external targets.
The flavours (:mod:`sitl.px4`, :mod:`sitl.ardupilot`) own the mode numbers, parameters,
rules and failsafes and call into this base. Logic runs on events (commands, setpoints)
and on a 10 Hz tick; the physics and controllers stay vectorised.
"""

from __future__ import annotations

import enum
import hashlib
import logging
import math
from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from sitl.networks import network_of, sysid_of
from sitl.params import ParamDef, ParamTable

if TYPE_CHECKING:
    from sitl.sim import Simulation

log = logging.getLogger(__name__)

# MAVLink enums used here (common.xml).
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4
MAV_SEVERITY_EMERGENCY = 0
MAV_SEVERITY_CRITICAL = 2
MAV_SEVERITY_ERROR = 3
MAV_SEVERITY_WARNING = 4
MAV_SEVERITY_NOTICE = 5
MAV_SEVERITY_INFO = 6
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_GUIDED_ENABLED = 8
MAV_MODE_FLAG_STABILIZE_ENABLED = 16
MAV_MODE_FLAG_MANUAL_INPUT_ENABLED = 64
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4
MAV_STATE_CRITICAL = 5
MAV_STATE_EMERGENCY = 6
MAV_FRAME_GLOBAL = 0
MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_FRAME_LOCAL_OFFSET_NED = 7
MAV_FRAME_BODY_NED = 8
MAV_FRAME_BODY_OFFSET_NED = 9
MAV_FRAME_GLOBAL_INT = 5
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = 6
MAV_LANDED_STATE_ON_GROUND = 1
MAV_LANDED_STATE_IN_AIR = 2
MAV_LANDED_STATE_TAKEOFF = 3
MAV_LANDED_STATE_LANDING = 4

FORCE_MAGIC = 21196  # MAV_CMD_COMPONENT_ARM_DISARM param2: force arm/disarm

# POSITION_TARGET_TYPEMASK bits
TM_POS = 0b000000111
TM_VEL = 0b000111000
TM_ACC = 0b111000000
TM_FORCE = 512
TM_YAW = 1024
TM_YAW_RATE = 2048

BRAKE_DECEL_MPS2 = 3.0


class Behaviour(enum.Enum):
    IDLE = "idle"  # on the ground (or motors stopped)
    HOLD = "hold"  # hold a point
    TAKEOFF = "takeoff"
    LAND = "land"
    RTL = "rtl"
    EXTERNAL = "external"  # OFFBOARD / GUIDED targets
    MANUAL = "manual"  # stick input from MANUAL_CONTROL


class RtlPhase(enum.Enum):
    CLIMB = 1
    RETURN = 2
    DESCEND = 3
    LOITER = 4
    LAND = 5


@dataclass
class Target:
    """An external setpoint in world NED (NaN = unused component)."""

    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    yaw: float
    yawrate: float
    t_s: float

    @property
    def kinematic(self) -> str:
        if np.isfinite(self.pos).any():
            return "position"
        if np.isfinite(self.vel).any():
            return "velocity"
        return "acceleration"


class RejectedTarget(Exception):
    """A SET_POSITION_TARGET_* that the autopilot does not accept (message says why)."""


def decode_typemask(
    type_mask: int,
    xyz: tuple[float, float, float],
    vxyz: tuple[float, float, float],
    axyz: tuple[float, float, float],
    yaw: float,
    yaw_rate: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:
    """Apply POSITION_TARGET_TYPEMASK: ignored components become NaN."""
    if type_mask & TM_FORCE:
        raise RejectedTarget("force setpoints are not supported")
    # Plain floats first, arrays once: every setpoint of every vehicle comes through here.
    nan = math.nan
    pos = [nan if type_mask & (1 << k) else float(xyz[k]) for k in range(3)]
    vel = [nan if type_mask & (1 << (k + 3)) else float(vxyz[k]) for k in range(3)]
    acc = [nan if type_mask & (1 << (k + 6)) else float(axyz[k]) for k in range(3)]
    yaw_v = math.nan if type_mask & TM_YAW else float(yaw)
    rate_v = math.nan if type_mask & TM_YAW_RATE else float(yaw_rate)
    if not any(map(math.isfinite, (*pos, *vel, *acc))):
        raise RejectedTarget("type_mask ignores position, velocity and acceleration")
    return np.array(pos), np.array(vel), np.array(acc), yaw_v, rate_v


class Vehicle:
    """Logic of one simulated autopilot; subclasses are the flavours."""

    AUTOPILOT: int = 0  # MAV_AUTOPILOT
    PARAM_BYTEWISE: bool = False
    CAPABILITIES: int = 0
    FLIGHT_SW_VERSION: int = 0

    def __init__(self, sim: Simulation, i: int) -> None:
        self.sim = sim
        self.i = i
        size = sim.config.per_network
        self.sysid = sysid_of(i, sim.config.first_sysid, size)
        self.network = network_of(i, size)
        self.setpoints_received = 0
        self.first_setpoint_s: float | None = None
        self.last_setpoint_s: float | None = None
        self.params = ParamTable(self.param_defs(), bytewise=self.PARAM_BYTEWISE)
        self.params.on_change = self.param_changed
        name = f"{self.sysid}" if self.network == 0 else f"{self.network}:{self.sysid}"
        digest = hashlib.sha256(f"gs-sitl-{self.AUTOPILOT}-{name}".encode()).digest()
        self.uid = int.from_bytes(digest[:8], "little")
        self.uid2 = list(digest[8:26])
        self.armed = False
        self.armed_at_s = 0.0
        self.behaviour = Behaviour.IDLE
        self.rtl_phase = RtlPhase.CLIMB
        self.phase_since_s = 0.0
        self.hold_world = np.zeros(3)
        self.takeoff_target_z = 0.0  # world NED z
        self.rtl_target_alt = 0.0  # m above home
        self.target: Target | None = None
        self.target_times: deque[float] = deque(maxlen=64)
        self.stream_start_s = 0.0
        self.last_gcs_heartbeat_s: float | None = None
        self.manual: tuple[float, float, float, float, float] | None = None  # x,y,z,r,t_s
        self.outbox: list[tuple[int, str]] = []  # STATUSTEXT (severity, text) to send
        self.was_flying = False
        self.in_failsafe = ""
        for d in self.params.defs:
            self.param_changed(d.name, self.params[d.name])

    # ---- to override --------------------------------------------------------------------
    def param_defs(self) -> list[ParamDef]:
        raise NotImplementedError

    def param_changed(self, name: str, value: float) -> None:
        """Apply a parameter to the controller or logic."""

    def heartbeat(self) -> tuple[int, int, int]:
        """(base_mode, custom_mode, system_status)."""
        raise NotImplementedError

    @property
    def mode_name(self) -> str:
        raise NotImplementedError

    def command(self, command: int, p: list[float], frame: int | None) -> int:
        """Handle a COMMAND_LONG/INT (frame None for LONG); returns MAV_RESULT."""
        raise NotImplementedError

    def set_mode_legacy(self, base_mode: int, custom_mode: int) -> int:
        raise NotImplementedError

    def tick(self, now_s: float) -> None:
        """10 Hz logic: phase transitions, timeouts, failsafes."""
        self.behaviour_tick(now_s)

    def gcs_heartbeat(self, sysid: int, compid: int, mav_type: int, now_s: float) -> None:
        raise NotImplementedError

    def position_target(self, target: Target, now_s: float) -> None:
        raise NotImplementedError

    def check_local_frame(self, frame: int) -> None:
        """Raise RejectedTarget for a SET_POSITION_TARGET_LOCAL_NED frame this flavour refuses."""
        raise NotImplementedError

    def reject_target(self) -> None:
        """What the flavour does on a refused setpoint (PX4: drop it; ArduPilot: stop and hold)."""

    # ---- shared helpers -----------------------------------------------------------------
    def text(self, severity: int, message: str) -> None:
        self.outbox.append((severity, message[:50]))

    @property
    def pos(self) -> np.ndarray:
        return self.sim.state.pos_ned_m[self.i]

    @property
    def vel(self) -> np.ndarray:
        return self.sim.state.vel_ned_mps[self.i]

    @property
    def home(self) -> np.ndarray:
        return self.sim.home_world_ned[self.i]

    @property
    def landed(self) -> bool:
        return bool(self.sim.landed[self.i])

    @property
    def altitude_rel_m(self) -> float:
        """Height above home (positive up)."""
        return float(self.home[2] - self.pos[2])

    def stopping_point(self) -> np.ndarray:
        v = self.vel.copy()
        decel = min(BRAKE_DECEL_MPS2, float(self.sim.gains.acc_xy_max[self.i]))
        return self.pos + v * np.abs(v) / (2 * decel)

    def do_arm(self, now_s: float) -> None:
        self.armed = True
        self.armed_at_s = now_s
        self.sim.armed[self.i] = True
        self.was_flying = False
        self.in_failsafe = ""

    def do_disarm(self, reason: str = "") -> None:
        self.armed = False
        self.sim.armed[self.i] = False
        self.sim.set_flying(self.i, False)
        self.behaviour = Behaviour.IDLE
        self.target = None

    def set_limits(self, xy_speed: float, z_up: float, z_down: float) -> None:
        g = self.sim.gains
        g.xy_vel_max[self.i] = xy_speed
        g.z_vel_max_up[self.i] = z_up
        g.z_vel_max_dn[self.i] = z_down

    # behaviours write world-NED setpoints
    def start_hold(self, now_s: float, point: np.ndarray | None = None) -> None:
        self.behaviour = Behaviour.HOLD
        self.phase_since_s = now_s
        if point is None:
            point = self.stopping_point()
            if self.landed:
                point[2] = self.pos[2]
        self.hold_world = np.array(point, dtype=float)
        self.sim.sp.set(self.i, pos=self.hold_world)
        if not self.landed and self.armed:
            self.sim.set_flying(self.i, True)

    def start_takeoff(self, now_s: float, target_z_world: float) -> None:
        self.behaviour = Behaviour.TAKEOFF
        self.phase_since_s = now_s
        self.takeoff_target_z = target_z_world
        xy = self.pos[:2]
        self.sim.sp.set(self.i, pos=np.array([xy[0], xy[1], target_z_world]), yaw=self.sim.yaw(self.i))
        if self.armed:
            self.sim.set_flying(self.i, True)

    def start_land(self, now_s: float, speed_mps: float) -> None:
        self.behaviour = Behaviour.LAND
        self.phase_since_s = now_s
        point = self.stopping_point()
        self.sim.sp.set(self.i, pos=np.array([point[0], point[1], np.nan]), vel=np.array([np.nan, np.nan, speed_mps]))

    def start_rtl(self, now_s: float) -> None:
        self.behaviour = Behaviour.RTL
        self.rtl_phase = RtlPhase.CLIMB
        self.phase_since_s = now_s
        self.hold_world = self.stopping_point()
        self.rtl_target_alt = max(self.rtl_alt_m(), self.altitude_rel_m)
        self._rtl_apply(now_s)

    def start_external(self, now_s: float) -> None:
        self.behaviour = Behaviour.EXTERNAL
        self.phase_since_s = now_s
        if self.target is None:
            self.sim.sp.set(self.i, pos=self.stopping_point())
        else:
            self.apply_target(self.target)

    def apply_target(self, target: Target) -> None:
        t = target
        self.sim.sp.set(
            self.i,
            pos=t.pos,
            vel=t.vel,
            acc=t.acc,
            yaw=None if math.isnan(t.yaw) else t.yaw,
            yawrate=None if math.isnan(t.yawrate) else t.yawrate,
        )

    def note_target(self, now_s: float, min_rate_hz: float) -> None:
        """Track how long setpoints have streamed without a gap longer than 1/min_rate_hz."""
        last = self.target_times[-1] if self.target_times else None
        if last is None or now_s - last > 1.0 / min_rate_hz:
            self.stream_start_s = now_s
        self.target_times.append(now_s)

    def target_stream_ok(self, now_s: float, min_rate_hz: float, duration_s: float) -> bool:
        """Setpoints have arrived faster than ``min_rate_hz`` for at least ``duration_s``."""
        if not self.target_times or now_s - self.target_times[-1] > 1.0 / min_rate_hz:
            return False
        return now_s - self.stream_start_s >= duration_s - 1e-9

    # overridable speed/limits of phases
    def rtl_alt_m(self) -> float:
        raise NotImplementedError

    def rtl_final_alt_m(self) -> float:
        return 0.0

    def rtl_loiter_s(self) -> float:
        return 0.0

    def rtl_speed_mps(self) -> float:
        raise NotImplementedError

    def land_speed_mps(self) -> float:
        raise NotImplementedError

    def rtl_sequence(self) -> list[RtlPhase]:
        """The flavour's RTL phases after climbing and returning."""
        raise NotImplementedError

    def _rtl_apply(self, now_s: float) -> None:
        home, i, sp = self.home, self.i, self.sim.sp
        phase = self.rtl_phase
        if phase == RtlPhase.CLIMB:
            sp.set(i, pos=np.array([self.hold_world[0], self.hold_world[1], home[2] - self.rtl_target_alt]))
        elif phase == RtlPhase.RETURN:
            sp.set(i, pos=np.array([home[0], home[1], home[2] - self.rtl_target_alt]))
        elif phase == RtlPhase.DESCEND:
            sp.set(i, pos=np.array([home[0], home[1], home[2] - self.rtl_final_alt_m()]))
        elif phase == RtlPhase.LOITER:
            sp.set(i, pos=np.array([home[0], home[1], self.pos[2]]))
        else:
            sp.set(i, pos=np.array([home[0], home[1], np.nan]), vel=np.array([np.nan, np.nan, self.land_speed_mps()]))

    def behaviour_tick(self, now_s: float) -> None:
        """Phase transitions of the guidance behaviours, and landing/disarm bookkeeping."""
        if not self.armed:
            return
        flying = not self.landed
        if flying:
            self.was_flying = True
        b = self.behaviour
        if b == Behaviour.TAKEOFF:
            if abs(self.pos[2] - self.takeoff_target_z) < 0.3:
                self.takeoff_complete(now_s)
        elif b == Behaviour.LAND:
            if self.landed:
                self.sim.set_flying(self.i, False)
                self.on_landed_in_land_phase(now_s)
        elif b == Behaviour.RTL:
            self._rtl_tick(now_s)

    def takeoff_complete(self, now_s: float) -> None:
        self.start_hold(now_s, np.array([self.pos[0], self.pos[1], self.takeoff_target_z]))

    def _rtl_tick(self, now_s: float) -> None:
        home = self.home
        phase = self.rtl_phase
        done = False
        if phase == RtlPhase.CLIMB:
            done = self.altitude_rel_m >= self.rtl_target_alt - 0.5
        elif phase == RtlPhase.RETURN:
            done = float(np.hypot(*(self.pos[:2] - home[:2]))) < 1.0 and float(np.hypot(*self.vel[:2])) < 0.5
        elif phase == RtlPhase.DESCEND:
            done = self.altitude_rel_m <= self.rtl_final_alt_m() + 0.5
        elif phase == RtlPhase.LOITER:
            done = now_s - self.phase_since_s >= self.rtl_loiter_s()
        elif phase == RtlPhase.LAND and self.landed:
            self.sim.set_flying(self.i, False)
            self.on_landed_in_land_phase(now_s)
        sequence = [RtlPhase.CLIMB, RtlPhase.RETURN, *self.rtl_sequence()]
        if done and sequence.index(phase) + 1 < len(sequence):
            self.rtl_phase = sequence[sequence.index(phase) + 1]
            self.phase_since_s = now_s
            self._rtl_apply(now_s)
            self.set_rtl_limits()

    def set_rtl_limits(self) -> None:
        """Speed limits while returning; flavours override."""

    def on_landed_in_land_phase(self, now_s: float) -> None:
        """Called each tick once landed in LAND or in RTL's landing phase."""

    def landed_state(self) -> int:
        if not self.armed or self.landed:
            return MAV_LANDED_STATE_ON_GROUND
        if self.behaviour == Behaviour.TAKEOFF:
            return MAV_LANDED_STATE_TAKEOFF
        if self.behaviour == Behaviour.LAND or (self.behaviour == Behaviour.RTL and self.rtl_phase == RtlPhase.LAND):
            return MAV_LANDED_STATE_LANDING
        return MAV_LANDED_STATE_IN_AIR

    def sensors(self) -> tuple[int, int, int]:
        """SYS_STATUS (present, enabled, health) bits, honest about what is simulated."""
        gyro, accel, mag, baro, gps = 1, 2, 4, 8, 32
        rate, att, yawpos, zctl, xyctl, motors = 1024, 2048, 4096, 8192, 16384, 32768
        ahrs, battery, prearm = 0x200000, 0x2000000, 0x10000000
        present = gyro | accel | mag | baro | gps | rate | att | yawpos | zctl | xyctl | motors
        present |= ahrs | battery | prearm
        enabled = gyro | accel | mag | baro | gps | ahrs | battery | prearm
        if self.armed:
            enabled |= rate | att | yawpos | zctl | xyctl | motors
        health = present
        if self.battery_critical():
            health &= ~battery
        if not self.prearm_ok():
            health &= ~prearm
        return present, enabled, health

    def battery_critical(self) -> bool:
        return False

    def prearm_ok(self) -> bool:
        return True


def make_vehicle(sim: Simulation, i: int, autopilot: str) -> Vehicle:
    if autopilot == "px4":
        from sitl.px4 import Px4Vehicle

        return Px4Vehicle(sim, i)
    if autopilot == "ardupilot":
        from sitl.ardupilot import ArduCopterVehicle

        return ArduCopterVehicle(sim, i)
    raise ValueError(f"unknown autopilot {autopilot!r}")
