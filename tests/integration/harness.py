"""A pymavlink ground station on real loopback UDP, driving an in-process SITL in lockstep.

The simulation only advances when the test says so, so failsafe timings of tens of
simulated seconds take a fraction of a second, while every message still crosses a real
UDP socket on 127.0.0.1 in both directions.
"""

from __future__ import annotations

import math
import socket
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink

from sitl.endpoint import Fleet, Ports
from sitl.sim import FRAME_S, SimConfig, Simulation
from sitl.vehicle import Vehicle

NAN = math.nan


@dataclass
class Received:
    msg: mavlink.MAVLink_message
    t_s: float
    raw_magic: int


@dataclass
class Gcs:
    """Simulation + fleet + one GCS socket that all vehicles send their GCS link to."""

    drones: int = 1
    autopilot: str = "px4"
    sysid: int = 255
    compid: int = 190
    spacing_m: float = 3.0
    signing_key: bytes | None = None
    inbox: list[Received] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        port = self.sock.getsockname()[1]
        names = tuple(self.autopilot.split(","))
        self.sim = Simulation(SimConfig(drones=self.drones, autopilots=names, spacing_m=self.spacing_m))
        # API links go to a closed port (nobody listens there in these tests).
        self.fleet = Fleet(
            self.sim,
            Ports(
                gcs_port=port,
                api_base_port=port + 1000 if port < 60000 else port - 1000,
                gcs_local_base=0,
                api_local_base=0,
                signing_key=self.signing_key,
            ),
        )
        self.mav = mavlink.MAVLink(None, srcSystem=self.sysid, srcComponent=self.compid)
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True

    def close(self) -> None:
        self.fleet.close()
        self.sock.close()

    def vehicle(self, sysid: int = 1) -> Vehicle:
        return self.sim.vehicles[sysid - 1]

    def address(self, sysid: int = 1) -> tuple[str, int]:
        return ("127.0.0.1", self.fleet.links[sysid - 1][0].local_port)

    def send(self, msg: mavlink.MAVLink_message, sysid: int = 1, mav: mavlink.MAVLink | None = None) -> None:
        self.sock.sendto(msg.pack(mav or self.mav), self.address(sysid))

    def send_raw(self, data: bytes, sysid: int = 1) -> None:
        self.sock.sendto(data, self.address(sysid))

    def _drain(self) -> None:
        while True:
            try:
                data, _ = self.sock.recvfrom(65535)
            except BlockingIOError:
                return
            for msg in self.parser.parse_buffer(data) or []:
                if msg.get_type() != "BAD_DATA":
                    self.inbox.append(Received(msg, self.sim.t_s, data[0]))

    def step(self, seconds: float = FRAME_S) -> None:
        for _ in range(max(1, round(seconds / FRAME_S))):
            self.fleet.receive_all()
            self.sim.step_frame()
            self.fleet.send_frame()
            self._drain()

    def heartbeat(self, mav_type: int = mavlink.MAV_TYPE_GCS, sysid: int = 1) -> None:
        self.send(self.mav.heartbeat_encode(mav_type, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3), sysid)

    def messages(self, mtype: str, sysid: int | None = None, since: float = -1.0) -> list[mavlink.MAVLink_message]:
        return [
            r.msg
            for r in self.inbox
            if r.msg.get_type() == mtype and r.t_s >= since and (sysid is None or r.msg.get_srcSystem() == sysid)
        ]

    def texts(self, sysid: int = 1, since: float = -1.0) -> list[str]:
        return [m.text for m in self.messages("STATUSTEXT", sysid, since)]

    def command(
        self,
        command: int,
        *params: float,
        sysid: int = 1,
        confirmation: int = 0,
        target_component: int = 1,
        wait_s: float = 0.1,
    ) -> list[mavlink.MAVLink_message]:
        """Send COMMAND_LONG; returns the ACKs for it that arrived (normally exactly one)."""
        p = [*params] + [0.0] * (7 - len(params))
        t0 = self.sim.t_s
        self.send(self.mav.command_long_encode(sysid, target_component, command, confirmation, *p), sysid)
        self.step(wait_s)
        return [a for a in self.messages("COMMAND_ACK", sysid, since=t0) if a.command == command]

    def result(self, command: int, *params: float, sysid: int = 1) -> int:
        acks = self.command(command, *params, sysid=sysid)
        assert len(acks) == 1, f"expected one ACK for {command}, got {len(acks)}"
        return int(acks[0].result)

    def command_int(
        self,
        command: int,
        frame: int,
        p1: float = 0,
        p2: float = 0,
        p3: float = 0,
        p4: float = 0,
        x: int = 0,
        y: int = 0,
        z: float = 0,
        sysid: int = 1,
    ) -> int:
        t0 = self.sim.t_s
        self.send(self.mav.command_int_encode(sysid, 1, frame, command, 0, 0, p1, p2, p3, p4, x, y, z), sysid)
        self.step(0.1)
        acks = [a for a in self.messages("COMMAND_ACK", sysid, since=t0) if a.command == command]
        assert len(acks) == 1
        return int(acks[0].result)

    def until(self, predicate: Callable[[], bool], timeout_s: float) -> float:
        """Step until predicate holds; returns the simulated time it took."""
        t0 = self.sim.t_s
        while not predicate():
            if self.sim.t_s - t0 > timeout_s:
                raise AssertionError(f"condition not met within {timeout_s} s simulated")
            self.step()
        return self.sim.t_s - t0

    def local_target(
        self,
        type_mask: int,
        pos=(0.0, 0.0, 0.0),
        vel=(0.0, 0.0, 0.0),
        acc=(0.0, 0.0, 0.0),
        yaw: float = 0.0,
        yaw_rate: float = 0.0,
        frame: int = mavlink.MAV_FRAME_LOCAL_NED,
        sysid: int = 1,
    ) -> None:
        t_ms = round(self.sim.t_s * 1000)
        self.send(
            self.mav.set_position_target_local_ned_encode(
                t_ms, sysid, 1, frame, type_mask, *pos, *vel, *acc, yaw, yaw_rate
            ),
            sysid,
        )

    def stream_target(self, seconds: float, rate_hz: float, **kwargs) -> None:  # type: ignore[no-untyped-def]
        steps = max(1, round(seconds * rate_hz))
        for _ in range(steps):
            self.local_target(**kwargs)
            self.step(1.0 / rate_hz)

    def altitude(self, sysid: int = 1) -> float:
        return self.vehicle(sysid).altitude_rel_m

    def mode(self, sysid: int = 1) -> str:
        return self.vehicle(sysid).mode_name

    def takeoff_px4(self, altitude_m: float = 5.0, sysid: int = 1) -> None:
        v = self.vehicle(sysid)
        v.params.set("MIS_TAKEOFF_ALT", altitude_m)
        assert self.result(400, 1, sysid=sysid) == 0
        assert self.result(22, NAN, 0, 0, NAN, NAN, NAN, NAN, sysid=sysid) == 0
        self.until(lambda: v.mode_name == "HOLD" and abs(self.altitude(sysid) - altitude_m) < 0.3, 30)

    def takeoff_ap(self, altitude_m: float = 5.0, sysid: int = 1) -> None:
        v = self.vehicle(sysid)
        assert self.result(176, 1, 4, sysid=sysid) == 0
        assert self.result(400, 1, sysid=sysid) == 0
        assert self.result(22, 0, 0, 0, 0, 0, 0, altitude_m, sysid=sysid) == 0
        self.until(lambda: abs(self.altitude(sysid) - altitude_m) < 0.2 and abs(v.vel[2]) < 0.1, 30)


POS_ONLY = 0b110111111000  # 3576: ignore vel, acc, yaw rate... and yaw
VEL_ONLY = 0b110111000111  # 3527
