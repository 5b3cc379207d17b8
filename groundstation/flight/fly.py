"""``gs fly --headless``: start (or connect to) the vehicles, take off, fly, land, report.

With ``--sitl N`` the bundled simulator runs in its own process on free loopback ports with
the course as its world, so its collision ground truth can be set beside gs's own count.
The report is JSON with stable keys (``format: gs-flight-report``, ``version: 1``).

A SITL started at ``--sitl-speed K`` other than 1 is flown on simulated time
(:class:`~groundstation.clock.SitlClock`): the control loop ticks 50 times per simulated second,
the pilots, operators, timeouts and gate times count simulated seconds. The report's times and
rates (``duration_s``, ``flight_s``, ``course.time_s``, the gates' ``time_s``,
``setpoint_rate_hz``, ``loop.rate_hz``) are in the seconds of its ``clock`` (``kind`` ``sitl``:
simulated, ``wall``: real; ``rate``: clock seconds per wall second, with the clock's ``drift``
from the vehicles' ``time_boot_ms``); its jitter and latency figures are wall milliseconds, and
``wall_s`` is the command's duration in real seconds.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from groundstation.cliutil import OneLineParser

HARD_LANDING_MPS = 3.0  # the default airframe's hard_landing_speed
STEP_ATTEMPTS = 3  # take-off, land and disarm are tried this often per vehicle
MAX_SITL_DRONES = 1024  # the bundled SITL's limit (past 254 on several MAVLink networks)


def flight_clock(args: argparse.Namespace) -> Any:
    """The time base of a headless flight: simulated time for a bundled SITL run faster or slower
    than real time, else the wall clock."""
    from groundstation.clock import SitlClock, WallClock

    speed = float(getattr(args, "sitl_speed", 1.0) or 1.0)
    return SitlClock(speed) if args.sitl and speed != 1.0 else WallClock()


async def fly(args: argparse.Namespace) -> dict[str, Any]:
    from groundstation.clock import describe, sleep
    from groundstation.course.course import GateProgress, collision_monitor, gate_frame, load_course
    from groundstation.flight.loop import SwarmLoop
    from groundstation.flight.operator_flight import check_operator, operator_flight
    from groundstation.flight.pilots import CoursePilot
    from groundstation.flight.scoring import vehicle_rows
    from groundstation.flight.sitl_launch import SITL_ORIGIN, launch_sitl
    from groundstation.link.config import on_networks
    from groundstation.link.fleet import Fleet, FleetConfig
    from groundstation.swarm.leader import DofCommand

    course = load_course(args.course) if args.course else None
    pilot_kind = getattr(args, "pilot", "auto")
    if pilot_kind != "auto":
        check_operator(args)  # before the simulator starts: a bad profile or input costs nothing
    launch = None
    summary_path = None
    wall_start = time.monotonic()
    clock = flight_clock(args)
    t_start = clock.now()
    if args.sitl:
        launch = launch_sitl(
            args.sitl, args.autopilot, args.sitl_speed, course.path if course is not None else None, api_streams=False
        )  # gs listens on the GCS link only
        summary_path = launch.summary_path
        connections, networks = launch.connections, launch.connection_networks
        origin = SITL_ORIGIN
    else:
        connections, networks = on_networks(args.connect, [(url,) for url in args.network or ()])
        origin = None
    cfg = FleetConfig(connections=connections, networks=networks, swarm_origin=origin, tlog=not args.no_tlog,
                      sessions_dir=args.sessions_dir)  # fmt: skip
    report: dict[str, Any] = {"format": "gs-flight-report", "version": 1}
    try:
        async with Fleet(cfg, clock) as fleet:
            expected = args.sitl or args.drones
            ids = await fleet.wait_for_vehicles(expected, 20)
            fleet.land_on_error = list(ids)  # an error from here on lands whatever took off
            altitude = course.start_altitude_m if course else 3.0
            took = await _each_again(fleet, lambda s: fleet.enter_external_control(s, altitude), ids)
            failed = {s: o.error for s, o in took.items() if not o.ok}
            if failed:
                raise RuntimeError(f"could not take control of {failed}")
            progress = GateProgress(course) if course else None
            pilot = CoursePilot(course) if course else None
            monitor = collision_monitor(course) if course else None
            loop_holder: list[SwarmLoop] = []

            def source(now: float) -> DofCommand:
                lp = loop_holder[0]
                if pilot is None:
                    a = 0.3 * (now - t_fly)
                    return DofCommand(x=0.4 * math.cos(a), y=0.4 * math.sin(a), t_s=now)
                return pilot.command(lp.commander.target, lp.commander.spread, now)

            person = None if pilot_kind == "auto" else operator_flight(args, fleet, ids, course, loop_holder)
            if person is None:
                loop = SwarmLoop(fleet, ids, source, course, limits=course_limits(course, fleet, ids))
            else:
                loop = SwarmLoop(fleet, ids, person.command, course, limits=course_limits(course, fleet, ids),
                                 leader_config=person.leader_config)  # fmt: skip
            loop_holder.append(loop)
            if person is not None:
                person.attach(loop)
                await person.start()
            t_fly = fleet.now()
            collisions: list[Any] = []
            gate_times: list[float] = []

            hard_landings: list[int] = []
            sink_mps = {s: 0.0 for s in ids}
            was_airborne = {s: True for s in ids}

            def watch() -> np.ndarray:
                pos, vel, _ = fleet.kinematics(ids)
                if monitor is not None and not np.isnan(pos).any():
                    collisions.extend(monitor.check(fleet.now() - t_fly, pos, vel))
                for sysid, v in zip(ids, vel, strict=True):
                    # A touchdown faster than the airframe's hard-landing speed, from telemetry.
                    on_ground = fleet.vehicles[sysid].state.landed_state == 1  # MAV_LANDED_STATE_ON_GROUND
                    if was_airborne[sysid] and on_ground and sink_mps[sysid] > HARD_LANDING_MPS:
                        hard_landings.append(sysid)
                    was_airborne[sysid] = not on_ground
                    if not on_ground:
                        sink_mps[sysid] = max(0.0, -float(v[2]))
                return pos

            def done() -> bool:
                pos = watch()
                if progress is not None and course is not None:
                    if progress.update(pos.mean(axis=0), fleet.now() - t_fly):
                        gate_times.append(fleet.now() - t_fly)
                    if not progress.completed:
                        return False
                    # Land only once every vehicle is well clear of the last gate.
                    last = course.gates[-1]
                    _, through = gate_frame(last)
                    return bool(((pos - np.array(last.center_enu_m)) @ through).min() > 3.0)
                return fleet.now() - t_fly >= (args.duration or 30.0)

            try:
                await loop.run(done, timeout_s=args.timeout)
            finally:
                if person is not None:
                    await person.stop()
            flight_s = fleet.now() - t_fly
            for s in ids:
                fleet.stream(s, False)
            landed = await _each_again(fleet, fleet.land, ids)

            def down() -> bool:
                watch()  # keep counting contacts while they descend
                return all(not fleet.snapshot(s).armed or fleet.snapshot(s).landed_state == "on_ground" for s in ids)

            with contextlib.suppress(TimeoutError):
                await fleet.wait_until(down, 60, "landed")
            # Landed vehicles still armed (auto-disarm pending) are disarmed by the operator.
            await _each_again(fleet, fleet.disarm, [s for s in ids if fleet.snapshot(s).armed
                                                    and fleet.snapshot(s).landed_state == "on_ground"])  # fmt: skip
            # What the report says at the end comes from heartbeats (1 Hz, some lost on a bad
            # link): wait for the landed vehicles' telemetry to show them disarmed.
            with contextlib.suppress(TimeoutError):
                await fleet.wait_until(lambda: not any(fleet.snapshot(s).armed for s in ids
                                                       if fleet.snapshot(s).landed_state == "on_ground"),
                                       10, "disarmed")  # fmt: skip
            await sleep(clock, 0.5)
            jitter = np.array(loop.stats.jitter_s) * 1000
            latency = np.array(loop.stats.latency_s) * 1000
            sending = np.array(loop.stats.send_s) * 1000
            timer_late = np.array(loop.stats.timer_late_s) * 1000
            spread = (
                np.array(loop.stats.spread_samples[len(loop.stats.spread_samples) // 2 :])
                if loop.stats.spread_samples
                else np.zeros((0, 2))
            )
            report.update({
                "clock": describe(clock),
                "duration_s": round(clock.now() - t_start, 2),
                "wall_s": round(time.monotonic() - wall_start, 2),
                "flight_s": round(flight_s, 2),
                "vehicles": vehicle_rows(fleet, ids, flight_s, {s: landed[s].ok for s in ids}),
                "course": None if course is None else {
                    "name": course.name, "completed": bool(progress and progress.completed),
                    "time_s": round(gate_times[-1], 2) if progress and progress.completed else None,
                    "gates": [{"index": k, "passed": k < len(gate_times),
                               "time_s": round(gate_times[k], 2) if k < len(gate_times) else None}
                              for k in range(len(course.gates))],
                },
                "collisions": {
                    "total": sum(1 for c in collisions if c.kind == "obstacle")
                    + len(collisions_drone(collisions))
                    + len(hard_landings),
                    "drone_drone": len(collisions_drone(collisions)),
                    "drone_obstacle": sum(1 for c in collisions if c.kind == "obstacle"),
                    "hard_landing": len(hard_landings),
                },
                "min_separation_m": round(loop.stats.min_separation_m, 3),
                "spread": {
                    "commanded_m": round(float(spread[:, 0].mean()), 3) if len(spread) else None,
                    "achieved_m": round(float(spread[:, 1].mean()), 3) if len(spread) else None,
                },
                "loop": {"rate_hz": round(loop.stats.ticks / max(flight_s, 1e-9), 2),
                         "jitter_p99_ms": _pct(jitter, 99),
                         "timer_late_p99_ms": _pct(timer_late, 99),
                         "holds": loop.stats.holds},
                "pilot": {"kind": pilot_kind, **(person.summary() if person is not None else {})},
                "latency_ms": {"p50": _pct(latency, 50),
                               "p99": _pct(latency, 99),
                               "send_p50": _pct(sending, 50),
                               "send_p99": _pct(sending, 99)},
                "station": {"networks": len(set(networks)) if networks else 1, "tlog": not args.no_tlog,
                            "peak_rss_mb": _peak_rss_mb()},
            })  # fmt: skip
    finally:
        if launch is not None:
            launch.stop()
    if summary_path is not None and summary_path.exists():
        sitl = json.loads(summary_path.read_text())
        truth = sitl["collisions"]
        report["sitl_collisions"] = {
            "total": truth["total"] - truth["drone"],  # drone-drone events are listed once per vehicle
            "drone_drone": truth["drone"],
            "drone_obstacle": truth["obstacle"],
            "hard_landing": truth["hard_landing"],
        }
        # Whether the simulator kept its speed (overruns: it fell a quarter wall second behind and
        # dropped the backlog), and the setpoint rates it received, per simulated second.
        report["sitl_run"] = {
            "speed": args.sitl_speed,
            "sim_time_s": sitl.get("sim_time_s"),
            "overruns": sitl.get("overruns"),
            "overrun_at_s": sitl.get("overrun_at_s"),
            "setpoint_rate_hz": [v.get("setpoint_rate_hz") for v in sitl.get("vehicles", [])],
        }
    return report


def _peak_rss_mb() -> float | None:
    """This process's peak resident memory (VmHWM; Linux), or None where it is not reported."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return round(int(line.split()[1]) / 1024, 1)
    except OSError:
        pass
    return None


