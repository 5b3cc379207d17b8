"""Physics and controller cores, stepped in lockstep: numbers a real quadrotor must meet."""

import itertools
from dataclasses import replace

import numpy as np
import pytest

from sitl import quat
from sitl.airframe import GRAVITY_MPS2, load_airframe
from sitl.physics import initial_state, state_of_charge, step

from .helpers import PHYSICS_HZ, ClosedLoop

DT = 1.0 / PHYSICS_HZ


def test_hover_thrust_equals_weight():
    loop = ClosedLoop([[0, 0, -10], [5, 0, -20]])
    loop.run(10.0)
    total = loop.state.motor_thrust_n.sum(axis=1)
    weight = loop.airframe.weight_n
    np.testing.assert_allclose(total, weight, rtol=0.01)
    assert np.abs(loop.state.pos_ned_m[:, 2] - [-10, -20]).max() < 0.02
    assert np.abs(loop.state.vel_ned_mps).max() < 0.01


def test_free_fall_at_g_without_drag():
    af = replace(load_airframe(), linear_drag_nspm=0.0)
    state = initial_state(np.array([[0.0, 0.0, -200.0]]), np.zeros(1), af)
    state = replace(state, on_ground=np.array([False]))
    t = 0.0
    for _ in range(PHYSICS_HZ):  # 1 s, motors off
        state, _ = step(state, np.zeros((1, 4)), af, DT)
        t += DT
    assert state.vel_ned_mps[0, 2] == pytest.approx(GRAVITY_MPS2 * t, rel=1e-3)
    assert -200.0 + 0.5 * GRAVITY_MPS2 * t**2 == pytest.approx(state.pos_ned_m[0, 2], rel=1e-2)
    np.testing.assert_allclose(state.vel_ned_mps[0, :2], 0.0, atol=1e-12)


def test_free_fall_with_linear_drag_matches_analytic():
    af = load_airframe()
    state = replace(initial_state(np.array([[0.0, 0.0, -500.0]]), np.zeros(1), af), on_ground=np.array([False]))
    for _ in range(3 * PHYSICS_HZ):
        state, _ = step(state, np.zeros((1, 4)), af, DT)
    c, m = af.linear_drag_nspm, af.mass_kg
    expected = m * GRAVITY_MPS2 / c * (1 - np.exp(-c * 3.0 / m))
    assert state.vel_ned_mps[0, 2] == pytest.approx(expected, rel=5e-3)


@pytest.mark.parametrize("axis, target", [(0, 10.0), (1, -10.0), (2, -15.0)])
def test_position_step_settles_within_5s_with_small_overshoot(axis, target):
    start = np.array([0.0, 0.0, -10.0])
    loop = ClosedLoop([start])
    goal = start.copy()
    goal[axis] = target
    loop.sp.pos[0] = goal
    log = loop.run(8.0)
    trace = log["pos"][:, 0, axis]
    step_size = goal[axis] - start[axis]
    progress = (trace - start[axis]) / step_size
    overshoot = progress.max() - 1.0
    outside = np.nonzero(np.abs(progress - 1.0) > 0.05)[0]
    settle_s = (outside[-1] + 1) * DT if len(outside) else 0.0
    assert overshoot < 0.15, f"overshoot {overshoot:.1%}"
    assert settle_s < 5.0, f"settled after {settle_s:.2f} s"
    assert abs(trace[-1] - goal[axis]) < 0.1
    # Cross-coupling stays small.
    others = [k for k in range(3) if k != axis]
    assert np.abs(log["pos"][:, 0, others] - start[others]).max() < 0.5


def test_limits_tilt_and_speed_respected():
    loop = ClosedLoop([[0, 0, -20]])
    loop.gains.xy_vel_max[:] = 6.0
    loop.gains.refresh()
    loop.sp.pos[0] = [80.0, 0.0, -20.0]
    log = loop.run(12.0)
    speed = np.linalg.norm(log["vel"][:, 0, :2], axis=1)
    assert speed.max() < 6.0 * 1.1
    assert speed.max() > 5.5  # it did reach cruise
    tilt = np.degrees(np.arccos(np.clip(quat.body_z(log["quat"][:, 0])[:, 2], -1, 1)))
    assert tilt.max() < 45.0 + 5.0


def test_quaternion_stays_normalised_in_aggressive_flight():
    loop = ClosedLoop([[0, 0, -30]])
    for k in range(6):
        loop.sp.pos[0] = [20.0 * (-1) ** k, 15.0 * (k % 2), -30.0 + 5 * (k % 3)]
        loop.sp.yaw[0] = 2.5 * (-1) ** k
        log = loop.run(2.0)
        norms = np.linalg.norm(log["quat"][:, 0], axis=1)
        assert np.abs(norms - 1.0).max() < 1e-9


def test_yaw_setpoint_tracked():
    loop = ClosedLoop([[0, 0, -10]])
    loop.sp.yaw[0] = 2.0
    loop.run(5.0)
    _, _, yaw = quat.to_euler(loop.state.quat_wxyz)
    assert yaw[0] == pytest.approx(2.0, abs=0.02)
    assert np.abs(loop.state.pos_ned_m[0] - [0, 0, -10]).max() < 0.1


