"""Keyboard flying, the remote-controller baseline: keys to DoF velocity commands.

Terminals report key presses, not releases; a held key repeats (after an initial delay of
about half a second). So a press sets its DoF for ``hold_s`` and every repeat renews it; when
the repeats stop the DoF returns to 0 within ``hold_s``. Opposite keys cancel. Arrows or WASD
fly x (right) and y (forward), R / F climb and descend, Q / E shrink and grow the spread.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from groundstation.swarm.leader import DofAxis, DofCommand, LeaderConfig

KEYS: dict[str, tuple[int, float]] = {
    "right": (0, 1.0), "d": (0, 1.0), "left": (0, -1.0), "a": (0, -1.0),
    "up": (1, 1.0), "w": (1, 1.0), "down": (1, -1.0), "s": (1, -1.0),
    "r": (2, 1.0), "f": (2, -1.0), "e": (3, 1.0), "q": (3, -1.0),
}  # fmt: skip


@dataclass
class KeyboardPilot:
    hold_s: float = 0.6
    _pressed: dict[tuple[int, float], float] = field(default_factory=dict)

    def press(self, key: str, now: float) -> bool:
        """A key event; True if it is a flying key."""
        k = KEYS.get(key.lower() if len(key) == 1 else key)
        if k is None:
            return False
        self._pressed[k] = now
        return True

    def release_all(self) -> None:
        self._pressed.clear()

    def __call__(self, now: float) -> DofCommand:
        v = [0.0, 0.0, 0.0, 0.0]
        for (axis, sign), t in list(self._pressed.items()):
            if now - t <= self.hold_s:
                v[axis] += sign
            else:
                del self._pressed[(axis, sign)]
        return DofCommand(v[0], v[1], v[2], v[3], t_s=now)

    @staticmethod
    def leader_config() -> LeaderConfig:
        """Velocity mode on every DoF, like a remote controller's sticks."""
        return LeaderConfig(x=DofAxis("velocity", 1.5), y=DofAxis("velocity", 1.5), z=DofAxis("velocity", 0.8),
                            spread=DofAxis("velocity", 0.8))  # fmt: skip
