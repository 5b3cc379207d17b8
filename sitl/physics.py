"""Vectorised 6-DoF quadrotor dynamics for N vehicles at once.

Pure functions of state, command and ``dt``: no clocks, sockets or Python loops over
vehicles. The world frame is NED about the simulation origin with the ground at ``z = 0``;
the body frame is FRD. Motors are first-order lags on thrust, mixed by the X-frame allocation
of :meth:`Airframe.allocation_matrix`; the battery supplies the current that momentum theory
says the rotors need and sags under load, which lowers the thrust the motors can reach.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, replace

import numpy as np

from sitl import quat
from sitl.airframe import AIR_DENSITY_KGPM3, GRAVITY_MPS2, Airframe

GROUND_EPS_M = 1e-3


@dataclass(frozen=True)
class QuadState:
    """State of N quadrotors; every array has N rows."""

    pos_ned_m: np.ndarray  # (N, 3) world NED
    vel_ned_mps: np.ndarray  # (N, 3)
    quat_wxyz: np.ndarray  # (N, 4) body FRD -> world NED
    rates_frd_radps: np.ndarray  # (N, 3)
    motor_thrust_n: np.ndarray  # (N, 4)
    battery_used_mah: np.ndarray  # (N,)
    battery_current_a: np.ndarray  # (N,)
    battery_voltage_v: np.ndarray  # (N,)
    on_ground: np.ndarray  # (N,) bool
    accel_ned_mps2: np.ndarray  # (N, 3) last kinematic acceleration

    @property
    def n(self) -> int:
        return int(self.pos_ned_m.shape[0])


@dataclass(frozen=True)
class StepEvents:
    """What happened during one step, for ground-truth accounting."""

    touchdown: np.ndarray  # (N,) bool: came into ground contact this step
    touchdown_speed_mps: np.ndarray  # (N,) vertical speed at contact (0 where no contact)


def initial_state(pos_ned_m: np.ndarray, yaw_rad: np.ndarray, airframe: Airframe) -> QuadState:
    """Vehicles at rest at the given positions (on the ground when ``z >= 0``)."""
    pos = np.array(pos_ned_m, dtype=float).reshape(-1, 3)
    n = pos.shape[0]
    zeros = np.zeros(n)
    q = quat.from_euler(zeros, zeros, np.broadcast_to(np.asarray(yaw_rad, dtype=float), (n,)))
    voltage = np.full(n, open_circuit_voltage(np.ones(n), airframe))
    return QuadState(
        pos_ned_m=pos,
        vel_ned_mps=np.zeros((n, 3)),
        quat_wxyz=q,
        rates_frd_radps=np.zeros((n, 3)),
        motor_thrust_n=np.zeros((n, 4)),
        battery_used_mah=np.zeros(n),
        battery_current_a=np.zeros(n),
        battery_voltage_v=voltage,
        on_ground=pos[:, 2] >= -GROUND_EPS_M,
        accel_ned_mps2=np.zeros((n, 3)),
    )


def state_of_charge(used_mah: np.ndarray, airframe: Airframe) -> np.ndarray:
    return np.minimum(np.maximum(1.0 - used_mah / airframe.battery_capacity_mah, 0.0), 1.0)


def open_circuit_voltage(soc: np.ndarray, airframe: Airframe) -> np.ndarray:
    cell = np.interp(soc, airframe.battery_ocv_soc, airframe.battery_ocv_cell_v)
    return cell * airframe.battery_cells


def full_voltage(airframe: Airframe) -> float:
    return float(airframe.battery_ocv_cell_v[-1] * airframe.battery_cells)


def available_thrust_n(voltage_v: np.ndarray, airframe: Airframe) -> np.ndarray:
    """Per-motor maximum thrust: rotor speed scales with voltage, thrust with its square."""
    return airframe.motor_max_thrust_n * (voltage_v / full_voltage(airframe)) ** 2


@functools.lru_cache(maxsize=8)
def _constants(airframe: Airframe) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Per-airframe arrays the step needs, computed once."""
    alloc_t = airframe.allocation_matrix().T.copy()
    momentum = 1.0 / (
        np.sqrt(2 * AIR_DENSITY_KGPM3 * airframe.rotor_disc_area_m2)
        * airframe.figure_of_merit
        * airframe.drive_efficiency
    )
    return alloc_t, airframe.inertia_kgm2, float(momentum), full_voltage(airframe)


