"""Vectorised PX4-style cascaded multicopter controller for N vehicles.

position -> velocity -> acceleration/thrust vector -> attitude -> body rates -> mixer, with
speed, tilt and rate limits and motor saturation handling. The structure follows PX4's
``PositionControl`` (thrust from acceleration with the hover thrust, tilt limited about the
vertical) and ``AttitudeControl`` (reduced-attitude tilt priority, yaw weighted by
``MC_YAW_P / MC_ROLL_P``); the rate loop commands angular acceleration through the known
inertia. All gains and limits are per-vehicle arrays so a mixed fleet steps in one call.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sitl import quat
from sitl.airframe import GRAVITY_MPS2, Airframe
from sitl.physics import QuadState, available_thrust_n


def _full(n: int, value: float) -> np.ndarray:
    return np.full(n, float(value))


@dataclass
class ControlGains:
    """Per-vehicle gains and limits, (N,) arrays; the flavour layer writes them from params.

    Defaults are PX4's (v1.14 parameter reference): MPC_XY_P 0.95, MPC_Z_P 1.0,
    MPC_XY_VEL_P_ACC 1.8 / I 0.4 / D 0.2, MPC_Z_VEL_P_ACC 4.0 / I 2.0 / D 0.0,
    MPC_XY_VEL_MAX 12 m/s, MPC_Z_VEL_MAX_UP 3 m/s, MPC_Z_VEL_MAX_DN 1.5 m/s,
    MPC_TILTMAX_AIR 45 deg, MPC_THR_MIN 0.12,
    MC_ROLL_P / MC_PITCH_P 6.5, MC_YAW_P 2.8, MC_ROLLRATE_MAX / MC_PITCHRATE_MAX 220 deg/s,
    MC_YAWRATE_MAX 200 deg/s. Rate-loop gains are in 1/s of angular acceleration per rate error.
    """

    n: int
    xy_p: np.ndarray = field(init=False)
    z_p: np.ndarray = field(init=False)
    xy_vel_p: np.ndarray = field(init=False)
    xy_vel_i: np.ndarray = field(init=False)
    xy_vel_d: np.ndarray = field(init=False)
    z_vel_p: np.ndarray = field(init=False)
    z_vel_i: np.ndarray = field(init=False)
    z_vel_d: np.ndarray = field(init=False)
    xy_vel_max: np.ndarray = field(init=False)
    z_vel_max_up: np.ndarray = field(init=False)
    z_vel_max_dn: np.ndarray = field(init=False)
    tilt_max_rad: np.ndarray = field(init=False)
    acc_xy_max: np.ndarray = field(init=False)  # m/s^2, horizontal acceleration limit (inf: tilt only)
    thr_min: np.ndarray = field(init=False)
    thr_max: np.ndarray = field(init=False)
    att_p: np.ndarray = field(init=False)  # (N, 3) roll, pitch, yaw
    rate_max: np.ndarray = field(init=False)  # (N, 3) rad/s
    rate_p: np.ndarray = field(init=False)  # (N, 3) 1/s
    rate_i: np.ndarray = field(init=False)  # (N, 3) 1/s^2
    rate_d: np.ndarray = field(init=False)  # (N, 3) dimensionless

    def __post_init__(self) -> None:
        n = self.n
        self.xy_p = _full(n, 0.95)
        self.z_p = _full(n, 1.0)
        self.xy_vel_p = _full(n, 1.8)
        self.xy_vel_i = _full(n, 0.4)
        self.xy_vel_d = _full(n, 0.2)
        self.z_vel_p = _full(n, 4.0)
        self.z_vel_i = _full(n, 2.0)
        self.z_vel_d = _full(n, 0.0)
        self.xy_vel_max = _full(n, 12.0)
        self.z_vel_max_up = _full(n, 3.0)
        self.z_vel_max_dn = _full(n, 1.5)
        self.tilt_max_rad = _full(n, np.radians(45.0))
        self.acc_xy_max = _full(n, np.inf)
        self.thr_min = _full(n, 0.12)
        self.thr_max = _full(n, 1.0)
        self.att_p = np.tile([6.5, 6.5, 2.8], (n, 1))
        self.rate_max = np.tile(np.radians([220.0, 220.0, 200.0]), (n, 1))
        self.rate_p = np.tile([18.0, 18.0, 8.0], (n, 1))
        self.rate_i = np.tile([10.0, 10.0, 4.0], (n, 1))
        self.rate_d = np.tile([0.02, 0.02, 0.0], (n, 1))
        self.refresh()

    def refresh(self) -> None:
        """Recompute the derived per-axis arrays; call after changing any gain."""
        self.kp3 = np.column_stack([self.xy_p, self.xy_p, self.z_p])
        self.kpv3 = np.column_stack([self.xy_vel_p, self.xy_vel_p, self.z_vel_p])
        self.kiv3 = np.column_stack([self.xy_vel_i, self.xy_vel_i, self.z_vel_i])
        self.kdv3 = np.column_stack([self.xy_vel_d, self.xy_vel_d, self.z_vel_d])
        # PX4 AttitudeControl: yaw enters through a weight, all axes use the roll gain.
        self.yaw_w = np.clip(self.att_p[:, 2] / self.att_p[:, 0], 0.0, 1.0)
        self.att_gain3 = np.column_stack([self.att_p[:, 0], self.att_p[:, 1], self.att_p[:, 0]])
        self.sin_tilt_max = np.sin(self.tilt_max_rad)
        self.finite_acc = np.isfinite(self.acc_xy_max)
        self.cos_tilt_max = np.cos(self.tilt_max_rad)


@dataclass
class Setpoints:
    """Per-vehicle trajectory setpoints in world NED; NaN marks a component as unused.

    Per axis as in PX4: a finite position is tracked (velocity then acts as feed-forward); a
    NaN position with a finite velocity is velocity control; NaN position and velocity with a
    finite acceleration is acceleration control. ``yaw`` NaN keeps the current heading;
    a finite ``yawrate`` turns at that rate.
    """

    n: int
    pos: np.ndarray = field(init=False)
    vel: np.ndarray = field(init=False)
    acc: np.ndarray = field(init=False)
    yaw: np.ndarray = field(init=False)
    yawrate: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.pos = np.full((self.n, 3), np.nan)
        self.vel = np.full((self.n, 3), np.nan)
        self.acc = np.full((self.n, 3), np.nan)
        self.yaw = np.full(self.n, np.nan)
        self.yawrate = np.full(self.n, np.nan)

    def set(
        self,
        i: int | np.ndarray,
        pos: np.ndarray | None = None,
        vel: np.ndarray | None = None,
        acc: np.ndarray | None = None,
        yaw: float | None = None,
        yawrate: float | None = None,
    ) -> None:
        """Replace vehicle i's setpoint; arguments left out become unused (NaN)."""
        self.pos[i] = np.nan if pos is None else pos
        self.vel[i] = np.nan if vel is None else vel
        self.acc[i] = np.nan if acc is None else acc
        self.yaw[i] = np.nan if yaw is None else yaw
        self.yawrate[i] = np.nan if yawrate is None else yawrate


