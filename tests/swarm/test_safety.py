"""The safety layer on point-mass vehicles: separation, geofence, altitude, dead-man, obstacles."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.distance import pdist

from groundstation.swarm.safety import SafetyLimits, apply

DT = 0.02


def _fly(pos, cmd_fn, limits, seconds, lag_s=0.4, **kw):  # type: ignore[no-untyped-def]
    """Vehicles follow the safe velocity command with a first-order lag (like the SITL)."""
    pos = np.array(pos, dtype=float)
    vel = np.zeros_like(pos)
    prev = np.zeros_like(pos)
    closest = np.inf
    trace = []
    for k in range(round(seconds / DT)):
        safe, _ = apply(pos, vel, cmd_fn(pos, k * DT), prev, DT, limits, **kw)
        prev = safe
        vel += (safe - vel) * (DT / lag_s)
        pos = pos + vel * DT
        if len(pos) > 1:
            closest = min(closest, float(pdist(pos).min()))
        trace.append(pos.copy())
    return pos, vel, closest, np.array(trace)


def test_head_on_pair_never_closer_than_d_min():
    limits = SafetyLimits(min_separation_m=1.5, max_speed_mps=3.0)
    start = [[-10.0, 0.0, 5.0], [10.0, 0.0, 5.0]]

    def head_on(pos, t):  # type: ignore[no-untyped-def]
        return np.array([[3.0, 0.0, 0.0], [-3.0, 0.0, 0.0]])

    _, _, closest, _ = _fly(start, head_on, limits, 15.0)
    assert closest >= 1.5


@given(st.integers(2, 12), st.integers(0, 10_000))
@settings(max_examples=25, deadline=None)
def test_random_swarms_converging_keep_min_separation(n, seed):
    rng = np.random.default_rng(seed)
    start = np.column_stack([rng.uniform(-15, 15, n), rng.uniform(-15, 15, n), rng.uniform(3, 10, n)])
    spread = pdist(start).min() if n > 1 else np.inf
    if spread < 1.6:
        return  # starts already too close: not the case under test
    limits = SafetyLimits(min_separation_m=1.5, max_speed_mps=3.0)

    def to_centre(pos, t):  # type: ignore[no-untyped-def]
        return np.clip((np.array([0.0, 0.0, 6.0]) - pos) * 1.0, -3, 3)

    _, _, closest, _ = _fly(start, to_centre, limits, 12.0)
    assert closest >= 1.5


def test_geofence_and_altitude_band_hold():
    limits = SafetyLimits(fence_min_enu_m=(-10, -10, 0), fence_max_enu_m=(10, 10, 30), altitude_floor_m=2.0,
                          altitude_ceiling_m=8.0)  # fmt: skip

    def escape(pos, t):  # type: ignore[no-untyped-def]
        return np.array([[3.0, -3.0, 3.0], [0.0, 3.0, -3.0]])

    _, _, _, trace = _fly([[0.0, 0.0, 5.0], [5.0, 0.0, 5.0]], escape, limits, 10.0)
    assert trace[:, :, 0].max() <= 10.0 + 0.3 and trace[:, :, 1].min() >= -10.0 - 0.3
    assert trace[:, :, 2].max() <= 8.0 + 0.3 and trace[:, :, 2].min() >= 2.0 - 0.3


def test_deadman_and_leader_loss_hold_the_swarm():
    limits = SafetyLimits()
    pos = np.array([[0.0, 0, 5], [5.0, 0, 5]])
    cmd = np.array([[2.0, 0, 0], [2.0, 0, 0]])
    safe, rep = apply(pos, cmd, cmd, cmd, DT, limits, input_age_s=0.6)
    assert rep.held.startswith("operator input")
    np.testing.assert_allclose(safe, 0.0)  # a hold stops at once, not at the ramp
    _, rep = apply(pos, cmd, cmd, cmd, DT, limits, leader_ok=False)
    assert rep.held == "leader telemetry lost"
    _, _, _, trace = _fly(pos, lambda p, t: np.full((2, 3), 2.0) * [1, 0, 0], limits, 1.0, input_age_s=1.0)
    speed = np.linalg.norm(np.diff(trace, axis=0)[-1] / DT, axis=1)
    assert (speed < 0.2).all()


def test_lost_vehicle_position_is_an_obstacle():
    limits = SafetyLimits(min_separation_m=2.0)
    lost = np.array([[0.0, 0.0, 5.0]])

    def through(pos, t):  # type: ignore[no-untyped-def]
        return np.array([[3.0, 0.0, 0.0]])

    _, _, _, trace = _fly([[-12.0, 0.05, 5.0]], through, limits, 10.0, obstacles=lost)
    dist = np.linalg.norm(trace[:, 0] - lost[0], axis=1)
    assert dist.min() >= 2.0


def test_speed_and_acceleration_clamped():
    limits = SafetyLimits(max_speed_mps=2.0, max_accel_mps2=1.0)
    pos = np.array([[0.0, 0, 5]])
    safe, rep = apply(pos, np.zeros((1, 3)), np.array([[10.0, 0, 0]]), np.zeros((1, 3)), DT, limits)
    assert np.linalg.norm(safe) == pytest.approx(1.0 * DT)
    assert rep.speed == 1 and rep.accel == 1


def test_bad_limits_rejected():
    with pytest.raises(ValueError, match="altitude_floor_m"):
        SafetyLimits(altitude_floor_m=10, altitude_ceiling_m=5)
    with pytest.raises(ValueError, match="fence_min_enu_m"):
        SafetyLimits(fence_min_enu_m=(0, 0, 0), fence_max_enu_m=(0, 1, 1))
