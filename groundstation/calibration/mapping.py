"""The runtime mapping: live hand frames through a fitted profile to DoF commands.

A position DoF gives the DoF's value (its target); a velocity DoF gives its rate, exactly as it
was trained (see :mod:`groundstation.calibration.model`). The hand variables a profile uses are
smoothed by a One-Euro filter first (Casiez, Roussel & Vogel, "1€ Filter", CHI 2012): a
low-pass whose cutoff rises with speed, so a still hand is steady and a moving one lags little.

A velocity DoF's neutral pose follows a resting hand (deviation within twice the dead band)
with the profile's ``filter.neutral_tau_s`` (5 s), so slow posture drift never turns into swarm motion;
a position DoF whose value stays within ``filter.rest_zone`` of its range from rest is followed
back to rest with the same time constant, so that drift never becomes a standing offset. A DoF
mapped from both hands runs on its one-hand fallback (when the profile has one) in frames that
lose the other hand; a position fallback is kept on the two-hand value while both are tracked
(``ALIGN_TAU_S``), so the switch does not jump. A DoF whose variables are not all tracked in a
frame (and no fallback's are), or that the profile marks untrusted, gives no value: the caller
holds it (stale input means hold, never repeat the last command).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from groundstation.calibration.dataset import nanmedian
from groundstation.calibration.model import DofModel, r2
from groundstation.calibration.profile import Profile
from groundstation.hands.features import FEATURE_INDEX, features
from groundstation.hands.filter import OneEuro
from groundstation.hands.frame import HandFrame, HandTrack
from groundstation.hands.recording import Recording
from groundstation.swarm.leader import DofAxis, DofCommand, LeaderConfig

DOFS = ("x", "y", "z", "s")
NEUTRAL_ZONE = 2.0  # velocity DoFs: deviations within this many dead bands count as a resting hand


ALIGN_TAU_S = 1.0  # a position DoF's one-hand fallback follows the two-hand mapping's value this fast


@dataclass(frozen=True)
class DofOutput:
    t_s: float
    value: dict[str, float | None]  # position DoFs: the DoF's value; velocity DoFs: its rate
    tracked: bool  # every trusted DoF had its variables
    one_hand: dict[str, str] = field(default_factory=dict)  # DoFs on a one-hand fallback -> that hand


class _Run:
    """One mapping's runtime state: where its variables are in the mapper's columns, the
    re-centring of a position mapping, the neutral pose of a velocity mapping."""

    def __init__(self, model: DofModel, columns: list[int]) -> None:
        self.model = model
        self.pos = [columns.index(FEATURE_INDEX[f]) for f in model.base_features]
        self.offset = 0.0
        self.neutral = model.neutral.copy()
        self.armed = True  # a fallback left out of the latest tare (its hand unseen) stays off

    def value(self, x: np.ndarray) -> float:
        """The DoF's value (position) or rate (velocity); NaN when a variable is untracked."""
        xi = x[self.pos]
        if self.model.mode == "position":
            return float(self.model.position(xi[None, :])[0]) - self.offset
        return float(self.model.velocity(xi[None, :], self.neutral)[0])

    def follow_rest(self, value: float, k: float, zone: float) -> None:
        """A position value that stays within ``zone`` of rest is followed back to rest: a hand
        resting near its rest pose creeps, and the drift must not become a standing offset."""
        if zone > 0 and abs(value - self.model.rest) <= zone:
            self.offset += k * (value - self.model.rest)

    def follow_neutral(self, x: np.ndarray, k: float) -> None:
        """While a velocity mapping's deviation stays inside the neutral zone (twice the dead band)
        the neutral follows it slowly, so the drift of a resting hand never grows into motion."""
        m = self.model
        if m.deadband is None:
            return
        dev = x[self.pos] - self.neutral
        if np.isfinite(dev).all() and (np.abs(dev) <= NEUTRAL_ZONE * m.deadband).all():
            self.neutral += k * dev

    def tare(self, pose: np.ndarray) -> None:
        x = pose[self.pos]
        if self.model.mode == "position":
            self.offset = float(self.model.position(x[None, :])[0]) - self.model.rest
        else:
            self.neutral = x.copy()


