"""``gs replay FILE.tlog`` in the flight screen: a recorded session played back on its own clock.

The log's messages are read once; the vehicles' telemetry goes through the same per-vehicle
state the live fleet keeps (``link.telemetry.VehicleState``), placed in one shared ENU frame
from the first vehicle's origin as the fleet does, so the views, the vehicle table and the
alerts read as they did in flight. What the station sent is in the log too: setpoint rates
per vehicle come from its SET_POSITION_TARGET_LOCAL_NED messages and its commands show in the
alerts. Keys: space pause, left / right seek 10 s, ``[`` / ``]`` half / double speed, ``v``
next vehicle, ``ctrl+q`` quit. Nothing is ever sent to a vehicle.
"""

from __future__ import annotations

import bisect
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from textual.binding import Binding, BindingType

from groundstation.course.course import Course
from groundstation.link import flavours
from groundstation.link.frames import Geodetic, LocalFrame
from groundstation.link.telemetry import VehicleState
from groundstation.tui.app import FlightApp
from groundstation.tui.view import FlightView, VehicleRow, course_shapes

MAV_TYPE_GCS = 6
SEEK_S = 10.0
LOST_AFTER_S = 2.5  # as the live fleet (FleetConfig.lost_after_s)
COMMANDS = {400: "arm/disarm", 176: "set mode", 22: "take off", 21: "land", 20: "return to launch",
            511: "set message interval", 512: "request message", 178: "change speed"}  # fmt: skip


class TlogError(ValueError):
    pass


class Timeline:
    """Every message of a tlog with its time (seconds since the log's first record)."""

    def __init__(self, path: Path) -> None:
        from groundstation.link.tlog import read_messages

        self.path = path
        self.times: list[float] = []
        self.messages: list[Any] = []
        self.bad = 0
        for msg in read_messages(path):
            t = getattr(msg, "_timestamp", None)
            if msg.get_type() == "BAD_DATA":
                self.bad += 1
            elif t is not None:
                self.times.append(float(t))
                self.messages.append(msg)
        if not self.messages:
            raise TlogError(f"{path}: no MAVLink messages found (not a tlog?)")
        t0 = self.times[0]
        self.times = [t - t0 for t in self.times]

    @property
    def duration_s(self) -> float:
        return self.times[-1]


