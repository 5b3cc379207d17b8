"""Ultraleap / LEAP Motion through Ultraleap's Python bindings (``import leap``).

The bindings are not on PyPI; they are built from Ultraleap's SDK
(github.com/ultraleap/leapc-python-bindings) and need the Ultraleap tracking service running.
A LEAP_HAND becomes a :class:`Hand` in the recording contract's frame, which is the LEAP
convention itself (mm, right-handed, x right, y up, z toward the operator):

- palm: ``hand.palm.position``;
- orientation: the rotation whose columns are normal x direction, -normal, -direction (palm
  normal and wrist-to-fingers direction from ``hand.palm``), i.e. palm-frame vectors to the
  sensor frame, identity for a flat palm-down hand pointing away from the operator. It is built
  from the two vectors rather than taken from ``hand.palm.orientation``, whose basis convention
  differs between SDK generations;
- fingertips: each digit's distal bone ``next_joint``, thumb to pinky;
- side from ``hand.type`` (HandType.Left / HandType.Right), confidence from ``hand.confidence``.

The service's events arrive on the bindings' own thread; frames are handed to the asyncio loop
with ``call_soon_threadsafe``. A lost connection is reported in the source's health and no
frame is published until the service is back (consumers see the newest frame age).
"""

from __future__ import annotations

import asyncio
import contextlib
import importlib.util
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from groundstation.clock import Clock
from groundstation.hands.filter import HandFilterSettings
from groundstation.hands.frame import Hand, HandFrame
from groundstation.hands.sources.base import Availability, HandSource

INSTALL_HINT = ("Ultraleap Python bindings not installed: build them from Ultraleap's SDK "
                "(github.com/ultraleap/leapc-python-bindings) with the Ultraleap tracking service running")  # fmt: skip


DEFAULT_FILTER = HandFilterSettings()


def _vec(v: Any) -> np.ndarray:
    return np.array([float(v.x), float(v.y), float(v.z)])


def palm_rotation(normal: np.ndarray, direction: np.ndarray) -> Rotation:
    """The palm frame (columns: normal x direction, -normal, -direction), re-orthogonalised."""
    n = normal / np.linalg.norm(normal)
    d = direction - (direction @ n) * n
    d = d / np.linalg.norm(d)
    return Rotation.from_matrix(np.column_stack([np.cross(n, d), -n, -d]))


def hand_side(leap_hand: Any) -> str:
    """'left' or 'right' from HandType (an enum whose name, or value 0 = left / 1 = right)."""
    t = leap_hand.type
    name = getattr(t, "name", None)
    if isinstance(name, str):
        return "left" if name.lower() == "left" else "right"
    return "left" if int(t) == 0 else "right"


def leap_to_hand(leap_hand: Any) -> tuple[str, Hand]:
    palm = leap_hand.palm
    rot = palm_rotation(_vec(palm.normal), _vec(palm.direction))
    tips = tuple(tuple(_vec(d.distal.next_joint)) for d in leap_hand.digits)
    conf = getattr(leap_hand, "confidence", None)
    return hand_side(leap_hand), Hand(
        tuple(_vec(palm.position)),
        tuple(rot.as_quat(scalar_first=True)),
        tips,
        None if conf is None else float(min(max(conf, 0.0), 1.0)),
    )


def leap_frame(hands: Sequence[Any], t_s: float) -> HandFrame:
    """A tracking event's hands -> one frame; a side not in the event is None (lost)."""
    found: dict[str, Hand] = {}
    for h in hands:
        side, hand = leap_to_hand(h)
        found.setdefault(side, hand)  # two of one side: keep the first (the service's most confident)
    return HandFrame(t_s, found.get("right"), found.get("left"))


class LeapSource(HandSource):
    name = "leap"

    def __init__(self, clock: Clock | Callable[[], float] = time.monotonic,
                 filter_settings: HandFilterSettings | None = DEFAULT_FILTER) -> None:  # fmt: skip
        super().__init__(clock, filter_settings)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stack = contextlib.ExitStack()
        self.connected = False

    @classmethod
    def availability(cls) -> Availability:
        if importlib.util.find_spec("leap") is None:
            return Availability(False, INSTALL_HINT)
        return Availability(True, "Ultraleap bindings found (the tracking service is checked on start)")

    # Listener callbacks, called on the bindings' thread (also driven directly by tests).
    def on_connection_event(self, event: Any) -> None:
        self.connected = True
        self.error = None

    def on_connection_lost_event(self, event: Any) -> None:
        self.connected = False
        self.error = "connection to the Ultraleap service lost"

    def on_device_lost_event(self, event: Any) -> None:
        self.error = "LEAP device unplugged"

    def on_device_event(self, event: Any) -> None:
        self.error = None

    def on_tracking_event(self, event: Any) -> None:
        frame = leap_frame(list(event.hands), self.clock())
        if self._loop is not None:
            self._loop.call_soon_threadsafe(self.publish, frame)
        else:
            self.publish(frame)

    async def start(self) -> None:
        avail = self.availability()
        if not avail.ok:
            raise RuntimeError(avail.reason)
        import leap

        self._loop = asyncio.get_running_loop()
        source = self

        class _Listener(leap.Listener):
            def on_connection_event(self, event: Any) -> None:
                source.on_connection_event(event)

            def on_connection_lost_event(self, event: Any) -> None:
                source.on_connection_lost_event(event)

            def on_device_event(self, event: Any) -> None:
                source.on_device_event(event)

            def on_device_lost_event(self, event: Any) -> None:
                source.on_device_lost_event(event)

            def on_tracking_event(self, event: Any) -> None:
                source.on_tracking_event(event)

        connection = leap.Connection()
        connection.add_listener(_Listener())
        try:
            self._stack.enter_context(connection.open())
        except Exception as e:  # the bindings raise their own error types
            raise RuntimeError(f"cannot open the Ultraleap service: {e} (is the tracking service running?)") from e
        with contextlib.suppress(Exception):
            connection.set_tracking_mode(leap.TrackingMode.Desktop)
        await super().start()

    async def stop(self) -> None:
        await super().stop()
        self._stack.close()
