"""Synthetic operators: simulated people imitating the swarm with a chosen hand strategy per DoF.

A :class:`Subject` maps each swarm DoF to a strategy the reference paper observed (Pilot
Study 2, its Fig. 4): a palm that goes where the swarm should be (position control), a palm
that tilts or pushes to make it move (velocity control), the grasp of the fingers or the gap
between two palms for the spread, with one hand, both, or both asymmetrically. On top come the
nuisances of real tracking: reaction lag, tremor, sensor noise, dropouts, an idle hand that
drifts, cross-talk between axes, saturation at the edge of the tracking volume, imperfect
repetition, jittered timestamps at any rate. Everything is seeded.

The operator renders hands for any intent: a calibration schedule (:func:`record_session`) or
live DoF intents during flight (:meth:`SyntheticOperator.render`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.signal import lfilter
from scipy.spatial.transform import Rotation

from groundstation.calibration.schedule import DOF_INDEX, Schedule
from groundstation.hands.frame import HANDS, HandTrack
from groundstation.hands.recording import Recording

KINDS = ("palm_position", "palm_rotation", "grasp", "palm_gap")
AXIS_INDEX = {"x": 0, "y": 1, "z": 2}
ANGLE_INDEX = {"roll": 0, "pitch": 1, "yaw": 2}
# Gains: hand motion per metre of displacement (position) or per m/s (velocity).
DEFAULT_GAIN = {
    ("palm_position", "position"): 80.0, ("palm_position", "velocity"): 150.0,  # mm
    ("palm_rotation", "position"): 18.0, ("palm_rotation", "velocity"): 35.0,  # degrees
    ("grasp", "position"): 0.25, ("grasp", "velocity"): 0.35,  # closure fraction
    ("palm_gap", "position"): 110.0, ("palm_gap", "velocity"): 160.0,  # mm of gap
}  # fmt: skip
REST_PALM_MM = {"right": np.array([110.0, 220.0, 20.0]), "left": np.array([-110.0, 220.0, 20.0])}
# Right-hand fingertips in the palm frame (x right, y up out of the back of the hand, fingers -z), mm.
TIPS_OPEN_MM = np.array([[-55.0, -10, -30], [-25, -5, -85], [0, -5, -92], [22, -5, -85], [42, -5, -68]])
TIPS_CURLED_MM = np.array([[-12.0, -35, -35], [-15, -45, -25], [0, -45, -25], [15, -45, -25], [28, -42, -25]])
REST_CLOSURE = 0.4


@dataclass(frozen=True)
class Strategy:
    kind: str  # palm_position | palm_rotation | grasp | palm_gap
    mode: str  # position | velocity
    hands: tuple[str, ...] = ("right",)
    axis: str = "x"  # palm_position: sensor axis x|y|z; palm_rotation: roll|pitch|yaw
    sign: float = 1.0
    gain: float | None = None
    weights: tuple[float, ...] | None = None  # per hand in ``hands`` (asymmetric two-hand motion)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"strategy kind {self.kind!r}: expected one of {', '.join(KINDS)}")
        if self.mode not in ("position", "velocity"):
            raise ValueError(f"strategy mode {self.mode!r}: expected position or velocity")
        if self.kind == "palm_gap" and set(self.hands) != set(HANDS):
            raise ValueError("a palm_gap strategy needs both hands")

    @property
    def family(self) -> tuple[frozenset[str], str]:
        """(hands, kind) as the calibration reports them: grasp is a finger feature, a gap a palm position."""
        kind = {"grasp": "fingers", "palm_gap": "palm_position"}.get(self.kind, self.kind)
        return frozenset(self.hands), kind


@dataclass(frozen=True)
class Subject:
    name: str
    strategies: dict[str, Strategy]  # dof (x y z s) -> strategy
    lag_s: float = 0.3
    tremor_mm: float = 0.8
    noise_mm: float = 1.5
    noise_deg: float = 1.0
    drift_mm_per_sqrt_s: float = 4.0  # posture drift of an idle hand (Ornstein-Uhlenbeck intensity)
    drift_tau_s: float = 20.0  # how long the drift takes to come back
    crosstalk: float = 0.1  # fraction of a palm motion that leaks into the next sensor axis
    saturation_mm: float = 170.0  # the edge of the tracking volume, from the rest pose
    dropout_per_s: float = 0.05  # chance per second that a hand is lost for dropout_s
    dropout_s: float = 0.25
    rate_hz: float = 60.0
    jitter_s: float = 0.002
    repeat_spread: float = 0.1  # sd of the per-maneuver amplitude factor
    posture_deg: tuple[float, float, float] = (0.0, 8.0, 0.0)  # rest palm angles (roll, pitch, yaw)
    visible: tuple[str, ...] = HANDS

    def with_(self, **changes: object) -> Subject:
        return replace(self, **changes)  # type: ignore[arg-type]


IntentFn = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]  # t -> (displacement (n, 4), rate (n, 4))


@dataclass
class SyntheticOperator:
    subject: Subject
    seed: int = 0
    rng: np.random.Generator = field(init=False)

    def __post_init__(self) -> None:
        self.rng = np.random.default_rng(self.seed)
        # Continuity between successive render() calls (a live stream renders a frame at a time).
        self._drift_last: dict[str, tuple[float, np.ndarray]] = {}
        self._tremor: dict[str, tuple[np.ndarray, float]] = {}
        self._dropout_until: dict[str, float] = {}
        self._presence_t: dict[str, float] = {}

    def times(self, duration_s: float) -> np.ndarray:
        s = self.subject
        t = np.arange(0.0, duration_s, 1.0 / s.rate_hz)
        return np.maximum.accumulate(t + self.rng.normal(scale=s.jitter_s, size=len(t))).clip(0.0)

    def render(self, t: np.ndarray, intent: IntentFn, segment: np.ndarray | None = None) -> HandTrack:
        """Hands at times ``t`` for the DoF intents ``intent(t - lag)``.

        ``segment`` labels each sample with the repetition it belongs to (a maneuver index), so
        that each repetition gets its own amplitude factor, as people never repeat a motion exactly.
        """
        s, rng, n = self.subject, self.rng, len(t)
        disp, rate = intent(t - s.lag_s)
        live = segment is None  # a live stream: no repetitions, the operator's gain stays put
        segment = np.zeros(n, dtype=int) if segment is None else segment
        n_seg = int(segment.max()) + 1 if n else 1
        palm = {h: np.tile(REST_PALM_MM[h], (n, 1)) for h in HANDS}
        mirror = {"right": 1.0, "left": -1.0}
        angles = {h: np.tile(np.array(s.posture_deg) * [mirror[h], 1, mirror[h]], (n, 1)) for h in HANDS}
        closure = {h: np.full(n, REST_CLOSURE) for h in HANDS}
        used = {h for st in s.strategies.values() for h in st.hands}
        for h in HANDS:
            scale = 1.0 if h not in used else 0.3
            palm[h] += scale * self._drift(t, h)
        for dof, st in s.strategies.items():
            k = DOF_INDEX[dof]
            factor = np.ones(n) if live else (1.0 + rng.normal(scale=s.repeat_spread, size=n_seg))[segment]
            u = (disp[:, k] if st.mode == "position" else rate[:, k]) * factor
            amount = st.sign * (st.gain or DEFAULT_GAIN[(st.kind, st.mode)]) * u
            weights = st.weights or (1.0,) * len(st.hands)
            for h, w in zip(st.hands, weights, strict=True):
                if st.kind == "palm_position":
                    a = AXIS_INDEX[st.axis]
                    palm[h][:, a] += w * amount
                    palm[h][:, (a + 1) % 3] += w * s.crosstalk * amount
                elif st.kind == "palm_rotation":
                    angles[h][:, ANGLE_INDEX[st.axis]] += w * amount
                elif st.kind == "grasp":
                    closure[h] += w * amount
                else:  # palm_gap: the palms move apart along x
                    palm[h][:, 0] += mirror[h] * w * amount / 2
        track = HandTrack.empty(n)
        track.t_s[:] = t
        for h in HANDS:
            if h not in s.visible:
                continue
            rest = REST_PALM_MM[h]
            p = rest + np.clip(palm[h] - rest, -s.saturation_mm, s.saturation_mm)
            if h not in self._tremor:
                self._tremor[h] = (rng.uniform(0, 2 * np.pi, size=3), float(rng.uniform(8.0, 11.0)))
            phase, freq = self._tremor[h]
            tremor = s.tremor_mm * np.sin(2 * np.pi * freq * t[:, None] + phase)
            p = p + tremor + rng.normal(scale=s.noise_mm, size=(n, 3))
            ang = np.clip(angles[h], -70.0, 70.0) + tremor * 0.3 + rng.normal(scale=s.noise_deg, size=(n, 3))
            rot = Rotation.from_euler("YXZ", ang[:, ::-1], degrees=True)  # yaw, pitch, roll: see hands.features
            c = np.clip(closure[h], 0.0, 0.9)[:, None, None]
            open_, curled = TIPS_OPEN_MM * [mirror[h], 1, 1], TIPS_CURLED_MM * [mirror[h], 1, 1]
            tips_palm = open_ + c * (curled - open_) + rng.normal(scale=s.noise_mm, size=(n, 5, 3))
            tips = p[:, None, :] + np.einsum("nij,nkj->nki", rot.as_matrix(), tips_palm)
            present = self._presence(t, h)
            track.present[h][:] = present
            track.palm_mm[h][present] = p[present]
            track.quat_wxyz[h][present] = rot.as_quat(scalar_first=True)[present]
            track.tips_mm[h][present] = tips[present]
            track.confidence[h][present] = rng.uniform(0.85, 1.0, size=int(present.sum()))
        return track

    def imitate(self, schedule: Schedule, t: np.ndarray) -> HandTrack:
        """Hands at ``t`` imitating ``schedule``: each maneuver (and the second after it, while
        the operator catches up) is one repetition with its own amplitude."""
        rest = schedule.rest()

        def intent(tt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            pos, vel = schedule.target(tt)
            return pos - rest, vel

        segment = np.zeros(len(t), dtype=int)
        for k, m in enumerate(schedule.maneuvers):
            segment[(t >= m.start_s) & (t < m.end_s + 1.0)] = k + 1
        return self.render(t, intent, segment)

    def _drift(self, t: np.ndarray, hand: str) -> np.ndarray:
        """(n, 3) posture drift: an Ornstein-Uhlenbeck wander around the rest pose (a resting
        hand creeps away and back, but stays within reach), intensity drift_mm_per_sqrt_s. Each
        call continues from where the hand's drift was at the end of the previous one."""
        s, n = self.subject, len(t)
        if n == 0 or s.drift_mm_per_sqrt_s <= 0:
            return np.zeros((n, 3))
        tau, q = s.drift_tau_s, s.drift_mm_per_sqrt_s
        if hand not in self._drift_last:
            if n < 2:
                start = self.rng.normal(scale=q * np.sqrt(tau / 2), size=(1, 3))
                self._drift_last[hand] = (float(t[-1]), start[0])
                return start.repeat(n, axis=0)
            dt = float(t[-1] - t[0]) / (n - 1)
            a = np.exp(-dt / tau)
            sd = q * np.sqrt((1 - a**2) * tau / 2)
            start = self.rng.normal(scale=q * np.sqrt(tau / 2), size=(1, 3))
            out = lfilter([1.0], [1.0, -a], self.rng.normal(scale=sd, size=(n, 3)), axis=0, zi=start * a)[0]
        else:
            t_last, x = self._drift_last[hand]
            out = np.empty((n, 3))
            for k, tk in enumerate(t):
                a = np.exp(-max(float(tk) - t_last, 0.0) / tau)
                x = a * x + q * np.sqrt((1 - a**2) * tau / 2) * self.rng.normal(size=3)
                out[k], t_last = x, float(tk)
        self._drift_last[hand] = (float(t[-1]), out[-1].copy())
        return out

    def _presence(self, t: np.ndarray, hand: str) -> np.ndarray:
        s = self.subject
        present = np.ones(len(t), dtype=bool)
        if s.dropout_per_s <= 0 or len(t) == 0:
            return present
        if hand not in self._presence_t and len(t) < 2:
            self._presence_t[hand] = float(t[-1])
            return present
        t0 = self._presence_t.get(hand, float(t[0]))
        present &= t >= self._dropout_until.get(hand, -np.inf)
        duration = float(t[-1]) - t0
        starts = self.rng.uniform(t0, t[-1], size=self.rng.poisson(s.dropout_per_s * max(duration, 0.0)))
        for ts in starts:
            present &= ~((t >= ts) & (t < ts + s.dropout_s))
            self._dropout_until[hand] = max(self._dropout_until.get(hand, -np.inf), ts + s.dropout_s)
        self._presence_t[hand] = float(t[-1])
        return present


