"""``gs demo``: the whole hand pipeline flying the gate course, no hardware needed.

The bundled SITL starts with four vehicles and the course as its world; a synthetic operator
renders hand frames (``hands/sources/live_synthetic.py``) that go through the shipped example
profile (features, then the profile's mapping, then the leader, the Reynolds followers, the
safety layer and MAVLink), while the flight screen shows it. The example profile is position
control, and a hand only reaches so far: the scripted operator flies the course the way a person
moves a mouse across a wide screen, gripping (clutch engaged) and moving the hand toward where
the course pilot wants the swarm, and at the edge of its reach releasing, bringing the hand back
and gripping again; each grip is a bumpless engage. Any flying key takes over with the keyboard.
"""

from __future__ import annotations

import argparse
import asyncio
import sys
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from groundstation.cliutil import OneLineParser

if TYPE_CHECKING:
    from groundstation.calibration.mapping import ProfileMapper
    from groundstation.course.course import Course
    from groundstation.hands.clutch import Clutch

REACH_M = 1.4  # how far (in swarm metres) the operator's hand goes from centre before re-gripping
RETURN_MPS = 2.0  # how fast the released hand comes back to centre (in swarm metres per second)
SETTLE_S = 0.6  # the hand rests at centre this long before gripping again (longer than the operator's lag)


class RegripOperator:
    """Turns the course pilot's velocity wishes into a hand displacement and clutch presses."""

    def __init__(self, wish: Callable[[float], np.ndarray], clutch: Clutch) -> None:
        self.wish = wish  # t -> desired DoF rate (m/s, view frame, spread in m/s)
        self.clutch = clutch
        self.hand = np.zeros(4)
        self.returning = False
        self._centred_at: float | None = None
        self._t: float | None = None
        self.regrips = 0

    def intent(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        dt = 0.0 if self._t is None else min(max(t - self._t, 0.0), 0.1)
        self._t = t
        if self.returning:
            dist = float(np.linalg.norm(self.hand))
            step = RETURN_MPS * dt
            self.hand = np.zeros(4) if dist <= step else self.hand * (1 - step / dist)
            if dist <= step and self._centred_at is None:
                self._centred_at = t
            # Grip again only once the hand has visibly settled: the rendered hand lags the
            # intent by the operator's reaction time, and gripping while it still moves would
            # take that motion as a command.
            if self._centred_at is not None and t - self._centred_at >= SETTLE_S:
                self.returning = False
                self._centred_at = None
                self.clutch.key_held = True
                self.regrips += 1
            return self.hand.copy(), np.zeros(4)
        rate = np.asarray(self.wish(t), dtype=float)
        self.clutch.key_held = True
        self.hand = self.hand + rate * dt
        if np.abs(self.hand[:3]).max() > REACH_M or abs(self.hand[3]) > REACH_M / 2:
            self.clutch.key_held = False
            self.returning = True
        return self.hand.copy(), rate


def parser() -> OneLineParser:
    p = OneLineParser(prog="gs demo", description="Fly the gate course with a synthetic operator's hands, in the TUI.")
    p.add_argument("--drones", type=int, default=4, help="how many simulated vehicles (default 4)")
    p.add_argument("--autopilot", choices=["px4", "ardupilot"], default="px4", help="simulated flavour")
    p.add_argument("--course", default="gates4", help="course name or YAML file (default gates4)")
    p.add_argument("--profile", default="example", help="operator profile (default: the shipped example)")
    p.add_argument("--profiles-dir", help="profiles folder")
    p.add_argument("--seconds", type=float, default=0.0, help="quit by itself after this long (0: never)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if not 1 <= args.drones <= 16:
        parser().error(f"argument --drones: expected 1..16, got {args.drones}")
    from groundstation.calibration.mapping import ProfileMapper
    from groundstation.calibration.profile import ProfileError, find_profile, load_profile, profiles_dir
    from groundstation.course.course import load_course
    from sitl.errors import ConfigError

    try:
        profile = load_profile(find_profile(args.profile, profiles_dir(args.profiles_dir)))
        course = load_course(args.course)
    except (ProfileError, ConfigError) as e:
        parser().error(str(e))
    return asyncio.run(_run(args, ProfileMapper(profile), course))


async def _run(args: argparse.Namespace, mapper: ProfileMapper, course: Course) -> int:
    from groundstation.flight.fly import course_limits
    from groundstation.flight.pilots import CoursePilot
    from groundstation.flight.sitl_launch import SITL_ORIGIN, launch_sitl
    from groundstation.hands.clutch import Clutch
    from groundstation.hands.sources.live_synthetic import SyntheticLiveSource
    from groundstation.hands.sources.synthetic import preset
    from groundstation.link.fleet import Fleet, FleetConfig
    from groundstation.tui.app import FlightApp
    from groundstation.tui.session import FlightSession
    from groundstation.tui.threaded import SessionThread, ThreadedSession

    launch = launch_sitl(args.drones, args.autopilot, 1.0, course.path)
    fleet = Fleet(FleetConfig(connections=(launch.connection,), swarm_origin=SITL_ORIGIN))
    holder: dict[str, object] = {}
    thread = SessionThread()

    async def build() -> FlightSession:
        """On the session's own loop: the fleet, the hands, the session."""
        await fleet.start()
        ids = await fleet.wait_for_vehicles(args.drones, 30)
        clutch = Clutch("key")
        pilot = CoursePilot(course)
        gains = np.array([1.2, 1.2, 0.6, 0.6])  # how fast the operator moves the hand (swarm m/s) at full wish

        def wish(t: float) -> np.ndarray:
            session = holder.get("session")
            if session is None or not session.flying:  # type: ignore[attr-defined]
                return np.zeros(4)
            cmd = session.loop.commander  # type: ignore[attr-defined]
            return pilot.command(cmd.target, cmd.spread, t).vector() * gains

        operator = RegripOperator(wish, clutch)
        source = SyntheticLiveSource(preset("common", rate_hz=60.0), operator.intent, seed=1, clock=fleet.now)
        tlog = str(fleet.tlog.path) if fleet.tlog is not None else None
        session = FlightSession(fleet, ids, course, mapper, source, clutch, takeoff_alt_m=course.start_altitude_m,
                                tlog=tlog)  # fmt: skip
        session.loop.limits = course_limits(course, fleet, ids)
        holder["session"] = session
        await source.start()
        session.alert("demo: taking off; the synthetic operator then flies the course with its hands")
        session.alert("any flying key (arrows, WASD, R/F, Q/E) takes over; tab gives control back")
        asyncio.get_running_loop().create_task(session.takeoff_all())
        return session

    async def close() -> None:
        await fleet.close()

    async def setup() -> ThreadedSession:
        thread.start()
        return ThreadedSession(await thread.call(build()), thread, close)

    async def teardown() -> None:
        launch.stop()

    app = FlightApp(setup, fleet.now, teardown)
    if args.seconds > 0:

        async def stop_later() -> None:
            await asyncio.sleep(args.seconds)
            await app.shutdown()

        asyncio.get_running_loop().create_task(stop_later())
    try:
        await app.run_async()
    finally:
        thread.stop()
        if launch.proc.poll() is None:
            launch.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