def _limit_tilt(body_z: np.ndarray, gains: ControlGains) -> tuple[np.ndarray, np.ndarray]:
    """Tilt ``body_z`` (unit, NED) back towards +z where it leans more than the tilt limit.

    Returns the limited vectors and a mask of the vehicles that were limited.
    """
    over = body_z[:, 2] < gains.cos_tilt_max
    if not over.any():
        return body_z, over
    horiz = body_z[:, :2]
    hnorm = np.maximum(quat.norm(horiz), 1e-9)
    limited = body_z.copy()
    limited[:, :2] = horiz * (gains.sin_tilt_max / hnorm)[:, None]
    limited[:, 2] = gains.cos_tilt_max
    return np.where(over[:, None], limited, body_z), over


def _body_z_to_attitude(body_z: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Attitude with body z axis ``body_z`` and heading ``yaw``: the yaw rotation, then the
    shortest tilt from the yawed frame's z axis onto ``body_z``."""
    c, s = np.cos(yaw), np.sin(yaw)
    # body_z in the yawed frame (rotate by -yaw about z)
    bx = c * body_z[:, 0] + s * body_z[:, 1]
    by = -s * body_z[:, 0] + c * body_z[:, 1]
    bz = body_z[:, 2]
    tilt = np.empty((body_z.shape[0], 4))
    tilt[:, 0] = 1.0 + bz
    tilt[:, 1] = -by
    tilt[:, 2] = bx
    tilt[:, 3] = 0.0
    norm = quat.norm(tilt)
    flipped = norm < 1e-6
    if flipped.any():
        tilt[flipped] = np.array([0.0, 1.0, 0.0, 0.0])
        norm[flipped] = 1.0
    tilt /= norm[:, None]
    q_yaw = np.zeros_like(tilt)
    q_yaw[:, 0] = np.cos(yaw / 2)
    q_yaw[:, 3] = np.sin(yaw / 2)
    return quat.multiply(q_yaw, tilt)


def _shortest_arc(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Quaternions rotating unit vectors a onto b (world frame)."""
    q = np.empty((a.shape[0], 4))
    q[:, 0] = 1.0 + (a * b).sum(axis=1)
    q[:, 1:] = quat.cross(a, b)
    norm = quat.norm(q)
    opposite = norm < 1e-6  # opposite vectors: rotate 180 deg about x
    if opposite.any():
        q[opposite] = np.array([0.0, 1.0, 0.0, 0.0])
        norm[opposite] = 1.0
    return q / norm[:, None]


class CascadeController:
    """Holds the integrators and the current thrust/attitude setpoints of N vehicles."""

    def __init__(self, airframe: Airframe, gains: ControlGains) -> None:
        n = gains.n
        self.airframe = airframe
        self.gains = gains
        self.n = n
        self.vel_int = np.zeros((n, 3))
        self.rate_int = np.zeros((n, 3))
        self.prev_rates = np.zeros((n, 3))
        self.thrust_sp = np.zeros((n, 3))  # NED, fraction of total nominal max thrust
        self.q_sp = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        self.yaw_hold = np.zeros(n)
        self.yawrate_ff = np.zeros(n)
        self.vel_sp = np.zeros((n, 3))  # last velocity setpoint, for telemetry
        self.hover_thr = np.full(n, airframe.hover_thrust_frac)
        self.body_z_sp = np.tile([0.0, 0.0, 1.0], (n, 1))
        self._nominal_total_n = 4.0 * airframe.motor_max_thrust_n
        self._alloc_inv = np.linalg.inv(airframe.allocation_matrix())
        self._inertia = airframe.inertia_kgm2

    def reset(self, mask: np.ndarray, state: QuadState) -> None:
        """Clear integrators and hold current heading for vehicles that are not flying."""
        if not mask.any():
            return
        self.vel_int[mask] = 0.0
        self.rate_int[mask] = 0.0
        self.thrust_sp[mask] = 0.0
        self.vel_sp[mask] = 0.0
        _, _, yaw = quat.to_euler(state.quat_wxyz[mask])
        self.yaw_hold[mask] = yaw
        self.q_sp[mask] = state.quat_wxyz[mask]
        self.body_z_sp[mask] = quat.body_z(state.quat_wxyz[mask])

    def update_position(self, state: QuadState, sp: Setpoints, dt: float, active: np.ndarray) -> None:
        """Position and velocity loops: new thrust vector and attitude setpoints."""
        g = self.gains
        pos, vel = state.pos_ned_m, state.vel_ned_mps
        pos_valid = np.isfinite(sp.pos)
        vel_given = np.isfinite(sp.vel)
        vel_valid = pos_valid | vel_given
        err = np.where(pos_valid, sp.pos - pos, 0.0)
        corr = g.kp3 * err
        if g.finite_acc.any():
            # ArduPilot's sqrt_controller: linear near the target, sqrt-shaped beyond
            # accel / p^2, so that braking within the acceleration limit is possible.
            dist = quat.norm(err[:, :2])
            linear = g.acc_xy_max / np.maximum(g.xy_p, 1e-6) ** 2
            sqrt_zone = g.finite_acc & (dist > linear)
            if sqrt_zone.any():
                speed = np.sqrt(2 * g.acc_xy_max[sqrt_zone] * (dist[sqrt_zone] - linear[sqrt_zone] / 2))
                corr[sqrt_zone, :2] = err[sqrt_zone, :2] * (speed / dist[sqrt_zone])[:, None]
        vel_sp = corr + np.where(vel_given, sp.vel, 0.0)
        # Horizontal speed limit on the norm, vertical limits apart (NED: up is negative).
        hspeed = quat.norm(vel_sp[:, :2])
        vel_sp[:, :2] *= np.minimum(1.0, g.xy_vel_max / np.maximum(hspeed, 1e-9))[:, None]
        vel_sp[:, 2] = np.minimum(np.maximum(vel_sp[:, 2], -g.z_vel_max_up), g.z_vel_max_dn)

        vel_err = np.where(vel_valid, vel_sp - vel, 0.0)
        acc_sp = g.kpv3 * vel_err + self.vel_int - g.kdv3 * state.accel_ned_mps2
        acc_sp = np.where(vel_valid, acc_sp, 0.0)
        acc_sp += np.where(np.isfinite(sp.acc), sp.acc, 0.0)
        acc_xy = quat.norm(acc_sp[:, :2])
        clipped = acc_xy > g.acc_xy_max
        if clipped.any():
            acc_sp[clipped, :2] *= (g.acc_xy_max[clipped] / acc_xy[clipped])[:, None]

        # PX4 PositionControl::_accelerationControl: tilt from horizontal acceleration with
        # gravity, collective from the vertical through the hover thrust.
        body_z = np.empty((self.n, 3))
        body_z[:, :2] = -acc_sp[:, :2]
        body_z[:, 2] = GRAVITY_MPS2
        body_z /= quat.norm(body_z)[:, None]
        body_z, tilted = _limit_tilt(body_z, g)
        collective = acc_sp[:, 2] * (self.hover_thr / GRAVITY_MPS2) - self.hover_thr
        collective /= np.maximum(body_z[:, 2], 0.1)
        collective = np.minimum(collective, -g.thr_min)
        saturated_up = collective <= -g.thr_max
        collective = np.maximum(collective, -g.thr_max)

        # Integrators with anti-windup: horizontally PX4's tilt correction (gain 2/Kp) and a
        # clamp while the acceleration limit acts; vertically, stop on thrust saturation.
        if tilted.any():
            # PX4's tilt anti-windup: drop the part of the error the tilt could not produce.
            acc_xy_lim = -body_z[:, :2] / body_z[:, 2:3] * GRAVITY_MPS2
            excess = np.where(tilted[:, None], acc_sp[:, :2] - acc_xy_lim, 0.0)
            vel_err[:, :2] -= 2.0 / g.kpv3[:, :2] * excess
        if clipped.any():
            vel_err[clipped, :2] = 0.0  # acceleration limit: no horizontal integration
        vel_err[:, 2] = np.where(saturated_up & (vel_err[:, 2] < 0), 0.0, vel_err[:, 2])
        integrate = vel_valid & active[:, None]
        self.vel_int += np.where(integrate, g.kiv3 * vel_err * dt, 0.0)
        np.minimum(np.maximum(self.vel_int, -GRAVITY_MPS2), GRAVITY_MPS2, out=self.vel_int)

        # Heading: explicit yaw, integrated yaw rate, or hold.
        yaw_valid = np.isfinite(sp.yaw)
        rate_only = np.isfinite(sp.yawrate) & ~yaw_valid
        yawrate = np.where(rate_only, sp.yawrate, 0.0)
        yaw = np.where(yaw_valid, sp.yaw, self.yaw_hold + yawrate * dt)
        self.yaw_hold = (yaw + np.pi) % (2 * np.pi) - np.pi
        self.yawrate_ff = yawrate

        thrust = body_z * collective[:, None]
        self.thrust_sp = np.where(active[:, None], thrust, 0.0)
        self.body_z_sp = np.where(active[:, None], body_z, self.body_z_sp)
        self.vel_sp = np.where(vel_valid, vel_sp, 0.0)
        self.q_sp = np.where(active[:, None], _body_z_to_attitude(body_z, self.yaw_hold), self.q_sp)

    def update_attitude_rates(self, state: QuadState, dt: float, active: np.ndarray, armed: np.ndarray) -> np.ndarray:
        """Attitude and rate loops and the mixer; returns motor commands (N, 4) in [0, 1]."""
        g = self.gains
        q = state.quat_wxyz
        # Reduced attitude (tilt) first, then yaw weighted in (PX4 AttitudeControl), worked in
        # the body frame: the shortest arc from the body z axis to the desired one.
        b = quat.rotate_inverse(q, self.body_z_sp)
        arc = np.empty((self.n, 4))
        arc[:, 0] = 1.0 + b[:, 2]
        arc[:, 1] = -b[:, 1]
        arc[:, 2] = b[:, 0]
        arc[:, 3] = 0.0
        norm = quat.norm(arc)
        flipped = norm < 1e-6  # desired thrust exactly opposite: roll over about x
        if flipped.any():
            arc[flipped] = np.array([0.0, 1.0, 0.0, 0.0])
            norm[flipped] = 1.0
        arc /= norm[:, None]
        # Remaining rotation to the full setpoint is a pure yaw in the reduced frame.
        q_mix = quat.multiply(quat.conjugate(arc), quat.multiply(quat.conjugate(q), self.q_sp))
        q_mix *= np.where(q_mix[:, 0] < 0, -1.0, 1.0)[:, None]
        w = np.minimum(q_mix[:, 0], 1.0)
        z = np.minimum(np.maximum(q_mix[:, 3], -1.0), 1.0)
        yw = np.cos(g.yaw_w * np.arccos(w))
        yz = np.sin(g.yaw_w * np.arcsin(z))
        # q_err = arc * [yw, 0, 0, yz]
        q_err = np.empty((self.n, 4))
        q_err[:, 0] = arc[:, 0] * yw - arc[:, 3] * yz
        q_err[:, 1] = arc[:, 1] * yw + arc[:, 2] * yz
        q_err[:, 2] = arc[:, 2] * yw - arc[:, 1] * yz
        q_err[:, 3] = arc[:, 0] * yz + arc[:, 3] * yw
        sign = np.where(q_err[:, 0] < 0, -2.0, 2.0)
        rate_sp = q_err[:, 1:] * sign[:, None] * g.att_gain3
        # Yaw-rate feed-forward: world-z rate expressed in the body frame.
        rate_sp += self.yawrate_ff[:, None] * quat.world_z_in_body(q)
        rate_sp = np.minimum(np.maximum(rate_sp, -g.rate_max), g.rate_max)

        omega = state.rates_frd_radps
        err = rate_sp - omega
        d_omega = (omega - self.prev_rates) / dt
        self.prev_rates = omega
        alpha = g.rate_p * err + self.rate_int - g.rate_d * d_omega
        inertia = self._inertia
        torque = alpha * inertia + quat.cross(omega, omega * inertia)

        t_avail = available_thrust_n(state.battery_voltage_v, self.airframe)
        collective_n = quat.norm(self.thrust_sp) * self._nominal_total_n
        cmd, saturated = self._mix(collective_n, torque, t_avail)

        integrate = active & ~saturated
        self.rate_int += np.where(integrate[:, None], g.rate_i * err * dt, 0.0)
        np.minimum(np.maximum(self.rate_int, -20.0), 20.0, out=self.rate_int)

        idle = np.where(armed, self.airframe.motor_idle_frac, 0.0)
        return np.where(active[:, None], cmd, idle[:, None])

    def _mix(self, collective_n: np.ndarray, torque: np.ndarray, t_avail: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Allocate with saturation handling: roll/pitch first, then collective, yaw last."""
        inv = self._alloc_inv  # columns: collective, roll, pitch, yaw
        lo = self.airframe.motor_idle_frac * t_avail
        hi = t_avail
        u_rp = torque[:, :2] @ inv[:, 1:3].T
        u_y = torque[:, 2:3] * inv[:, 3]
        rp_max, rp_min = u_rp.max(axis=1), u_rp.min(axis=1)
        # Roll/pitch larger than the motors' range: scale them down.
        span = rp_max - rp_min
        rp_scale = np.minimum(1.0, (hi - lo) / np.maximum(span, 1e-12))
        u_rp *= rp_scale[:, None]
        rp_max *= rp_scale
        rp_min *= rp_scale
        # Shift collective so roll/pitch fit inside [lo, hi].
        wanted = collective_n * 0.25
        t_each = np.minimum(np.maximum(wanted, lo - rp_min), hi - rp_max)
        base = u_rp + t_each[:, None]
        # Yaw gets what is left: the largest k in [0, 1] keeping every motor in range.
        with np.errstate(divide="ignore", invalid="ignore"):
            room = np.where(u_y > 0, (hi[:, None] - base) / u_y, np.where(u_y < 0, (lo[:, None] - base) / u_y, np.inf))
        k = np.minimum(np.maximum(room.min(axis=1), 0.0), 1.0)
        u = base + u_y * k[:, None]
        saturated = (rp_scale < 1.0) | (k < 1.0) | (np.abs(t_each - wanted) > 1e-9)
        cmd = np.minimum(np.maximum(u / t_avail[:, None], 0.0), 1.0)
        return cmd, saturated
