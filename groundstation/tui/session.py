"""A flight session behind the TUI: the fleet, the control loop, the input sources, the actions.

The session owns no terminal: the app asks it for a :class:`FlightView` ~10 times a second and
calls its actions from key bindings. The control loop runs as a task on the same asyncio loop
(Textual's) and takes its commands from :meth:`FlightSession.command`: hands through the
profile and clutch, or the keyboard; holding (space) gives it none, so it holds the swarm.
"""

from __future__ import annotations

import asyncio
import collections
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from groundstation.calibration.mapping import ProfileMapper
from groundstation.calibration.profile import Profile
from groundstation.course.course import Course
from groundstation.flight.hand_pilot import HandPilot
from groundstation.flight.kill import KillSwitch, confirmed_kill
from groundstation.flight.loop import SwarmLoop
from groundstation.hands.clutch import Clutch
from groundstation.hands.sources.base import HandSource
from groundstation.link.fleet import Fleet
from groundstation.link.ids import label
from groundstation.swarm.leader import DofCommand, LeaderCommander, LeaderConfig
from groundstation.tui.keyboard import KEYS, KeyboardPilot
from groundstation.tui.view import FlightView, VehicleRow, course_shapes

if TYPE_CHECKING:
    from groundstation.calibration.session import SessionSource


def _percent(fraction: float | None) -> float | None:
    return None if fraction is None else 100.0 * fraction


def _pct(values: list[float], q: float) -> float:
    return float(np.percentile(values[-500:], q)) * 1000 if values else 0.0


def tracking_text(tracked: Sequence[str], rate_hz: float, one_hand: Mapping[str, str]) -> str:
    """The flight view's hand line: the hands in view, the input's rate, and the DoFs flying on
    one hand's fallback mapping because the other hand is lost."""
    text = f"{' '.join(tracked) or 'no hands'} {rate_hz:3.0f} Hz"
    return text + (f" · {' '.join(sorted(one_hand))} on one hand" if one_hand else "")


