"""The study calibrates each synthetic subject as ``gs calibrate`` does, repeat included."""

from __future__ import annotations

import numpy as np

from groundstation.calibration.fit import fit
from groundstation.calibration.schedule import Schedule
from groundstation.calibration.study import calibrate, explain
from groundstation.hands.sources.synthetic import preset, record_session


def test_the_maneuvers_of_an_untrusted_dof_are_repeated_once_and_everything_fitted_again():
    subject = preset("two-hand-position", "hard", 120.0)  # as in the battery
    assert not fit(record_session(subject, Schedule(), 2))["s"].trusted  # this session's spread fails
    models, rec, _ = calibrate(subject, "default", 2, repeats=0)
    assert not models["s"].trusted and len(rec.maneuvers) == 8
    models, rec, _ = calibrate(subject, "default", 2)
    # The same session, then the spread's two maneuvers again on the same clock and operator.
    assert [m.name for m in rec.maneuvers[8:]] == ["expand", "contract"]
    assert rec.maneuvers[8].start_s > rec.maneuvers[7].end_s and np.all(np.diff(rec.track.t_s) >= 0)
    assert len(rec.target) == len(rec.track)
    assert models["s"].trusted and models["s"].mode == "position" and models["s"].features == ["both.palm_gap"]


def test_a_shortfall_is_taken_apart_into_calibration_scale_and_lost_frames():
    steady = preset("common").with_(dropout_per_s=0.0)
    e = explain(steady, "x", 3)
    assert e.r2_heldout >= 0.9 and e.r2_exact_calibration >= 0.9
    assert 0.85 <= e.scale <= 1.15 and e.untracked == 0.0
    # A tracker that loses the (only) hand for 0.3 s every other second: about 15% of the frames.
    lossy = steady.with_(dropout_per_s=0.5, dropout_s=0.3)
    e = explain(lossy, "x", 3)
    assert 0.07 <= e.untracked <= 0.25, e
    # A subject repeating exactly scores what the exact-repetition calibration does.
    exact = steady.with_(repeat_spread=0.0)
    a, b = explain(exact, "z", 3), explain(exact, "z", 3)
    assert a.r2_heldout == a.r2_exact_calibration == b.r2_heldout
