"""Geodesy for the simulator, through pymap3d.

The physics runs in one flat NED frame tangent at the simulation origin; geodetic positions
come from that frame. Each vehicle's LOCAL_NED frame is the tangent frame at its own home
(see :mod:`sitl.frames`), as a real autopilot's EKF origin would be.
Altitudes are treated as AMSL (the geoid is taken to coincide with the ellipsoid here).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pymap3d

# PX4 SITL's default home (PX4_HOME_LAT/LON/ALT in PX4-Autopilot's simulator startup).
DEFAULT_ORIGIN = (47.397742, 8.545594, 488.0)


@dataclass(frozen=True)
class Origin:
    lat_deg: float
    lon_deg: float
    alt_m: float


def world_to_geodetic(ned: np.ndarray, origin: Origin) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    lat, lon, alt = pymap3d.ned2geodetic(ned[:, 0], ned[:, 1], ned[:, 2], origin.lat_deg, origin.lon_deg, origin.alt_m)
    return np.asarray(lat), np.asarray(lon), np.asarray(alt)


def geodetic_to_world(lat: np.ndarray, lon: np.ndarray, alt: np.ndarray, origin: Origin) -> np.ndarray:
    n, e, d = pymap3d.geodetic2ned(lat, lon, alt, origin.lat_deg, origin.lon_deg, origin.alt_m)
    return np.column_stack([np.atleast_1d(n), np.atleast_1d(e), np.atleast_1d(d)])
