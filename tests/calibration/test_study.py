"""The study calibrates each synthetic subject as ``gs calibrate`` does, repeat included."""

from __future__ import annotations

import numpy as np

from groundstation.calibration.fit import fit
from groundstation.calibration.schedule import Schedule
from groundstation.calibration.study import calibrate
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
