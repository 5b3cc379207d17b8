"""Airframe parameters of the simulated quadrotor, loaded from a YAML file.

Every value in an airframe file is written as ``{value: ..., unit: ..., source: ...}`` so a
reader can see where each number comes from; the loader checks the unit against the one the
physics expects and names the file and key of anything malformed.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, fields
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from sitl.errors import ConfigError
from sitl.yamlfile import parse_yaml, read_yaml

GRAVITY_MPS2 = 9.80665
AIR_DENSITY_KGPM3 = 1.225

# key -> (expected unit, minimum allowed, maximum allowed)
_SCALARS: dict[str, tuple[str, float, float]] = {
    "mass": ("kg", 0.01, 100.0),
    "arm_length": ("m", 0.01, 5.0),
    "inertia_xx": ("kg*m^2", 1e-6, 100.0),
    "inertia_yy": ("kg*m^2", 1e-6, 100.0),
    "inertia_zz": ("kg*m^2", 1e-6, 100.0),
    "motor_max_thrust": ("N", 0.01, 1000.0),
    "motor_time_constant": ("s", 1e-4, 1.0),
    "motor_idle": ("fraction", 0.0, 0.3),
    "yaw_moment_coefficient": ("m", 1e-5, 1.0),
    "linear_drag": ("N*s/m", 0.0, 100.0),
    "rate_damping": ("N*m*s/rad", 0.0, 10.0),
    "rotor_radius": ("m", 0.005, 2.0),
    "figure_of_merit": ("fraction", 0.05, 1.0),
    "drive_efficiency": ("fraction", 0.05, 1.0),
    "avionics_current": ("A", 0.0, 50.0),
    "battery_cells": ("count", 1, 14),
    "battery_capacity": ("mAh", 10, 1e6),
    "battery_internal_resistance": ("ohm", 0.0, 10.0),
    "collision_radius": ("m", 0.01, 10.0),
    "hard_landing_speed": ("m/s", 0.1, 50.0),
}
_CURVES: dict[str, str] = {"battery_ocv_soc": "fraction", "battery_ocv_cell": "V"}


@dataclass(frozen=True)
class Airframe:
    """Physical parameters of one quadrotor type (SI units)."""

    name: str
    mass_kg: float
    arm_length_m: float
    inertia_xx_kgm2: float
    inertia_yy_kgm2: float
    inertia_zz_kgm2: float
    motor_max_thrust_n: float
    motor_time_constant_s: float
    motor_idle_frac: float
    yaw_moment_coefficient_m: float
    linear_drag_nspm: float
    rate_damping_nmsprad: float
    rotor_radius_m: float
    figure_of_merit: float
    drive_efficiency: float
    avionics_current_a: float
    battery_cells: int
    battery_capacity_mah: float
    battery_internal_resistance_ohm: float
    battery_ocv_soc: tuple[float, ...]
    battery_ocv_cell_v: tuple[float, ...]
    collision_radius_m: float
    hard_landing_speed_mps: float

    @property
    def weight_n(self) -> float:
        return self.mass_kg * GRAVITY_MPS2

    @property
    def hover_thrust_frac(self) -> float:
        """Collective thrust needed to hover, as a fraction of the four motors' maximum."""
        return self.weight_n / (4.0 * self.motor_max_thrust_n)

    @property
    def inertia_kgm2(self) -> np.ndarray:
        return np.array([self.inertia_xx_kgm2, self.inertia_yy_kgm2, self.inertia_zz_kgm2])

    @property
    def rotor_disc_area_m2(self) -> float:
        return math.pi * self.rotor_radius_m**2

    def allocation_matrix(self) -> np.ndarray:
        """Map motor thrusts (N) to [collective thrust N, roll, pitch, yaw torque N*m].

        PX4 quad X motor order: 1 front-right (CCW), 2 rear-left (CCW), 3 front-left (CW),
        4 rear-right (CW); body frame FRD. A thrust T at (x, y) gives roll torque -y*T and pitch
        torque x*T; a CCW rotor's drag torque yaws the body clockwise seen from above, which is
        positive yaw about the FRD z axis.
        """
        d = self.arm_length_m / math.sqrt(2.0)
        x = np.array([d, -d, d, -d])
        y = np.array([d, -d, -d, d])
        spin = np.array([1.0, 1.0, -1.0, -1.0])  # +1 CCW
        return np.vstack([np.ones(4), -y, x, spin * self.yaw_moment_coefficient_m])