class ProfileMapper:
    def __init__(self, profile: Profile, smooth: bool = True) -> None:
        self.profile = profile
        self.models = {d: m for d, m in profile.dofs.items() if m.trusted and m.features}
        every = [m for d in self.models.values() for m in (d, *d.fallback.values())]
        self.columns = sorted({FEATURE_INDEX[f] for m in every for f in m.base_features})
        self._runs = {d: _Run(m, self.columns) for d, m in self.models.items()}
        self._fallbacks = {
            d: {h: _Run(f, self.columns) for h, f in sorted(m.fallback.items())} for d, m in self.models.items()
        }
        self._t: float | None = None
        self._last_position: dict[str, float] = {}
        f = profile.filter
        self.filter = OneEuro(len(self.columns), f.min_cutoff_hz, f.beta, f.d_cutoff_hz) if smooth else None

    def _step(self, t_s: float, x: np.ndarray) -> tuple[dict[str, float], dict[str, str]]:
        """One frame's (k,) variables -> per DoF value or rate (NaN where untracked), and the
        DoFs that ran on a one-hand fallback."""
        if self.filter is not None:
            x = self.filter(t_s, x)
        dt = 0.0 if self._t is None else max(t_s - self._t, 0.0)
        self._t = t_s
        settings = self.profile.filter
        tau = settings.neutral_tau_s
        k = 1.0 - math.exp(-dt / tau) if dt > 0 and tau > 0 else 0.0
        k_align = 1.0 - math.exp(-dt / ALIGN_TAU_S)
        out: dict[str, float] = {}
        one_hand: dict[str, str] = {}
        for dof, run in self._runs.items():
            value = run.value(x)
            position = run.model.mode == "position"
            zone = settings.rest_zone * run.model.range
            for hand, fb in self._fallbacks[dof].items():
                fv = fb.value(x)
                if not position:
                    fb.follow_neutral(x, k)
                if not fb.armed or not math.isfinite(fv):
                    continue
                if math.isfinite(value):
                    if position:  # keep the one-hand value on the two-hand one: no jump on a switch
                        fb.offset += k_align * (fv - value)
                elif dof not in one_hand:
                    one_hand[dof] = hand
                    out[dof] = fv
                    if position:
                        fb.follow_rest(fv, k, zone)
            if dof in one_hand:
                continue
            out[dof] = value
            if math.isfinite(value):
                if position:
                    run.follow_rest(value, k, zone)
                else:
                    run.follow_neutral(x, k)
        return out, one_hand

    def tare(self, rest_frames: list[HandFrame] | Recording) -> bool:
        """Re-centre on the operator's pose while the swarm is at rest: from then on that pose
        means "rest" (position DoFs) and "no motion" (velocity DoFs). Returns False, changing
        nothing, when the frames do not track every variable the DoF mappings use. A one-hand
        fallback whose hand the frames do not show is switched off until a tare that shows it:
        it would fly from a pose it was never re-centred on."""
        track = rest_frames.track if isinstance(rest_frames, Recording) else HandTrack.from_frames(rest_frames)
        if len(track) == 0:
            return False
        pose = nanmedian(features(track)[:, self.columns])
        if not all(np.isfinite(pose[run.pos]).all() for run in self._runs.values()):
            return False
        for dof, run in self._runs.items():
            run.tare(pose)
            for fb in self._fallbacks[dof].values():
                fb.armed = bool(np.isfinite(pose[fb.pos]).all())
                if fb.armed:
                    fb.tare(pose)
        return True

    def update(self, frame: HandFrame) -> DofOutput:
        outs, one_hand = self._step(frame.t_s, features(HandTrack.from_frames([frame]))[0, self.columns])
        value: dict[str, float | None] = {d: None for d in DOFS}
        for d, v in outs.items():
            value[d] = None if not math.isfinite(v) else v
        tracked = all(value[d] is not None for d in self.models)
        return DofOutput(frame.t_s, value, tracked, one_hand)

    def command(self, out: DofOutput) -> DofCommand | None:
        """Normalised DoF command for :class:`LeaderCommander` (scaled by :meth:`leader_config`),
        or None when nothing is tracked (the caller's dead-man then holds the swarm)."""
        if not any(v is not None for v in out.value.values()):
            return None
        v = {}
        for d in DOFS:
            m = self.models.get(d)
            val = out.value[d]
            if m is None:
                v[d] = 0.0  # untrusted: never commanded, stays where it is
            elif val is None:
                # Untracked: a position DoF holds its last value (not its rest: that would be a
                # jump), a velocity DoF stops.
                v[d] = self._last_position.get(d, 0.0) if m.mode == "position" else 0.0
            elif m.mode == "position":
                v[d] = (val - m.rest) / m.range
                self._last_position[d] = v[d]
            else:
                v[d] = val / m.rate
        return DofCommand(v["x"], v["y"], v["z"], v["s"], t_s=out.t_s)

    def leader_config(self, **overrides: object) -> LeaderConfig:
        """Leader DoF axes with the profile's modes, scaled so that a command of 1 is the largest
        displacement (position) or rate (velocity) shown during calibration."""
        axes = {}
        for d, name in zip(DOFS, ("x", "y", "z", "spread"), strict=True):
            m = self.profile.dofs[d]
            axes[name] = DofAxis(m.mode, m.range if m.mode == "position" else m.rate)
        return LeaderConfig(**axes, **overrides)  # type: ignore[arg-type]

    def batch(self, rec: Recording) -> dict[str, np.ndarray]:
        """The mapping over a whole recording, frame by frame as it would run live."""
        X = features(rec.track)[:, self.columns]
        rows = [self._step(float(t), x)[0] for t, x in zip(rec.track.t_s, X, strict=True)]
        return {d: np.array([r[d] for r in rows]) for d in self.models}


