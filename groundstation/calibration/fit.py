"""The calibration fit: from an imitation recording to one linear mapping per swarm DoF.

Two methods, both over the same candidates (every kinematic variable and its integral):

``paper`` follows the reference paper's Method literally: integrals of the raw variables,
z-scoring, Pearson alpha against each DoF, quality lambda = alpha * SNR^k with k = 2, the first
M variables whose normalised lambda sum reaches tau = 0.7, and ridge regression with the ridge
parameter chosen by BIC. The paper leaves SNR undefined; here it is the variance of the signal
smoothed over 0.2 s over the variance of what smoothing removes. The paper lets a DoF's mode
follow the selected variables; here it is the mode of the top-ranked one, and only variables of
that mode are kept, so that the DoF runs as pure position or pure velocity control.

``default`` keeps that structure and fixes what makes the literal reading fragile (each
deviation is measured by ``tools/calibration_study.py``; the README has the table):

1. The operator's reaction lag is estimated (0 to 0.8 s) and the target shifted by it before
   anything is scored: people follow the display a few hundred milliseconds late.
2. Integrals are of the deviation from each maneuver's start pose, not of the raw variable,
   so a hand's posture offset does not integrate into a ramp that correlates with anything.
3. No SNR weighting: integrals are smooth, so SNR^2 ranks them above every position variable
   whatever the operator did. Candidates are scored instead by how well they predict a
   maneuver they were not fitted on (leave-one-maneuver-out cross-validated R^2), which also
   rejects an idle hand's drift and cross-talk between axes.
4. Selection runs per family (palm position, palm rotation, fingers; any hand, plus the
   two-hand variables) and per mode. It first decides which hands take part (a hand whose best
   variable alone predicts held-out maneuvers), then greedily adds their variables while
   held-out R^2 improves by at least ``MIN_GAIN_R2``; the best family/mode wins, preferring
   position control and fewer variables on a near tie.
5. BIC uses an effective sample size n (1 - rho) / (1 + rho), rho the lag-1 autocorrelation of
   the residuals, since neighbouring samples of a slow hand motion are far from independent.
6. Velocity control gets a dead band: deviations from the neutral pose smaller than 10% of the
   variable's range in the session (its 98th percentile) give no rate, so the slow drift of a
   resting hand neither integrates into the fit nor moves the swarm in flight.
7. Everything is resampled on a uniform 30 Hz grid per maneuver first, so the result does not
   depend on the sensor's rate or its timestamp jitter.

8. A DoF the operator moves with both hands also gets a mapping from each hand alone (one that
   its mapping does not need by itself), selected and fitted the same way over that hand's
   variables in the DoF's mode, and kept when its held-out R^2 reaches ``FALLBACK_R2``. At
   runtime it carries the DoF through frames that lose a hand the mapping needs, which would
   otherwise hold it (trackers often lose one hand for a fraction of a second).

A DoF whose held-out R^2 stays below ``TRUST_R2`` is marked untrusted with a warning.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import uniform_filter1d

from groundstation.calibration.dataset import Dataset, build
from groundstation.calibration.model import DofModel, lag1_autocorrelation, r2, ridge_bic, zscore
from groundstation.calibration.schedule import DOF_INDEX
from groundstation.hands.features import FEATURE_NAMES, family
from groundstation.hands.recording import Recording

DOFS = ("x", "y", "z", "s")
METHODS = ("default", "paper")
TAU = 0.7  # the paper's selection threshold
SNR_K = 2  # the paper's exponent
MAX_MISSING = 0.2  # a variable missing in more of the calibration frames is not a candidate
GRID_HZ = 30.0
LAGS_S = np.arange(0.0, 0.8001, 1 / GRID_HZ)
MAX_FEATURES = 4
MIN_GAIN_R2 = 0.02
TIE_R2 = 0.01
TRUST_R2 = 0.6
FALLBACK_R2 = 0.8
DEADBAND_FRACTION = 0.1
PARTICIPATE_R2 = 0.5
PARTICIPATE_SHARE = 0.6
TWO_HAND_MARGIN_R2 = 0.05
OWN_CORR = 0.8
KINDS = ("palm_position", "palm_rotation", "fingers")
INT_NAMES = [f"int:{n}" for n in FEATURE_NAMES]


@dataclass(frozen=True)
class Options:
    """The default method's deviations from the paper, each of which can be switched off to
    measure it (``tools/calibration_study.py --ablations``)."""

    lag: bool = True  # 1. estimate and compensate the operator's reaction lag
    start_pose_integrals: bool = True  # 2. integrate deviations from each maneuver's start pose
    hands_first: bool = True  # 4. decide the hands taking part before selecting variables
    effective_n: bool = True  # 5. BIC with the autocorrelation-corrected sample size
    deadband: bool = True  # 6. a dead band around the neutral pose for velocity control
    grid: bool = True  # 7. resample on a uniform 30 Hz grid
    bridge: bool = True  # integrals interpolate across dropouts in the fit
    neutral_tracking: bool = True  # at runtime, a velocity DoF's neutral follows a resting hand
    rest_tracking: bool = True  # at runtime, a position DoF near its rest is followed back to it
    fallback: bool = True  # 8. a two-hand DoF gets a one-hand mapping for frames that lose a hand


def fit(rec: Recording, method: str = "default", options: Options | None = None) -> dict[str, DofModel]:
    if method == "paper":
        return fit_paper(rec)
    if method == "default":
        return fit_default(rec, options or Options())
    raise ValueError(f"unknown method {method!r}: expected one of {', '.join(METHODS)}")


def _dof_stats(ds: Dataset, j: int, dof: str) -> tuple[float, float, float]:
    starts = [ds.Y[ds.segment == m][0, j] for m in range(ds.n_maneuvers) if (ds.segment == m).any()]
    rest = float(np.median(starts)) if starts else 0.0
    y = ds.Y[:, j]
    rng = float(np.max(np.abs(y - rest))) if len(y) else 0.0
    rate = 0.0
    for m in range(ds.n_maneuvers):
        rows = ds.segment == m
        dt, dy = np.diff(ds.t_s[rows]), np.diff(ds.Y[rows, j])
        ok = dt > 1e-4
        if ok.any():
            rate = max(rate, float(np.max(np.abs(dy[ok] / dt[ok]))))
    return rest, max(rng, 1e-6), max(rate, 1e-6)


def _hands_lost(ds: Dataset) -> dict[str, DofModel] | None:
    """Every DoF untrusted when no variable is tracked in enough of the maneuver frames."""
    if (np.isnan(ds.X).mean(axis=0) <= MAX_MISSING).any():
        return None
    why = (f"no hand variable was tracked in {1 - MAX_MISSING:.0%} of the maneuver frames: "
           "repeat the session with the hands in the sensor's view")  # fmt: skip
    return {dof: _untrusted(dof, *_dof_stats(ds, DOF_INDEX[dof], dof), why) for dof in DOFS}


# ----------------------------------------------------------------------------- paper


def fit_paper(rec: Recording) -> dict[str, DofModel]:
    ds = build(rec)
    lost = _hands_lost(ds)
    if lost is not None:
        return lost
    C = np.hstack([ds.X, ds.integrals(neutral=np.zeros(len(FEATURE_NAMES)))])
    names = FEATURE_NAMES + INT_NAMES
    usable = np.nonzero(np.isnan(C).mean(axis=0) <= MAX_MISSING)[0]
    rows = np.isfinite(C[:, usable]).all(axis=1)
    Z, mean, std = zscore(C[rows][:, usable])
    width = max(3, round(0.2 * ds.rate_hz))
    smooth = uniform_filter1d(Z, size=width, axis=0, mode="nearest")
    snr = smooth.var(axis=0) / np.maximum((Z - smooth).var(axis=0), 1e-12)
    models = {}
    for dof in DOFS:
        j = DOF_INDEX[dof]
        y = ds.Y[rows, j]
        rest, rng, rate = _dof_stats(ds, j, dof)
        if y.std() < 1e-9:
            models[dof] = _untrusted(dof, rest, rng, rate, "no maneuver moved this DoF")
            continue
        alpha = np.abs(((Z - Z.mean(0)) * (y - y.mean())[:, None]).mean(0) / (Z.std(0) * y.std()))
        lam = alpha * snr**SNR_K
        lam = lam / lam.sum()
        order = np.argsort(-lam)
        selected = select_tau(lam, TAU)
        velocity = names[usable[selected[0]]].startswith("int:")
        keep = [k for k in selected if names[usable[k]].startswith("int:") == velocity]
        coef, intercept, ridge, df = ridge_bic(Z[:, keep], y)
        pred = intercept + Z[:, keep] @ coef
        cols = usable[keep]
        models[dof] = DofModel(
            dof=dof, mode="velocity" if velocity else "position", features=[names[c] for c in cols],
            weights=coef, mean=mean[keep], std=std[keep], intercept=intercept,
            neutral=np.zeros(len(keep)), ridge=ridge, rest=rest, range=rng, rate=rate,
            quality={"r2_fit": r2(y, pred), "df": df, "n": float(len(y))},
            ranking=[(names[usable[k]], float(lam[k])) for k in order[:5]],
        )  # fmt: skip
    return models


def select_tau(lam: np.ndarray, tau: float = TAU) -> np.ndarray:
    """The paper's rule: rank by normalised lambda, keep the first M whose sum reaches ``tau``."""
    lam = np.asarray(lam, dtype=float)
    order = np.argsort(-lam, kind="stable")
    total = np.cumsum(lam[order] / lam.sum())
    m = int(np.searchsorted(total, tau - 1e-12) + 1)
    return order[: min(m, len(order))]


