"""The simulated people of headless flights (``groundstation.flight.operators``), without a
simulator: their lag, noise, sticks, dead zone, re-grips and holds, and a synthetic operator's
hands through real profiles giving the commands the wish asks for."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from groundstation.calibration.fit import fit
from groundstation.calibration.mapping import ProfileMapper
from groundstation.calibration.profile import Profile, find_profile, load_profile
from groundstation.calibration.schedule import Schedule
from groundstation.flight.hand_pilot import HandPilot
from groundstation.flight.operators import (
    CAUGHT_UP_M,
    NOISE_SD,
    REACH_M,
    SETTLE_S,
    DelayLine,
    MotorNoise,
    RegripOperator,
    RemoteControllerModel,
    RemoteParams,
    fresh_commands,
    person_subject,
    synthetic_hands,
)
from groundstation.hands.clutch import Clutch
from groundstation.hands.sources.synthetic import preset, record_session
from groundstation.swarm.leader import DofCommand


def test_delay_line_gives_what_came_lag_earlier():
    d = DelayLine(0.3)
    out = [float(d(k * 0.01, np.array([k * 0.01, 0, 0, 0]))[0]) for k in range(200)]
    assert out[:30] == [0.0] * 30  # nothing seen yet
    assert out[100] == pytest.approx(0.7, abs=0.011) and out[199] == pytest.approx(1.69, abs=0.011)


def test_motor_noise_is_seeded_and_has_its_sd():
    a, b = MotorNoise(0.06, seed=4), MotorNoise(0.06, seed=4)
    xs = np.array([a(k * 0.01) for k in range(60_000)])
    assert np.array_equal(xs[:5], np.array([b(k * 0.01) for k in range(5)]))
    assert xs.std(axis=0) == pytest.approx([0.06] * 4, rel=0.2)
    # correlated over its 0.6 s, not white
    lag = 60
    r = np.corrcoef(xs[:-lag, 0], xs[lag:, 0])[0, 1]
    assert r == pytest.approx(np.exp(-0.6 / 0.6), abs=0.08)
    assert not MotorNoise(0.0)(1.0).any()


def _remote(wish: np.ndarray, lag: float = 0.3, noise: float = 0.0) -> RemoteControllerModel:
    return RemoteControllerModel(lambda t: wish if t >= 1.0 else np.zeros(4), RemoteParams(lag_s=lag, noise=noise))


def test_remote_model_reacts_late_through_the_dead_zone_on_8_bit_sticks():
    m = _remote(np.array([0.5, -0.5, 0.08, 1.0]))
    cmds = {round(k * 0.01, 2): m.step(k * 0.01) for k in range(200)}
    assert cmds[1.25].vector().tolist() == [0.0, 0.0, 0.0, 0.0]  # 1.0 s + lag 0.3 s
    v = cmds[1.5].vector()
    step = 1 / 127.5  # one stick position, rescaled past the dead zone
    assert v[0] == pytest.approx((0.5 - 0.1) / 0.9, abs=step) and v[1] == pytest.approx(-v[0])  # y stick inverted
    assert v[2] == 0.0  # 0.08 is inside the 0.1 dead zone: lost
    assert v[3] == 1.0
    q = (np.array(m.sticks(1.5)) * 127.5).round(6)
    assert np.allclose(q, np.round(q))  # quantised to 256 positions


def test_remote_model_noise_and_stale_commands_hold():
    m = _remote(np.array([0.6, 0.0, 0.0, 0.0]), noise=2.0)
    xs = np.array([m.step(1.5 + k * 0.01).x for k in range(3000)])
    assert xs.std() == pytest.approx(2 * NOISE_SD / 0.9, rel=0.35) and xs.mean() == pytest.approx(0.5 / 0.9, abs=0.05)
    pilot = fresh_commands(m, stale_s=0.25)
    last = m.latest()
    assert isinstance(last, DofCommand)
    assert pilot(last.t_s + 0.1) is last
    assert pilot(last.t_s + 0.3) is None  # stale means hold, never the last command again


def test_regrip_on_position_dofs_only():
    clutch = Clutch("key")
    op = RegripOperator(lambda t: np.array([1.0, 0.0, 0.0, 0.0]), clutch)
    held = []
    for k in range(800):
        hand, _ = op.intent(k * 0.01)
        held.append(clutch.key_held)
        assert hand[0] <= REACH_M + 0.011
    assert op.regrips >= 2 and not all(held) and held[0]
    released = np.diff(np.array(held, dtype=int))
    gap = (np.nonzero(released == 1)[0][0] - np.nonzero(released == -1)[0][0]) * 0.01
    assert gap >= SETTLE_S  # let go, hand back to centre, rest, grip again
    # velocity DoFs: the wish is the hand's rate, the hand never runs out of reach
    clutch = Clutch("key")
    op = RegripOperator(lambda t: np.array([1.0, 0.2, 0.0, 0.0]), clutch, position=[False, False, True, True])
    rates = [op.intent(k * 0.01) for k in range(1000)]
    assert op.regrips == 0 and clutch.key_held and not rates[-1][0].any()
    # a persisting wish is pushed harder (a person whose swarm does not move)
    assert rates[-1][1][0] > 1.5 * rates[10][1][0] and rates[-1][1][1] > 1.5 * rates[10][1][1]


def test_regrip_waits_for_the_swarm():
    clutch = Clutch("key")
    trailing = {"m": 2.0}
    op = RegripOperator(lambda t: np.array([1.0, 0.0, 0.0, 0.0]), clutch, lag_m=lambda: trailing["m"])
    for k in range(100):
        hand, _ = op.intent(k * 0.01)
    assert hand[0] == 0.0  # the swarm trails by more than FOLLOW_M: the hand waits
    trailing["m"] = 0.5
    for k in range(100, 400):
        hand, _ = op.intent(k * 0.01)
    assert hand[0] > REACH_M and clutch.key_held  # at the edge of reach, still gripping: swarm 0.5 m behind
    trailing["m"] = CAUGHT_UP_M
    op.intent(4.0)
    assert not clutch.key_held and op.returning


def _profile(name: str) -> Profile:
    if name == "example":
        return load_profile(find_profile("example", Path("/nonexistent")))
    rec = record_session(preset(name), Schedule(), seed=2)
    return Profile(name, fit(rec))


@pytest.mark.parametrize("name", ["example", "rotation-velocity"])
def test_synthetic_hands_through_a_profile_fly_the_wish(name: str):
    """A wish forward (y) and up (z): the hand pilot's commands go forward and up, for a
    position profile (re-gripping) and a mostly velocity one."""
    profile = _profile(name)
    mapper = ProfileMapper(profile)
    now = {"t": 0.0}
    modes = [m.mode for m in profile.dofs.values()]
    subject = person_subject(preset("common" if name == "example" else name), 0.3, 1.0)
    source, clutch, op = synthetic_hands(subject, lambda t: np.array([0.0, 0.8, 0.4, 0.0]), lambda: now["t"],
                                         seed=3, modes=modes, noise=1.0)  # fmt: skip
    pilot = HandPilot(source, mapper, clutch)
    target = np.zeros(4)
    cmds = []
    for k in range(12 * 60):
        now["t"] = k / 60
        source.step(now["t"])
        cmd = pilot(now["t"])
        if cmd is None:
            continue
        v = cmd.vector()
        gains = np.array([profile.dofs[d].range if m == "position" else profile.dofs[d].rate
                          for d, m in zip("xyzs", modes, strict=True)])  # fmt: skip
        for j, m in enumerate(modes):  # what the leader commander would do with it, per 1/60 s
            target[j] = target[j] + gains[j] * v[j] / 60 if m == "velocity" else gains[j] * v[j]
        cmds.append(v)
    assert pilot.engages >= 1 and len(cmds) > 300
    c = np.array(cmds)
    if name == "example":
        assert op.regrips >= 2  # position control with a limited reach
        assert np.percentile(c[:, 1], 90) > 0.4  # pushed well forward within each grip
    else:
        assert op.regrips == 0 or modes[2] == "position"
        assert np.median(c[len(c) // 2 :, 1]) > 0.3  # a steady forward rate
        assert target[1] > 3.0  # metres forward over the 12 s
    assert np.median(c[:, 0]) == pytest.approx(0.0, abs=0.15)  # no sideways wish, little sideways command


class _LostFleet:
    """Every vehicle's link lost: last known positions, nothing fresh."""

    def __init__(self) -> None:
        from types import SimpleNamespace

        self.sent = 0
        state = SimpleNamespace(flavour="px4", mode="OFFBOARD", armed=True, local_t=-10.0)
        self.vehicles = {s: SimpleNamespace(state=state) for s in (1, 2, 3)}

    def kinematics(self, ids: list[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = len(ids)
        return np.arange(3 * n, dtype=float).reshape(n, 3), np.zeros((n, 3)), np.ones(n, dtype=bool)

    def now(self) -> float:
        return 0.0

    def set_setpoint(self, *a: object) -> None:
        self.sent += 1

    def send_setpoints(self) -> None:
        self.sent += 1


def test_loop_holds_without_crashing_when_every_vehicle_is_lost():
    from groundstation.flight.loop import SwarmLoop

    fleet = _LostFleet()
    loop = SwarmLoop(fleet, [1, 2, 3], lambda now: DofCommand(y=1.0, t_s=now))  # type: ignore[arg-type]
    for _ in range(5):
        loop.tick()
    assert loop.stats.holds == 5 and fleet.sent == 0
