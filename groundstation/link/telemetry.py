"""Per-vehicle telemetry state and its immutable snapshot.

The state is updated by a dispatch table of message handlers (one per message type); the
snapshot is what the rest of gs reads: frozen, units in names, positions both in the shared
ENU frame and in the vehicle's own LOCAL_NED. Packet loss comes from gaps in the vehicle's
MAVLink sequence numbers, round-trip time from TIMESYNC.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from groundstation.link import flavours
from groundstation.link.frames import Geodetic, LocalFrame
from groundstation.link.mav import Message

LANDED_STATES = {0: "undefined", 1: "on_ground", 2: "in_air", 3: "takeoff", 4: "landing"}
RATE_WINDOW_S = 2.0


@dataclass(frozen=True)
class VehicleSnapshot:
    sysid: int
    autopilot: str
    link: str
    mode: str
    armed: bool
    landed_state: str
    system_status: int
    pos_enu_m: tuple[float, float, float] | None
    vel_enu_mps: tuple[float, float, float] | None
    pos_local_ned_m: tuple[float, float, float] | None
    vel_local_ned_mps: tuple[float, float, float] | None
    roll_rad: float
    pitch_rad: float
    yaw_ned_rad: float
    lat_deg: float | None
    lon_deg: float | None
    alt_amsl_m: float | None
    relative_alt_m: float | None
    home: Geodetic | None
    battery_voltage_v: float | None
    battery_remaining: float | None
    gps_fix_type: int
    satellites: int
    heartbeat_age_s: float
    lost: bool
    rx_rate_hz: float
    rates_hz: dict[str, float]
    packet_loss: float
    rtt_s: float | None
    last_text: str

    @property
    def airborne(self) -> bool:
        return self.landed_state in ("in_air", "takeoff", "landing")


@dataclass
class SequenceTracker:
    """Lost packets from MAVLink sequence gaps (per source), over a sliding window."""

    last: int | None = None
    received: int = 0
    lost: int = 0
    window: list[tuple[float, int, int]] = field(default_factory=list)

    def update(self, seq: int, now: float) -> None:
        if self.last is not None:
            gap = (seq - self.last - 1) % 256
            if gap < 128:  # larger jumps are reordering or a restart, not loss
                self.lost += gap
        self.last = seq
        self.received += 1
        if not self.window or now - self.window[-1][0] >= 0.5:
            self.window.append((now, self.received, self.lost))
            while len(self.window) > 1 and now - self.window[0][0] > 5.0:
                self.window.pop(0)

    def loss(self) -> float:
        if len(self.window) < 2:
            total = self.received + self.lost
            return self.lost / total if total else 0.0
        _, r0, l0 = self.window[0]
        r, lost = self.received - r0, self.lost - l0
        return lost / (r + lost) if r + lost else 0.0


class VehicleState:
    """Everything known about one vehicle, updated message by message."""

    def __init__(self, sysid: int, autopilot: int, link: str, now: float) -> None:
        self.sysid = sysid
        self.flavour = flavours.flavour_of(autopilot)
        self.link = link
        self.base_mode = 0
        self.custom_mode = 0
        self.mode = "UNKNOWN"
        self.armed = False
        self.system_status = 0
        self.landed_state = 0
        self.last_heartbeat = now
        self.first_seen = now
        self.lost = False
        self.local_ned: np.ndarray | None = None
        self.local_vel: np.ndarray | None = None
        self.local_t = 0.0
        self.attitude = (0.0, 0.0, 0.0)
        self.global_pos: tuple[float, float, float, float] | None = None  # lat, lon, alt AMSL, rel alt
        self.global_vel_ned: np.ndarray | None = None
        self.home: Geodetic | None = None
        self.ekf_origin: Geodetic | None = None
        self.frame: LocalFrame | None = None
        self.battery_v: float | None = None
        self.battery_remaining: float | None = None
        self.gps_fix = 0
        self.satellites = 0
        self.seq = SequenceTracker()
        self.rx_times: list[float] = []
        self.rx_counts: Counter[str] = Counter()
        self._rate_mark = now
        self.rates_hz: dict[str, float] = {}
        self.rx_rate_hz = 0.0
        self.rtt_s: float | None = None
        self.last_text = ""
        self.mode_waiters: list[tuple[str, Callable[[], None]]] = []

    # ---- message handlers ------------------------------------------------------------
    def on_heartbeat(self, m: Message, now: float) -> None:
        self.last_heartbeat = now
        self.lost = False
        self.base_mode, self.custom_mode = m.base_mode, m.custom_mode
        self.armed = bool(m.base_mode & 128)
        self.system_status = m.system_status
        self.mode = flavours.mode_name(self.flavour, m.base_mode, m.custom_mode)

    def on_local_position_ned(self, m: Message, now: float) -> None:
        self.local_ned = np.array([m.x, m.y, m.z])
        self.local_vel = np.array([m.vx, m.vy, m.vz])
        self.local_t = now

    def on_global_position_int(self, m: Message, now: float) -> None:
        self.global_pos = (m.lat / 1e7, m.lon / 1e7, m.alt / 1000.0, m.relative_alt / 1000.0)
        self.global_vel_ned = np.array([m.vx, m.vy, m.vz]) / 100.0

    def on_attitude(self, m: Message, now: float) -> None:
        self.attitude = (m.roll, m.pitch, m.yaw)

    def on_extended_sys_state(self, m: Message, now: float) -> None:
        self.landed_state = m.landed_state

    def on_sys_status(self, m: Message, now: float) -> None:
        if m.voltage_battery != 65535:
            self.battery_v = m.voltage_battery / 1000.0
        if m.battery_remaining >= 0:
            self.battery_remaining = m.battery_remaining / 100.0

    def on_gps_raw_int(self, m: Message, now: float) -> None:
        self.gps_fix, self.satellites = m.fix_type, m.satellites_visible

    def on_home_position(self, m: Message, now: float) -> None:
        self.home = Geodetic(m.latitude / 1e7, m.longitude / 1e7, m.altitude / 1000.0)

    def on_gps_global_origin(self, m: Message, now: float) -> None:
        origin = Geodetic(m.latitude / 1e7, m.longitude / 1e7, m.altitude / 1000.0)
        if origin != self.ekf_origin:
            self.ekf_origin = origin
            self.frame = None  # rebuilt against the swarm origin

    def on_statustext(self, m: Message, now: float) -> None:
        self.last_text = m.text

    HANDLERS: ClassVar[dict[str, Callable[[VehicleState, Message, float], None]]] = {}

    # ---- bookkeeping -------------------------------------------------------------------
    def count(self, msg: Message, now: float) -> None:
        self.seq.update(msg.get_seq(), now)
        self.rx_counts[msg.get_type()] += 1
        span = now - self._rate_mark
        if span >= RATE_WINDOW_S:
            self.rates_hz = {k: v / span for k, v in self.rx_counts.items()}
            self.rx_rate_hz = sum(self.rx_counts.values()) / span
            self.rx_counts.clear()
            self._rate_mark = now

    def local_origin(self) -> Geodetic | None:
        return self.ekf_origin or self.home

    def snapshot(self, now: float | None = None) -> VehicleSnapshot:
        now = time.monotonic() if now is None else now
        pos_enu = vel_enu = None
        if self.frame is not None and self.local_ned is not None and self.local_vel is not None:
            pos_enu = tuple(float(v) for v in self.frame.ned_to_enu(self.local_ned))
            vel_enu = tuple(float(v) for v in self.frame.vec_ned_to_enu(self.local_vel))
        g = self.global_pos
        return VehicleSnapshot(
            sysid=self.sysid,
            autopilot=self.flavour,
            link=self.link,
            mode=self.mode,
            armed=self.armed,
            landed_state=LANDED_STATES.get(self.landed_state, "undefined"),
            system_status=self.system_status,
            pos_enu_m=pos_enu,  # type: ignore[arg-type]
            vel_enu_mps=vel_enu,  # type: ignore[arg-type]
            pos_local_ned_m=None if self.local_ned is None else tuple(float(v) for v in self.local_ned),  # type: ignore[arg-type]
            vel_local_ned_mps=None if self.local_vel is None else tuple(float(v) for v in self.local_vel),  # type: ignore[arg-type]
            roll_rad=self.attitude[0],
            pitch_rad=self.attitude[1],
            yaw_ned_rad=self.attitude[2],
            lat_deg=None if g is None else g[0],
            lon_deg=None if g is None else g[1],
            alt_amsl_m=None if g is None else g[2],
            relative_alt_m=None if g is None else g[3],
            home=self.home,
            battery_voltage_v=self.battery_v,
            battery_remaining=self.battery_remaining,
            gps_fix_type=self.gps_fix,
            satellites=self.satellites,
            heartbeat_age_s=max(0.0, now - self.last_heartbeat),
            lost=self.lost,
            rx_rate_hz=self.rx_rate_hz,
            rates_hz=dict(self.rates_hz),
            packet_loss=self.seq.loss(),
            rtt_s=self.rtt_s,
            last_text=self.last_text,
        )


VehicleState.HANDLERS = {
    "HEARTBEAT": VehicleState.on_heartbeat,
    "LOCAL_POSITION_NED": VehicleState.on_local_position_ned,
    "GLOBAL_POSITION_INT": VehicleState.on_global_position_int,
    "ATTITUDE": VehicleState.on_attitude,
    "EXTENDED_SYS_STATE": VehicleState.on_extended_sys_state,
    "SYS_STATUS": VehicleState.on_sys_status,
    "GPS_RAW_INT": VehicleState.on_gps_raw_int,
    "HOME_POSITION": VehicleState.on_home_position,
    "GPS_GLOBAL_ORIGIN": VehicleState.on_gps_global_origin,
    "STATUSTEXT": VehicleState.on_statustext,
}