def record_session(subject: Subject, schedule: Schedule, seed: int = 0,
                   operator: SyntheticOperator | None = None) -> Recording:  # fmt: skip
    """The recording of ``subject`` imitating ``schedule`` (what a calibration session saves).
    ``operator`` carries on an earlier recording's operator (its drift, its random stream), for a
    schedule that continues that session's clock (``Schedule(..., start_s=...)``)."""
    op = operator or SyntheticOperator(subject, seed)
    t = schedule.start_s + op.times(schedule.duration_s - schedule.start_s)
    track = op.imitate(schedule, t)
    target, _ = schedule.target(t)
    strategies = {d: _describe(st) for d, st in subject.strategies.items()}
    meta = {"subject": subject.name, "seed": seed, "strategies": strategies}
    return Recording(track, target, list(schedule.maneuvers), "synthetic", meta)


def _describe(st: Strategy) -> dict[str, object]:
    return {"kind": st.kind, "mode": st.mode, "hands": list(st.hands), "axis": st.axis}


# ------------------------------------------------------------------ the paper's strategies

R, L, B = ("right",), ("left",), ("right", "left")
PRESETS: dict[str, dict[str, Strategy]] = {
    # The four common patterns: right-hand position control, right-hand grasp for the spread.
    "common": {
        "x": Strategy("palm_position", "position", R, "x"),
        "y": Strategy("palm_position", "position", R, "z", -1.0),
        "z": Strategy("palm_position", "position", R, "y"),
        "s": Strategy("grasp", "position", R, sign=-1.0),
    },
    # Double-handed velocity control through palm rotation; velocity through palm proximity.
    "rotation-velocity": {
        "x": Strategy("palm_rotation", "velocity", B, "roll", -1.0),
        "y": Strategy("palm_rotation", "velocity", B, "pitch", -1.0),
        "z": Strategy("palm_position", "position", B, "y"),
        "s": Strategy("palm_gap", "velocity", B),
    },
    # Double-handed position control through palm positions; the gap between the palms for spread.
    "two-hand-position": {
        "x": Strategy("palm_position", "position", B, "x"),
        "y": Strategy("palm_position", "position", B, "z", -1.0),
        "z": Strategy("palm_position", "position", B, "y"),
        "s": Strategy("palm_gap", "position", B),
    },
    # Single-handed (left) position control and grasp.
    "left-hand": {
        "x": Strategy("palm_position", "position", L, "x"),
        "y": Strategy("palm_position", "position", L, "z", -1.0),
        "z": Strategy("palm_position", "position", L, "y"),
        "s": Strategy("grasp", "position", L, sign=-1.0),
    },
    # Asymmetric double-handed position control through palm proximity; velocity by pushing a palm.
    "asymmetric": {
        "x": Strategy("palm_rotation", "velocity", R, "roll", -1.0),
        "y": Strategy("palm_position", "velocity", R, "z", -1.0),
        "z": Strategy("palm_position", "position", R, "y"),
        "s": Strategy("palm_gap", "position", B, weights=(1.0, 0.35)),
    },
    # One hand, all velocity: tilt to translate, lift to climb, grasp rate for the spread.
    "right-velocity": {
        "x": Strategy("palm_rotation", "velocity", R, "roll", -1.0),
        "y": Strategy("palm_rotation", "velocity", R, "pitch", -1.0),
        "z": Strategy("palm_position", "velocity", R, "y"),
        "s": Strategy("grasp", "velocity", R, sign=-1.0),
    },
}

