"""Exact affine maps between each vehicle's LOCAL_NED frame and the simulation's world frame.

Both are tangent-plane (NED) frames of the same ellipsoid, so each is a rotation plus a
translation of ECEF and the map between them is exactly affine:
``world = A_i @ local + b_i`` with ``b_i`` the world position of vehicle i's home. The
matrices come from pymap3d once at start; converting a setpoint or a whole telemetry frame
is then one small matrix product instead of a geodetic round trip.
"""

from __future__ import annotations

import numpy as np
import pymap3d

from sitl.geo import Origin


def local_frames(home_geo: np.ndarray, origin: Origin) -> tuple[np.ndarray, np.ndarray]:
    """(A, b): A (N, 3, 3), b (N, 3) with world = A @ local + b for each vehicle."""
    n = home_geo.shape[0]
    pts = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    a = np.empty((n, 3, 3))
    b = np.empty((n, 3))
    for i in range(n):
        lat, lon, alt = home_geo[i]
        x, y, z = pymap3d.ned2ecef(pts[:, 0], pts[:, 1], pts[:, 2], lat, lon, alt)
        nn, ee, dd = pymap3d.ecef2ned(x, y, z, origin.lat_deg, origin.lon_deg, origin.alt_m)
        world = np.column_stack([nn, ee, dd])
        b[i] = world[0]
        a[i] = (world[1:] - world[0]).T
    return a, b


def to_world(a: np.ndarray, b: np.ndarray, local: np.ndarray) -> np.ndarray:
    """Positions (N, 3) from each vehicle's LOCAL_NED into the world frame."""
    return np.einsum("nij,nj->ni", a, local) + b


def to_local(a: np.ndarray, b: np.ndarray, world: np.ndarray) -> np.ndarray:
    """Positions (N, 3) from the world frame into each vehicle's LOCAL_NED (A is orthonormal)."""
    return np.einsum("nji,nj->ni", a, world - b)


def rotate_to_local(a: np.ndarray, world_vec: np.ndarray) -> np.ndarray:
    """Free vectors (velocities) from world axes into each vehicle's local axes."""
    return np.einsum("nji,nj->ni", a, world_vec)
