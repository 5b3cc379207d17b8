"""The study app's course score, stepped by hand: a gate counts when the centroid goes through
its opening, the flight ends 3 m past the last gate, contacts count once, and a fast touchdown
is a hard landing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from groundstation.course.course import load_course
from groundstation.flight.scoring import CourseScore

COURSE = """\
name: gate1
start_altitude_m: 3.0
obstacles:
  - {type: gate, name: gate1, center: [0, 8, 3.0], width: 6, height: 4, yaw: 0}
"""
AIR, GROUND = 2, 1  # MAV_LANDED_STATE


def _score(tmp: Path) -> CourseScore:
    (tmp / "gate1.yaml").write_text(COURSE)
    return CourseScore(load_course(str(tmp / "gate1.yaml")), [1, 2], t0_s=100.0)


def _fly(score: CourseScore, xs: tuple[float, float], ys: np.ndarray, t_start: float) -> list[int]:
    passed = []
    for k, y in enumerate(ys):
        pos = np.array([[xs[0], y, 3.0], [xs[1], y, 3.0]])
        gate = score.watch(t_start + 0.1 * k, pos, np.zeros((2, 3)), [AIR, AIR])
        if gate is not None:
            passed.append(gate)
    return passed


def test_a_gate_counts_through_its_opening_and_the_flight_ends_past_it(tmp_path):
    score = _score(tmp_path)
    ys = np.arange(0.0, 10.05, 0.5)  # y = 8.0 at k = 16: 101.6 s, 1.6 s after t0
    assert _fly(score, (-1.0, 1.0), ys, 100.0) == [0]
    assert score.gate_times_s == pytest.approx([1.6]) and score.completed
    assert not score.cleared(np.array([[-1.0, 10.0, 3.0], [1.0, 11.5, 3.0]]))  # one only 2 m past
    assert score.cleared(np.array([[-1.0, 11.1, 3.0], [1.0, 12.0, 3.0]]))
    assert score.course_dict() == {"name": "gate1", "completed": True, "time_s": 1.6,
                                   "gates": [{"index": 0, "passed": True, "time_s": 1.6}]}  # fmt: skip
    assert score.collisions_dict() == {"total": 0, "drone_drone": 0, "drone_obstacle": 0, "hard_landing": 0}


def test_beside_the_gate_is_no_crossing(tmp_path):
    score = _score(tmp_path)
    assert _fly(score, (8.0, 10.0), np.arange(0.0, 12.0, 0.5), 100.0) == []
    assert not score.completed and not score.cleared(np.array([[9.0, 12.0, 3.0], [9.0, 12.0, 3.0]]))
    assert score.course_dict()["gates"] == [{"index": 0, "passed": False, "time_s": None}]  # type: ignore[index]


def test_contacts_count_once_and_a_fast_touchdown_is_a_hard_landing(tmp_path):
    score = _score(tmp_path)
    together = np.array([[5.0, 0.0, 3.0], [5.2, 0.0, 3.0]])  # 0.2 m apart: both radii (0.35 m) overlap
    for k in range(5):
        score.watch(100.0 + 0.02 * k, together, np.zeros((2, 3)), [AIR, AIR])
    post = np.array([[-3.0, 8.0, 3.0], [10.0, 0.0, 3.0]])  # vehicle 1 in the gate's left post
    for k in range(3):
        score.watch(101.0 + 0.02 * k, post, np.zeros((2, 3)), [AIR, AIR])
    apart = np.array([[10.0, 5.0, 0.1], [20.0, 5.0, 0.1]])
    score.watch(102.0, apart, np.array([[0.0, 0.0, -4.0], [0.0, 0.0, -1.0]]), [AIR, AIR])
    score.watch(102.02, apart, np.zeros((2, 3)), [GROUND, GROUND])
    assert score.hard_landings == [1]
    assert score.collisions_dict() == {"total": 3, "drone_drone": 1, "drone_obstacle": 1, "hard_landing": 1}