NUISANCE = {
    "mild": {},
    "hard": {
        "lag_s": 0.45, "tremor_mm": 1.5, "noise_mm": 3.0, "noise_deg": 2.0, "drift_mm_per_sqrt_s": 8.0,
        "crosstalk": 0.25, "dropout_per_s": 0.15, "dropout_s": 0.4, "repeat_spread": 0.12,
        "posture_deg": (5.0, 15.0, -5.0),
    },
}  # fmt: skip


def preset(name: str, nuisance: str = "mild", rate_hz: float = 60.0) -> Subject:
    if name not in PRESETS:
        raise ValueError(f"unknown synthetic subject {name!r}: expected one of {', '.join(PRESETS)}")
    if nuisance not in NUISANCE:
        raise ValueError(f"unknown nuisance level {nuisance!r}: expected one of {', '.join(NUISANCE)}")
    return Subject(f"{name}/{nuisance}", PRESETS[name], rate_hz=rate_hz).with_(**NUISANCE[nuisance])


def battery() -> list[Subject]:
    """Every preset at both nuisance levels, at rates from 30 to 120 Hz: 12 subjects."""
    rates = (30.0, 60.0, 90.0, 120.0)
    out = []
    for k, name in enumerate(PRESETS):
        for j, level in enumerate(NUISANCE):
            out.append(preset(name, level, rates[(k + j) % len(rates)]))
    return out
