"""Hands to DoF commands for the control loop: source -> profile mapping -> clutch -> command.

Every frame the source publishes goes through the profile's mapping (so its filter sees the
tracker's rate, not the loop's). The loop asks for a command each tick and gets None — the
dead-man: the swarm holds where it is — when the newest frame is stale or nothing the profile
needs is tracked. With the clutch released on a hand still in view it gets a ``hold`` command:
the reference stays where the hand left it, so the swarm completes the move it was given and
stops there (re-gripping then carries on from that reference, losing nothing).

Engaging is bumpless: at that instant the mapping is re-centred on the current hand pose
(velocity DoFs: this pose means no motion) and the leader commander re-references every
position DoF to where the swarm's reference is now (``LeaderCommander.rereference``), so the
swarm never jumps to wherever the hand happens to map and moves with the hand from there.
Switching to hands from another source is an engage.
"""

from __future__ import annotations

from groundstation.calibration.mapping import DofOutput, ProfileMapper
from groundstation.hands.clutch import Clutch
from groundstation.hands.frame import HandFrame
from groundstation.hands.sources.base import HandSource
from groundstation.swarm.leader import DofCommand, LeaderCommander


class HandPilot:
    def __init__(self, source: HandSource, mapper: ProfileMapper, clutch: Clutch | None = None,
                 commander: LeaderCommander | None = None, stale_s: float = 0.25) -> None:  # fmt: skip
        self.source = source
        self.mapper = mapper
        self.clutch = clutch or Clutch()
        self.commander = commander  # re-referenced at each engage (the control loop's)
        self.stale_s = stale_s
        self._command: DofCommand | None = None
        self._rereference = False
        self.engages = 0
        self.output: DofOutput | None = None  # the newest frame's mapping (which DoFs run on one hand)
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
                self._rereference = True
                self.engages += 1
        out = self.mapper.update(sample)
        self.output = out
        cmd = self.mapper.command(out)
        if cmd is not None and not engaged:
            # Let go of on a hand still in view: hold the reference where the hand left it.
            cmd = DofCommand(t_s=cmd.t_s, hold=True)
        if cmd is not None and engaged and self._rereference and self.commander is not None:
            self.commander.rereference(cmd)
            self._rereference = False
        self._command = cmd

    def __call__(self, now: float) -> DofCommand | None:
        cmd = self._command
        if cmd is None or now - cmd.t_s > self.stale_s:
            return None
        return cmd
