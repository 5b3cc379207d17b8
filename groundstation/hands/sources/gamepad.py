"""A gamepad as the "remote controller" baseline: sticks to DoF velocities, buttons to commands.

Needs the optional extra ``gamepad`` (pygame; SDL runs with its dummy video driver, so no
window opens). The mapping is YAML (``GamepadMapping.load``); the default is a two-stick
layout: left stick x / y for x / y, right stick y for z, triggers or right stick x for the
spread, and buttons for hold, land, take off and the clutch. Every axis has a dead zone, an
inversion flag and a scale; the output is a DoF command in [-1, 1] per DoF, which the leader
commander flies in velocity mode, like a remote controller.
"""

from __future__ import annotations

import asyncio
import importlib.util
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from groundstation.clock import Clock
from groundstation.hands.sources.base import Availability, TaskSource
from groundstation.swarm.leader import DofCommand

DOF_NAMES = ("x", "y", "z", "s")
COMMANDS = ("hold", "land", "takeoff", "engage", "rtl", "kill")


class MappingError(ValueError):
    """A gamepad mapping file with a problem; the message names the file and key."""


@dataclass(frozen=True)
class AxisMap:
    axis: int
    invert: bool = False
    deadzone: float = 0.1
    scale: float = 1.0

    def value(self, axes: list[float]) -> float:
        raw = axes[self.axis] if self.axis < len(axes) else 0.0
        raw = -raw if self.invert else raw
        if abs(raw) <= self.deadzone:
            return 0.0
        # Rescale so the output starts at 0 at the dead zone's edge (no step) and reaches 1.
        v = math.copysign((abs(raw) - self.deadzone) / (1.0 - self.deadzone), raw) * self.scale
        return max(-1.0, min(1.0, v))


@dataclass(frozen=True)
class GamepadMapping:
    axes: dict[str, AxisMap] = field(default_factory=lambda: {
        "x": AxisMap(0), "y": AxisMap(1, invert=True), "z": AxisMap(4, invert=True), "s": AxisMap(3),
    })  # fmt: skip
    buttons: dict[str, int] = field(default_factory=lambda: {"hold": 0, "land": 1, "takeoff": 3, "engage": 5})

    @classmethod
    def load(cls, path: str | Path) -> GamepadMapping:
        path = Path(path)
        try:
            doc = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
        except OSError as e:
            raise MappingError(f"{path}: cannot read: {e.strerror or e}") from None
        except UnicodeDecodeError as e:
            raise MappingError(f"{path}: not UTF-8 text (byte {e.start})") from None
        except yaml.YAMLError as e:
            mark = getattr(e, "problem_mark", None)
            raise MappingError(f"{path}: not valid YAML{'' if mark is None else f' at line {mark.line + 1}'}") from None
        return cls.from_dict(doc, str(path))

    @classmethod
    def from_dict(cls, doc: Any, where: str = "mapping") -> GamepadMapping:
        if not isinstance(doc, dict):
            raise MappingError(f"{where}: expected a mapping with axes and buttons")
        axes: dict[str, AxisMap] = {}
        for dof, spec in (doc.get("axes") or {}).items():
            if dof not in DOF_NAMES:
                raise MappingError(f"{where}: axes.{dof}: unknown DoF (expected x, y, z, s)")
            if not isinstance(spec, dict) or not isinstance(spec.get("axis"), int) or spec["axis"] < 0:
                raise MappingError(f"{where}: axes.{dof}.axis: expected an axis number >= 0")
            dz = spec.get("deadzone", 0.1)
            if not isinstance(dz, int | float) or not 0 <= dz < 1:
                raise MappingError(f"{where}: axes.{dof}.deadzone: expected a number in [0, 1), got {dz!r}")
            sc = spec.get("scale", 1.0)
            if not isinstance(sc, int | float) or not sc > 0:
                raise MappingError(f"{where}: axes.{dof}.scale: expected a positive number, got {sc!r}")
            axes[dof] = AxisMap(spec["axis"], bool(spec.get("invert", False)), float(dz), float(sc))
        buttons: dict[str, int] = {}
        for cmd, b in (doc.get("buttons") or {}).items():
            if cmd not in COMMANDS:
                raise MappingError(f"{where}: buttons.{cmd}: unknown command (expected {', '.join(COMMANDS)})")
            if not isinstance(b, int) or b < 0:
                raise MappingError(f"{where}: buttons.{cmd}: expected a button number >= 0, got {b!r}")
            buttons[cmd] = b
        return cls(axes, buttons)

    def apply(self, axes: list[float], buttons: list[bool], t_s: float) -> tuple[DofCommand, frozenset[str]]:
        v = {d: (m.value(axes) if (m := self.axes.get(d)) else 0.0) for d in DOF_NAMES}
        pressed = frozenset(c for c, b in self.buttons.items() if b < len(buttons) and buttons[b])
        return DofCommand(v["x"], v["y"], v["z"], v["s"], t_s=t_s), pressed


class GamepadSource(TaskSource):
    name = "gamepad"
    kind = "dof"

    def __init__(self, mapping: GamepadMapping | None = None, index: int = 0, rate_hz: float = 100.0,
                 clock: Clock | Callable[[], float] = time.monotonic) -> None:  # fmt: skip
        super().__init__(clock)
        self.mapping = mapping or GamepadMapping()
        self.index = index
        self.rate_hz = rate_hz
        self.pressed: frozenset[str] = frozenset()

    @classmethod
    def availability(cls) -> Availability:
        if importlib.util.find_spec("pygame") is None:
            return Availability(False, "pygame not installed: pip install 'gs[gamepad]'")
        os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        import pygame

        pygame.joystick.init()
        n = pygame.joystick.get_count()
        if n == 0:
            return Availability(False, "pygame found, no joystick connected")
        names = [pygame.joystick.Joystick(i).get_name() for i in range(n)]
        return Availability(True, f"joysticks: {', '.join(names)}")

    async def start(self) -> None:
        avail = self.availability()
        if not avail.ok:
            raise RuntimeError(avail.reason)
        await super().start()

    async def _run(self) -> None:
        import pygame

        pygame.init()
        stick = pygame.joystick.Joystick(self.index)
        stick.init()
        period = 1.0 / self.rate_hz
        while self.running:
            pygame.event.pump()
            axes = [stick.get_axis(i) for i in range(stick.get_numaxes())]
            buttons = [bool(stick.get_button(i)) for i in range(stick.get_numbuttons())]
            cmd, self.pressed = self.mapping.apply(axes, buttons, self.clock())
            self.publish(cmd)
            await asyncio.sleep(period)  # the device's polling: wall time at any clock rate
