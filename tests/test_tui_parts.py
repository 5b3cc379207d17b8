"""The TUI's pure parts: the character plots and keyboard flying."""

from __future__ import annotations

import numpy as np
import pytest

from groundstation.tui.canvas import Bounds, Scene, render
from groundstation.tui.keyboard import KeyboardPilot


def _plain(rows) -> list[str]:
    return [r.plain for r in rows]


def test_vehicles_land_in_their_cells_with_the_leader_on_top_and_arrows_for_motion():
    bounds = Bounds(0.0, 20.0, 0.0, 10.0)
    scene = Scene(np.array([[5.0, 5.0], [5.0, 5.0], [15.0, 2.0]]), np.array([[2.0, 0.0], [0.0, 0.0], [0.0, 0.0]]),
                  leader=0, lost=[False, False, True])  # fmt: skip
    rows = _plain(render(scene, bounds, 20, 10))
    assert len(rows) == 10 and all(len(r) == 20 for r in rows)
    assert rows[5][5] == "@"  # the leader drawn over the follower sharing its cell
    assert rows[5][6] == "→"  # moving east
    assert rows[8][15] == "x"  # lost
    assert sum(r.count("o") for r in rows) == 0


def test_gates_and_obstacles_are_drawn_and_points_outside_are_not():
    bounds = Bounds(-10.0, 10.0, -10.0, 10.0)
    scene = Scene(np.array([[50.0, 0.0]]), np.zeros((1, 2)), segments=[((-5.0, 0.0), (5.0, 0.0))],
                  circles=[(0.0, 5.0, 2.0)])  # fmt: skip
    rows = _plain(render(scene, bounds, 40, 20))
    assert rows[10].count("#") >= 18  # a 10 m gate across half of a 20 m window
    assert sum(r.count("O") for r in rows) > 10
    assert sum(r.count("@") for r in rows) == 0  # off the window


def test_bounds_keep_a_minimum_span():
    b = Bounds.around(np.array([1.0, 1.2]), np.array([3.0, 3.0]))
    assert b.u_max - b.u_min >= 10.0 and b.v_max - b.v_min >= 10.0
    assert b.cell(b.u_min, b.v_max, 10, 5) == (0, 0) and b.cell(b.u_max, b.v_min, 10, 5) == (9, 4)


def test_keyboard_flying_holds_a_key_for_its_repeat_and_opposite_keys_cancel():
    k = KeyboardPilot(hold_s=0.6)
    assert k.press("w", 0.0) and k.press("right", 0.0) and not k.press("z", 0.0)
    cmd = k(0.3)
    assert (cmd.x, cmd.y, cmd.z, cmd.spread) == (1.0, 1.0, 0.0, 0.0) and cmd.t_s == 0.3
    k.press("left", 0.4)
    assert k(0.5).x == 0.0  # right and left cancel
    assert k(1.5).vector().tolist() == [0.0, 0.0, 0.0, 0.0]  # repeats stopped: back to 0
    k.press("R", 2.0)
    k.press("q", 2.0)
    assert k(2.1).z == 1.0 and k(2.1).spread == -1.0
    assert KeyboardPilot.leader_config().x.mode == "velocity"


@pytest.mark.parametrize("key", ["up", "w", "d", "f", "e"])
def test_every_flying_key_maps_to_one_dof(key: str):
    k = KeyboardPilot()
    k.press(key, 0.0)
    assert np.count_nonzero(k(0.1).vector()) == 1


def test_a_view_without_vehicles_draws_the_course_alone():
    """A replay before its first position, or a fleet not yet discovered: no vehicle, no error."""
    scene = Scene(np.zeros((0, 2)), np.zeros((0, 2)), leader=0, segments=[((0.0, 5.0), (4.0, 5.0))])
    rows = render(scene, Bounds(-10, 10, -10, 10), 40, 10)
    text = "".join(r.plain for r in rows)
    assert "#" in text and "@" not in text and "o" not in text
