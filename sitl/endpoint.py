"""The MAVLink side of the simulator: links per vehicle, inbound dispatch, telemetry out.

Every vehicle has a GCS link (to the GCS port, like PX4's NORMAL instance on 18570+i) and an
API link (to 14540+i, like PX4's ONBOARD instance on 14580+i). Inbound messages go through a
dispatch table; messages addressed to another system are dropped and counted; every
COMMAND_LONG and COMMAND_INT gets exactly one COMMAND_ACK, addressed to its sender.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from sitl import telemetry as tm
from sitl.sim import Simulation
from sitl.udp import Address, UdpLink
from sitl.vehicle import (
    MAV_FRAME_BODY_NED,
    MAV_FRAME_BODY_OFFSET_NED,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MAV_FRAME_LOCAL_OFFSET_NED,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_UNSUPPORTED,
    MAV_SEVERITY_CRITICAL,
    MAV_SEVERITY_WARNING,
    RejectedTarget,
    Target,
    Vehicle,
    decode_typemask,
)
from sitl.world import Collision

log = logging.getLogger(__name__)

INT32_MAX = 2**31 - 1
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES = 520
LINK_KINDS = ("gcs", "api")

# ArduPilot's REQUEST_DATA_STREAM groups (GCS_MAVLink stream ids) -> streams.
DATA_STREAMS = {
    1: ["GPS_RAW_INT"],
    2: ["SYS_STATUS", "GPS_RAW_INT", "EXTENDED_SYS_STATE"],
    6: ["GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"],
    10: ["ATTITUDE"],
    11: ["VFR_HUD"],
    12: ["BATTERY_STATUS", "HOME_POSITION"],
}


def _decode(
    msg: mavlink.MAVLink_message, xyz: tuple[float, float, float]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:
    """The components of a SET_POSITION_TARGET_* message that its type_mask does not ignore."""
    return decode_typemask(msg.type_mask, xyz, (msg.vx, msg.vy, msg.vz), (msg.afx, msg.afy, msg.afz), msg.yaw,
                           msg.yaw_rate)  # fmt: skip


@dataclass(frozen=True)
class Ports:
    """Where the vehicles send (targets) and bind (local), like PX4 multi-vehicle SITL."""

    host: str = "127.0.0.1"
    gcs_port: int = 14550  # network n (see SimConfig.network_size) sends to gcs_port + n
    api_base_port: int = 14540
    gcs_local_base: int = 18570  # 0: ephemeral
    api_local_base: int = 14580  # 0: ephemeral
    bind_host: str = "127.0.0.1"
    signing_key: bytes | None = None  # MAVLink 2 signing: sign everything, accept only signed
    api_streams: bool = True  # False: the API links send telemetry only when asked (SET_MESSAGE_INTERVAL)


class Fleet:
    """All vehicles' links, dispatch and telemetry scheduling."""

    def __init__(self, sim: Simulation, ports: Ports) -> None:
        self.sim = sim
        self.ports = ports
        self.links: list[tuple[UdpLink, UdpLink]] = []
        try:
            for i in range(sim.n):
                sysid = sim.vehicles[i].sysid
                gcs = UdpLink(
                    "gcs",
                    sysid,
                    (ports.bind_host, ports.gcs_local_base + i if ports.gcs_local_base else 0),
                    (ports.host, ports.gcs_port + sim.vehicles[i].network),
                    signing_key=ports.signing_key,
                    link_id=0,
                )
                api = UdpLink(
                    "api",
                    sysid,
                    (ports.bind_host, ports.api_local_base + i if ports.api_local_base else 0),
                    (ports.host, ports.api_base_port + i),
                    signing_key=ports.signing_key,
                    link_id=1,
                )
                self.links.append((gcs, api))
        except OSError:
            self.close()
            raise
        self.schedules = {
            "gcs": tm.Schedule(sim.n, [s[1] for s in tm.STREAMS]),
            "api": tm.Schedule(sim.n, [s[2] if ports.api_streams else 0.0 for s in tm.STREAMS]),
        }
        self.handlers: dict[str, Callable[[Vehicle, UdpLink, mavlink.MAVLink_message, Address], None]] = {
            "HEARTBEAT": self._on_heartbeat,
            "COMMAND_LONG": self._on_command_long,
            "COMMAND_INT": self._on_command_int,
            "SET_MODE": self._on_set_mode,
            "PARAM_REQUEST_LIST": self._on_param_request_list,
            "PARAM_REQUEST_READ": self._on_param_request_read,
            "PARAM_SET": self._on_param_set,
            "MISSION_REQUEST_LIST": self._on_mission_request_list,
            "SET_POSITION_TARGET_LOCAL_NED": self._on_target_local,
            "SET_POSITION_TARGET_GLOBAL_INT": self._on_target_global,
            "TIMESYNC": self._on_timesync,
            "MANUAL_CONTROL": self._on_manual_control,
            "REQUEST_DATA_STREAM": self._on_request_data_stream,
        }
        self.handler_errors = 0
        self.commands_received = 0
        self.acks_sent = 0
        sim.on_collision = self._on_collision

    def all_links(self) -> list[UdpLink]:
        return [link for pair in self.links for link in pair]

    def close(self) -> None:
        for pair in self.links:
            for link in pair:
                link.close()

    # ---- inbound --------------------------------------------------------------------------
    def receive(self, link: UdpLink, i: int) -> None:
        link.now_s = self.sim.t_s
        self.dispatch(link, i, link.receive())

    def dispatch(self, link: UdpLink, i: int, messages: list[tuple[mavlink.MAVLink_message, Address]]) -> None:
        """Hand each message to its handler; a handler that fails is counted, never fatal."""
        vehicle = self.sim.vehicles[i]
        for msg, addr in messages:
            target = getattr(msg, "target_system", None)
            if target is not None and target not in (0, vehicle.sysid):
                link.counters.rx_foreign += 1
                continue
            handler = self.handlers.get(msg.get_type())
            if handler is None:
                continue
            try:
                handler(vehicle, link, msg, addr)
            except Exception:
                self.handler_errors += 1
                log.exception("vehicle %d: handling %s failed", vehicle.sysid, msg.get_type())

    def receive_all(self) -> None:
        for i, (gcs, api) in enumerate(self.links):
            self.receive(gcs, i)
            self.receive(api, i)

    def _ack(self, link: UdpLink, msg: mavlink.MAVLink_message, addr: Address, command: int, result: int) -> None:
        ack = link.mav.command_ack_encode(command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())
        link.reply(ack, addr)
        self.acks_sent += 1

    def _on_heartbeat(self, v: Vehicle, link: UdpLink, msg: mavlink.MAVLink_message, addr: Address) -> None:
        v.gcs_heartbeat(msg.get_srcSystem(), msg.get_srcComponent(), msg.type, self.sim.t_s)

    def _command_targets_us(self, v: Vehicle, msg: mavlink.MAVLink_message) -> bool:
        if msg.target_system == 0:
            return msg.command == MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES  # PX4's broadcast exception
        return msg.target_component in (0, 1)

    def _on_command_long(self, v: Vehicle, link: UdpLink, msg: mavlink.MAVLink_message, addr: Address) -> None:
        if not self._command_targets_us(v, msg):
            return
        p = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7]
        self._command(v, link, msg, addr, p, None)

    def _on_command_int(self, v: Vehicle, link: UdpLink, msg: mavlink.MAVLink_message, addr: Address) -> None:
        if not self._command_targets_us(v, msg):
            return
        x = math.nan if msg.x == INT32_MAX else msg.x / 1e7
        y = math.nan if msg.y == INT32_MAX else msg.y / 1e7
        p = [msg.param1, msg.param2, msg.param3, msg.param4, x, y, msg.z]
        self._command(v, link, msg, addr, p, msg.frame)

    def _command(
        self, v: Vehicle, link: UdpLink, msg: mavlink.MAVLink_message, addr: Address, p: list[float], frame: int | None
    ) -> None:
        self.commands_received += 1
        cmd = msg.command
        result = MAV_RESULT_UNSUPPORTED
        send_after: mavlink.MAVLink_message | None = None
        if cmd == MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._set_interval(v, link, p[0], p[1])
        elif cmd in (MAV_CMD_REQUEST_MESSAGE, MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES):
            msg_id = tm.AUTOPILOT_VERSION_ID if cmd == MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES else p[0]
            send_after = self._requested(v, link, msg_id)
            result = MAV_RESULT_ACCEPTED if send_after is not None else MAV_RESULT_DENIED
        else:
            try:
                result = v.command(cmd, p, frame)
            finally:
                self._drain_outbox(v)
        self._ack(link, msg, addr, cmd, result)
        if send_after is not None:
            link.reply(send_after, addr)

    def _set_interval(self, v: Vehicle, link: UdpLink, msg_id: float, interval_us: float) -> int:
        name = tm.NAME_OF_ID.get(round(msg_id)) if math.isfinite(msg_id) else None
        if name is None or not math.isfinite(interval_us):
            return MAV_RESULT_DENIED
        self.schedules[link.name].set_interval(v.i, tm.STREAM_INDEX[name], interval_us, self.sim.t_s)
        return MAV_RESULT_ACCEPTED

    def _requested(self, v: Vehicle, link: UdpLink, msg_id: float) -> mavlink.MAVLink_message | None:
        if not math.isfinite(msg_id):
            return None
        mid = round(msg_id)
        if mid == tm.AUTOPILOT_VERSION_ID:
            return tm.autopilot_version(link.mav, v)
        name = tm.NAME_OF_ID.get(mid)
        if name is None:
            return None
        return tm.ENCODERS[name](link.mav, tm.take_snapshot(self.sim), v)

    def _on_set_mode(self, v: Vehicle, link: UdpLink, msg: mavlink.MAVLink_message, addr: Address) -> None:
        result = v.set_mode_legacy(msg.base_mode, msg.custom_mode)
        self._drain_outbox(v)
        # ArduPilot answers SET_MODE with an ACK for command 11; PX4 turns it into DO_SET_MODE.
        self._ack(link, msg, addr, 11 if v.AUTOPILOT == 3 else 176, result)

    def _param_value(self, v: Vehicle, link: UdpLink, index: int) -> mavlink.MAVLink_message:
        d, _ = v.params.by_index(index)
        return link.mav.param_value_encode(d.name.encode(), v.params.wire_value(index), d.kind, len(v.params), index)

    def _on_param_request_list(self, v: Vehicle, link: UdpLink, msg: mavlink.MAVLink_message, addr: Address) -> None:
        for k in range(len(v.params)):
            link.reply(self._param_value(v, link, k), addr)

    @staticmethod
    def _param_name(raw: object) -> str:
        text = raw.decode("ascii", "replace") if isinstance(raw, bytes) else str(raw)
        return text.split("\x00", 1)[0]

    def _on_param_request_read(self, v: Vehicle, link: UdpLink, msg: mavlink.MAVLink_message, addr: Address) -> None:
        if msg.param_index >= 0:
            if msg.param_index < len(v.params):
                link.reply(self._param_value(v, link, msg.param_index), addr)
            return
        found = v.params.by_name(self._param_name(msg.param_id))
        if found is not None:
            link.reply(self._param_value(v, link, found[0]), addr)

    def _on_param_set(self, v: Vehicle, link: UdpLink, msg: mavlink.MAVLink_message, addr: Address) -> None:
        name = self._param_name(msg.param_id)
        found = v.params.by_name(name)
        if found is None:
            v.text(MAV_SEVERITY_WARNING, f"unknown parameter {name}")
            self._drain_outbox(v)
            return
        value = v.params.decode(name, msg.param_value)
        if not v.params.set(name, value):
            d = found[1]
            v.text(MAV_SEVERITY_WARNING, f"{name}: {value:g} outside [{d.minimum:g}, {d.maximum:g}]")
            self._drain_outbox(v)
        # The echo carries the value now in force (unchanged when the set was refused).
        link.reply(self._param_value(v, link, found[0]), addr)

    def _on_mission_request_list(self, v: Vehicle, link: UdpLink, msg: mavlink.MAVLink_message, addr: Address) -> None:
        mission_type = getattr(msg, "mission_type", 0)
        link.reply(link.mav.mission_count_encode(msg.get_srcSystem(), msg.get_srcComponent(), 0, mission_type), addr)

    def _reject(self, v: Vehicle, text: str) -> None:
        v.reject_target()
        v.text(MAV_SEVERITY_CRITICAL, text)
        self._drain_outbox(v)

    def _count_setpoint(self, v: Vehicle) -> None:
        v.setpoints_received += 1
        if v.first_setpoint_s is None:
            v.first_setpoint_s = self.sim.t_s
        v.last_setpoint_s = self.sim.t_s

    def _on_target_local(self, v: Vehicle, link: UdpLink, msg: mavlink.MAVLink_message, addr: Address) -> None:
        self._count_setpoint(v)
        try:
            v.check_local_frame(msg.coordinate_frame)
            pos, vel, acc, yaw, yawrate = _decode(msg, (msg.x, msg.y, msg.z))
        except RejectedTarget as exc:
            self._reject(v, str(exc))
            return
        target = self._local_target(v, msg.coordinate_frame, pos, vel, acc, yaw, yawrate)
        v.position_target(target, self.sim.t_s)

    def _local_target(
        self, v: Vehicle, frame: int, pos: np.ndarray, vel: np.ndarray, acc: np.ndarray, yaw: float, yawrate: float
    ) -> Target:
        sim, i = self.sim, v.i
        is_ap = v.AUTOPILOT == 3
        if frame in (MAV_FRAME_BODY_NED, MAV_FRAME_BODY_OFFSET_NED):
            heading = sim.yaw(i)  # only body frames need it (a quaternion to Euler per message)
            c, s = math.cos(heading), math.sin(heading)
            rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            if is_ap:
                pos = np.where(np.isfinite(pos), rot @ np.nan_to_num(pos), np.nan) + v.pos
                if math.isfinite(yaw):
                    yaw = heading + yaw
            else:
                pos = np.full(3, np.nan)  # PX4 ignores position in BODY_NED
            # Velocity and acceleration are rotated by heading; ignored parts count as 0 (PX4).
            if np.isfinite(vel).any():
                vel = rot @ np.nan_to_num(vel)
            if np.isfinite(acc).any():
                acc = rot @ np.nan_to_num(acc)
        elif frame == MAV_FRAME_LOCAL_OFFSET_NED:
            pos = pos + v.pos
        else:
            # Finiteness in plain floats (a numpy reduction per 3-vector costs more than the maths).
            finite = [math.isfinite(x) for x in pos.tolist()]
            if all(finite):
                pos = sim.local_to_world(i, pos)
            elif any(finite):
                mask = ~np.isfinite(pos)
                pos = sim.local_to_world(i, np.nan_to_num(pos))
                pos[mask] = np.nan
            # else: a velocity or acceleration setpoint, the position all NaN as it came
            vel = sim.local_vec_to_world(i, vel) if all(map(math.isfinite, vel.tolist())) else vel
            acc = sim.local_vec_to_world(i, acc) if all(map(math.isfinite, acc.tolist())) else acc
        return Target(pos, vel, acc, yaw, yawrate, sim.t_s)

    def _on_target_global(self, v: Vehicle, link: UdpLink, msg: mavlink.MAVLink_message, addr: Address) -> None:
        self._count_setpoint(v)
        frame = msg.coordinate_frame
        allowed: tuple[int, ...] = (MAV_FRAME_GLOBAL_INT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
        if v.AUTOPILOT == 3:
            allowed = (*allowed, MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_RELATIVE_ALT)
        if frame not in allowed:
            self._reject(v, "SET_POSITION_TARGET_GLOBAL_INT invalid coordinate frame")
            return
        try:
            pos, vel, acc, yaw, yawrate = _decode(msg, (msg.lat_int / 1e7, msg.lon_int / 1e7, msg.alt))
        except RejectedTarget as exc:
            self._reject(v, str(exc))
            return
        world = np.full(3, np.nan)
        if np.isfinite(pos).any():
            alt = pos[2]
            if frame in (MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, MAV_FRAME_GLOBAL_RELATIVE_ALT):
                alt = alt + self.sim.home_geo[v.i, 2]
            lat = pos[0] if math.isfinite(pos[0]) else self.sim.home_geo[v.i, 0]
            lon = pos[1] if math.isfinite(pos[1]) else self.sim.home_geo[v.i, 1]
            world = self.sim.geodetic_to_world(lat, lon, alt if math.isfinite(alt) else 0.0)
            world[~np.isfinite(pos)] = np.nan
        v.position_target(Target(world, vel, acc, yaw, yawrate, self.sim.t_s), self.sim.t_s)

    def _on_timesync(self, v: Vehicle, link: UdpLink, msg: mavlink.MAVLink_message, addr: Address) -> None:
        if msg.tc1 == 0:
            link.reply(link.mav.timesync_encode(round(self.sim.t_s * 1e9), msg.ts1), addr)

    def _on_manual_control(self, v: Vehicle, link: UdpLink, msg: mavlink.MAVLink_message, addr: Address) -> None:
        v.manual = (float(msg.x), float(msg.y), float(msg.z), float(msg.r), self.sim.t_s)

    def _on_request_data_stream(self, v: Vehicle, link: UdpLink, msg: mavlink.MAVLink_message, addr: Address) -> None:
        if v.AUTOPILOT != 3:
            return  # PX4 does not implement the legacy stream requests
        groups = list(DATA_STREAMS) if msg.req_stream_id == 0 else [msg.req_stream_id]
        interval = 1e6 / msg.req_message_rate if msg.start_stop and msg.req_message_rate > 0 else -1
        for g in groups:
            for name in DATA_STREAMS.get(g, []):
                self.schedules[link.name].set_interval(v.i, tm.STREAM_INDEX[name], interval, self.sim.t_s)

    # ---- outbound -------------------------------------------------------------------------
    def _statustext(self, v: Vehicle, severity: int, text: str) -> None:
        for link in self.links[v.i]:
            link.queue(link.mav.statustext_encode(severity, text.encode()[:50]))

    def _drain_outbox(self, v: Vehicle) -> None:
        while v.outbox:
            severity, text = v.outbox.pop(0)
            self._statustext(v, severity, text)

    def _on_collision(self, event: Collision) -> None:
        v = self.sim.vehicles[event.vehicle]
        if event.kind == "hard_landing":
            label = "Hard landing"
        elif event.kind == "drone":
            label = f"Collision with drone {int(event.other) + 1}"
        else:
            label = f"Collision with {event.other}"
        v.text(MAV_SEVERITY_CRITICAL, f"{label} at {event.speed_mps:.1f} m/s")

    def send_frame(self) -> None:
        """Queue due telemetry and pending STATUSTEXT for every vehicle and flush the links."""
        now = self.sim.t_s
        vehicles = self.sim.vehicles
        for v in vehicles:
            if v.outbox:
                self._drain_outbox(v)
        snap: tm.Snapshot | None = None
        for kind, k in (("gcs", 0), ("api", 1)):
            rows, cols = self.schedules[kind].due(now)
            if not rows.size:
                continue
            if snap is None:
                snap = tm.take_snapshot(self.sim)
            links = self.links
            encoders = tm.ENCODER_LIST
            for i, m in zip(rows.tolist(), cols.tolist(), strict=True):
                link = links[i][k]
                link.queue(encoders[m](link.mav, snap, vehicles[i]))
        for pair in self.links:
            for link in pair:
                link.now_s = now
                link.flush()
