"""The swarm's shared ENU frame and each vehicle's own LOCAL_NED frame.

Vehicles report LOCAL_POSITION_NED about their own EKF origin (GPS_GLOBAL_ORIGIN, else their
home). Both that frame and the shared ENU frame are tangent frames of the WGS-84 ellipsoid, so
the map between them is exactly affine, ``enu = A @ ned + b``; A and b come from pymap3d once
per vehicle origin, after which positions and setpoints convert with one small product.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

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

    @cached_property
    def _to_ned_rows(self) -> tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]:
        r0, r1, r2 = (tuple(float(x) for x in row) for row in self.a.T)
        return r0, r1, r2  # type: ignore[return-value]

    @cached_property
    def _b_floats(self) -> tuple[float, float, float]:
        return float(self.b[0]), float(self.b[1]), float(self.b[2])

    def enu_to_ned_floats(self, enu: tuple[float, float, float], is_vec: bool) -> tuple[float, float, float]:
        """``vec_enu_to_ned`` (``is_vec``) or ``enu_to_ned`` of one vector in plain floats: the
        setpoint path converts one per vehicle and tick, where building arrays cost more than
        the nine products (the results agree to rounding, 1e-12 m)."""
        e, n, u = enu
        if not is_vec:
            b = self._b_floats
            e, n, u = e - b[0], n - b[1], u - b[2]
        r0, r1, r2 = self._to_ned_rows
        return (r0[0] * e + r0[1] * n + r0[2] * u, r1[0] * e + r1[1] * n + r1[2] * u, r2[0] * e + r2[1] * n + r2[2] * u)


def geodetic_to_enu(point: Geodetic, swarm: Geodetic) -> np.ndarray:
    e, n, u = pymap3d.geodetic2enu(point.lat_deg, point.lon_deg, point.alt_m, swarm.lat_deg, swarm.lon_deg,
                                   swarm.alt_m)  # fmt: skip
    return np.array([e, n, u], dtype=float)


def yaw_ned_to_enu(yaw_ned_rad: float) -> float:
    """Heading (clockwise from north) to the ENU yaw (counter-clockwise from east)."""
    return float((np.pi / 2 - yaw_ned_rad + np.pi) % (2 * np.pi) - np.pi)


def yaw_enu_to_ned(yaw_enu_rad: float) -> float:
    return yaw_ned_to_enu(yaw_enu_rad)  # the map is its own inverse