def test_motor_commands_bounded_and_thrust_lags():
    af = load_airframe()
    state = replace(initial_state(np.array([[0, 0, -50.0]]), np.zeros(1), af), on_ground=np.array([False]))
    state, _ = step(state, np.full((1, 4), 1.0), af, DT)
    tau = af.motor_time_constant_s
    expected = af.motor_max_thrust_n * (1 - np.exp(-DT / tau))
    np.testing.assert_allclose(state.motor_thrust_n[0], expected, rtol=1e-6)
    state, _ = step(state, np.full((1, 4), 7.0), af, DT)  # out of range is clipped
    assert state.motor_thrust_n.max() <= af.motor_max_thrust_n


def test_battery_drains_monotonically_and_sags_under_load():
    loop = ClosedLoop([[0, 0, -10]])
    soc, volts = [], []
    for _ in range(20):
        loop.run(1.0)
        soc.append(float(state_of_charge(loop.state.battery_used_mah, loop.airframe)[0]))
        volts.append(float(loop.state.battery_voltage_v[0]))
    assert all(b < a for a, b in itertools.pairwise(soc))
    # Hover current of a 1 kg quad is several amps, not milliamps or hundreds.
    assert 4.0 < loop.state.battery_current_a[0] < 20.0
    af = loop.airframe
    resting = af.battery_ocv_cell_v[-1] * af.battery_cells
    assert volts[-1] < resting - 0.1


def test_landed_state_right_on_the_ground():
    af = load_airframe()
    state = initial_state(np.array([[0.0, 0.0, 0.0]]), np.zeros(1), af)
    assert state.on_ground[0]
    for _ in range(PHYSICS_HZ):  # armed idle for 1 s: stays down, level, still
        state, _ = step(state, np.full((1, 4), af.motor_idle_frac), af, DT)
    assert state.on_ground[0]
    assert state.pos_ned_m[0, 2] == 0.0
    np.testing.assert_allclose(state.vel_ned_mps, 0.0)
    # Take off with full thrust: leaves the ground.
    for _ in range(PHYSICS_HZ // 2):
        state, _ = step(state, np.full((1, 4), 0.9), af, DT)
    assert not state.on_ground[0]
    assert state.pos_ned_m[0, 2] < -0.5
    # Motors off: falls back, touches down once, never goes below ground.
    touchdowns = 0
    for _ in range(3 * PHYSICS_HZ):
        state, ev = step(state, np.zeros((1, 4)), af, DT)
        touchdowns += int(ev.touchdown[0])
        assert state.pos_ned_m[0, 2] <= 0.0
    assert touchdowns == 1
    assert state.on_ground[0]


def test_mixer_keeps_motors_in_range_and_gives_up_yaw_first():
    loop = ClosedLoop([[0, 0, -10]])
    af = loop.airframe
    ctrl = loop.ctrl
    t_avail = np.array([af.motor_max_thrust_n])
    collective = np.array([af.weight_n])
    huge_roll_and_yaw = np.array([[5.0, 0.0, 2.0]])  # N*m, far beyond what the motors can give
    cmd, saturated = ctrl._mix(collective, huge_roll_and_yaw, t_avail)
    assert saturated[0]
    assert cmd.min() >= af.motor_idle_frac - 1e-12 and cmd.max() <= 1.0
    wrench = (cmd * af.motor_max_thrust_n) @ af.allocation_matrix().T
    assert wrench[0, 1] > 0.5  # roll kept, in the right direction
    assert abs(wrench[0, 3]) < 0.05 * abs(wrench[0, 1])  # yaw given up
    # Within the motors' range the allocation is exact.
    cmd, saturated = ctrl._mix(collective, np.array([[0.2, -0.1, 0.02]]), t_avail)
    wrench = (cmd * af.motor_max_thrust_n) @ af.allocation_matrix().T
    assert not saturated[0]
    np.testing.assert_allclose(wrench[0], [af.weight_n, 0.2, -0.1, 0.02], atol=1e-9)


def test_gusts_are_seeded_and_rejected():
    from sitl.wind import Wind

    def fly(seed: int) -> np.ndarray:
        loop = ClosedLoop([[0, 0, -10]])
        wind = Wind((2.0, 0.0, 0.0), 1.5, seed)
        trace = []
        for _ in range(50 * 20):
            gust = wind.sample(0.02)
            for _ in range(5):
                if loop.k % 5 == 0:
                    loop.ctrl.update_position(loop.state, loop.sp, 0.02, loop.active)
                cmd = loop.ctrl.update_attitude_rates(loop.state, loop.dt, loop.active, loop.armed)
                loop.state, _ = step(loop.state, cmd, loop.airframe, loop.dt, gust)
                loop.k += 1
            trace.append(loop.state.pos_ned_m[0].copy())
        return np.array(trace)

    a, b, c = fly(1), fly(1), fly(2)
    np.testing.assert_array_equal(a, b)  # same seed, same flight
    assert np.abs(a - c).max() > 0.01  # another seed, other gusts
    drift = np.linalg.norm(a[250:] - [0, 0, -10], axis=1)
    assert 0.02 < drift.max() < 1.5  # pushed about, held near the point