def _untrusted(dof: str, rest: float, rng: float, rate: float, why: str) -> DofModel:
    return DofModel(dof, "position", [], np.zeros(0), np.zeros(0), np.ones(0), rest, np.zeros(0), 0.0,
                    rest=rest, range=rng, rate=rate, trusted=False, warnings=[why])  # fmt: skip


# --------------------------------------------------------------------------- default


def shift_targets(ds: Dataset, lag_s: float) -> np.ndarray:
    """(n, 4) the target ``lag_s`` earlier than each row, within its maneuver."""
    out = ds.Y.copy()
    if lag_s <= 0:
        return out
    for m in range(ds.n_maneuvers):
        rows = np.nonzero(ds.segment == m)[0]
        if len(rows) < 2:
            continue
        t = ds.t_s[rows]
        for k in range(4):
            out[rows, k] = np.interp(t - lag_s, t, ds.Y[rows, k])
    return out


def estimate_lag(ds: Dataset, C: np.ndarray) -> float:
    """The reaction lag that makes the best single candidate of each DoF correlate most."""
    filled = np.where(np.isnan(C), np.nanmean(C, axis=0), C)
    Zc = filled - filled.mean(0)
    Zc /= np.maximum(np.linalg.norm(Zc, axis=0), 1e-12)
    moved = [DOF_INDEX[d] for d in DOFS if d in ds.maneuver_dofs]
    scores = []
    for lag in LAGS_S:
        Y = shift_targets(ds, float(lag))[:, moved]
        Yc = Y - Y.mean(0)
        Yc /= np.maximum(np.linalg.norm(Yc, axis=0), 1e-12)
        corr = Zc.T @ Yc  # (features, dofs)
        scores.append(float(np.mean(np.max(corr**2, axis=0))))
    return float(LAGS_S[int(np.argmax(scores))])


