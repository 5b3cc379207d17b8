"""Simulated people flying the course: the operator models of ``gs fly --headless --pilot
hands|remote``, of the demo's synthetic operator, and of the simulated study replication.

Both models are the same simulated person on two interfaces. The person wants what the
scripted course pilot (:class:`~groundstation.flight.pilots.CoursePilot`) would command toward
the next gate — its *wish* — judged from what they see, and acts on it through:

- **hands** (:func:`synthetic_hands`): a synthetic subject (its strategy, its tracking
  nuisances) renders hand frames for the wish; the frames go through the participant's fitted
  profile, the clutch and :class:`~groundstation.flight.hand_pilot.HandPilot` exactly as a
  tracker's would. Position-mode DoFs are flown the way a person moves a mouse across a wide
  screen (:class:`RegripOperator`: grip, move, release at the edge of reach, come back, grip
  again); velocity-mode DoFs get the wish as the hand's rate.
- **a remote controller** (:class:`RemoteControllerModel`): the wish, seen ``lag_s`` late, with
  motor noise, pushed onto two physical sticks (quantised like an 8-bit gamepad ADC) and read
  back through the gamepad's own axis mapping with its dead zone
  (:class:`~groundstation.hands.sources.gamepad.GamepadMapping`), flown in velocity mode.

The person: reaction lag ``lag_s`` (hands: the synthetic subject's own lag; remote: a delay
line), motor noise (an Ornstein–Uhlenbeck wander on each DoF, ``NOISE_SD`` of full scale at
``noise`` 1, which for hands also scales the subject's tremor and tracking noise); a study
gives a synthetic participant a learning curve over runs (``groundstation.study.spec.SkillSpec``).
Stale input means hold: a model whose newest sample is older than ``stale_s`` gives no command,
and the control loop's dead-man holds the swarm.
"""

from __future__ import annotations

import bisect
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from groundstation.clock import Clock
from groundstation.hands.clutch import Clutch
from groundstation.hands.sources.base import Availability, HandSource, Source, TaskSource
from groundstation.hands.sources.gamepad import GamepadMapping
from groundstation.hands.sources.live_synthetic import SyntheticLiveSource
from groundstation.hands.sources.synthetic import Subject
from groundstation.swarm.leader import DofCommand, LeaderConfig

REACH_M = 1.8  # how far (in swarm metres) the synthetic operator's hand goes from centre before re-gripping
RETURN_MPS = 2.0  # how fast the released hand comes back to centre (in swarm metres per second)
SETTLE_S = 0.6  # the hand rests at centre this long before gripping again (longer than the operator's lag)
FOLLOW_M = 1.0  # the hand waits while the swarm trails its reference by more than this
CAUGHT_UP_M = 0.3  # at the edge of reach, let go once the swarm trails by no more than this
CATCH_UP_S = 3.0  # or after this long
PUSH_GAIN = 0.6  # velocity DoFs: how fast a person pushes harder while the wish persists (1/s)
PUSH_TAU_S = 3.0  # and how fast that extra push fades
HAND_GAINS = np.array([1.2, 1.2, 0.6, 0.6])  # swarm m/s of hand motion at a full wish (x, y, z, spread)
NOISE_SD = 0.06  # motor noise, fraction of full scale, at noise 1
NOISE_TAU_S = 0.6  # its correlation time: a wandering hand or thumb, not white noise
STALE_S = 0.25

Wish = Callable[[float], np.ndarray]  # t -> normalised DoF command [x, y, z, s] in [-1, 1]


class MotorNoise:
    """Independent Ornstein–Uhlenbeck wanders, one per DoF, stationary sd ``sd``; seeded."""

    def __init__(self, sd: float, tau_s: float = NOISE_TAU_S, seed: int = 0, n: int = 4) -> None:
        self.sd = sd
        self.tau_s = tau_s
        self.rng = np.random.default_rng(seed)
        self.x = self.rng.normal(scale=sd, size=n) if sd > 0 else np.zeros(n)
        self._t: float | None = None

    def __call__(self, t: float) -> np.ndarray:
        if self.sd <= 0:
            return np.zeros_like(self.x)
        dt = 0.0 if self._t is None else max(t - self._t, 0.0)
        self._t = t
        a = np.exp(-dt / self.tau_s)
        self.x = a * self.x + self.sd * np.sqrt(1.0 - a * a) * self.rng.normal(size=self.x.shape)
        return self.x.copy()


class DelayLine:
    """What was put in ``lag_s`` ago (zeros before anything was): a person reacts late."""

    def __init__(self, lag_s: float) -> None:
        self.lag_s = lag_s
        self._t: list[float] = []
        self._v: list[np.ndarray] = []

    def __call__(self, t: float, value: np.ndarray) -> np.ndarray:
        self._t.append(t)
        self._v.append(np.asarray(value, dtype=float))
        i = bisect.bisect_right(self._t, t - self.lag_s) - 1
        out = self._v[i] if i >= 0 else np.zeros_like(self._v[-1])
        if i > 0:  # forget what can no longer be asked for
            del self._t[:i]
            del self._v[:i]
        return out


