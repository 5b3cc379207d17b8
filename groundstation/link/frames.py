"""The swarm's shared ENU frame and each vehicle's own LOCAL_NED frame.

Vehicles report LOCAL_POSITION_NED about their own EKF origin (GPS_GLOBAL_ORIGIN, else their
home). Both that frame and the shared ENU frame are tangent frames of the WGS-84 ellipsoid, so
the map between them is exactly affine, ``enu = A @ ned + b``; A and b come from pymap3d once
per vehicle origin, after which positions and setpoints convert with one small product.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pymap3d


@dataclass(frozen=True)
class Geodetic:
    lat_deg: float
    lon_deg: float
    alt_m: float


@dataclass(frozen=True)
class LocalFrame:
    """Vehicle LOCAL_NED (origin ``origin``) into the shared ENU frame (origin ``swarm``)."""

    origin: Geodetic
    swarm: Geodetic
    a: np.ndarray  # (3, 3)
    b: np.ndarray  # (3,)

    @classmethod
    def between(cls, origin: Geodetic, swarm: Geodetic) -> LocalFrame:
        pts = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
        x, y, z = pymap3d.ned2ecef(pts[:, 0], pts[:, 1], pts[:, 2], origin.lat_deg, origin.lon_deg, origin.alt_m)
        e, n, u = pymap3d.ecef2enu(x, y, z, swarm.lat_deg, swarm.lon_deg, swarm.alt_m)
        enu = np.column_stack([e, n, u])
        return cls(origin, swarm, (enu[1:] - enu[0]).T.copy(), enu[0].copy())

    def ned_to_enu(self, ned: np.ndarray) -> np.ndarray:
        return self.a @ np.asarray(ned, dtype=float) + self.b

    def enu_to_ned(self, enu: np.ndarray) -> np.ndarray:
        return self.a.T @ (np.asarray(enu, dtype=float) - self.b)

    def vec_ned_to_enu(self, vec: np.ndarray) -> np.ndarray:
        return self.a @ np.asarray(vec, dtype=float)

    def vec_enu_to_ned(self, vec: np.ndarray) -> np.ndarray:
        return self.a.T @ np.asarray(vec, dtype=float)


def geodetic_to_enu(point: Geodetic, swarm: Geodetic) -> np.ndarray:
    e, n, u = pymap3d.geodetic2enu(point.lat_deg, point.lon_deg, point.alt_m, swarm.lat_deg, swarm.lon_deg,
                                   swarm.alt_m)  # fmt: skip
    return np.array([e, n, u], dtype=float)


def yaw_ned_to_enu(yaw_ned_rad: float) -> float:
    """Heading (clockwise from north) to the ENU yaw (counter-clockwise from east)."""
    return float((np.pi / 2 - yaw_ned_rad + np.pi) % (2 * np.pi) - np.pi)


def yaw_enu_to_ned(yaw_enu_rad: float) -> float:
    return yaw_ned_to_enu(yaw_enu_rad)  # the map is its own inverse
