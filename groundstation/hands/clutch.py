"""The clutch: hand control acts only while engaged; releasing it holds the swarm.

Modes: ``pinch`` (the other hand's thumb and index tips closer than ``engage_mm``; released
beyond ``release_mm`` or when that hand is lost, a hysteresis so a trembling pinch does not
chatter), ``key`` (engaged while :attr:`Clutch.key_held` is set, e.g. by the TUI) and
``always``. Only a transition from released to engaged counts as engaging, which is when the
pilot re-references the mapping (see :class:`groundstation.flight.hand_pilot.HandPilot`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from groundstation.hands.frame import HandFrame

MODES = ("pinch", "key", "always")


@dataclass
class Clutch:
    mode: str = "pinch"
    hand: str = "left"  # the pinching hand (pinch mode)
    engage_mm: float = 30.0
    release_mm: float = 45.0
    key_held: bool = False
    engaged: bool = field(default=False, init=False)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"clutch mode {self.mode!r}: expected one of {', '.join(MODES)}")
        if self.hand not in ("left", "right"):
            raise ValueError(f"clutch hand {self.hand!r}: expected left or right")
        if not 0 < self.engage_mm < self.release_mm:
            raise ValueError("clutch: expected 0 < engage_mm < release_mm")

    def pinch_mm(self, frame: HandFrame) -> float | None:
        hand = frame.hand(self.hand)
        if hand is None:
            return None
        return float(np.linalg.norm(np.subtract(hand.tips_mm[0], hand.tips_mm[1])))

    def update(self, frame: HandFrame | None) -> tuple[bool, bool]:
        """(engaged, just engaged) after ``frame``."""
        before = self.engaged
        if self.mode == "always":
            self.engaged = frame is not None
        elif self.mode == "key":
            self.engaged = self.key_held and frame is not None
        else:
            d = self.pinch_mm(frame) if frame is not None else None
            if d is None:
                self.engaged = False
            elif self.engaged:
                self.engaged = d < self.release_mm
            else:
                self.engaged = d < self.engage_mm
        return self.engaged, self.engaged and not before

    def release(self) -> None:
        self.engaged = False