class FlightSession:
    def __init__(self, fleet: Fleet, sysids: list[int], course: Course | None = None,
                 mapper: ProfileMapper | None = None, hand_source: HandSource | None = None,
                 clutch: Clutch | None = None, takeoff_alt_m: float = 4.0,
                 tlog: str | None = None) -> None:  # fmt: skip
        self.fleet = fleet
        self.sysids = list(sysids)
        self.course = course
        self._shapes = course_shapes(course)
        self.mapper = mapper
        self.hand_source = hand_source
        self.keyboard = KeyboardPilot()
        self.hands = HandPilot(hand_source, mapper, clutch or Clutch("always")) if hand_source and mapper else None
        self.source = "hands" if self.hands is not None else "keyboard"
        self.held = False
        self.takeoff_alt_m = takeoff_alt_m
        self.tlog = tlog
        self.kill_switch = KillSwitch()
        self.loop = SwarmLoop(fleet, self.sysids, self.command, course=course, leader_config=self._config())
        if self.hands is not None:
            self.hands.commander = self.loop.commander
        self._alerts: collections.deque[str] = collections.deque(maxlen=200)
        self._texts: dict[int, str] = {}
        self._lost: dict[int, bool] = {}
        self._last: DofCommand | None = None
        self._task: asyncio.Task[None] | None = None
        self._stop = False
        self.taking_off = False
        self._was_holding = False
        self._sent_prev: tuple[float | None, dict[int, int]] = (None, {})
        self._ticks_prev: tuple[float | None, int] = (None, 0)

    # ------------------------------------------------------------------ commands

    def _config(self) -> LeaderConfig:
        if self.source == "hands" and self.mapper is not None:
            return self.mapper.leader_config()
        return KeyboardPilot.leader_config()

    def command(self, now: float) -> DofCommand | None:
        if self.held:
            self._last = None
            return None
        cmd = self.hands(now) if self.source == "hands" and self.hands is not None else self.keyboard(now)
        self._last = cmd
        return cmd

    def switch_source(self, to: str | None = None) -> str:
        """Hands <-> keyboard; the swarm's reference carries over (no jump), hands re-engage."""
        target = to or ("keyboard" if self.source == "hands" else "hands")
        if target == "hands" and self.hands is None:
            self.alert("no hand source in this session")
            return self.source
        if target == self.source:
            return self.source
        self.source = target
        old = self.loop.commander
        new = LeaderCommander(self._config(), old.target)
        new.spread = new.spread_origin = old.spread
        self.loop.commander = new
        if self.hands is not None:
            self.hands.commander = new
            self.hands.clutch.release()  # the next frame engages afresh: bumpless
        self.keyboard.release_all()
        self.alert(f"control: {target}")
        return target

    def calibration_source(self) -> SessionSource | None:
        """What imitates the calibration schedule: the running tracker, tapped; a synthetic
        operator of the same subject; a replayed recording's own session (None without hands)."""
        from groundstation.calibration.session import LiveSessionSource, SyntheticSource
        from groundstation.hands.sources.live_synthetic import SyntheticLiveSource
        from groundstation.hands.sources.replay import ReplaySource

        src = self.hand_source
        if src is None:
            return None
        if isinstance(src, SyntheticLiveSource):
            return SyntheticSource(src.subject, seed=7)
        if isinstance(src, ReplaySource):
            return src
        return LiveSessionSource(src)

    def use_profile(self, profile: Profile) -> bool:
        """Fly with a new profile from now on (on the ground only: a mapping must not change in flight)."""
        if self.flying or self.hands is None:
            self.alert("a new profile is taken on the ground only" if self.flying else "no hand source in this session")
            return False
        self.mapper = ProfileMapper(profile)
        self.hands.mapper = self.mapper
        if self.source == "hands":
            old = self.loop.commander
            new = LeaderCommander(self._config(), old.target)
            new.spread = new.spread_origin = old.spread
            self.loop.commander = self.hands.commander = new
        self.hands.clutch.release()
        modes = " ".join(f"{d}:{m.mode[0].upper()}" for d, m in profile.dofs.items())
        self.alert(f"profile {profile.name}: {modes}")
        return True

    def key(self, key: str, now: float) -> bool:
        """A flying key; it takes over from the hands."""
        if self.source != "keyboard" and key in KEYS:
            self.switch_source("keyboard")
        return self.keyboard.press(key, now)

    def toggle_hold(self) -> bool:
        self.held = not self.held
        self.alert("HOLD: the swarm holds its position" if self.held else "hold released")
        return self.held

    async def takeoff_all(self) -> None:
        """Arm and climb every vehicle under external control, then start the control loop (it
        would otherwise hold them where they stand while they climb).

        Refused while a take-off is under way or the loop flies (a second loop would move the
        reference twice as fast). A stop during the take-off (kill, land, RTL) drops it, and the
        loop is not started."""
        if self.taking_off or self.flying:
            self.alert("take-off refused: " + ("a take-off is under way" if self.taking_off else "already flying"))
            return
        self.taking_off = True
        try:
            await self._takeoff_all()
        finally:
            self.taking_off = False

    async def _takeoff_all(self) -> None:
        since = {s: self.fleet.intent(s) for s in self.sysids}
        self.alert(f"take off all to {self.takeoff_alt_m:.0f} m")
        out = await self.fleet.each(lambda s: self.fleet.enter_external_control(s, self.takeoff_alt_m), self.sysids)
        for sysid, o in out.items():
            if not o.ok:
                self.alert(f"vehicle {label(sysid)}: take-off failed: {o.error}")
        if any(self.fleet.intent(s) != since[s] for s in self.sysids):
            self.alert("take-off dropped: a stop came meanwhile; the control loop stays off")
            return
        # The climb may still be finishing: the reference starts over the leader at the take-off height.
        start = self.loop._positions()[0][0].copy()
        start[2] = max(float(start[2]), self.takeoff_alt_m)
        self.loop.commander.hold_at(start)
        self.loop.commander.origin = start.copy()
        self._start_loop()
        self.alert("airborne: the control loop flies the swarm")

    async def land_all(self) -> None:
        self.alert("land all")
        await self._stop_loop()
        await self._each(self.fleet.land, "land")

    async def rtl_all(self) -> None:
        self.alert("return to launch: all")
        await self._stop_loop()
        await self._each(self.fleet.rtl, "RTL")

    async def _each(self, fn: Any, what: str) -> None:
        out = await self.fleet.each(fn, self.sysids)
        for sysid, o in out.items():
            if not o.ok:
                self.alert(f"vehicle {label(sysid)}: {what} failed: {o.error}")

    async def kill_request(self) -> bool:
        """First press arms (a warning shows), a second within 1 s force-disarms every vehicle."""
        now = self.fleet.now()
        result = await confirmed_kill(self.kill_switch, self.fleet, now)
        if result is None:
            self.alert("KILL armed: press again within 1 s to stop all motors")
            return False
        failed = {s: o.error for s, o in result.items() if not o.ok}
        for sysid, error in failed.items():
            self.alert(f"vehicle {label(sysid)}: KILL NOT CONFIRMED: {error}")
        done = [s for s in result if s not in failed]
        self.alert(f"KILL: vehicles {', '.join(map(str, done))} force-disarmed" if done else "KILL: none confirmed")
        await self._stop_loop()  # nothing left to fly (the kill stopped every stream)
        return not failed

    # --------------------------------------------------------------- lifecycle

    def _start_loop(self) -> None:
        self._stop = False
        self._task = asyncio.create_task(self.loop.run(lambda: self._stop, 1e9))
        self._task.add_done_callback(self._loop_ended)

    def _loop_ended(self, task: asyncio.Task[None]) -> None:
        if not task.cancelled() and task.exception() is not None:
            self.alert(f"CONTROL LOOP STOPPED: {task.exception()!r}; the vehicles hold where they are")

    async def _stop_loop(self) -> None:
        self._stop = True
        if self._task is not None:
            await asyncio.gather(self._task, return_exceptions=True)
            self._task = None

    @property
    def flying(self) -> bool:
        return self._task is not None

    async def start(self) -> None:
        """The control loop starts with the take-off (see :meth:`takeoff_all`)."""

    async def stop(self) -> None:
        await self._stop_loop()
        if self.hand_source is not None:
            await self.hand_source.stop()

    # --------------------------------------------------------------------- view

    def alert(self, text: str) -> None:
        self._alerts.append(f"{self.fleet.now():7.1f}  {text}")

    def view(self) -> FlightView:
        now = self.fleet.now()
        rows = []
        rates = self._setpoint_rates(now)
        for k, sysid in enumerate(self.sysids):
            s = self.fleet.snapshot(sysid)
            pos = s.pos_enu_m or (0.0, 0.0, 0.0)
            vel = s.vel_enu_mps or (0.0, 0.0, 0.0)
            rows.append(VehicleRow(sysid, "leader" if k == 0 else "follower", s.mode, s.armed,
                                   float(s.relative_alt_m if s.relative_alt_m is not None else pos[2]),
                                   float(np.linalg.norm(vel)), _percent(s.battery_remaining), s.heartbeat_age_s,
                                   s.packet_loss, float(rates.get(sysid, 0.0)), pos, vel, s.lost))  # fmt: skip
            if s.last_text and self._texts.get(sysid) != s.last_text:
                self._texts[sysid] = s.last_text
                self.alert(f"vehicle {label(sysid)}: {s.last_text}")
            if self._lost.get(sysid, False) != s.lost:
                self._lost[sysid] = s.lost
                self.alert(f"vehicle {label(sysid)}: link {'LOST' if s.lost else 'back'}")
        holding = self.flying and self.loop.last_report is not None and bool(self.loop.last_report.held)
        released = self.source == "hands" and self.hands is not None and not self.hands.clutch.engaged
        if holding and not self._was_holding and not self.held and not released:
            self.alert(f"safety: {self.loop.last_report.held if self.loop.last_report else 'holding'}")
        self._was_holding = holding
        cmd = self._last
        cfg = self.loop.commander.config
        modes = tuple("P" if getattr(cfg, n).mode == "position" else "V" for n in ("x", "y", "z", "spread"))
        tracking, conf, clutch = "", None, ""
        if self.source == "hands" and self.hand_source is not None:
            h = self.hand_source.health()
            out = self.hands.output if self.hands is not None else None
            tracking = tracking_text(h.tracked, h.rate_hz, out.one_hand if out is not None else {})
            conf = h.confidence
            clutch = "engaged" if self.hands is not None and self.hands.clutch.engaged else "released"
        elif self.source == "keyboard":
            tracking = "arrows/WASD x-y, R/F up-down, Q/E spread"
        stats = self.loop.stats
        # The loop's rate as measured over the time since the previous view, not its nominal rate.
        last_t, last_ticks = self._ticks_prev
        self._ticks_prev = (now, stats.ticks)
        loop_rate = (stats.ticks - last_ticks) / (now - last_t) if self.flying and last_t and now > last_t else 0.0
        alerts = []
        while self._alerts:  # popleft is atomic: an alert raised meanwhile is kept for the next view
            alerts.append(self._alerts.popleft())
        return FlightView(
            t_s=now, vehicles=rows, dof=tuple(cmd.vector()) if cmd is not None else (0.0, 0.0, 0.0, 0.0),
            dof_modes=modes, source=self.source, tracking=tracking, confidence=conf, clutch=clutch,  # type: ignore[arg-type]
            held=self.held, loop_rate_hz=loop_rate, jitter_p99_ms=_pct(stats.jitter_s, 99),
            latency_p99_ms=_pct(stats.latency_s, 99), tlog=self.tlog, kill_warning=self.kill_switch.warning(now),
            alerts=alerts, gates=self._shapes[0], spheres=self._shapes[1],
        )  # fmt: skip

    def _setpoint_rates(self, now: float) -> dict[int, float]:
        """Setpoints sent per second to each vehicle, over the time since the previous view."""
        sent = {s: self.fleet.vehicles[s].stream.sent for s in self.sysids if s in self.fleet.vehicles}
        last_t, last = self._sent_prev
        self._sent_prev = (now, sent)
        if last_t is None or now <= last_t:
            return {}
        return {s: (n - last.get(s, n)) / (now - last_t) for s, n in sent.items()}