class _CvGroup:
    """Leave-one-maneuver-out ridge fits over one candidate group, from per-fold Gram matrices."""

    def __init__(self, Z: np.ndarray, y: np.ndarray, folds: np.ndarray) -> None:
        A = np.hstack([np.ones((len(y), 1)), Z])
        self.fold_ids = np.unique(folds)
        self.G = np.stack([A[folds == f].T @ A[folds == f] for f in self.fold_ids])
        self.b = np.stack([A[folds == f].T @ y[folds == f] for f in self.fold_ids])
        self.yy = np.array([y[folds == f] @ y[folds == f] for f in self.fold_ids])
        self.Gt, self.bt = self.G.sum(0), self.b.sum(0)
        self.sst = float(np.sum((y - y.mean()) ** 2))
        self.n = len(y)

    def score(self, cols: list[int]) -> float:
        s = [0] + [c + 1 for c in cols]
        pen = np.eye(len(s)) * 0.01 * self.n
        pen[0, 0] = 0.0
        sse = 0.0
        for f in range(len(self.fold_ids)):
            G = self.Gt[np.ix_(s, s)] - self.G[f][np.ix_(s, s)]
            b = self.bt[s] - self.b[f][s]
            try:
                w = np.linalg.solve(G + pen, b)
            except np.linalg.LinAlgError:
                return -np.inf
            Gf = self.G[f][np.ix_(s, s)]
            sse += float(self.yy[f] - 2 * w @ self.b[f][s] + w @ Gf @ w)
        return 1.0 - sse / self.sst if self.sst > 0 else -np.inf

    def greedy(self, candidates: list[int], seed: list[int] | None = None) -> tuple[list[int], float]:
        chosen: list[int] = list(seed or [])
        best = self.score(chosen) if chosen else -np.inf
        for _ in range(MAX_FEATURES):
            trials = [(self.score([*chosen, c]), c) for c in candidates if c not in chosen]
            if not trials:
                break
            score, c = max(trials)
            if score < best + MIN_GAIN_R2:
                break
            chosen.append(c)
            best = score
        return chosen, best