_FIELD_OF_KEY = {
    "mass": "mass_kg",
    "arm_length": "arm_length_m",
    "inertia_xx": "inertia_xx_kgm2",
    "inertia_yy": "inertia_yy_kgm2",
    "inertia_zz": "inertia_zz_kgm2",
    "motor_max_thrust": "motor_max_thrust_n",
    "motor_time_constant": "motor_time_constant_s",
    "motor_idle": "motor_idle_frac",
    "yaw_moment_coefficient": "yaw_moment_coefficient_m",
    "linear_drag": "linear_drag_nspm",
    "rate_damping": "rate_damping_nmsprad",
    "rotor_radius": "rotor_radius_m",
    "figure_of_merit": "figure_of_merit",
    "drive_efficiency": "drive_efficiency",
    "avionics_current": "avionics_current_a",
    "battery_cells": "battery_cells",
    "battery_capacity": "battery_capacity_mah",
    "battery_internal_resistance": "battery_internal_resistance_ohm",
    "battery_ocv_soc": "battery_ocv_soc",
    "battery_ocv_cell": "battery_ocv_cell_v",
    "collision_radius": "collision_radius_m",
    "hard_landing_speed": "hard_landing_speed_mps",
}
assert set(_FIELD_OF_KEY.values()) | {"name"} == {f.name for f in fields(Airframe)}


def _entry(path: str, data: dict[str, Any], key: str, unit: str) -> Any:
    if key not in data:
        raise ConfigError(f"{path}: missing key '{key}' (expected {{value, unit: {unit}, source}})")
    entry = data[key]
    if not isinstance(entry, dict) or "value" not in entry:
        raise ConfigError(f"{path}: key '{key}' must be a mapping with 'value', 'unit', 'source'")
    if entry.get("unit") != unit:
        raise ConfigError(f"{path}: key '{key}' has unit {entry.get('unit')!r}, expected {unit!r}")
    if not isinstance(entry.get("source"), str) or not entry["source"].strip():
        raise ConfigError(f"{path}: key '{key}' needs a 'source' saying where the value comes from")
    return entry["value"]


def parse_airframe(data: Any, path: str) -> Airframe:
    """Validate a parsed YAML document and build an Airframe; errors name file and key."""
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of airframe keys at the top level")
    unknown = set(data) - set(_SCALARS) - set(_CURVES) - {"name"}
    if unknown:
        raise ConfigError(f"{path}: unknown key '{sorted(unknown)[0]}'")
    values: dict[str, Any] = {"name": str(data.get("name", Path(path).stem))}
    for key, (unit, lo, hi) in _SCALARS.items():
        raw = _entry(path, data, key, unit)
        if isinstance(raw, bool) or not isinstance(raw, int | float) or not math.isfinite(raw):
            raise ConfigError(f"{path}: key '{key}' must be a finite number, got {raw!r}")
        if not lo <= raw <= hi:
            raise ConfigError(f"{path}: key '{key}' = {raw} is outside [{lo}, {hi}] {unit}")
        values[_FIELD_OF_KEY[key]] = int(raw) if unit == "count" else float(raw)
    curves: dict[str, tuple[float, ...]] = {}
    for key, unit in _CURVES.items():
        raw = _entry(path, data, key, unit)
        if not isinstance(raw, list) or len(raw) < 2:
            raise ConfigError(f"{path}: key '{key}' must be a list of at least two numbers")
        try:
            curves[key] = tuple(float(v) for v in raw)
        except (TypeError, ValueError):
            raise ConfigError(f"{path}: key '{key}' must contain only numbers") from None
        values[_FIELD_OF_KEY[key]] = curves[key]
    soc = curves["battery_ocv_soc"]
    if len(soc) != len(curves["battery_ocv_cell"]):
        raise ConfigError(f"{path}: 'battery_ocv_soc' and 'battery_ocv_cell' differ in length")
    if soc[0] != 0.0 or soc[-1] != 1.0 or any(b <= a for a, b in itertools.pairwise(soc)):
        raise ConfigError(f"{path}: 'battery_ocv_soc' must rise strictly from 0.0 to 1.0")
    if values["motor_max_thrust_n"] * 4 <= values["mass_kg"] * GRAVITY_MPS2:
        raise ConfigError(f"{path}: key 'motor_max_thrust' too small: four motors cannot lift 'mass'")
    return Airframe(**values)


def load_airframe(path: str | Path | None = None) -> Airframe:
    """Load an airframe file; None loads the bundled default ``quad_x_1kg``."""
    if path is None:
        text = resources.files("sitl").joinpath("airframes/quad_x_1kg.yaml").read_text()
        return parse_airframe(parse_yaml(text, "quad_x_1kg.yaml"), "quad_x_1kg.yaml")
    return parse_airframe(read_yaml(path, "airframe file"), str(path))
