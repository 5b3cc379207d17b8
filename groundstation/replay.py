"""``gs replay FILE.tlog``: play a session log back; headless, it prints what the log holds."""

from __future__ import annotations

import argparse
import sys
from collections import Counter, defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from groundstation.cliutil import OneLineParser


@dataclass
class SourceSummary:
    messages: Counter[str] = field(default_factory=Counter)
    modes: list[str] = field(default_factory=list)
    autopilot: str = "-"
    armed_changes: int = 0
    texts: list[str] = field(default_factory=list)
    _armed: bool | None = None


@dataclass
class LogSummary:
    path: Path
    first_s: float | None = None
    last_s: float | None = None
    total: int = 0
    bad: int = 0
    sources: dict[tuple[int, int], SourceSummary] = field(default_factory=lambda: defaultdict(SourceSummary))

    @property
    def duration_s(self) -> float:
        return 0.0 if self.first_s is None or self.last_s is None else self.last_s - self.first_s


def summarise(path: Path) -> LogSummary:
    from groundstation.link import flavours
    from groundstation.link.tlog import read_messages

    out = LogSummary(path)
    for msg in read_messages(path):
        if msg.get_type() == "BAD_DATA":
            out.bad += 1
            continue
        t = getattr(msg, "_timestamp", None)
        if t is not None:
            out.first_s = t if out.first_s is None else out.first_s
            out.last_s = t
        out.total += 1
        src = out.sources[(msg.get_srcSystem(), msg.get_srcComponent())]
        src.messages[msg.get_type()] += 1
        if msg.get_type() == "HEARTBEAT":
            flavour = flavours.flavour_of(msg.autopilot)
            src.autopilot = flavour if msg.type != 6 else "gcs"
            if msg.type == 6:
                continue  # a ground station has no flight mode
            mode = flavours.mode_name(flavour, msg.base_mode, msg.custom_mode)
            if not src.modes or src.modes[-1] != mode:
                src.modes.append(mode)
            armed = bool(msg.base_mode & 128)
            if src._armed is not None and armed != src._armed:
                src.armed_changes += 1
            src._armed = armed
        elif msg.get_type() == "STATUSTEXT":
            src.texts.append(msg.text)
    return out


def render(s: LogSummary) -> str:
    lines = [f"{s.path}: {s.total} messages over {s.duration_s:.1f} s ({s.bad} bad)"]
    for (sysid, compid), src in sorted(s.sources.items()):
        top = ", ".join(f"{k} {v}" for k, v in src.messages.most_common(4))
        modes = " > ".join(src.modes[:12]) or "-"
        lines.append(f"  {sysid}:{compid} {src.autopilot}: {sum(src.messages.values())} messages ({top}); "
                     f"modes {modes}; armed changes {src.armed_changes}; {len(src.texts)} texts")  # fmt: skip
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    p = OneLineParser(prog="gs replay", description=(
        "Play back a session tlog in the flight screen (or, with --headless or without a terminal, "
        "print a summary)."))  # fmt: skip
    p.add_argument("tlog", type=Path, help="a .tlog file written by gs (or MAVProxy, QGroundControl)")
    p.add_argument("--headless", action="store_true", help="print a summary instead of the flight screen")
    p.add_argument("--course", help="draw this course (name or YAML file) in the views")
    p.add_argument("--speed", type=float, default=1.0, help="playback speed (default 1)")
    args = p.parse_args(argv)
    if not args.tlog.is_file():
        p.error(f"{args.tlog}: no such file")
    if not 0.125 <= args.speed <= 64:
        p.error(f"argument --speed: expected 0.125..64, got {args.speed:g}")
    if not args.headless and sys.stdout.isatty() and sys.stdin.isatty():
        return _screen(args, p)
    summary = summarise(args.tlog)
    if summary.total == 0:
        p.error(f"{args.tlog}: no MAVLink messages found (not a tlog?)")
    sys.stdout.write(render(summary) + "\n")
    return 0


def _screen(args: argparse.Namespace, p: OneLineParser) -> int:
    from groundstation.course.course import load_course
    from groundstation.tui.replay_screen import ReplayApp, ReplaySession, Timeline, TlogError
    from sitl.errors import ConfigError

    try:
        course = load_course(args.course) if args.course else None
        timeline = Timeline(args.tlog)
    except (ConfigError, TlogError) as e:
        p.error(str(e))
    session = ReplaySession(timeline, course)
    session.speed = args.speed
    ReplayApp(session).run()
    return 0