def lead_in(rec: Recording, min_s: float = 0.5) -> Recording | None:
    """The frames before the first maneuver (the swarm at rest), if there are ``min_s`` of them."""
    if not rec.maneuvers or len(rec) == 0:
        return None
    t = rec.track.t_s
    first = min(m.start_s for m in rec.maneuvers)
    rows = np.nonzero(t < first)[0]
    if len(rows) == 0 or t[rows[-1]] - t[0] < min_s:
        return None
    track = HandTrack.empty(len(rows))
    track.t_s[:] = t[rows]
    for h in track.present:
        track.present[h][:] = rec.track.present[h][rows]
        track.palm_mm[h][:] = rec.track.palm_mm[h][rows]
        track.quat_wxyz[h][:] = rec.track.quat_wxyz[h][rows]
        track.tips_mm[h][:] = rec.track.tips_mm[h][rows]
    return Recording(track, rec.target[rows], [], rec.source)


def predict_positions(profile: Profile, rec: Recording, smooth: bool = True, tare: bool = True) -> np.ndarray:
    """(n, 4) the DoF positions the profile commands over ``rec``.

    Position DoFs give their value (held through untracked frames); velocity DoFs integrate
    their rate from the target at each maneuver's start (0 through untracked frames), which is
    how ``gs profile evaluate`` compares a velocity DoF with the target it was shown. With
    ``tare``, the mapping is first re-centred on the recording's lead-in (when it has one), as
    a flight re-centres on the operator's pose before take-off.
    """
    mapper = ProfileMapper(profile, smooth)
    rest = lead_in(rec) if tare else None
    if rest is not None:
        mapper.tare(rest)
    outs = mapper.batch(rec)
    t = rec.track.t_s
    n = len(t)
    pred = np.tile([profile.dofs[d].rest for d in DOFS], (n, 1)).astype(float)
    segment = np.full(n, -1)
    for k, man in enumerate(rec.maneuvers):
        segment[(t >= man.start_s) & (t < man.end_s)] = k
    for j, d in enumerate(DOFS):
        if d not in outs:
            continue
        v = outs[d]
        if profile.dofs[d].mode == "position":
            ok = np.isfinite(v)
            if ok.any():
                idx = np.maximum.accumulate(np.where(ok, np.arange(n), 0))
                pred[:, j] = np.where(ok[idx], v[idx], profile.dofs[d].rest)
            continue
        rate = np.nan_to_num(v, nan=0.0)
        dt = np.diff(t, prepend=t[0]) if n else np.zeros(0)
        for k in range(len(rec.maneuvers)):
            rows = np.nonzero(segment == k)[0]
            if len(rows) == 0:
                continue
            start = rec.target[rows[0], j]
            step = np.concatenate([[0.0], (rate[rows][1:] + rate[rows][:-1]) / 2 * dt[rows][1:]])
            pred[rows, j] = (start if np.isfinite(start) else profile.dofs[d].rest) + np.cumsum(step)
    return pred


def maneuver_frames(rec: Recording, dof: str | None = None) -> np.ndarray:
    """(n,) the frames inside the recording's maneuvers (only those moving ``dof``, if given)."""
    t = rec.track.t_s
    inside = np.zeros(len(t), dtype=bool)
    for man in rec.maneuvers:
        if dof is None or man.dof == dof:
            inside |= (t >= man.start_s) & (t < man.end_s)
    return inside


def evaluate(profile: Profile, rec: Recording) -> dict[str, dict[str, float | str | bool]]:
    """Per DoF: R^2 between the recording's target and the profile's output position over the
    maneuver frames, with the target delayed by the profile's reaction lag (``r2``) and as
    recorded (``r2_raw``); and the output's scale against the delayed target (``scale``: its
    displacement from rest over the target's, least squares; 1 is the operator's own gain)."""
    pred = predict_positions(profile, rec)
    t = rec.track.t_s
    inside = maneuver_frames(rec)
    result: dict[str, dict[str, float | str | bool]] = {}
    for j, d in enumerate(DOFS):
        m = profile.dofs[d]
        y = rec.target[:, j]
        lagged = np.interp(t - m.lag_s, t, y) if len(t) else y
        ok = inside & np.isfinite(y)
        out, want = pred[ok, j] - m.rest, lagged[ok] - m.rest
        cross = float(out @ want)
        result[d] = {
            "mode": m.mode,
            "trusted": m.trusted,
            "r2": r2(lagged[ok], pred[ok, j]),
            "r2_raw": r2(y[ok], pred[ok, j]),
            "scale": float(out @ out) / cross if cross > 0 else float("nan"),
        }
    return result
