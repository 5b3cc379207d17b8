"""World files and ground-truth collision detection."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sitl.errors import ConfigError
from sitl.world import CollisionMonitor, load_world, parse_world

GOOD = {
    "obstacles": [
        {"type": "box", "name": "wall", "center": [10, 0, 2], "size": [1, 4, 4]},
        {"type": "sphere", "name": "ball", "center": [0, 10, 3], "radius": 1.0},
        {"type": "gate", "name": "g1", "center": [0, 20, 2], "width": 2.0, "height": 2.0},
    ]
}


def test_parse_world_builds_gate_frames():
    world = parse_world(GOOD, "w.yaml")
    assert [b.name for b in world.all_boxes()] == ["wall", "g1.left", "g1.right", "g1.top", "g1.bottom"]


@pytest.mark.parametrize(
    "data, expected",
    [
        ([], "expected a mapping"),
        ({"obstacle": []}, "unknown key 'obstacle'"),
        ({"obstacles": {}}, "'obstacles' must be a list"),
        ({"obstacles": [{"type": "cone"}]}, "obstacles[0].type"),
        ({"obstacles": [{"type": "box", "size": [1, 1, 1]}]}, "missing key 'obstacles[0].center'"),
        ({"obstacles": [{"type": "box", "center": [0, 0], "size": [1, 1, 1]}]}, "obstacles[0].center"),
        ({"obstacles": [{"type": "box", "center": [0, 0, 0], "size": [1, -1, 1]}]}, "obstacles[0].size"),
        ({"obstacles": [{"type": "sphere", "center": [0, 0, 0], "radius": "big"}]}, "obstacles[0].radius"),
        ({"obstacles": [{"type": "gate", "center": [0, 0, 0], "width": 1}]}, "obstacles[0].height"),
        ({"obstacles": [{"type": "box", "center": [0, 0, 0], "size": [1, 1, 1], "colour": 1}]}, "obstacles[0].colour"),
    ],
)
def test_malformed_worlds_name_file_and_key(data, expected):
    with pytest.raises(ConfigError) as err:
        parse_world(data, "course.yaml")
    assert str(err.value).startswith("course.yaml: ")
    assert expected in str(err.value)
    assert "\n" not in str(err.value)


def test_load_world_errors(tmp_path: Path):
    with pytest.raises(ConfigError, match="cannot read world file"):
        load_world(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("obstacles: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_world(bad)


def _monitor() -> CollisionMonitor:
    return CollisionMonitor(parse_world(GOOD, "w.yaml"), radius_m=0.35, hard_landing_speed_mps=3.0)


def test_flying_through_a_gate_opening_is_free_touching_the_frame_is_not():
    mon = _monitor()
    # Straight through the centre of g1 (opening 2 x 2 m, drone radius 0.35 m).
    for y in np.linspace(17, 23, 61):
        assert mon.check(0.0, np.array([[0.0, y, 2.0]]), np.array([[0.0, 5.0, 0.0]])) == []
    # Through the left post.
    events = []
    for y in np.linspace(17, 23, 61):
        events += mon.check(0.0, np.array([[-1.05, y, 2.0]]), np.array([[0.0, 5.0, 0.0]]))
    assert [(e.kind, e.other) for e in events] == [("obstacle", "g1.left")]


def test_contacts_counted_once_per_contact():
    mon = _monitor()
    inside = np.array([[0.0, 10.0, 3.0]])
    still = np.zeros((1, 3))
    assert len(mon.check(0.0, inside, still)) == 1
    assert mon.check(0.1, inside, still) == []  # same contact
    mon.check(0.2, np.array([[0.0, 0.0, 3.0]]), still)  # clear
    assert len(mon.check(0.3, inside, still)) == 1  # a new contact


def test_drone_drone_and_hard_landing():
    mon = _monitor()
    pos = np.array([[50.0, 50.0, 5.0], [50.5, 50.0, 5.0], [60.0, 60.0, 5.0]])
    vel = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    events = mon.check(1.0, pos, vel)
    assert sorted((e.kind, e.vehicle, e.other) for e in events) == [("drone", 0, "1"), ("drone", 1, "0")]
    assert events[0].speed_mps == pytest.approx(2.0)
    events = mon.check(1.1, pos + 100, vel, touchdown_speed_mps=np.array([1.0, 4.0, 0.0]))
    assert [(e.kind, e.vehicle) for e in events] == [("hard_landing", 1)]
