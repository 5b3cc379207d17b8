"""From a recording to the calibration's design data: features, integrals and targets per maneuver.

Only frames inside a maneuver take part. Short tracking gaps (up to ``MAX_GAP_S``) are bridged
by linear interpolation; longer ones stay missing and their frames are left out of a fit that
needs that hand. Integral features (the velocity-control candidates, prefixed ``int:``) restart
at every maneuver's start, as in the reference paper's Method; what is integrated is the
variable's deviation from a neutral value (the paper integrates the raw variable: neutral 0).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from groundstation.hands.features import FEATURE_NAMES, features
from groundstation.hands.recording import Recording

MAX_GAP_S = 0.3
NEUTRAL_WINDOW_S = 0.3  # the start pose of a maneuver: median of its first frames


class CalibrationDataError(ValueError):
    """A recording that holds nothing to calibrate from (no maneuvers, no hands, no targets)."""


@dataclass
class Dataset:
    t_s: np.ndarray  # (n,)
    X: np.ndarray  # (n, F) kinematic variables (FEATURE_NAMES)
    Y: np.ndarray  # (n, 4) swarm reference
    segment: np.ndarray  # (n,) maneuver index of each row
    maneuver_dofs: list[str]  # DoF of each maneuver
    neutral: np.ndarray  # (n_maneuvers, F) the start pose of each maneuver
    rate_hz: float

    @property
    def n_maneuvers(self) -> int:
        return len(self.maneuver_dofs)

    def deviations(self) -> np.ndarray:
        """(n, F) each variable minus its maneuver's start pose."""
        return self.X - self.neutral[self.segment]

    def integrals(self, neutral: np.ndarray | None = None, deadband: np.ndarray | None = None,
                  bridge: bool = False) -> np.ndarray:  # fmt: skip
        """(n, F) integral of each variable minus ``neutral`` (per maneuver, or the dataset's own
        start poses when None), restarting at each maneuver; missing samples add nothing, or with
        ``bridge`` the variable is interpolated across them (so a dropout does not bias the fit's
        gain). With ``deadband``, deviations are soft-thresholded first (:func:`soft_threshold`)."""
        out = np.zeros_like(self.X)
        for m in range(self.n_maneuvers):
            rows = np.nonzero(self.segment == m)[0]
            if len(rows) == 0:
                continue
            base = self.neutral[m] if neutral is None else neutral
            x = self.X[rows]
            if bridge:
                x = np.column_stack([_fill(self.t_s[rows], x[:, i]) for i in range(x.shape[1])])
            dev = np.nan_to_num(x - base, nan=0.0)
            if deadband is not None:
                dev = soft_threshold(dev, deadband)
            dt = np.diff(self.t_s[rows], prepend=self.t_s[rows[0]])
            # Trapezoid from the maneuver's first sample.
            mid = np.vstack([np.zeros((1, dev.shape[1])), (dev[1:] + dev[:-1]) / 2])
            out[rows] = np.cumsum(mid * dt[:, None], axis=0)
        return out


def _fill(t: np.ndarray, col: np.ndarray) -> np.ndarray:
    ok = np.isfinite(col)
    if ok.all() or not ok.any():
        return col
    return np.interp(t, t[ok], col[ok])


def soft_threshold(dev: np.ndarray, deadband: np.ndarray) -> np.ndarray:
    """Deviations within +-deadband count as 0; beyond it they grow from 0 (no step at the edge)."""
    return np.sign(dev) * np.maximum(np.abs(dev) - deadband, 0.0)


def _bridge_gaps(t: np.ndarray, col: np.ndarray) -> np.ndarray:
    ok = np.isfinite(col)
    if ok.all() or ok.sum() < 2:
        return col
    tv = t[ok]
    filled = np.interp(t, tv, col[ok])
    nxt = np.searchsorted(tv, t)
    gap = tv[np.clip(nxt, 0, len(tv) - 1)] - tv[np.clip(nxt - 1, 0, len(tv) - 1)]
    filled[(~ok) & ((gap > MAX_GAP_S) | (nxt == 0) | (nxt == len(tv)))] = np.nan
    return filled


def build(rec: Recording, grid_hz: float | None = None) -> Dataset:
    """The calibration data of ``rec``; with ``grid_hz``, resampled on a uniform grid per maneuver
    (so that the fit does not depend on the sensor's rate or its timestamp jitter)."""
    if not rec.maneuvers:
        raise CalibrationDataError("the recording has no maneuvers (a flight recording cannot be calibrated from)")
    if len(rec) < 2:
        raise CalibrationDataError("the recording has fewer than two frames")
    t = rec.track.t_s
    X = features(rec.track)
    X = np.column_stack([_bridge_gaps(t, X[:, i]) for i in range(X.shape[1])])
    Y = rec.target
    rows_t, rows_x, rows_y, seg = [], [], [], []
    for m, man in enumerate(rec.maneuvers):
        if grid_hz:
            tt = np.arange(man.start_s, man.end_s, 1.0 / grid_hz)
            tt = tt[(tt >= t[0]) & (tt <= t[-1])]
            if len(tt) == 0:
                continue
            idx = np.clip(np.searchsorted(t, tt), 1, len(t) - 1)
            # Nearest-neighbour gaps decide missingness; values are interpolated linearly.
            xs = np.column_stack([_resample(t, X[:, i], tt, idx) for i in range(X.shape[1])])
            ys = np.column_stack([_resample(t, Y[:, k], tt, idx) for k in range(4)])
        else:
            sel = (t >= man.start_s) & (t < man.end_s)
            tt, xs, ys = t[sel], X[sel], Y[sel]
        keep = np.isfinite(ys).all(axis=1)
        rows_t.append(tt[keep])
        rows_x.append(xs[keep])
        rows_y.append(ys[keep])
        seg.append(np.full(int(keep.sum()), m))
    if not rows_t or sum(len(r) for r in rows_t) < 10:
        raise CalibrationDataError("no frames with a target inside the maneuvers")
    ts, Xs, Ys, segs = (np.concatenate(a) for a in (rows_t, rows_x, rows_y, seg))
    if np.isnan(Xs).all(axis=0).all():
        raise CalibrationDataError("no hand is tracked during the maneuvers")
    neutral = np.full((len(rec.maneuvers), len(FEATURE_NAMES)), np.nan)
    for m in range(len(rec.maneuvers)):
        rows = segs == m
        if rows.any():
            first = rows & (ts < ts[rows][0] + NEUTRAL_WINDOW_S)
            neutral[m] = nanmedian(Xs[first])
    neutral = np.where(np.isnan(neutral), nanmedian(Xs), neutral)
    rate = grid_hz or rec.rate_hz
    dofs = [m.dof for m in rec.maneuvers]
    # Maneuvers with no frames keep their index (so segment numbers match the recording) but no rows.
    return Dataset(ts, Xs, Ys, segs.astype(int), dofs, neutral, float(rate))


def nanmedian(a: np.ndarray) -> np.ndarray:
    """Column medians ignoring NaN; NaN for a column with no value (without numpy's warning)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmedian(a, axis=0)


def _resample(t: np.ndarray, col: np.ndarray, tt: np.ndarray, idx: np.ndarray) -> np.ndarray:
    ok = np.isfinite(col)
    if ok.sum() < 2:
        return np.full(len(tt), np.nan)
    out = np.interp(tt, t[ok], col[ok])
    near = np.where(np.abs(t[idx] - tt) < np.abs(t[idx - 1] - tt), idx, idx - 1)
    out[~ok[near]] = np.nan
    return out