def step(
    state: QuadState,
    motor_cmd: np.ndarray,
    airframe: Airframe,
    dt: float,
    wind_ned_mps: np.ndarray | None = None,
    extra_force_ned_n: np.ndarray | None = None,
) -> tuple[QuadState, StepEvents]:
    """Advance N quadrotors by ``dt`` seconds.

    ``motor_cmd`` is ``(N, 4)`` in [0, 1] of each motor's available thrust (0 = stopped).
    Semi-implicit Euler: velocities first, then positions with the new velocities.
    """
    alloc_t, inertia, momentum, v_full = _constants(airframe)
    cmd = np.minimum(np.maximum(motor_cmd, 0.0), 1.0)
    t_avail = airframe.motor_max_thrust_n * (state.battery_voltage_v / v_full) ** 2
    target = cmd * t_avail[:, None]
    lag = 1.0 - np.exp(-dt / airframe.motor_time_constant_s)
    thrust = state.motor_thrust_n + (target - state.motor_thrust_n) * lag

    wrench = thrust @ alloc_t  # (N, 4): T, tau_x, tau_y, tau_z
    collective = wrench[:, 0]
    torque = wrench[:, 1:]

    thrust_world = quat.body_z(state.quat_wxyz) * -collective[:, None]  # along body -z
    air_vel = state.vel_ned_mps if wind_ned_mps is None else state.vel_ned_mps - wind_ned_mps
    force = thrust_world - airframe.linear_drag_nspm * air_vel
    force[:, 2] += airframe.mass_kg * GRAVITY_MPS2
    if extra_force_ned_n is not None:
        force = force + extra_force_ned_n
    accel = force / airframe.mass_kg

    omega = state.rates_frd_radps
    gyro = quat.cross(omega, omega * inertia)
    omega_dot = (torque - gyro - airframe.rate_damping_nmsprad * omega) / inertia

    vel = state.vel_ned_mps + accel * dt
    pos = state.pos_ned_m + vel * dt
    omega = omega + omega_dot * dt
    q = quat.integrate(state.quat_wxyz, omega, dt)

    # Ground contact: the ground pushes back; resting vehicles sit level and still.
    below = pos[:, 2] >= 0.0
    touchdown = below & ~state.on_ground
    touchdown_speed = np.where(touchdown, np.maximum(vel[:, 2], 0.0), 0.0)
    if below.any():
        pos[below, 2] = 0.0
        vel[below, 2] = np.minimum(vel[below, 2], 0.0)
        resting = below & (collective < airframe.weight_n)
        if resting.any():
            vel[resting] = 0.0
            omega[resting] = 0.0
            # Sit level, keeping the heading: q = [cos(yaw/2), 0, 0, sin(yaw/2)].
            tilted = resting & ((q[:, 1] != 0.0) | (q[:, 2] != 0.0))
            if tilted.any():
                w, x, y, z = q[tilted].T
                yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
                level = np.zeros((yaw.shape[0], 4))
                level[:, 0] = np.cos(yaw / 2)
                level[:, 3] = np.sin(yaw / 2)
                q[tilted] = level
    on_ground = pos[:, 2] >= -GROUND_EPS_M

    # Battery: electrical power from momentum theory, P = T^1.5 / sqrt(2 rho A) / (FM * eta).
    power_w = (thrust * np.sqrt(thrust)).sum(axis=1) * momentum
    voltage_prev = np.maximum(state.battery_voltage_v, 1e-3)
    current = power_w / voltage_prev + airframe.avionics_current_a
    used = state.battery_used_mah + current * dt * (1000.0 / 3600.0)
    soc = state_of_charge(used, airframe)
    voltage = np.maximum(open_circuit_voltage(soc, airframe) - current * airframe.battery_internal_resistance_ohm, 0.0)
    accel_out = (vel - state.vel_ned_mps) / dt if below.any() else accel

    new = replace(
        state,
        pos_ned_m=pos,
        vel_ned_mps=vel,
        quat_wxyz=q,
        rates_frd_radps=omega,
        motor_thrust_n=thrust,
        battery_used_mah=used,
        battery_current_a=current,
        battery_voltage_v=voltage,
        on_ground=on_ground,
        accel_ned_mps2=accel_out,
    )
    return new, StepEvents(touchdown=touchdown, touchdown_speed_mps=touchdown_speed)
