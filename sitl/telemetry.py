"""Telemetry of the simulated vehicles: one vectorised snapshot per frame and the encoders.

The snapshot turns the physics state into MAVLink units for all vehicles at once (geodetic
through pymap3d, local positions through each vehicle's exact local frame); the encoders then
build one message for one vehicle from plain Python lists. Stream tables and their default
rates follow PX4's ``configure_streams_to_default`` for a NORMAL (GCS) and an ONBOARD (API)
link (src/modules/mavlink/mavlink_main.cpp).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from sitl import frames, geo, quat
from sitl.physics import state_of_charge

if TYPE_CHECKING:
    from sitl.sim import Simulation
    from sitl.vehicle import Vehicle

MAX_RATE_HZ = 50.0  # one telemetry pass per control frame

# (message name, GCS link Hz, API link Hz); PX4 NORMAL and ONBOARD defaults.
STREAMS: list[tuple[str, float, float]] = [
    ("HEARTBEAT", 1.0, 1.0),
    ("SYS_STATUS", 1.0, 5.0),
    ("GPS_RAW_INT", 1.0, 5.0),
    ("GLOBAL_POSITION_INT", 5.0, 50.0),
    ("LOCAL_POSITION_NED", 1.0, 30.0),
    ("ATTITUDE", 15.0, 50.0),
    ("VFR_HUD", 4.0, 10.0),
    ("EXTENDED_SYS_STATE", 1.0, 5.0),
    ("HOME_POSITION", 0.5, 0.5),
    ("BATTERY_STATUS", 0.5, 0.5),
    ("GPS_GLOBAL_ORIGIN", 1.0, 0.0),
    ("ATTITUDE_QUATERNION", 0.0, 0.0),
    ("ALTITUDE", 0.0, 0.0),
]
STREAM_NAMES = [s[0] for s in STREAMS]
STREAM_INDEX = {name: k for k, name in enumerate(STREAM_NAMES)}
MSG_ID = {name: getattr(mavlink, f"MAVLINK_MSG_ID_{name}") for name in STREAM_NAMES}
NAME_OF_ID = {v: k for k, v in MSG_ID.items()}
AUTOPILOT_VERSION_ID = mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION

MAV_TYPE_QUADROTOR = 2
GPS_FIX_TYPE_3D = 3


@dataclass
class Snapshot:
    """One frame of telemetry for all vehicles, as Python lists for the encoders."""

    time_boot_ms: int
    time_usec: int
    lat_e7: list[int]
    lon_e7: list[int]
    alt_mm: list[int]
    rel_alt_mm: list[int]
    vel_cms: list[list[int]]
    hdg_cdeg: list[int]
    local: list[list[float]]
    local_vel: list[list[float]]
    euler: list[list[float]]
    rates: list[list[float]]
    quat: list[list[float]]
    groundspeed: list[float]
    heading_deg: list[int]
    throttle_pct: list[int]
    alt_m: list[float]
    climb: list[float]
    volt_mv: list[int]
    current_ca: list[int]
    remaining_pct: list[int]
    consumed_mah: list[int]
    cell_mv: list[int]


def take_snapshot(sim: Simulation) -> Snapshot:
    st = sim.state
    pos, vel = st.pos_ned_m, st.vel_ned_mps
    lat, lon, alt = geo.world_to_geodetic(pos, sim.origin)
    local = frames.to_local(sim.local_a, sim.local_b, pos)
    local_vel = frames.rotate_to_local(sim.local_a, vel)
    roll, pitch, yaw = quat.to_euler(st.quat_wxyz)
    heading = np.degrees(yaw) % 360.0
    soc = state_of_charge(st.battery_used_mah, sim.airframe)
    thrust_frac = st.motor_thrust_n.sum(axis=1) / (4 * sim.airframe.motor_max_thrust_n)
    t_ms = round(sim.t_s * 1000.0)
    return Snapshot(
        time_boot_ms=t_ms,
        time_usec=round(sim.t_s * 1e6),
        lat_e7=np.round(lat * 1e7).astype(np.int64).tolist(),
        lon_e7=np.round(lon * 1e7).astype(np.int64).tolist(),
        alt_mm=np.round(alt * 1000).astype(np.int64).tolist(),
        rel_alt_mm=np.round(-local[:, 2] * 1000).astype(np.int64).tolist(),
        vel_cms=np.round(vel * 100).astype(np.int64).tolist(),
        hdg_cdeg=(np.round(heading * 100).astype(np.int64) % 36000).tolist(),
        local=local.tolist(),
        local_vel=local_vel.tolist(),
        euler=np.column_stack([roll, pitch, yaw]).tolist(),
        rates=st.rates_frd_radps.tolist(),
        quat=st.quat_wxyz.tolist(),
        groundspeed=np.hypot(vel[:, 0], vel[:, 1]).tolist(),
        heading_deg=(np.round(heading).astype(np.int64) % 360).tolist(),
        throttle_pct=np.clip(np.round(thrust_frac * 100), 0, 100).astype(np.int64).tolist(),
        alt_m=alt.tolist(),
        climb=(-vel[:, 2]).tolist(),
        volt_mv=np.round(st.battery_voltage_v * 1000).astype(np.int64).tolist(),
        current_ca=np.round(st.battery_current_a * 100).astype(np.int64).tolist(),
        remaining_pct=np.round(soc * 100).astype(np.int64).tolist(),
        consumed_mah=np.round(st.battery_used_mah).astype(np.int64).tolist(),
        cell_mv=np.round(st.battery_voltage_v / sim.airframe.battery_cells * 1000).astype(np.int64).tolist(),
    )


Encoder = Callable[[mavlink.MAVLink, Snapshot, "Vehicle"], mavlink.MAVLink_message]


def _heartbeat(mav: mavlink.MAVLink, s: Snapshot, v: Vehicle) -> mavlink.MAVLink_message:
    base, custom, status = v.heartbeat()
    return mav.heartbeat_encode(MAV_TYPE_QUADROTOR, v.AUTOPILOT, base, custom, status, 3)


def _sys_status(mav: mavlink.MAVLink, s: Snapshot, v: Vehicle) -> mavlink.MAVLink_message:
    i = v.i
    present, enabled, health = v.sensors()
    return mav.sys_status_encode(
        present, enabled, health, 250, s.volt_mv[i], s.current_ca[i], s.remaining_pct[i], 0, 0, 0, 0, 0, 0
    )


def _gps_raw_int(mav: mavlink.MAVLink, s: Snapshot, v: Vehicle) -> mavlink.MAVLink_message:
    i = v.i
    vn, ve, _ = s.vel_cms[i]
    cog = round(math.degrees(math.atan2(ve, vn)) * 100) % 36000 if (vn or ve) else 65535
    return mav.gps_raw_int_encode(
        s.time_usec,
        GPS_FIX_TYPE_3D,
        s.lat_e7[i],
        s.lon_e7[i],
        s.alt_mm[i],
        80,
        120,
        round(math.hypot(vn, ve)),
        cog,
        14,
        s.alt_mm[i],
        500,
        800,
        100,
        0,
        0,
    )


def _global_position_int(mav: mavlink.MAVLink, s: Snapshot, v: Vehicle) -> mavlink.MAVLink_message:
    i = v.i
    vx, vy, vz = s.vel_cms[i]
    return mav.global_position_int_encode(
        s.time_boot_ms, s.lat_e7[i], s.lon_e7[i], s.alt_mm[i], s.rel_alt_mm[i], vx, vy, vz, s.hdg_cdeg[i]
    )


def _local_position_ned(mav: mavlink.MAVLink, s: Snapshot, v: Vehicle) -> mavlink.MAVLink_message:
    x, y, z = s.local[v.i]
    vx, vy, vz = s.local_vel[v.i]
    return mav.local_position_ned_encode(s.time_boot_ms, x, y, z, vx, vy, vz)


def _attitude(mav: mavlink.MAVLink, s: Snapshot, v: Vehicle) -> mavlink.MAVLink_message:
    r, p, y = s.euler[v.i]
    p_, q_, r_ = s.rates[v.i]
    return mav.attitude_encode(s.time_boot_ms, r, p, y, p_, q_, r_)


def _attitude_quaternion(mav: mavlink.MAVLink, s: Snapshot, v: Vehicle) -> mavlink.MAVLink_message:
    w, x, y, z = s.quat[v.i]
    p_, q_, r_ = s.rates[v.i]
    return mav.attitude_quaternion_encode(s.time_boot_ms, w, x, y, z, p_, q_, r_)


def _vfr_hud(mav: mavlink.MAVLink, s: Snapshot, v: Vehicle) -> mavlink.MAVLink_message:
    i = v.i
    return mav.vfr_hud_encode(
        s.groundspeed[i], s.groundspeed[i], s.heading_deg[i], s.throttle_pct[i], s.alt_m[i], s.climb[i]
    )


def _extended_sys_state(mav: mavlink.MAVLink, s: Snapshot, v: Vehicle) -> mavlink.MAVLink_message:
    return mav.extended_sys_state_encode(0, v.landed_state())


def _home_position(mav: mavlink.MAVLink, s: Snapshot, v: Vehicle) -> mavlink.MAVLink_message:
    lat, lon, alt = v.sim.home_geo[v.i]
    return mav.home_position_encode(
        round(lat * 1e7),
        round(lon * 1e7),
        round(alt * 1000),
        0.0,
        0.0,
        0.0,
        [1.0, 0.0, 0.0, 0.0],
        0.0,
        0.0,
        0.0,
        s.time_usec,
    )


def _gps_global_origin(mav: mavlink.MAVLink, s: Snapshot, v: Vehicle) -> mavlink.MAVLink_message:
    lat, lon, alt = v.sim.home_geo[v.i]
    return mav.gps_global_origin_encode(round(lat * 1e7), round(lon * 1e7), round(alt * 1000), s.time_usec)


def _battery_status(mav: mavlink.MAVLink, s: Snapshot, v: Vehicle) -> mavlink.MAVLink_message:
    i = v.i
    cells = v.sim.airframe.battery_cells
    volts = [s.cell_mv[i]] * min(cells, 10) + [65535] * (10 - min(cells, 10))
    charge = 1
    if v.battery_critical():
        charge = 3
    elif s.remaining_pct[i] < 15:
        charge = 2
    return mav.battery_status_encode(
        0, 1, 3, 32767, volts, s.current_ca[i], s.consumed_mah[i], -1, s.remaining_pct[i], 0, charge
    )


def _altitude(mav: mavlink.MAVLink, s: Snapshot, v: Vehicle) -> mavlink.MAVLink_message:
    i = v.i
    rel = s.rel_alt_mm[i] / 1000.0
    return mav.altitude_encode(s.time_usec, s.alt_m[i], s.alt_m[i], -s.local[i][2], rel, float("nan"), float("nan"))


ENCODERS: dict[str, Encoder] = {
    "HEARTBEAT": _heartbeat,
    "SYS_STATUS": _sys_status,
    "GPS_RAW_INT": _gps_raw_int,
    "GLOBAL_POSITION_INT": _global_position_int,
    "LOCAL_POSITION_NED": _local_position_ned,
    "ATTITUDE": _attitude,
    "ATTITUDE_QUATERNION": _attitude_quaternion,
    "VFR_HUD": _vfr_hud,
    "EXTENDED_SYS_STATE": _extended_sys_state,
    "HOME_POSITION": _home_position,
    "GPS_GLOBAL_ORIGIN": _gps_global_origin,
    "BATTERY_STATUS": _battery_status,
    "ALTITUDE": _altitude,
}
ENCODER_LIST = [ENCODERS[name] for name in STREAM_NAMES]


def autopilot_version(mav: mavlink.MAVLink, v: Vehicle) -> mavlink.MAVLink_message:
    return mav.autopilot_version_encode(
        v.CAPABILITIES, v.FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0x3185, 0x0001, v.uid, v.uid2
    )


class Schedule:
    """Per-vehicle, per-stream intervals and due times of one kind of link, as arrays."""

    def __init__(self, n: int, defaults_hz: list[float]) -> None:
        rates = np.array(defaults_hz)
        self.default_interval = np.where(rates > 0, 1.0 / np.maximum(rates, 1e-9), np.inf)
        self.interval = np.tile(self.default_interval, (n, 1))
        # Stagger the first messages so N vehicles do not all send in the same frame.
        phase = (np.arange(n)[:, None] * 0.0173) % 1.0
        self.next_due = np.where(np.isfinite(self.interval), phase * np.minimum(self.interval, 1.0), np.inf)

    def due(self, now_s: float) -> tuple[np.ndarray, np.ndarray]:
        rows, cols = np.nonzero(self.next_due <= now_s + 1e-9)
        if rows.size:
            step = self.interval[rows, cols]
            nxt = self.next_due[rows, cols] + step
            self.next_due[rows, cols] = np.where(nxt <= now_s, now_s + step, nxt)
        return rows, cols

    def set_interval(self, i: int, stream: int, interval_us: float, now_s: float) -> None:
        """SET_MESSAGE_INTERVAL semantics: -1 off, 0 default, else microseconds (capped)."""
        if interval_us < 0:
            value = np.inf
        elif interval_us == 0:
            value = self.default_interval[stream]
        else:
            value = max(interval_us * 1e-6, 1.0 / MAX_RATE_HZ)
        self.interval[i, stream] = value
        self.next_due[i, stream] = now_s + (0.0 if np.isfinite(value) else np.inf)