async def _each_again(fleet: Any, step: Any, ids: list[int], attempts: int = STEP_ATTEMPTS) -> dict[int, Any]:
    """``fleet.each(step, ids)``, and again for the vehicles whose step failed: on a lossy link a
    step can fail all of a command's tries. Every step used here is idempotent (an armed vehicle
    in the air is not taken off again; a landing vehicle lands; a disarmed one stays so)."""
    out: dict[int, Any] = {}
    todo = list(ids)
    for _ in range(attempts):
        if not todo:
            break
        done = await fleet.each(step, todo)
        out.update(done)
        todo = [s for s, o in done.items() if not o.ok]
    return out


def _pct(values: np.ndarray, q: float) -> float | None:
    return round(float(np.percentile(values, q)), 3) if len(values) else None


def course_limits(course: Any, fleet: Any, ids: list[int]) -> Any:
    """A geofence around the homes and the course with 15 m to spare; ceiling above the gates."""
    from groundstation.swarm.safety import SafetyLimits

    pts = [np.array(fleet.snapshot(s).pos_enu_m) for s in ids]
    if course is not None:
        for gate in course.gates:
            c = np.array(gate.center_enu_m)
            pts.append(c + np.array([0.0, 0.0, gate.height_m / 2]))
    arr = np.array(pts)
    lo, hi = arr.min(axis=0) - 15.0, arr.max(axis=0) + 15.0
    ceiling = float(arr[:, 2].max() + 5.0)
    return SafetyLimits(fence_min_enu_m=(float(lo[0]), float(lo[1]), 0.0),
                        fence_max_enu_m=(float(hi[0]), float(hi[1]), ceiling + 5.0),
                        altitude_floor_m=1.0, altitude_ceiling_m=ceiling)  # fmt: skip


