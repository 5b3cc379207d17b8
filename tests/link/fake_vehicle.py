"""A scripted MAVLink vehicle on a UDP socket, for link-layer tests that need exact control."""

from __future__ import annotations

import asyncio
import contextlib
import socket
from collections.abc import Callable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink


@dataclass
class FakeVehicle:
    port: int  # the ground station's udpin port
    sysid: int = 1
    autopilot: int = mavlink.MAV_AUTOPILOT_PX4
    custom_mode: int = (4 << 16) | (3 << 24)
    local_ned: tuple[float, float, float] = (1.0, 2.0, -3.0)
    on_command: Callable[[mavlink.MAVLink_message], list[int]] | None = None  # results to ACK with
    received: list[tuple[float, mavlink.MAVLink_message]] = field(default_factory=list)
    armed: bool = False  # what its heartbeat reports
    home_after_s: float = 0.0  # HOME_POSITION is lost on the link until then
    lose_in_10: int = 0  # of every ten packets this many are numbered but never sent (a lossy downlink)

    def __post_init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.mav = mavlink.MAVLink(None, srcSystem=self.sysid, srcComponent=1)
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self._task: asyncio.Task[None] | None = None

    def send(self, msg: mavlink.MAVLink_message) -> None:
        data = msg.pack(self.mav)
        if self.mav.seq % 10 >= self.lose_in_10:
            self.sock.sendto(data, ("127.0.0.1", self.port))
        self.mav.seq = (self.mav.seq + 1) % 256

    async def run(self) -> None:
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        k = 0
        while True:
            if k % 10 == 0:
                base = 1 | (128 if self.armed else 0)
                self.send(self.mav.heartbeat_encode(2, self.autopilot, base, self.custom_mode, 3, 3))
                self.send(self.mav.gps_global_origin_encode(473977420, 85455940, 488000, 0))
                if loop.time() - t0 >= self.home_after_s:
                    self.send(self.mav.home_position_encode(473977420, 85455940, 488000, 0, 0, 0, [1, 0, 0, 0],
                                                            0, 0, 0))  # fmt: skip
            self.send(self.mav.local_position_ned_encode(k * 20, *self.local_ned, 0.0, 0.0, 0.0))
            while True:
                try:
                    data = self.sock.recv(65535)
                except BlockingIOError:
                    break
                for msg in self.parser.parse_buffer(data) or []:
                    self.received.append((loop.time(), msg))
                    if msg.get_type() == "COMMAND_LONG" and self.on_command is not None:
                        for result in self.on_command(msg):
                            self.send(self.mav.command_ack_encode(msg.command, result, 0, 0, 255, 190))
            k += 1
            await asyncio.sleep(0.02)

    def start(self) -> None:
        self._task = asyncio.get_running_loop().create_task(self.run())

    async def stop(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
        self.sock.close()

    def of_type(self, mtype: str) -> list[tuple[float, mavlink.MAVLink_message]]:
        return [(t, m) for t, m in self.received if m.get_type() == mtype]
