"""The One-Euro filter on hand geometry: how much jitter it removes and how much lag it adds."""

from __future__ import annotations

import numpy as np

from groundstation.bench.filter_bench import figures
from groundstation.hands.filter import HandFilter, HandFilterSettings
from groundstation.hands.frame import Hand, HandFrame


def test_tremor_jitter_cut_by_three_with_tens_of_milliseconds_of_lag():
    off = figures(None, 90.0)
    on = figures(HandFilterSettings(), 90.0)
    assert off["lag_ms"] <= 1.0 and off["jitter_mm"] > 1.5
    assert on["jitter_mm"] < off["jitter_mm"] / 3
    assert 5.0 < on["lag_ms"] < 40.0


def test_quaternion_sign_flips_do_not_tear_the_filter_and_a_lost_hand_restarts():
    f = HandFilter()
    tips = tuple((0.0, 0.0, -80.0) for _ in range(5))
    q = np.array([0.9, 0.1, 0.3, 0.3])
    q /= np.linalg.norm(q)
    outs = []
    for k in range(20):
        sign = 1.0 if k % 2 else -1.0  # the same rotation, alternately written as q and -q
        frame = f(HandFrame(k / 60, Hand((0.0, 200.0, 0.0), tuple(sign * q), tips)))
        assert frame.right is not None
        outs.append(np.array(frame.right.quat_wxyz))
    assert all(abs(abs(float(o @ q)) - 1.0) < 1e-9 for o in outs)
    assert f(HandFrame(1.0, None, None)).right is None
    back = f(HandFrame(1.1, Hand((50.0, 200.0, 0.0), tuple(q), tips)))
    assert back.right is not None and back.right.palm_mm[0] == 50.0  # no smoothing toward the old pose
