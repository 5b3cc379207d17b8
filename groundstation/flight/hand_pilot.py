"""Hands to DoF commands for the control loop: source -> profile mapping -> clutch -> command.

Every frame the source publishes goes through the profile's mapping (so its filter sees the
tracker's rate, not the loop's). The loop asks for a command each tick and gets None — hold —
when the newest frame is stale, the clutch is released, or nothing the profile needs is
tracked.

Engaging is bumpless: at that instant the mapping is re-centred on the current hand pose
(velocity DoFs: this pose means no motion), and every position DoF is re-referenced to where
the swarm's reference is now, so the swarm never jumps to wherever the hand happens to map.
Switching to hands from another source is an engage.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from groundstation.calibration.mapping import ProfileMapper
from groundstation.hands.clutch import Clutch
from groundstation.hands.frame import HandFrame
from groundstation.hands.sources.base import HandSource
from groundstation.swarm.leader import DofCommand, LeaderCommander

DOFS = ("x", "y", "z", "s")


def commander_reference(commander: LeaderCommander) -> Callable[[], np.ndarray]:
    """The commander's reference as a normalised position command [x, y, z, s] (what a
    position-mode command would have to be to leave the reference where it is)."""

    def ref() -> np.ndarray:
        cfg = commander.config
        out = np.zeros(4)
        for k, axis in enumerate((cfg.x, cfg.y, cfg.z)):
            along = float(commander.view_to_enu[:, k] @ (commander.target - commander.origin))
            out[k] = along / axis.gain
        out[3] = (commander.spread - cfg.spread_nominal_m) / cfg.spread.gain
        return out

    return ref


class HandPilot:
    def __init__(self, source: HandSource, mapper: ProfileMapper, clutch: Clutch | None = None,
                 reference: Callable[[], np.ndarray] | None = None, stale_s: float = 0.25) -> None:  # fmt: skip
        self.source = source
        self.mapper = mapper
        self.clutch = clutch or Clutch()
        self.reference = reference or (lambda: np.zeros(4))
        self.stale_s = stale_s
        self._offset = np.zeros(4)  # added to position DoFs since the last engage
        self._command: DofCommand | None = None
        self.engages = 0
        source.listeners.append(self._on_sample)

    def _on_sample(self, sample: object) -> None:
        if not isinstance(sample, HandFrame):
            return
        engaged, just = self.clutch.update(sample)
        if just:
            if not self.mapper.tare([sample]):
                self.clutch.release()  # cannot re-centre on a hand it cannot see: stay released
                engaged = False
            else:
                self._offset = self.reference().copy()
                self.engages += 1
        out = self.mapper.update(sample)
        cmd = self.mapper.command(out) if engaged else None
        if cmd is None:
            self._command = None
            return
        v = cmd.vector()
        for k, d in enumerate(DOFS):
            m = self.mapper.models.get(d)
            if m is not None and m.mode == "position":
                v[k] += self._offset[k]
        self._command = DofCommand(float(v[0]), float(v[1]), float(v[2]), float(v[3]), t_s=cmd.t_s)

    def __call__(self, now: float) -> DofCommand | None:
        cmd = self._command
        if cmd is None or now - cmd.t_s > self.stale_s:
            return None
        return cmd