def collisions_drone(collisions: list[Any]) -> set[tuple[int, int]]:
    pairs = {(min(c.vehicle, int(c.other)), max(c.vehicle, int(c.other))) for c in collisions if c.kind == "drone"}
    return pairs


def main(argv: Sequence[str] | None = None) -> int:
    p = OneLineParser(prog="gs fly", description=(
        "Fly the swarm: in the flight screen with hands (through a profile) or the keyboard, or --headless "
        "with a scripted pilot flying a course and a report."))  # fmt: skip
    p.add_argument("--headless", action="store_true", help="no screen: the scripted pilot flies, a report is written")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--sitl", type=int, metavar="N", help="start the bundled SITL with N drones")
    src.add_argument("--connect", action="append", metavar="URL", help="fly real endpoints (repeatable)")
    p.add_argument("--network", action="append", metavar="URL",
                   help="with --connect: one more MAVLink network, with system ids of its own (repeatable; "
                   "for more than 254 vehicles)")  # fmt: skip
    p.add_argument("--drones", type=int, default=0, help="with --connect: how many vehicles to wait for")
    p.add_argument("--autopilot", default="px4", help="with --sitl: px4, ardupilot or a comma list")
    p.add_argument("--sitl-speed", type=float, default=1.0,
                   help="with --sitl: simulation speed, x real time (headless: flown on simulated time)")  # fmt: skip
    p.add_argument("--course", default="gates4", help="course name or YAML file (default gates4); '' for none")
    p.add_argument("--profile", help="operator profile for hand input (see 'gs profile list')")
    p.add_argument("--profiles-dir", help="profiles folder")
    p.add_argument("--input", default=None, help="flight screen input: keyboard (default without --profile), "
                   "synthetic[:PRESET] (default with one), replay:FILE, leap, camera")  # fmt: skip
    p.add_argument(
        "--pilot",
        choices=["auto", "hands", "remote"],
        default="auto",
        help=(
            "headless: who issues the DoF commands: the scripted course pilot (auto), a synthetic operator's hands "
            "through --profile (hands: --input synthetic[:PRESET] or replay:FILE), a remote-controller model (remote)"
        ),
    )
    p.add_argument("--lag", type=float, help="headless hands/remote: the person's reaction lag (s, default 0.35)")
    p.add_argument("--noise", type=float, help="headless hands/remote: the person's motor noise (scale, default 1)")
    p.add_argument("--seed", type=int, default=1, help="headless hands/remote: the person's random seed")
    p.add_argument("--record-input", type=Path, metavar="FILE",
                   help="headless hands: write the hand frames as a recording (.jsonl or .jsonl.gz)")  # fmt: skip
    p.add_argument("--duration", type=float, help="headless, no course: fly a pattern this long (s)")
    p.add_argument("--seconds", type=float, default=0.0, help="flight screen: quit by itself after this long")
    p.add_argument("--timeout", type=float, default=240.0, help="headless: give up the course after this long (s)")
    p.add_argument("--report", type=Path, help="headless: write the flight report (JSON) here")
    p.add_argument("--force", action="store_true", help="overwrite an existing report")
    p.add_argument("--no-tlog", action="store_true")
    p.add_argument("--sessions-dir", type=Path)
    args = p.parse_args(argv)
    if args.sitl is not None and not 1 <= args.sitl <= MAX_SITL_DRONES:
        p.error(f"argument --sitl: expected 1..{MAX_SITL_DRONES} drones, got {args.sitl}")
    if args.network and not args.connect:
        p.error("argument --network: goes with --connect (the bundled SITL's networks are connected by themselves)")
    if args.connect and args.drones < 1:
        p.error("argument --drones: with --connect, say how many vehicles to fly")
    if not (math.isfinite(args.sitl_speed) and args.sitl_speed > 0):
        p.error(f"argument --sitl-speed: expected a positive number, got {args.sitl_speed:g}")
    if not (math.isfinite(args.timeout) and args.timeout > 0):
        p.error(f"argument --timeout: expected a positive number of seconds, got {args.timeout:g}")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        p.error(f"argument --duration: expected a positive number of seconds, got {args.duration:g}")
    if not (math.isfinite(args.seconds) and args.seconds >= 0):
        p.error(f"argument --seconds: expected 0 or more seconds, got {args.seconds:g}")
    if args.sitl is not None:
        from sitl.sim import autopilot_names

        try:
            autopilot_names(args.autopilot, args.sitl)
        except ValueError as e:
            p.error(f"argument {e}")
    if args.report is not None and args.report.exists() and not args.force:
        p.error(f"argument --report: {args.report} exists (use --force to overwrite)")
    from sitl.errors import ConfigError

    if not args.headless:
        if args.report is not None:
            p.error("argument --report: reports come from --headless flights")
        if args.pilot != "auto" or args.lag is not None or args.noise is not None or args.record_input is not None:
            p.error("argument --pilot: hands and remote pilots fly --headless (the flight screen takes --input)")
        try:
            return _screen(args, p)
        except ConfigError as exc:
            p.error(str(exc))
    from groundstation.flight.operator_flight import PilotError, check_operator

    try:
        check_operator(args)
    except PilotError as exc:
        p.error(str(exc))
    try:
        report = asyncio.run(fly(args))
    except (ConfigError, PilotError) as exc:
        p.error(str(exc))
    except (RuntimeError, TimeoutError) as exc:
        sys.stderr.write(f"gs fly: error: {exc}\n")
        return 1
    text = json.dumps(report, indent=2)
    if args.report is not None:
        from sitl.runner import write_json_atomic

        write_json_atomic(args.report, report)
    sys.stdout.write(text + "\n")
    return 0