def course_wish(pilot: object | None, state: Callable[[], tuple[np.ndarray, float] | None]) -> Wish:
    """The course pilot's command toward the next gate, judged from ``state()`` — (where the
    person sees the swarm, its commanded spread), or None while not flying (no wish). Without a
    course (``pilot`` None), a slow circle."""
    from groundstation.flight.pilots import CoursePilot

    def wish(t: float) -> np.ndarray:
        seen = state()
        if seen is None:
            return np.zeros(4)
        if not isinstance(pilot, CoursePilot):
            return np.array([np.cos(0.2 * t), np.sin(0.2 * t), 0.0, 0.0]) * 0.4
        return pilot.command(seen[0], seen[1], t).vector()

    return wish


class RegripOperator:
    """Turns velocity wishes into a hand displacement and clutch presses.

    A hand only reaches so far: on position-mode DoFs the scripted operator flies the course
    the way a person moves a mouse across a wide screen, gripping (clutch engaged) and moving
    the hand toward where the wish says, and at the edge of its reach releasing, bringing the
    hand back and gripping again; each grip is a bumpless engage. Velocity-mode DoFs (``position``
    False) get the wish as the hand's rate and never need a re-grip.

    Letting go holds the reference where the hand left it, and the swarm completes that move.
    With ``lag_m`` (t -> how far the swarm trails its reference, m), the operator does as a
    person watching the swarm would: the hand waits while the swarm trails by more than
    ``FOLLOW_M``, and at the edge of reach it keeps gripping until the swarm has caught up to
    within ``CAUGHT_UP_M`` (at most ``CATCH_UP_S``) before letting go.

    On velocity DoFs a small steady rate sits inside the profile's neutral zone, which the
    mapping slowly re-centres on (drift is not motion), so it would fade to nothing. A person
    whose swarm does not move pushes harder: the hand's rate is the wish plus a leaky integral
    of it (gain ``PUSH_GAIN``, fading with ``PUSH_TAU_S``).
    """

    def __init__(self, wish: Callable[[float], np.ndarray], clutch: Clutch,
                 position: Sequence[bool] = (True, True, True, True),
                 lag_m: Callable[[], float | None] | None = None) -> None:  # fmt: skip
        self.wish = wish  # t -> desired DoF rate (m/s, view frame, spread in m/s)
        self.clutch = clutch
        self.position = np.asarray(position, dtype=bool)
        self.lag_m = lag_m
        self._at_reach: float | None = None
        self.push = np.zeros(4)
        self.reach = np.array([REACH_M, REACH_M, REACH_M, REACH_M / 2])
        self.hand = np.zeros(4)
        self.returning = False
        self._centred_at: float | None = None
        self._t: float | None = None
        self.regrips = 0

    def intent(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        dt = 0.0 if self._t is None else min(max(t - self._t, 0.0), 0.1)
        self._t = t
        if self.returning:
            dist = float(np.linalg.norm(self.hand))
            step = RETURN_MPS * dt
            self.hand = np.zeros(4) if dist <= step else self.hand * (1 - step / dist)
            if dist <= step and self._centred_at is None:
                self._centred_at = t
            # Grip again only once the hand has visibly settled: the rendered hand lags the
            # intent by the operator's reaction time, and gripping while it still moves would
            # take that motion as a command.
            if self._centred_at is not None and t - self._centred_at >= SETTLE_S:
                self.returning = False
                self._centred_at = None
                self.clutch.key_held = True
                self.regrips += 1
            return self.hand.copy(), np.zeros(4)
        rate = np.asarray(self.wish(t), dtype=float)
        velocity = ~self.position
        self.push = self.push * np.exp(-dt / PUSH_TAU_S) + np.where(velocity, rate, 0.0) * PUSH_GAIN * dt
        rate = rate + np.where(velocity, self.push, 0.0)
        self.clutch.key_held = True
        trailing = self.lag_m() if self.lag_m is not None else None
        if self._at_reach is not None:  # at the edge of reach, gripping, waiting for the swarm
            if trailing is None or trailing <= CAUGHT_UP_M or t - self._at_reach >= CATCH_UP_S:
                self._at_reach = None
                self.clutch.key_held = False
                self.returning = True
                self.push[:] = 0.0
            return self.hand.copy(), np.where(self.position, 0.0, rate)
        if trailing is None or trailing <= FOLLOW_M:
            self.hand = self.hand + np.where(self.position, rate, 0.0) * dt
        if (np.abs(self.hand) > self.reach)[self.position].any():
            if self.lag_m is None:
                self.clutch.key_held = False
                self.returning = True
                self.push[:] = 0.0
            else:
                self._at_reach = t
        return self.hand.copy(), rate


def synthetic_hands(subject: Subject, wish: Wish, clock: Clock | Callable[[], float], seed: int = 1,
                    modes: Sequence[str] | None = None, noise: float = 0.0,
                    lag_m: Callable[[], float | None] | None = None,
                    gains: np.ndarray = HAND_GAINS) -> tuple[SyntheticLiveSource, Clutch, RegripOperator]:  # fmt: skip
    """A synthetic operator's live hands flying ``wish`` (normalised, scaled to hand speed by
    ``gains``) with motor noise ``noise`` (1 = ``NOISE_SD`` of full scale); ``modes`` are the
    profile's DoF modes (None: all position, the demo's example profile); ``lag_m`` how far the
    swarm trails its reference (see :class:`RegripOperator`). The clutch is a key the operator
    presses while gripping."""
    clutch = Clutch("key")
    motor = MotorNoise(NOISE_SD * noise, seed=seed + 7919)
    position = [m == "position" for m in modes] if modes is not None else [True] * 4

    def rate(t: float) -> np.ndarray:
        return (np.asarray(wish(t), dtype=float) + motor(t)) * gains

    operator = RegripOperator(rate, clutch, position, lag_m)
    source = SyntheticLiveSource(subject, operator.intent, seed=seed, clock=clock)
    return source, clutch, operator


def replay_hands(path: str, clock: Clock | Callable[[], float]) -> tuple[HandSource, Clutch]:
    """A recording's hands, looped, on ``clock``; the clutch always engaged (the recording has no
    clutch presses)."""
    from groundstation.hands.sources.replay import ReplaySource

    return ReplaySource(path, loop=True, clock=clock), Clutch("always")


def person_subject(subject: Subject, lag_s: float, noise: float) -> Subject:
    """``subject`` with this person's reaction lag, tremor and tracking noise scaled by ``noise``."""
    return subject.with_(lag_s=lag_s, tremor_mm=subject.tremor_mm * noise, noise_mm=subject.noise_mm * noise,
                         noise_deg=subject.noise_deg * noise)  # fmt: skip


@dataclass(frozen=True)
class RemoteParams:
    lag_s: float = 0.35  # reaction lag
    noise: float = 1.0  # motor noise scale (1 = NOISE_SD of full stick)
    levels: int = 256  # stick positions per axis (an 8-bit ADC)
    rate_hz: float = 100.0  # the gamepad's polling rate, as GamepadSource

    def to_dict(self, mapping: GamepadMapping) -> dict[str, float | int | dict[str, float]]:
        return {"lag_s": round(self.lag_s, 4), "noise": round(self.noise, 4),
                "noise_sd": round(NOISE_SD * self.noise, 4), "levels": self.levels, "rate_hz": self.rate_hz,
                "deadzone": {d: m.deadzone for d, m in mapping.axes.items()}}  # fmt: skip


class RemoteControllerModel(TaskSource):
    """A person on a gamepad: the wish seen ``lag_s`` late, plus motor noise, as stick
    deflections (quantised to ``levels``), read back through the gamepad mapping (its dead zone
    eats small corrections a novice does not push through). Publishes DoF commands at the
    gamepad's polling rate, like :class:`~groundstation.hands.sources.gamepad.GamepadSource`."""

    name = "remote-model"
    kind = "dof"

    def __init__(self, wish: Wish, params: RemoteParams | None = None, seed: int = 0,
                 clock: Clock | Callable[[], float] = time.monotonic,
                 mapping: GamepadMapping | None = None) -> None:  # fmt: skip
        super().__init__(clock)
        self.wish = wish
        self.params = params or RemoteParams()
        self.mapping = mapping or GamepadMapping()
        self.delay = DelayLine(self.params.lag_s)
        self.motor = MotorNoise(NOISE_SD * self.params.noise, seed=seed)
        self._n_axes = 1 + max((m.axis for m in self.mapping.axes.values()), default=0)

    @classmethod
    def availability(cls) -> Availability:
        return Availability(True, "simulated person on a gamepad (gs fly --headless --pilot remote)")

    @staticmethod
    def leader_config() -> LeaderConfig:
        """Velocity mode on every DoF, as a gamepad flies (the auto pilot's gains)."""
        return LeaderConfig()

    def sticks(self, t: float) -> list[float]:
        """The raw axes the person holds at ``t`` (what the gamepad would report)."""
        want = np.clip(self.delay(t, self.wish(t)) + self.motor(t), -1.0, 1.0)
        half = (self.params.levels - 1) / 2
        axes = [0.0] * self._n_axes
        for k, d in enumerate(("x", "y", "z", "s")):
            m = self.mapping.axes.get(d)
            if m is None:
                continue
            raw = float(want[k]) / m.scale
            raw = -raw if m.invert else raw
            axes[m.axis] = float(np.clip(np.round(raw * half) / half, -1.0, 1.0))
        return axes

    def step(self, t: float) -> DofCommand:
        cmd, _ = self.mapping.apply(self.sticks(t), [], t)
        self.publish(cmd)
        return cmd

    async def _run(self) -> None:
        await self._step_at(self.params.rate_hz, self.step)


def fresh_commands(source: Source, stale_s: float = STALE_S) -> Callable[[float], DofCommand | None]:
    """The control loop's command source for a DoF source: its newest command, or None (hold)
    when that is older than ``stale_s`` — a stale command is never repeated."""

    def command(now: float) -> DofCommand | None:
        cmd = source.latest()
        if not isinstance(cmd, DofCommand) or now - cmd.t_s > stale_s:
            return None
        return cmd

    return command
