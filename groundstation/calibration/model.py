"""A fitted DoF mapping and the linear algebra both calibration methods share.

A :class:`DofModel` is linear in z-scored variables. In position mode it gives the DoF's value:
``intercept + sum(w * (x - mean) / std)``. In velocity mode its variables are integrals
(``int:NAME``) and it gives the DoF's rate, the time derivative of the same expression:
``sum(w * (x - neutral) / std)``, where ``neutral`` is the pose whose integral is zero (with
the deviation soft-thresholded by a dead band, when the model has one).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class DofModel:
    dof: str
    mode: str  # position | velocity
    features: list[str]  # ranked; velocity-mode names carry the int: prefix
    weights: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    intercept: float
    neutral: np.ndarray  # raw value of each base variable at which a velocity DoF's rate is 0
    ridge: float
    deadband: np.ndarray | None = None  # velocity mode: deviations from neutral within it give no rate
    lag_s: float = 0.0
    rest: float = 0.0  # the DoF's value at rest during calibration
    range: float = 1.0  # largest displacement from rest shown during calibration
    rate: float = 1.0  # largest rate shown during calibration
    hands: list[str] = field(default_factory=list)  # the hands the operator uses for this DoF
    quality: dict[str, float] = field(default_factory=dict)
    trusted: bool = True
    warnings: list[str] = field(default_factory=list)
    ranking: list[tuple[str, float]] = field(default_factory=list)
    # A DoF mapped from both hands: the mapping from one hand alone (keyed by that hand), for the
    # frames that lose the other. Same DoF, same mode.
    fallback: dict[str, DofModel] = field(default_factory=dict)

    @property
    def base_features(self) -> list[str]:
        return [f.removeprefix("int:") for f in self.features]

    def position(self, x: np.ndarray) -> np.ndarray:
        """Position mode: (n, k) raw variables -> (n,) DoF value."""
        return self.intercept + ((x - self.mean) / self.std) @ self.weights

    def velocity(self, x: np.ndarray, neutral: np.ndarray | None = None) -> np.ndarray:
        """Velocity mode: (n, k) raw base variables -> (n,) DoF rate."""
        dev = x - (self.neutral if neutral is None else neutral)
        if self.deadband is not None:
            dev = np.sign(dev) * np.maximum(np.abs(dev) - self.deadband, 0.0)
        return (dev / self.std) @ self.weights


def zscore(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    mean = np.nanmean(a, axis=0)
    std = np.nanstd(a, axis=0)
    std = np.where(std > 1e-9, std, 1.0)
    return (a - mean) / std, mean, std


def ridge_bic(Z: np.ndarray, y: np.ndarray, n_eff: float | None = None,
              grid: np.ndarray | None = None) -> tuple[np.ndarray, float, float, float]:  # fmt: skip
    """Ridge regression on z-scored ``Z`` with the ridge parameter that minimises BIC.

    BIC = n ln(RSS/n) + df ln(n), with the effective degrees of freedom of ridge from the SVD of
    the centred design, df = sum d_i^2 / (d_i^2 + lambda) (Hastie, Tibshirani & Friedman, ESL
    eq. 3.50). ``n_eff`` replaces n where samples are autocorrelated. Returns (weights on ``Z``,
    intercept, lambda, df).
    """
    n = len(y)
    n_b = float(n if n_eff is None else max(n_eff, 2.0))
    zm, ym = Z.mean(axis=0), y.mean()
    U, d, Vt = np.linalg.svd(Z - zm, full_matrices=False)
    uy = U.T @ (y - ym)
    resid0 = float(np.sum((y - ym) ** 2) - np.sum(uy**2))
    lambdas = grid if grid is not None else np.concatenate([[0.0], np.logspace(-4, 2, 25) * n])
    best = (np.inf, 0.0, 0.0)
    for lam in lambdas:
        shrink = d**2 / (d**2 + lam) if lam > 0 else np.ones_like(d)
        rss = resid0 + float(np.sum(((1 - shrink) * uy) ** 2))
        df = float(shrink.sum())
        bic = n_b * np.log(max(rss, 1e-300) / n) + df * np.log(n_b)
        if bic < best[0] - 1e-9:
            best = (bic, float(lam), df)
    _, lam, df = best
    coef = Vt.T @ ((d / (d**2 + lam)) * uy) if len(d) else np.zeros(Z.shape[1])
    return coef, float(ym - zm @ coef), lam, df


def r2(y: np.ndarray, pred: np.ndarray) -> float:
    """Coefficient of determination; NaN when ``y`` does not vary (or is empty)."""
    ss = float(np.sum((y - y.mean()) ** 2)) if len(y) else 0.0
    return 1.0 - float(np.sum((y - pred) ** 2)) / ss if ss > 0 else float("nan")


def lag1_autocorrelation(r: np.ndarray) -> float:
    r = r - r.mean()
    den = float(r @ r)
    return float(r[1:] @ r[:-1]) / den if den > 0 else 0.0
