"""Kill with confirmation: force-disarm every vehicle, but only on a second request.

Stopping the motors in the air drops the vehicles, so one key press must never do it. The
first request arms the switch and raises a warning for ``window_s``; a second request inside
that window fires it; a request after the window has passed arms it afresh. The switch is pure
(time is passed in) so that a TUI can bind a key to :meth:`KillSwitch.request` and show
:meth:`KillSwitch.warning`; :func:`confirmed_kill` puts it together with the fleet's force
disarm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from groundstation.link.fleet import Fleet, Outcome


@dataclass
class KillSwitch:
    window_s: float = 1.0
    armed_at_s: float = -math.inf  # when the pending first request came
    fired: int = 0

    def __post_init__(self) -> None:
        if not self.window_s > 0:
            raise ValueError("window_s must be positive")

    def request(self, now_s: float) -> bool:
        """One kill request; True when it confirms a pending one (then kill now)."""
        if self.pending(now_s):
            self.armed_at_s = -math.inf
            self.fired += 1
            return True
        self.armed_at_s = now_s
        return False

    def pending(self, now_s: float) -> bool:
        return 0.0 <= now_s - self.armed_at_s <= self.window_s

    def cancel(self) -> None:
        self.armed_at_s = -math.inf

    def warning(self, now_s: float) -> str:
        """The text to show while a first request waits for its confirmation ("" otherwise)."""
        if not self.pending(now_s):
            return ""
        left = self.window_s - (now_s - self.armed_at_s)
        return f"KILL armed: request again within {left:.1f} s to stop all motors"


async def confirmed_kill(switch: KillSwitch, fleet: Fleet, now_s: float) -> dict[int, Outcome] | None:
    """A kill request: None while only armed, else the force disarm's outcome per vehicle."""
    if not switch.request(now_s):
        return None
    return await fleet.kill_all()
