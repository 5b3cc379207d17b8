"""Vectorised quaternion helpers, Hamilton convention, scalar first ``[w, x, y, z]``.

A quaternion ``q`` rotates body (FRD) vectors into the world (NED) frame. Arrays are
``(N, 4)``; the functions are the few that the physics and controller hot paths need, written
for batches (scipy's Rotation is used to check them in the tests).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    out = np.empty(a.shape if a.shape == b.shape else np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = aw * bw - ax * bx - ay * by - az * bz
    out[..., 1] = aw * bx + ax * bw + ay * bz - az * by
    out[..., 2] = aw * by - ax * bz + ay * bw + az * bx
    out[..., 3] = aw * bz + ax * by - ay * bx + az * bw
    return out


def conjugate(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def normalize(q: np.ndarray) -> np.ndarray:
    return q / np.sqrt((q * q).sum(axis=-1, keepdims=True))


def norm(v: np.ndarray) -> np.ndarray:
    """Row norms of ``(N, k)`` vectors (cheaper than ``np.linalg.norm`` for small k)."""
    return np.sqrt((v * v).sum(axis=-1))


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products of ``(N, 3)`` arrays (np.cross is slow for small N)."""
    out = np.empty(a.shape if a.shape == b.shape else np.broadcast_shapes(a.shape, b.shape))
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def body_z(q: np.ndarray) -> np.ndarray:
    """The body z (down) axis in the world frame: third column of ``to_matrix(q)``."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty((*q.shape[:-1], 3))
    out[..., 0] = 2 * (x * z + w * y)
    out[..., 1] = 2 * (y * z - w * x)
    out[..., 2] = 1 - 2 * (x * x + y * y)
    return out


def rotate_inverse(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """World vectors ``(N, 3)`` expressed in the body frame: ``R(q).T @ v`` row by row."""
    u = -q[..., 1:]
    t = 2.0 * cross(u, v)
    return v + q[..., 0:1] * t + cross(u, t)


def world_z_in_body(q: np.ndarray) -> np.ndarray:
    """The world z axis expressed in the body frame: third row of ``to_matrix(q)``."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty((*q.shape[:-1], 3))
    out[..., 0] = 2 * (x * z - w * y)
    out[..., 1] = 2 * (y * z + w * x)
    out[..., 2] = 1 - 2 * (x * x + y * y)
    return out


def to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(N, 3, 3)`` with ``v_world = R @ v_body``."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    r = np.empty((*q.shape[:-1], 3, 3))
    r[..., 0, 0] = 1 - 2 * (y * y + z * z)
    r[..., 0, 1] = 2 * (x * y - w * z)
    r[..., 0, 2] = 2 * (x * z + w * y)
    r[..., 1, 0] = 2 * (x * y + w * z)
    r[..., 1, 1] = 1 - 2 * (x * x + z * z)
    r[..., 1, 2] = 2 * (y * z - w * x)
    r[..., 2, 0] = 2 * (x * z - w * y)
    r[..., 2, 1] = 2 * (y * z + w * x)
    r[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def from_matrix(r: np.ndarray) -> np.ndarray:
    """Quaternions (w >= 0) from rotation matrices ``(N, 3, 3)``, through scipy."""
    xyzw = Rotation.from_matrix(r.reshape(-1, 3, 3)).as_quat()
    q = xyzw[:, [3, 0, 1, 2]]
    q *= np.where(q[:, 0] < 0, -1.0, 1.0)[:, None]
    return q.reshape((*r.shape[:-2], 4))


def from_euler(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Aerospace ZYX Euler angles (rad) to quaternions."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=-1,
    )


def to_euler(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quaternions to aerospace ZYX Euler angles (roll, pitch, yaw) in rad."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def integrate(q: np.ndarray, omega_body: np.ndarray, dt: float) -> np.ndarray:
    """Advance attitudes by body rates ``(N, 3)`` rad/s over ``dt`` (exact for constant rate)."""
    half = (0.5 * dt) * norm(omega_body)
    # sin(half)/|omega| -> 0.5*dt as the angle -> 0; np.sinc(x) = sin(pi x)/(pi x)
    k = (0.5 * dt) * np.sinc(half / np.pi)
    dq = np.empty(q.shape)
    dq[..., 0] = np.cos(half)
    dq[..., 1:] = omega_body * k[..., None]
    return normalize(multiply(q, dq))
