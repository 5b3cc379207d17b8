"""``gs bench filter``: what the One-Euro filter on live hand streams buys and costs.

A palm moving like an operator's (a 0.4 Hz sweep of +-80 mm, then holding still) with 9 Hz
physiological tremor and sensor noise at the tracker's rate goes through :class:`HandFilter`.
Jitter is the RMS of the output minus the clean motion while the hand holds still; lag is the
delay that best aligns the output with the clean motion while it sweeps (cross-correlation,
0.5 ms resolution); the cost is CPU time per frame.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from groundstation.bench.stats import Figure, table
from groundstation.hands.filter import HandFilter, HandFilterSettings
from groundstation.hands.frame import Hand, HandFrame
from groundstation.hands.sources.camera import CAMERA_FILTER
from groundstation.hands.sources.leap import DEFAULT_FILTER

DEFAULT_SIZES = (60, 90, 120)  # tracker rates, Hz
SETTINGS = {
    "off": None,
    "leap default (1.5 Hz, beta 0.01)": DEFAULT_FILTER,
    "camera default (1.0 Hz, beta 0.02)": CAMERA_FILTER,
}


def signal(rate_hz: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, clean x, measured x): 10 s sweeping, then 10 s still."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 20.0, 1.0 / rate_hz)
    clean = np.where(t < 10.0, 80.0 * np.sin(2 * np.pi * 0.4 * t), 0.0)
    tremor = 1.5 * np.sin(2 * np.pi * 9.0 * t + rng.uniform(0, 2 * np.pi))
    return t, clean, clean + tremor + rng.normal(scale=1.5, size=len(t))


def run_filter(settings: HandFilterSettings | None, t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, float]:
    f = HandFilter(settings) if settings is not None else None
    out = np.empty_like(x)
    tips = tuple((0.0, 0.0, -80.0) for _ in range(5))
    t0 = time.perf_counter()
    for k, (tk, xk) in enumerate(zip(t, x, strict=True)):
        frame = HandFrame(float(tk), Hand((float(xk), 200.0, 0.0), (1.0, 0.0, 0.0, 0.0), tips))
        if f is not None:
            frame = f(frame)
        assert frame.right is not None
        out[k] = frame.right.palm_mm[0]
    return out, (time.perf_counter() - t0) / len(t) * 1e6


def figures(settings: HandFilterSettings | None, rate_hz: float) -> dict[str, float]:
    t, clean, measured = signal(rate_hz)
    out, us = run_filter(settings, t, measured)
    still = t > 11.0
    jitter = float(np.sqrt(np.mean((out[still] - clean[still]) ** 2)))
    sweep = (t > 1.0) & (t < 9.5)
    lags = np.arange(0.0, 0.15, 0.0005)
    errs = [np.mean((np.interp(t[sweep] - lag, t, clean) - out[sweep]) ** 2) for lag in lags]
    return {"jitter_mm": jitter, "lag_ms": float(lags[int(np.argmin(errs))] * 1000), "us_per_frame": us}


def run(sizes: tuple[int, ...], seconds: float, repeat: int) -> tuple[str, dict[str, Any]]:
    del seconds
    rows, data = [], []
    for rate in sizes:
        for label, settings in SETTINGS.items():
            figures(settings, rate)  # warm-up
            runs = [figures(settings, rate) for _ in range(repeat)]
            fig = {k: Figure.of([r[k] for r in runs]) for k in runs[0]}
            rows.append([str(rate), label, f"{fig['jitter_mm'].median:.2f}", f"{fig['lag_ms'].median:.1f}",
                         f"{fig['us_per_frame'].median:.0f}"])  # fmt: skip
            data.append({"rate_hz": rate, "filter": label, **{k: v.as_dict() for k, v in fig.items()}})
    text = "One-Euro on a palm: 0.4 Hz +-80 mm sweep, 9 Hz 1.5 mm tremor, 1.5 mm noise\n"
    text += table(["rate Hz", "filter", "jitter mm (still)", "lag ms (sweeping)", "us/frame"], rows)
    return text, {"runs": data, "repeat": repeat}
