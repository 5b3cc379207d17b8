"""The flight screen on a real or simulated fleet: what ``gs fly`` (without ``--headless``) and
``gs demo`` run.

The session (fleet, control loop, hand source) lives on its own thread and asyncio loop; the
screen reads its views and calls its actions through :class:`ThreadedSession`. The input is one
of: ``keyboard`` (no hands), ``synthetic[:PRESET]`` (a scripted operator's hands flying the
course, the demo's), ``replay:FILE`` (a recording's hands, looped), ``leap`` or ``camera``.
With hands, the operator's profile maps them to DoF commands; any flying key takes over.
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from groundstation.calibration.mapping import ProfileMapper
    from groundstation.calibration.run import CalibrationRun
    from groundstation.calibration.session import SessionSource
    from groundstation.course.course import Course
    from groundstation.flight.operators import RegripOperator
    from groundstation.flight.sitl_launch import SitlLaunch
    from groundstation.hands.clutch import Clutch
    from groundstation.hands.sources.base import HandSource
    from groundstation.link.fleet import Fleet
    from groundstation.tui.app import FlightApp
    from groundstation.tui.session import FlightSession
    from groundstation.tui.threaded import SessionThread, ThreadedSession

INPUTS = "keyboard, synthetic[:PRESET], replay:FILE, leap, camera"


@dataclass
class ScreenOptions:
    """What to fly and with what: one of ``drones`` (bundled SITL) or ``connect`` (real endpoints)."""

    drones: int = 0  # bundled SITL with this many vehicles
    autopilot: str = "px4"
    sitl_speed: float = 1.0
    connect: tuple[str, ...] = ()
    networks: tuple[str, ...] = ()  # with connect: one connection per further MAVLink network
    expect: int = 0  # with connect: vehicles to wait for
    course: Course | None = None
    mapper: ProfileMapper | None = None
    input: str = "keyboard"
    auto_takeoff: bool = False
    seconds: float = 0.0  # quit by itself after this long (0: never)
    seed: int = 1
    tlog: bool = True
    sessions_dir: Path | None = None
    greeting: list[str] = field(default_factory=list)
    profile_name: str | None = None  # the operator whose profile ``c`` (calibrate) refits
    profiles_dir: Path | None = None


def check_input(spec: str, has_profile: bool) -> str | None:
    """A one-line problem with ``--input`` (before anything starts), or None."""
    kind, _, arg = spec.partition(":")
    if kind == "keyboard":
        return None
    if kind not in ("synthetic", "replay", "leap", "camera"):
        return f"argument --input: {spec!r} is not an input (expected one of: {INPUTS})"
    if not has_profile:
        return f"argument --input {spec}: hands need an operator profile (--profile NAME)"
    if kind == "synthetic":
        from groundstation.hands.sources.synthetic import PRESETS

        if (arg or "common") not in PRESETS:
            return f"argument --input synthetic:{arg}: unknown subject (expected one of {', '.join(PRESETS)})"
    if kind == "replay":
        if not arg:
            return "argument --input replay:FILE: expected a recording file after 'replay:'"
        from groundstation.hands.recording import RecordingError, read_recording

        try:
            read_recording(arg)
        except RecordingError as e:
            return str(e)
    if kind in ("leap", "camera"):
        from groundstation.hands.sources.registry import SOURCES

        avail = SOURCES[kind].availability()
        if not avail.ok:
            return f"argument --input {kind}: not available here: {avail.reason}"
    return None


def hand_input(spec: str, fleet: Fleet, course: Course | None, session_of: Callable[[], FlightSession | None],
               seed: int = 1, modes: Sequence[str] | None = None,
               ) -> tuple[HandSource | None, Clutch | None, RegripOperator | None]:  # fmt: skip
    """The hand source and clutch for ``spec`` (already checked), on the fleet's clock.
    ``modes``: the profile's DoF modes, so that the synthetic operator re-grips only for
    position-mode DoFs (None: all position, as the example profile)."""
    kind, _, arg = spec.partition(":")
    if kind == "keyboard":
        return None, None, None
    if kind in ("synthetic", "replay"):
        from groundstation.flight.operators import course_wish, replay_hands, synthetic_hands
        from groundstation.flight.pilots import CoursePilot
        from groundstation.hands.sources.synthetic import preset

        if kind == "replay":
            source, clutch = replay_hands(arg, fleet.clock)
            return source, clutch, None

        def seen() -> tuple[np.ndarray, float] | None:
            session = session_of()
            if session is None or not session.flying:
                return None
            cmd = session.loop.commander
            return cmd.target, cmd.spread

        def trailing() -> float | None:
            session = session_of()
            if session is None or not session.flying:
                return None
            pos = fleet.kinematics([session.loop.leader])[0][0]
            return None if np.isnan(pos).any() else float(np.linalg.norm(session.loop.commander.target - pos))

        wish = course_wish(CoursePilot(course) if course is not None else None, seen)
        return synthetic_hands(preset(arg or "common", rate_hz=60.0), wish, fleet.clock, seed, modes, lag_m=trailing)
    from groundstation.hands.clutch import Clutch
    from groundstation.hands.sources.registry import SOURCES

    live = SOURCES[kind](clock=fleet.clock)
    return live, Clutch("pinch"), None  # type: ignore[return-value]


@dataclass
class Prepared:
    """A flight's pieces before any screen: how a screen starts its session and what to clean up."""

    setup: Callable[[], Awaitable[ThreadedSession]]
    teardown: Callable[[], Awaitable[None]]
    fleet: Fleet
    sessions: dict[str, FlightSession]
    thread: SessionThread
    launch: SitlLaunch | None

    def cleanup(self) -> None:
        self.thread.stop()
        if self.launch is not None and self.launch.proc.poll() is None:
            self.launch.stop()