def _select(group: _CvGroup, hand_of: list[str], singles: list[float],
            own: np.ndarray) -> tuple[list[int], float, frozenset[str]]:  # fmt: skip
    """Which hands the operator uses for this DoF, then which of their variables.

    A hand takes part when its best variable alone predicts held-out maneuvers (R^2 at least
    ``PARTICIPATE_R2`` and ``PARTICIPATE_SHARE`` of the best hand's), and both do when a two-hand
    variable predicts clearly better than either hand alone: the gap between the palms, or their
    mean when each hand has a variable following the DoF through its own maneuvers (``own``, the
    |correlation| of each variable with the target there, at least ``OWN_CORR``); the greedy search then
    runs over that hand's (or both hands' and the two-hand) variables only, starting from the
    best two-hand variable for a two-handed strategy when it is within ``TIE_R2`` of the best.
    """
    best = {h: max((sc for sc, hh in zip(singles, hand_of, strict=True) if hh == h), default=-np.inf)
            for h in ("right", "left")}  # fmt: skip
    top = max(best.values())
    hands = {h for h, sc in best.items() if sc >= max(PARTICIPATE_R2, PARTICIPATE_SHARE * top)}
    moving = {h for h in ("right", "left") if any(o >= OWN_CORR for o, hh in zip(own, hand_of, strict=True) if hh == h)}
    two_kinds = ("both", "pair") if moving == {"right", "left"} else ("pair",)
    two_hand = max((sc for sc, hh in zip(singles, hand_of, strict=True) if hh in two_kinds), default=-np.inf)
    if two_hand >= PARTICIPATE_R2 and two_hand > top + TWO_HAND_MARGIN_R2:
        # Only the two hands together carry it: the gap between the palms, or their mean where
        # each hand alone also moves for another DoF (the palms part along x to spread).
        hands = {"right", "left"}
    if not hands:
        hands = {max(best, key=lambda h: best[h])}
    two = len(hands) == 2
    allowed = [k for k, h in enumerate(hand_of) if h in hands or (two and h in ("both", "pair"))]
    seed: list[int] = []
    if two:
        # Both hands do the same thing: their two-hand variable (the mean of the palms, or the
        # gap between them) is the natural single regressor, and keeps working when one drops.
        both = [k for k in allowed if hand_of[k] in ("both", "pair")]
        best_any = max(singles[k] for k in allowed)
        if both and max(singles[k] for k in both) >= best_any - TIE_R2:
            seed = [max(both, key=lambda k: singles[k])]
    chosen, score = group.greedy(allowed, seed)
    return chosen, score, frozenset(hands)


def _own_corr(Z: np.ndarray, y: np.ndarray, own: np.ndarray) -> np.ndarray:
    """|Pearson correlation| of each column with ``y`` over the rows of the DoF's own maneuvers."""
    if own.sum() < 3:
        return np.zeros(Z.shape[1])
    zc = Z[own] - Z[own].mean(0)
    yc = y[own] - y[own].mean()
    den = np.linalg.norm(zc, axis=0) * np.linalg.norm(yc)
    return np.abs(zc.T @ yc) / np.maximum(den, 1e-12)


