"""The control loop against bad telemetry and its own failures: a NaN or an infinity on the
wire puts that vehicle out (it never spreads into its neighbours' commands), a tick that raises
is reported and the loop goes on, a hold's brake keeps to the speed limit, and the spread trim
does not wind up while nothing can spread."""

from __future__ import annotations

import asyncio
from types import SimpleNamespace

import numpy as np
import pytest

from groundstation.clock import CallableClock, WallClock
from groundstation.flight.loop import SwarmLoop
from groundstation.swarm.leader import DofCommand
from groundstation.swarm.safety import SafetyLimits


class FakeFleet:
    """Telemetry set by the test; setpoints kept per vehicle; a clock stepped by the test."""

    def __init__(self, pos: list[list[float]]) -> None:
        self.t = 0.0
        self.clock: CallableClock | WallClock = CallableClock(self.now)
        self.pos = np.array(pos, dtype=float)
        self.vel = np.zeros_like(self.pos)
        self.lost = np.zeros(len(self.pos), dtype=bool)
        flying = {"flavour": "px4", "mode": "OFFBOARD", "armed": True, "local_t": 0.0}
        self.vehicles = {s: SimpleNamespace(state=SimpleNamespace(**flying)) for s in range(1, len(self.pos) + 1)}
        self.sp: dict[int, object] = {}
        self.alerts: list[tuple[int, str]] = []

    def kinematics(self, ids: list[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        idx = [i - 1 for i in ids]
        return self.pos[idx].copy(), self.vel[idx].copy(), self.lost[idx].copy()

    def now(self) -> float:
        return self.t

    def set_setpoint(self, sysid: int, sp: object) -> None:
        self.sp[sysid] = sp

    def send_setpoints(self) -> None:
        pass

    def alert(self, sysid: int, text: str) -> None:
        self.alerts.append((sysid, text))

    def reader_fds(self) -> list[int]:
        return []

    def step(self, dt: float = 0.02) -> None:
        self.t += dt
        for v in self.vehicles.values():
            v.state.local_t = self.t

    def commands(self) -> dict[int, tuple[float, ...]]:
        return {s: sp.vel_enu_mps for s, sp in self.sp.items()}  # type: ignore[attr-defined]


SQUARE = [[0, 0, 5], [3, 0, 5], [0, 3, 5], [3, 3, 5]]


def _loop(fleet: FakeFleet, **kw) -> SwarmLoop:  # type: ignore[no-untyped-def]
    return SwarmLoop(fleet, sorted(fleet.vehicles), lambda now: DofCommand(y=0.5, t_s=now), **kw)  # type: ignore[arg-type]


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("field", ["vel", "pos"])
def test_a_non_finite_reading_puts_its_vehicle_out_and_no_command_goes_bad(field: str, bad: float):
    fleet = FakeFleet(SQUARE)
    loop = _loop(fleet)
    for k in range(100):
        getattr(fleet, field)[2, 0] = bad if k == 10 else (0.0 if field == "vel" else SQUARE[2][0])
        before = dict(fleet.sp)
        loop.tick()
        if k == 10:
            assert fleet.sp[3] is before.get(3)  # out of the swarm this tick: no new command for it
        fleet.step()
        assert all(np.isfinite(v).all() for v in fleet.commands().values()), k
    assert np.isfinite(loop.prev_cmd).all()
    assert loop.stats.errors == 0


def test_the_safety_layer_turns_a_non_finite_command_into_a_stop():
    from groundstation.swarm import safety

    pos = np.array(SQUARE, dtype=float) * 3
    cmd = np.array([[0.5, 0, 0], [np.nan, 0, 0], [0, np.inf, 0], [0, 0.5, 0]])
    out, report = safety.apply(pos, np.zeros((4, 3)), cmd, np.zeros((4, 3)), 0.02, SafetyLimits())
    assert report.invalid == 1  # the NaN; the fence already stops the infinite one (its braking point is out)
    np.testing.assert_array_equal(out[1:3], 0.0)
    assert out[0, 0] > 0 and out[3, 1] > 0


def test_a_tick_that_raises_is_reported_once_and_the_loop_goes_on():
    fleet = FakeFleet(SQUARE)
    fleet.clock = WallClock()  # the loop runs on its own timer here: the telemetry is kept fresh on it
    fleet.now = fleet.clock.now  # type: ignore[method-assign]
    calls = {"n": 0}

    def source(now: float) -> DofCommand:
        calls["n"] += 1
        if 3 <= calls["n"] < 8:
            raise RuntimeError("input device gone")
        return DofCommand(y=0.5, t_s=now)

    loop = SwarmLoop(fleet, [1, 2, 3, 4], source)  # type: ignore[arg-type]
    ticks = {"n": 0}

    def until() -> bool:
        ticks["n"] += 1
        for v in fleet.vehicles.values():
            v.state.local_t = fleet.now()
        return ticks["n"] > 12

    asyncio.run(loop.run(until, timeout_s=5.0))
    assert loop.stats.errors == 5
    assert len(fleet.alerts) == 1 and "input device gone" in fleet.alerts[0][1] and "holds" in fleet.alerts[0][1]
    assert calls["n"] == 12  # it kept ticking after the failures
    assert fleet.now() - fleet.sp[1].made_s < 0.1  # type: ignore[attr-defined]  # the last tick sent


def test_the_hold_brake_keeps_to_the_speed_limit():
    fleet = FakeFleet(SQUARE)
    loop = SwarmLoop(fleet, [1, 2, 3, 4], lambda now: None)  # type: ignore[arg-type]  # no input: hold
    fleet.vel[:] = [0.0, 25.0, 0.0]  # a glitched reading, or a fast swarm
    loop.tick()
    assert loop.last_report is not None and loop.last_report.held
    for v in fleet.commands().values():
        assert np.linalg.norm(v) <= SafetyLimits().max_speed_mps + 1e-9
        assert v[1] < 0  # still braking against the motion


def test_the_spread_trim_does_not_wind_up_while_the_leader_flies_alone():
    fleet = FakeFleet(SQUARE)
    loop = _loop(fleet)
    trim0 = loop.spread_ctl.trim
    fleet.lost[1:] = True  # the followers out: nothing to spread
    for _ in range(1500):  # 30 s
        loop.tick()
        fleet.step()
    assert loop.spread_ctl.trim == trim0


def test_a_held_position_mode_swarm_stays_where_it_is_not_at_the_origin():
    """The operator steered a position-mode leader 1 m east, then the input went stale: the hold
    keeps the leader where it is. A zero command instead would fly it back to the origin."""
    from groundstation.swarm.leader import DofAxis, LeaderConfig

    cfg = LeaderConfig(x=DofAxis("position", 2.0), y=DofAxis("position", 2.0), z=DofAxis("position", 1.0),
                       spread=DofAxis("position", 1.0))  # fmt: skip
    fleet = FakeFleet(SQUARE)
    sample = [DofCommand(x=0.5, t_s=0.0)]
    loop = SwarmLoop(fleet, [1, 2, 3, 4], lambda now: sample[0], leader_config=cfg)  # type: ignore[arg-type]
    for _ in range(25):
        sample[0] = DofCommand(x=0.5, t_s=fleet.t)
        loop.tick()
        fleet.step()
    assert loop.commander.target[0] == pytest.approx(1.0)  # origin + gain x command
    fleet.pos[0, 0] = 1.0  # the leader got there
    for _ in range(40):  # 0.8 s without a new sample: past the 0.5 s dead-man
        loop.tick()
        fleet.step()
    assert loop.last_report is not None and loop.last_report.held
    assert loop.commander.target[0] == pytest.approx(1.0)
    assert np.abs(fleet.commands()[1]).max() < 1e-9  # no pull toward the origin