def prepare(opts: ScreenOptions, make: Callable[..., FlightSession] | None = None) -> Prepared:
    """Start the SITL (if asked); the fleet and the session (made by ``make``, with the arguments
    of :class:`FlightSession`) start on their own thread when a screen calls ``setup``."""
    from groundstation.flight.fly import course_limits
    from groundstation.flight.sitl_launch import SITL_ORIGIN, launch_sitl
    from groundstation.link.config import on_networks
    from groundstation.link.fleet import Fleet, FleetConfig
    from groundstation.tui.session import FlightSession
    from groundstation.tui.threaded import SessionThread, ThreadedSession

    make_flight = make or FlightSession
    launch = None
    if opts.drones:
        launch = launch_sitl(opts.drones, opts.autopilot, opts.sitl_speed,
                             opts.course.path if opts.course is not None else None)  # fmt: skip
        cfg = FleetConfig(connections=launch.connections, networks=launch.connection_networks,
                          swarm_origin=SITL_ORIGIN, tlog=opts.tlog, sessions_dir=opts.sessions_dir)  # fmt: skip
        expect = opts.drones
    else:
        connections, networks = on_networks(opts.connect, [(url,) for url in opts.networks])
        cfg = FleetConfig(connections=connections, networks=networks, tlog=opts.tlog, sessions_dir=opts.sessions_dir)
        expect = opts.expect
    fleet = Fleet(cfg)
    holder: dict[str, FlightSession] = {}
    thread = SessionThread()

    async def make_session() -> FlightSession:
        """On the session's own loop: the fleet, the hands, the session."""
        await fleet.start()
        ids = await fleet.wait_for_vehicles(expect, 30)
        modes = [m.mode for m in opts.mapper.profile.dofs.values()] if opts.mapper is not None else None
        source, clutch, _ = hand_input(opts.input, fleet, opts.course, lambda: holder.get("session"), opts.seed,
                                       modes)  # fmt: skip
        tlog = str(fleet.tlog.path) if fleet.tlog is not None else None
        alt = opts.course.start_altitude_m if opts.course is not None else 4.0
        session = make_flight(fleet, ids, opts.course, opts.mapper if source is not None else None, source, clutch,
                              takeoff_alt_m=alt, tlog=tlog)  # fmt: skip
        session.loop.limits = course_limits(opts.course, fleet, ids)
        holder["session"] = session
        if source is not None:
            await source.start()
        for line in opts.greeting:
            session.alert(line)
        if tlog is not None:
            session.alert(f"tlog: {tlog}")
        if opts.auto_takeoff:
            asyncio.get_running_loop().create_task(session.takeoff_all())
        return session

    async def close() -> None:
        await fleet.close()

    async def setup() -> ThreadedSession:
        thread.start()
        return ThreadedSession(await thread.call(make_session()), thread, close)

    async def teardown() -> None:
        if launch is not None:
            launch.stop()

    return Prepared(setup, teardown, fleet, holder, thread, launch)


@dataclass
class Built:
    """The flight screen over its prepared pieces (its session, once built, and the cleanup)."""

    app: FlightApp
    prepared: Prepared

    @property
    def sessions(self) -> dict[str, FlightSession]:
        return self.prepared.sessions

    def cleanup(self) -> None:
        self.prepared.cleanup()


def build(opts: ScreenOptions) -> Built:
    """Start the SITL (if asked) and make the screen; the fleet and session start with the screen."""
    from groundstation.tui.app import FlightApp

    p = prepare(opts)
    return Built(FlightApp(p.setup, p.fleet.now, p.teardown, calibrator(opts)), p)


def calibrator(opts: ScreenOptions) -> Callable[[SessionSource], CalibrationRun] | None:
    """How the flight screen's ``c`` makes a calibration of the operator's profile."""
    name = opts.profile_name
    if name is None:
        return None

    def make(source: SessionSource) -> CalibrationRun:
        from datetime import UTC, datetime

        from groundstation.calibration.profile import profiles_dir, recordings_dir
        from groundstation.calibration.run import CalibrationRun
        from groundstation.calibration.schedule import Schedule

        pdir = profiles_dir(str(opts.profiles_dir) if opts.profiles_dir else None)
        stamp = datetime.now(UTC).strftime("%Y-%m-%dT%H-%M-%S")
        return CalibrationRun(name, source, Schedule(), recordings_dir(pdir) / f"{name}-{stamp}.jsonl.gz",
                              pdir / f"{name}.yaml", profiles_root=pdir)  # fmt: skip

    return make


async def run(opts: ScreenOptions) -> int:
    built = build(opts)
    app = built.app
    if opts.seconds > 0:

        async def stop_later() -> None:
            await asyncio.sleep(opts.seconds)
            await app.shutdown()

        asyncio.get_running_loop().create_task(stop_later())
    try:
        await app.run_async()
    finally:
        built.cleanup()
    return 0