def _columns(usable: np.ndarray, names: list[str], kind: str, velocity: bool, hand: str | None = None) -> list[int]:
    """The usable candidates of one family kind (of one hand, or any) in one mode: integrals
    (``int:``) for velocity control, the variables themselves for position control."""
    return [int(c) for c in usable if family(names[c])[1] == kind and names[c].startswith("int:") == velocity
            and (hand is None or family(names[c])[0] == hand)]  # fmt: skip


def _hand(name: str) -> str:
    """right, left, both (the palms' mean) or pair (the gap between the palms)."""
    return "pair" if name.endswith("palm_gap") else family(name)[0]


def _one_hand(C: np.ndarray, y: np.ndarray, folds: np.ndarray, names: list[str], usable: np.ndarray,
              hand: str, velocity: bool) -> tuple[float, list[int]]:  # fmt: skip
    """The best mapping of a DoF from ``hand`` alone, in the DoF's mode: (held-out R^2, columns)."""
    best: tuple[float, list[int]] = (-np.inf, [])
    for kind in KINDS:
        cols = _columns(usable, names, kind, velocity, hand)
        rows = np.isfinite(C[:, cols]).all(axis=1)
        if len(cols) == 0 or rows.sum() < 20:
            continue
        Z, _, _ = zscore(C[rows][:, cols])
        chosen, score = _CvGroup(Z, y[rows], folds[rows]).greedy(list(range(len(cols))))
        if chosen and score > best[0]:
            best = (score, [cols[k] for k in chosen])
    return best


def _hands_of(h: str) -> tuple[str, ...]:
    return ("right", "left") if h in ("both", "pair") else (h,)