class ReplaySession:
    """The flight screen's session, made of a log instead of a fleet (see ``tui.app.Session``)."""

    def __init__(self, timeline: Timeline, course: Course | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:  # fmt: skip
        self.timeline = timeline
        self.course = course
        self._shapes = course_shapes(course)
        self.clock = clock
        self.speed = 1.0
        self.paused = False
        self._anchor = (clock(), 0.0)  # (wall, log time) when playback last (re)started
        self._reset()

    def _reset(self) -> None:
        self.vehicles: dict[int, VehicleState] = {}
        self.origin: Geodetic | None = None
        self.cursor = 0  # next message to apply
        self.sent: dict[int, list[float]] = {}  # setpoint times per target vehicle
        self._alerts: list[str] = []

    @property
    def source(self) -> str:
        return "replay"

    # ------------------------------------------------------------------ the clock

    def log_time(self) -> float:
        wall, t = self._anchor
        if not self.paused:
            t += (self.clock() - wall) * self.speed
        return min(max(t, 0.0), self.timeline.duration_s)

    def _rebase(self, t: float) -> None:
        self._anchor = (self.clock(), t)

    def toggle_hold(self) -> bool:
        """Space: pause or resume."""
        t = self.log_time()
        self.paused = not self.paused
        self._rebase(t)
        self.alert("paused" if self.paused else f"playing at {self.speed:g}x")
        return self.paused

    def seek(self, dt: float) -> float:
        t = min(max(self.log_time() + dt, 0.0), self.timeline.duration_s)
        if t < self.timeline.times[max(self.cursor - 1, 0)]:
            self._reset()  # backwards: replay from the start (the state is built message by message)
        self._rebase(t)
        return t

    def set_speed(self, factor: float) -> float:
        t = self.log_time()
        self.speed = min(max(self.speed * factor, 0.125), 64.0)
        self._rebase(t)
        self.alert(f"speed {self.speed:g}x")
        return self.speed

    # ------------------------------------------------------------------ applying the log

    def _advance(self, t: float) -> None:
        times, msgs = self.timeline.times, self.timeline.messages
        end = bisect.bisect_right(times, t)
        for k in range(self.cursor, end):
            self._apply(times[k], msgs[k])
        self.cursor = max(self.cursor, end)

    def _apply(self, t: float, msg: Any) -> None:
        mtype = msg.get_type()
        sysid, compid = msg.get_srcSystem(), msg.get_srcComponent()
        if mtype == "HEARTBEAT" and msg.type == MAV_TYPE_GCS:
            return
        if mtype == "SET_POSITION_TARGET_LOCAL_NED":
            self.sent.setdefault(msg.target_system, []).append(t)
            return
        if mtype == "COMMAND_LONG" and msg.command in COMMANDS and msg.command not in (511, 512):
            what = COMMANDS[msg.command]
            if msg.command == 400:
                what = "force disarm" if msg.param2 == 21196 else ("arm" if msg.param1 else "disarm")
            self.alert(f"station -> vehicle {msg.target_system}: {what}", t)
            return
        state = self.vehicles.get(sysid)
        if state is None:
            if mtype != "HEARTBEAT" or compid != 1 or msg.autopilot == flavours.MAV_AUTOPILOT_INVALID:
                return
            state = self.vehicles[sysid] = VehicleState(sysid, msg.autopilot, str(self.timeline.path), t)
        if compid != 1:
            return
        state.count(msg, t)
        handler = VehicleState.HANDLERS.get(mtype)
        if handler is None:
            return
        mode, armed = state.mode, state.armed
        handler(state, msg, t)
        if mtype == "HEARTBEAT" and (state.mode != mode or state.armed != armed) and state.first_seen < t:
            self.alert(f"vehicle {sysid}: {state.mode}{', armed' if state.armed else ', disarmed'}", t)
        elif mtype in ("HOME_POSITION", "GPS_GLOBAL_ORIGIN"):
            self._frames()
        elif mtype == "STATUSTEXT":
            self.alert(f"vehicle {sysid}: {msg.text}", t)

    def _frames(self) -> None:
        for s in self.vehicles.values():
            o = s.local_origin()
            if o is None:
                continue
            if self.origin is None:
                self.origin = s.home or o
            if s.frame is None or s.frame.origin != o:
                s.frame = LocalFrame.between(o, self.origin)

    # ------------------------------------------------------------------ the view

    def alert(self, text: str, t: float | None = None) -> None:
        self._alerts.append(f"{self.log_time() if t is None else t:7.1f}  {text}")

    def view(self) -> FlightView:
        t = self.log_time()
        self._advance(t)
        rows = []
        for k, sysid in enumerate(sorted(self.vehicles)):
            s = self.vehicles[sysid].snapshot(t)
            pos = s.pos_enu_m or (0.0, 0.0, 0.0)
            vel = s.vel_enu_mps or (0.0, 0.0, 0.0)
            recent = self.sent.get(sysid, [])
            rate = (len(recent) - bisect.bisect_left(recent, t - 1.0)) / 1.0 if recent else 0.0
            rows.append(VehicleRow(sysid, "leader" if k == 0 else "follower", s.mode, s.armed,
                                   float(s.relative_alt_m if s.relative_alt_m is not None else pos[2]),
                                   float(np.linalg.norm(vel)),
                                   None if s.battery_remaining is None else 100.0 * s.battery_remaining,
                                   s.heartbeat_age_s, s.packet_loss, rate, pos, vel,
                                   s.heartbeat_age_s > LOST_AFTER_S))  # fmt: skip
        alerts, self._alerts = self._alerts, []
        state = "PAUSED" if self.paused else f"{self.speed:g}x"
        return FlightView(t_s=t, vehicles=rows, source="replay", dof_modes=("-", "-", "-", "-"),
                          tracking=f"{t:6.1f} / {self.timeline.duration_s:.1f} s  {state}",
                          tlog=str(self.timeline.path), alerts=alerts, gates=self._shapes[0],
                          spheres=self._shapes[1])  # fmt: skip

    # ------------------------------------------------------------------ the flight actions: none

    def switch_source(self, to: str | None = None) -> str:
        return "replay"

    def calibration_source(self) -> None:
        return None

    def use_profile(self, profile: object) -> bool:
        return False

    def key(self, key: str, now: float) -> bool:
        return False

    async def _read_only(self) -> None:
        self.alert("replay: nothing is sent to any vehicle")

    async def takeoff_all(self) -> None:
        await self._read_only()

    async def land_all(self) -> None:
        await self._read_only()

    async def rtl_all(self) -> None:
        await self._read_only()

    async def kill_request(self) -> bool:
        await self._read_only()
        return False

    async def start(self) -> None:
        self.alert(f"replay of {self.timeline.path.name}: {len(self.timeline.messages)} messages over "
                   f"{self.timeline.duration_s:.1f} s ({self.timeline.bad} bad)")  # fmt: skip

    async def stop(self) -> None:
        pass


class ReplayApp(FlightApp, inherit_bindings=False):
    TITLE = "gs replay"
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("space", "hold", "pause"),
        Binding("left", "seek(-1)", "-10 s", priority=True),
        Binding("right", "seek(1)", "+10 s", priority=True),
        Binding("left_square_bracket", "speed(0.5)", "slower"),
        Binding("right_square_bracket", "speed(2)", "faster"),
        Binding("v", "select", "vehicle"),
        Binding("ctrl+q", "quit_replay", "quit", priority=True),
    ]
    FLY_KEYS: ClassVar[frozenset[str]] = frozenset()

    def __init__(self, session: ReplaySession) -> None:
        async def setup() -> ReplaySession:
            return session

        super().__init__(setup, session.clock)
        self.replay = session

    def action_seek(self, direction: int) -> None:
        self.replay.seek(direction * SEEK_S)
        self.refresh_view()

    def action_speed(self, factor: float) -> None:
        self.replay.set_speed(factor)

    async def action_quit_replay(self) -> None:
        self.exit()
