"""Hand frames: one tracked instant of the operator's hands, and columnar tracks of many.

A :class:`Hand` follows the recording contract (``shared/contracts/recording-v1.md``): palm
centre and fingertips in millimetres in the sensor frame (LEAP convention: x right, y up, z
toward the operator), and the palm orientation as a unit quaternion ``[w, x, y, z]`` that
rotates palm-frame vectors into the sensor frame (identity: palm down, fingers pointing -z).

Feature extraction and fitting work on a :class:`HandTrack`, the same data as arrays over
frames, with a presence mask per hand, so nothing in the pipeline loops over frames in Python.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

HANDS = ("right", "left")
FINGERS = ("thumb", "index", "middle", "ring", "pinky")


@dataclass(frozen=True)
class Hand:
    palm_mm: tuple[float, float, float]
    quat_wxyz: tuple[float, float, float, float]
    tips_mm: tuple[tuple[float, float, float], ...]  # thumb, index, middle, ring, pinky
    confidence: float | None = None


@dataclass(frozen=True)
class HandFrame:
    t_s: float
    right: Hand | None = None
    left: Hand | None = None
    target: tuple[float, float, float, float] | None = None  # swarm reference [x, y, z, s] shown

    def hand(self, name: str) -> Hand | None:
        return self.right if name == "right" else self.left


@dataclass
class HandTrack:
    """Columnar hand data over ``n`` frames; rows of an absent hand are NaN."""

    t_s: np.ndarray  # (n,)
    present: dict[str, np.ndarray]  # hand -> (n,) bool
    palm_mm: dict[str, np.ndarray]  # hand -> (n, 3)
    quat_wxyz: dict[str, np.ndarray]  # hand -> (n, 4)
    tips_mm: dict[str, np.ndarray]  # hand -> (n, 5, 3)
    confidence: dict[str, np.ndarray]  # hand -> (n,), NaN where not given

    def __len__(self) -> int:
        return len(self.t_s)

    @classmethod
    def empty(cls, n: int) -> HandTrack:
        def nan(*shape: int) -> np.ndarray:
            return np.full((n, *shape), np.nan)

        return cls(
            t_s=np.zeros(n),
            present={h: np.zeros(n, dtype=bool) for h in HANDS},
            palm_mm={h: nan(3) for h in HANDS},
            quat_wxyz={h: nan(4) for h in HANDS},
            tips_mm={h: nan(5, 3) for h in HANDS},
            confidence={h: nan() for h in HANDS},
        )

    @classmethod
    def concat(cls, tracks: list[HandTrack]) -> HandTrack:
        """The frames of ``tracks`` one after the other (their clocks are kept as they are)."""
        return cls(
            t_s=np.concatenate([t.t_s for t in tracks]),
            present={h: np.concatenate([t.present[h] for t in tracks]) for h in HANDS},
            palm_mm={h: np.concatenate([t.palm_mm[h] for t in tracks]) for h in HANDS},
            quat_wxyz={h: np.concatenate([t.quat_wxyz[h] for t in tracks]) for h in HANDS},
            tips_mm={h: np.concatenate([t.tips_mm[h] for t in tracks]) for h in HANDS},
            confidence={h: np.concatenate([t.confidence[h] for t in tracks]) for h in HANDS},
        )

    @classmethod
    def from_frames(cls, frames: list[HandFrame]) -> HandTrack:
        track = cls.empty(len(frames))
        track.t_s[:] = [f.t_s for f in frames]
        for h in HANDS:
            for i, f in enumerate(frames):
                hand = f.hand(h)
                if hand is None:
                    continue
                track.present[h][i] = True
                track.palm_mm[h][i] = hand.palm_mm
                track.quat_wxyz[h][i] = hand.quat_wxyz
                track.tips_mm[h][i] = hand.tips_mm
                if hand.confidence is not None:
                    track.confidence[h][i] = hand.confidence
        return track

    def frame(self, i: int, target: tuple[float, float, float, float] | None = None) -> HandFrame:
        hands: dict[str, Hand | None] = {}
        for h in HANDS:
            if not self.present[h][i]:
                hands[h] = None
                continue
            conf = float(self.confidence[h][i])
            hands[h] = Hand(
                palm_mm=tuple(float(v) for v in self.palm_mm[h][i]),  # type: ignore[arg-type]
                quat_wxyz=tuple(float(v) for v in self.quat_wxyz[h][i]),  # type: ignore[arg-type]
                tips_mm=tuple(tuple(float(v) for v in tip) for tip in self.tips_mm[h][i]),  # type: ignore[misc]
                confidence=None if np.isnan(conf) else conf,
            )
        return HandFrame(float(self.t_s[i]), hands["right"], hands["left"], target)
