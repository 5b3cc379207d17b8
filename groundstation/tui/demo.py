"""``gs demo``: the whole hand pipeline flying the gate course, no hardware needed.

The bundled SITL starts with four vehicles and the course as its world; a synthetic operator
renders hand frames (``hands/sources/live_synthetic.py``) that go through the shipped example
profile (features, then the profile's mapping, then the leader, the Reynolds followers, the
safety layer and MAVLink), while the flight screen shows it. The example profile is position
control: the scripted operator grips, moves its hand toward where the course pilot wants the
swarm, releases at the edge of its reach and grips again
(``groundstation.flight.operators.RegripOperator``). Any flying key takes over with the keyboard.
It is ``gs fly --sitl 4 --profile example --input synthetic`` with an automatic take-off.
"""

from __future__ import annotations

import argparse
import asyncio
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING

from groundstation.cliutil import OneLineParser

if TYPE_CHECKING:
    from groundstation.calibration.mapping import ProfileMapper
    from groundstation.course.course import Course
    from groundstation.tui.flyscreen import ScreenOptions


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
    from groundstation.tui.flyscreen import run
    from sitl.errors import ConfigError

    try:
        profile = load_profile(find_profile(args.profile, profiles_dir(args.profiles_dir)))
        course = load_course(args.course)
    except (ProfileError, ConfigError) as e:
        parser().error(str(e))
    if not (sys.stdin.isatty() and sys.stdout.isatty()):
        parser().error("the demo is a terminal screen: run it in a terminal")
    return asyncio.run(run(options(args, ProfileMapper(profile), course)))


def options(args: argparse.Namespace, mapper: ProfileMapper, course: Course) -> ScreenOptions:
    from groundstation.tui.flyscreen import ScreenOptions

    greeting = ["demo: taking off; the synthetic operator then flies the course with its hands",
                "any flying key (arrows, WASD, R/F, Q/E) takes over; tab gives control back"]  # fmt: skip
    return ScreenOptions(drones=args.drones, autopilot=args.autopilot, course=course, mapper=mapper,
                         input="synthetic", auto_takeoff=True, seconds=args.seconds, greeting=greeting)  # fmt: skip


if __name__ == "__main__":
    sys.exit(main())
