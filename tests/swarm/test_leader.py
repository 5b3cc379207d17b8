"""DoF commands to the leader reference: modes, gains, heading, spread limits."""

import math

import numpy as np
import pytest

from groundstation.swarm.leader import DofAxis, DofCommand, LeaderCommander, LeaderConfig


def test_velocity_mode_integrates_and_position_mode_offsets():
    cfg = LeaderConfig(x=DofAxis("position", 4.0), y=DofAxis("velocity", 2.0), z=DofAxis("velocity", 1.0))
    lead = LeaderCommander(cfg, np.array([0.0, 0.0, 5.0]))
    for _ in range(50):  # 1 s at 50 Hz
        ref = lead.update(DofCommand(x=0.5, y=1.0, z=-0.5), 0.02)
    np.testing.assert_allclose(ref.pos_enu_m, [2.0, 2.0, 4.5], atol=1e-9)
    np.testing.assert_allclose(ref.vel_enu_mps, [0.0, 2.0, -0.5])
    ref = lead.update(DofCommand(x=-0.25), 0.02)  # position mode jumps to the new offset
    assert ref.pos_enu_m[0] == pytest.approx(-1.0)


def test_operator_heading_rotates_the_view_frame():
    lead = LeaderCommander(LeaderConfig(heading_rad=math.pi / 2), np.zeros(3))  # facing west
    ref = lead.update(DofCommand(y=1.0), 1.0)  # forward
    np.testing.assert_allclose(ref.pos_enu_m, [-2.0, 0.0, 0.0], atol=1e-9)


def test_spread_clamped_and_commands_saturate():
    lead = LeaderCommander(LeaderConfig(), np.zeros(3))
    for _ in range(500):
        ref = lead.update(DofCommand(spread=5.0), 0.02)  # beyond 1 is clipped to 1
    assert ref.spread_m == 8.0
    with pytest.raises(ValueError, match="DoF mode"):
        DofAxis("jerk", 1.0)
