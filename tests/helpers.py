"""Closed-loop stepping of the physics and controller cores for unit tests, and a key press
for Textual apps that does not wait on the screen it removes."""

from __future__ import annotations

import asyncio
from dataclasses import replace
from typing import Any

import numpy as np

from sitl.airframe import Airframe, load_airframe
from sitl.control import CascadeController, ControlGains, Setpoints
from sitl.physics import QuadState, initial_state, step

PHYSICS_HZ = 250
POSITION_DIVIDER = 5


class ClosedLoop:
    """N vehicles flying under the cascade controller, started in hover or on the ground."""

    def __init__(self, start_ned: np.ndarray, airframe: Airframe | None = None, hover: bool = True):
        self.airframe = airframe or load_airframe()
        start = np.asarray(start_ned, dtype=float).reshape(-1, 3)
        n = start.shape[0]
        state = initial_state(start, np.zeros(n), self.airframe)
        if hover:
            state = replace(
                state, motor_thrust_n=np.full((n, 4), self.airframe.weight_n / 4), on_ground=start[:, 2] > 0
            )
        self.state: QuadState = state
        self.gains = ControlGains(n)
        self.ctrl = CascadeController(self.airframe, self.gains)
        self.sp = Setpoints(n)
        self.sp.pos[:] = start
        self.active = np.ones(n, bool)
        self.armed = np.ones(n, bool)
        self.dt = 1.0 / PHYSICS_HZ
        self.k = 0
        self.ctrl.reset(np.ones(n, bool), self.state)

    def run(self, seconds: float) -> dict[str, np.ndarray]:
        """Fly for ``seconds``; returns per-step logs (steps, N, ...)."""
        steps = round(seconds * PHYSICS_HZ)
        logs: dict[str, list[np.ndarray]] = {"pos": [], "vel": [], "quat": [], "thrust": [], "cmd": []}
        for _ in range(steps):
            if self.k % POSITION_DIVIDER == 0:
                self.ctrl.update_position(self.state, self.sp, self.dt * POSITION_DIVIDER, self.active)
            cmd = self.ctrl.update_attitude_rates(self.state, self.dt, self.active, self.armed)
            self.state, _ = step(self.state, cmd, self.airframe, self.dt)
            self.k += 1
            logs["pos"].append(self.state.pos_ned_m.copy())
            logs["vel"].append(self.state.vel_ned_mps.copy())
            logs["quat"].append(self.state.quat_wxyz.copy())
            logs["thrust"].append(self.state.motor_thrust_n.copy())
            logs["cmd"].append(cmd.copy())
        return {k: np.array(v) for k, v in logs.items()}


async def answer(app: Any, key: str) -> None:
    """Press ``key`` in a Textual app without the pilot's wait for the current screen's widgets
    to go idle: a key that removes the screen (ending a flight) would leave that wait to time
    out on widgets that are gone."""
    app.simulate_key(key)
    await asyncio.sleep(0.05)
