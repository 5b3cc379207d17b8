"""Every input source gs knows, and ``gs inputs``: which can run here, and why not."""

from __future__ import annotations

import sys
from collections.abc import Sequence

from groundstation.cliutil import OneLineParser
from groundstation.hands.sources.base import Availability, Source
from groundstation.hands.sources.camera import CameraSource
from groundstation.hands.sources.gamepad import GamepadSource
from groundstation.hands.sources.leap import LeapSource
from groundstation.hands.sources.live_synthetic import SyntheticLiveSource
from groundstation.hands.sources.replay import ReplaySource

SOURCES: dict[str, type[Source]] = {
    "leap": LeapSource,
    "camera": CameraSource,
    "gamepad": GamepadSource,
    "replay": ReplaySource,
    "synthetic": SyntheticLiveSource,
}
DESCRIPTION = {
    "leap": "Ultraleap / LEAP Motion hand tracking",
    "camera": "webcam through MediaPipe Hands",
    "gamepad": "gamepad sticks as DoF velocities (the remote-controller baseline)",
    "replay": "a recording v1 played back (replay:FILE)",
    "synthetic": "a simulated operator (synthetic[:PRESET])",
}


def availability() -> list[tuple[str, str, Availability]]:
    rows = []
    for name, cls in SOURCES.items():
        try:
            avail = cls.availability()
        except Exception as e:  # a broken optional package must not break the listing
            avail = Availability(False, f"{type(e).__name__}: {e}")
        rows.append((name, cls.kind, avail))
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    p = OneLineParser(prog="gs inputs", description="List every input source and whether it can run here.")
    p.parse_args(argv)
    rows = availability()
    out = sys.stdout
    out.write(f"{'source':10s} {'gives':6s} {'status':12s} detail\n")
    for name, kind, avail in rows:
        status = "available" if avail.ok else "unavailable"
        out.write(f"{name:10s} {kind:6s} {status:12s} {DESCRIPTION[name]}: {avail.reason}\n")
    return 0
