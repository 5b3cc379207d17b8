"""The imitation session: frames stamped with what was shown, repeats, and nothing half-written."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from groundstation.calibration.fit import fit
from groundstation.calibration.schedule import Schedule
from groundstation.calibration.session import Progress, Session, SyntheticSource
from groundstation.hands.recording import read_recording
from groundstation.hands.sources.synthetic import PRESETS, Subject


def test_schedule_fits_two_minutes_and_starts_and_ends_each_maneuver_at_rest():
    s = Schedule()
    assert s.duration_s <= 120.0 and len(s.maneuvers) == 8
    for m in s.maneuvers:
        pos, vel = s.target(np.array([m.start_s, m.end_s - 1e-9]))
        assert np.allclose(pos, s.rest()) and np.allclose(vel, 0.0)
    t = np.arange(0.0, s.duration_s, 0.001)
    pos, vel = s.target(t)
    assert np.allclose(np.cumsum(vel, axis=0) * 0.001 + s.rest(), pos, atol=0.01)  # the rate is the derivative
    assert pos[:, 3].max() == pytest.approx(3.0) and pos[:, 3].min() == pytest.approx(0.75)


def test_session_repeats_the_maneuvers_of_an_untrusted_dof(tmp_path: Path):
    strategies = dict(PRESETS["common"])
    del strategies["s"]  # this operator ignores the spread maneuvers
    source = SyntheticSource(Subject("ignores-spread", strategies), seed=1)
    seen: list[Progress] = []
    path = tmp_path / "rec.jsonl.gz"
    session = Session(source, path, {"subject": "t"}, speed=0, on_progress=seen.append)
    schedule = Schedule()
    session.run(schedule)
    models = fit(session.recording())
    assert not models["s"].trusted
    session.run(Schedule(("expand", "contract"), start_s=session.end_s))
    rec = session.finish()
    assert [m.name for m in rec.maneuvers][-3:] == ["contract", "expand", "contract"]
    assert rec.maneuvers[-2].start_s > schedule.duration_s
    back = read_recording(path)
    assert len(back) == len(rec) and back.maneuvers == rec.maneuvers
    assert (np.diff(back.track.t_s) >= 0).all()
    # Every frame carries the reference shown at its instant.
    expected, _ = Schedule(("expand", "contract"), start_s=schedule.duration_s).target(back.track.t_s[-100:])
    assert np.allclose(back.target[-100:], expected, atol=1e-6)
    assert [p.maneuver.name for p in seen if p.maneuver] == [m.name for m in rec.maneuvers]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rec.jsonl.gz"]


def test_an_interrupted_session_keeps_its_partial_stream(tmp_path: Path):
    source = SyntheticSource(Subject("c", PRESETS["common"]), seed=2)
    path = tmp_path / "rec.jsonl.gz"
    session = Session(source, path, {}, speed=0)
    session.run(Schedule(("right", "left")))
    partial = session.abort()
    assert partial is not None and partial.exists() and not path.exists()
    assert len(read_recording(partial, partial=True)) == len(session.frames)


def test_a_live_tracker_is_recorded_on_the_session_clock(tmp_path: Path):
    from groundstation.calibration.schedule import ScheduleConfig
    from groundstation.calibration.session import LiveSessionSource
    from groundstation.hands.sources.live_synthetic import SyntheticLiveSource
    from groundstation.hands.sources.synthetic import preset

    schedule = Schedule(("right",), ScheduleConfig(lead_in_s=0.3, rest_s=0.2, move_s=0.5, hold_s=0.2))
    rest = schedule.rest()

    def intent(t: float) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros(4), np.zeros(4)

    tracker = SyntheticLiveSource(preset("common", rate_hz=60.0), intent)
    live = LiveSessionSource(tracker)
    session = Session(live, tmp_path / "live.jsonl.gz", {}, speed=1.0)
    session.run(schedule)
    rec = session.finish()
    assert not tracker.running and not tracker.listeners  # stopped and detached after the session
    assert 0.0 <= rec.track.t_s[0] < 0.1 and rec.track.t_s[-1] < schedule.duration_s
    assert abs(len(rec) - 60 * schedule.duration_s) < 15  # the tracker's rate, in real time
    assert np.allclose(rec.target[0], rest)