def _screen(args: argparse.Namespace, p: OneLineParser) -> int:
    """The flight screen: hands through the profile (or the keyboard), the operator in charge."""
    from groundstation.calibration.mapping import ProfileMapper
    from groundstation.calibration.profile import ProfileError, find_profile, load_profile, profiles_dir
    from groundstation.course.course import load_course
    from groundstation.tui.flyscreen import ScreenOptions, check_input, run

    spec = args.input or ("synthetic" if args.profile else "keyboard")
    problem = check_input(spec, args.profile is not None)
    if problem is not None:
        p.error(problem)
    mapper = None
    if args.profile is not None:
        try:
            mapper = ProfileMapper(load_profile(find_profile(args.profile, profiles_dir(args.profiles_dir))))
        except ProfileError as e:
            p.error(str(e))
    course = load_course(args.course) if args.course else None
    if not (sys.stdin.isatty() and sys.stdout.isatty()):
        p.error("the flight screen needs a terminal (--headless flies the scripted pilot and writes a report)")
    opts = ScreenOptions(drones=args.sitl or 0, autopilot=args.autopilot, sitl_speed=args.sitl_speed,
                         connect=tuple(args.connect or ()), networks=tuple(args.network or ()), expect=args.drones,
                         course=course, mapper=mapper,
                         input=spec, seconds=args.seconds, tlog=not args.no_tlog, sessions_dir=args.sessions_dir,
                         greeting=[f"input: {spec}; press t to arm and take off"], profile_name=args.profile,
                         profiles_dir=Path(args.profiles_dir) if args.profiles_dir else None)  # fmt: skip
    try:
        return asyncio.run(run(opts))
    except (RuntimeError, TimeoutError) as exc:
        sys.stderr.write(f"gs fly: error: {exc}\n")
        return 1