def _folds(ds: Dataset, dof: str) -> np.ndarray:
    """Maneuvers as folds; a DoF moved by a single maneuver gets it split in two halves."""
    folds = ds.segment.copy()
    own = [m for m in range(ds.n_maneuvers) if ds.maneuver_dofs[m] == dof and (ds.segment == m).any()]
    if len(own) == 1:
        rows = np.nonzero(ds.segment == own[0])[0]
        folds[rows[len(rows) // 2 :]] = ds.n_maneuvers
    return folds


@dataclass(frozen=True)
class _Fixed:
    """What a DoF's final fit shares between its mapping and its one-hand fallbacks."""

    C: np.ndarray  # (n, 2F) candidates
    y: np.ndarray  # (n,) the DoF's lag-shifted target
    names: list[str]
    neutral: np.ndarray  # (F,) the mean start pose
    deadband: np.ndarray | None
    lag_s: float
    effective_n: bool
    dof: str
    velocity: bool
    stats: tuple[float, float, float]  # the DoF's rest, range and rate


def _final(f: _Fixed, cols: list[int], cv: float, hands: frozenset[str], extra: dict[str, float]) -> DofModel:
    """The BIC ridge fit of ``cols`` on every row where they are tracked."""
    rows = np.isfinite(f.C[:, cols]).all(axis=1)
    Z, mean, std = zscore(f.C[rows][:, cols])
    y = f.y[rows]
    coef0, b0, _, _ = ridge_bic(Z, y, grid=np.array([0.0]))
    rho = min(max(lag1_autocorrelation(y - b0 - Z @ coef0), 0.0), 0.99)
    n_eff = len(y) * (1 - rho) / (1 + rho) if f.effective_n else float(len(y))
    coef, intercept, ridge, df = ridge_bic(Z, y, n_eff=n_eff)
    base = [c % len(FEATURE_NAMES) for c in cols]
    rest, rng, rate = f.stats
    return DofModel(
        dof=f.dof, mode="velocity" if f.velocity else "position", features=[f.names[c] for c in cols],
        weights=coef, mean=mean, std=std, intercept=intercept,
        neutral=f.neutral[base] if f.velocity else np.zeros(len(base)), ridge=ridge, lag_s=f.lag_s,
        deadband=f.deadband[base] if f.velocity and f.deadband is not None else None,
        rest=rest, range=rng, rate=rate, hands=sorted(hands),
        quality={"r2_fit": r2(y, intercept + Z @ coef), "r2_cv": float(cv), **extra,
                 "df": df, "n": float(len(y)), "n_eff": n_eff},
    )  # fmt: skip


def fit_default(rec: Recording, options: Options | None = None) -> dict[str, DofModel]:
    opt = options or Options()
    ds = build(rec, GRID_HZ if opt.grid else None)
    lost = _hands_lost(ds)
    if lost is not None:
        return lost
    zero = None if opt.start_pose_integrals else np.zeros(len(FEATURE_NAMES))
    deadband = None
    if opt.deadband and opt.start_pose_integrals:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            deadband = DEADBAND_FRACTION * np.nan_to_num(np.nanpercentile(np.abs(ds.deviations()), 98, axis=0))
    C = np.hstack([ds.X, ds.integrals(neutral=zero, deadband=deadband, bridge=opt.bridge)])
    names = FEATURE_NAMES + INT_NAMES
    usable = np.nonzero(np.isnan(ds.X).mean(axis=0) <= MAX_MISSING)[0]
    usable = np.concatenate([usable, usable + len(FEATURE_NAMES)])
    lag = estimate_lag(ds, C[:, usable]) if opt.lag else 0.0
    Y = shift_targets(ds, lag)
    neutral = np.nanmean(ds.neutral, axis=0) if opt.start_pose_integrals else np.zeros(len(FEATURE_NAMES))
    models = {}
    for dof in DOFS:
        j = DOF_INDEX[dof]
        rest, rng, rate = _dof_stats(ds, j, dof)
        if dof not in ds.maneuver_dofs or Y[:, j].std() < 1e-9:
            models[dof] = _untrusted(dof, rest, rng, rate, "no maneuver moved this DoF")
            continue
        folds = _folds(ds, dof)
        own = np.isin(ds.segment, [m for m in range(ds.n_maneuvers) if ds.maneuver_dofs[m] == dof])
        results = []
        single: list[tuple[float, str]] = []
        for kind in KINDS:
            for velocity in (False, True):
                cols = _columns(usable, names, kind, velocity)
                rows = np.isfinite(C[:, cols]).all(axis=1)
                if len(cols) == 0 or rows.sum() < 20:
                    continue
                Z, _, _ = zscore(C[rows][:, cols])
                group = _CvGroup(Z, Y[rows, j], folds[rows])
                singles = [group.score([k]) for k in range(len(cols))]
                hand_of = [_hand(names[c]) for c in cols]
                if opt.hands_first:
                    chosen, score, hands = _select(group, hand_of, singles, _own_corr(Z, Y[rows, j], own[rows]))
                else:
                    chosen, score = group.greedy(list(range(len(cols))))
                    hands = frozenset(h for k in chosen for h in _hands_of(hand_of[k]))
                single += [(sc, names[c]) for sc, c in zip(singles, cols, strict=True)]
                results.append((score, velocity, [cols[k] for k in chosen], hands))
        if not results:
            models[dof] = _untrusted(dof, rest, rng, rate, "too few frames with the hands tracked")
            continue
        best = max(r[0] for r in results)
        near = [r for r in results if r[0] >= best - TIE_R2]
        score, velocity, chosen_cols, hands = min(near, key=lambda r: (r[1], len(r[2]), -r[0]))
        other = max((r[0] for r in results if r[1] != velocity), default=float("nan"))
        fixed = _Fixed(C, Y[:, j], names, neutral, deadband, lag, opt.effective_n, dof, velocity, (rest, rng, rate))
        model = _final(fixed, chosen_cols, score, hands, {"r2_cv_other_mode": other})
        model.ranking = [(n, float(s)) for s, n in sorted(single, reverse=True)[:5]]
        if opt.fallback and score >= TRUST_R2:
            # A DoF moved with both hands: from each hand h, the mapping for the frames that lose
            # the other, unless h alone is all the mapping needs (losing the other then stops nothing).
            needs = {h for c in chosen_cols for h in _hands_of(_hand(names[c]))}
            uses = needs | hands
            for h in sorted(uses) if len(uses) == 2 else ():
                if needs <= {h}:
                    continue
                cv, one = _one_hand(C, Y[:, j], folds, names, usable, h, velocity)
                if cv >= FALLBACK_R2:
                    model.fallback[h] = _final(fixed, one, cv, frozenset({h}), {})
        if score < TRUST_R2:
            model.trusted = False
            model.warnings.append(
                f"no trustworthy mapping: held-out R² {score:.2f} < {TRUST_R2}; repeat the {dof} maneuvers"
            )
        models[dof] = model
    return models
