"""The simulation: N vehicles' physics, controllers, autopilot logic and world in lockstep.

``Simulation.step_frame()`` advances one control frame (``FRAME_STEPS`` physics steps); it
takes no wall-clock time and opens no sockets, so scenarios can be run as fast as the CPU
allows. The MAVLink side (:mod:`sitl.endpoint`) and the real-time runner
(:mod:`sitl.runner`) sit on top.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from sitl import frames, geo, networks, quat
from sitl.airframe import Airframe, load_airframe
from sitl.control import CascadeController, ControlGains, Setpoints
from sitl.physics import initial_state, state_of_charge, step
from sitl.wind import Wind
from sitl.world import Collision, CollisionMonitor, World

log = logging.getLogger(__name__)

PHYSICS_HZ = 250
FRAME_STEPS = 5  # physics steps per control frame: 50 Hz position control and telemetry
FRAME_S = FRAME_STEPS / PHYSICS_HZ
LOGIC_DIVIDER = 5  # autopilot logic (modes, failsafes) every 5 frames: 10 Hz
LAND_DETECT_S = 0.5  # ground contact with low thrust for this long means landed


@dataclass(frozen=True)
class SimConfig:
    drones: int = 1
    autopilots: tuple[str, ...] = ("px4",)  # one entry, or one per vehicle
    origin: geo.Origin = field(default_factory=lambda: geo.Origin(*geo.DEFAULT_ORIGIN))
    spacing_m: float = 3.0
    airframe: Airframe | None = None
    world: World = field(default_factory=World)
    wind_mean_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gust_std_mps: float = 0.0
    seed: int = 0
    first_sysid: int = 1  # vehicle i has sysid first_sysid + i, like PX4's instance numbering
    # Vehicles per GCS network (at most 254; None: as many as fit, split evenly): vehicle i is
    # on network i // network_size, which sends to GCS port + network, with sysid
    # first_sysid + i % network_size.
    network_size: int | None = None

    @property
    def per_network(self) -> int:
        return self.network_size or networks.balanced_network_size(self.drones)

    @property
    def networks(self) -> int:
        return networks.network_count(self.drones, self.per_network)

    def autopilot_of(self, i: int) -> str:
        return self.autopilots[i % len(self.autopilots)]


def spawn_grid(n: int, spacing_m: float) -> np.ndarray:
    """Home positions (world NED, on the ground): a near-square grid growing east then north."""
    cols = math.ceil(math.sqrt(n))
    idx = np.arange(n)
    return np.column_stack([(idx // cols) * spacing_m, (idx % cols) * spacing_m, np.zeros(n)])


class Simulation:
    """All vehicles of one simulator process."""

    def __init__(self, config: SimConfig) -> None:
        from sitl.vehicle import make_vehicle  # late: vehicles import the simulation types

        if config.drones < 1:
            raise ValueError("at least one drone")
        self.config = config
        self.n = n = config.drones
        self.airframe = config.airframe or load_airframe()
        self.origin = config.origin
        self.t_s = 0.0
        self.frame = 0
        self.home_world_ned = spawn_grid(n, config.spacing_m)
        lat, lon, alt = geo.world_to_geodetic(self.home_world_ned, self.origin)
        self.home_geo = np.column_stack([lat, lon, alt])
        self.local_a, self.local_b = frames.local_frames(self.home_geo, self.origin)
        self.state = initial_state(self.home_world_ned, np.zeros(n), self.airframe)
        self.gains = ControlGains(n)
        self.ctrl = CascadeController(self.airframe, self.gains)
        self.sp = Setpoints(n)
        self.armed = np.zeros(n, bool)
        self.flying = np.zeros(n, bool)  # controller active (else idle or stopped motors)
        self.landed = np.ones(n, bool)
        self._ground_time = np.full(n, LAND_DETECT_S)
        self.touchdown_speed = np.zeros(n)
        self.wind = Wind(config.wind_mean_ned_mps, config.gust_std_mps, config.seed)
        self.collisions = CollisionMonitor(
            config.world, self.airframe.collision_radius_m, self.airframe.hard_landing_speed_mps
        )
        self.on_collision: Callable[[Collision], None] | None = None
        self.vehicles = [make_vehicle(self, i, config.autopilot_of(i)) for i in range(n)]

    # ---- frames -------------------------------------------------------------------------
    def local_to_world(self, i: int, local_ned: np.ndarray) -> np.ndarray:
        """A position in vehicle i's LOCAL_NED frame, in the simulation's world frame."""
        return self.local_a[i] @ np.asarray(local_ned, dtype=float) + self.local_b[i]

    def local_vec_to_world(self, i: int, vec: np.ndarray) -> np.ndarray:
        return self.local_a[i] @ np.asarray(vec, dtype=float)

    def world_to_local(self, i: int, world_ned: np.ndarray) -> np.ndarray:
        return self.local_a[i].T @ (np.asarray(world_ned, dtype=float) - self.local_b[i])

    def geodetic_to_world(self, lat: float, lon: float, alt: float) -> np.ndarray:
        return geo.geodetic_to_world(np.array([lat]), np.array([lon]), np.array([alt]), self.origin)[0]

    def yaw(self, i: int) -> float:
        _, _, yaw = quat.to_euler(self.state.quat_wxyz[i : i + 1])
        return float(yaw[0])

    def soc(self) -> np.ndarray:
        return state_of_charge(self.state.battery_used_mah, self.airframe)

    def set_flying(self, i: int, flying: bool) -> None:
        """Turn vehicle i's controller on (from a clean state) or off (idle motors)."""
        if flying and not self.flying[i]:
            mask = np.zeros(self.n, bool)
            mask[i] = True
            self.ctrl.reset(mask, self.state)
        self.flying[i] = flying

    # ---- stepping -----------------------------------------------------------------------
    def step_frame(self) -> None:
        dt = 1.0 / PHYSICS_HZ
        self.flying &= self.armed
        wind = self.wind.sample(FRAME_S)
        self.ctrl.update_position(self.state, self.sp, FRAME_S, self.flying)
        touchdown_speed = np.zeros(self.n)
        for _ in range(FRAME_STEPS):
            cmd = self.ctrl.update_attitude_rates(self.state, dt, self.flying, self.armed)
            self.state, events = step(self.state, cmd, self.airframe, dt, wind)
            touchdown_speed = np.maximum(touchdown_speed, events.touchdown_speed_mps)
        self.t_s += FRAME_S
        self.frame += 1
        self._detect_landing()
        self._check_collisions(touchdown_speed)
        if self.frame % LOGIC_DIVIDER == 0:
            for vehicle in self.vehicles:
                vehicle.tick(self.t_s)

    def _detect_landing(self) -> None:
        thrust = self.state.motor_thrust_n.sum(axis=1)
        resting = self.state.on_ground & (thrust < 0.9 * self.airframe.weight_n)
        self._ground_time = np.where(resting, self._ground_time + FRAME_S, 0.0)
        self.landed = self._ground_time >= LAND_DETECT_S

    def _check_collisions(self, touchdown_speed: np.ndarray) -> None:
        pos = self.state.pos_ned_m
        vel = self.state.vel_ned_mps
        enu = np.column_stack([pos[:, 1], pos[:, 0], -pos[:, 2]])
        venu = np.column_stack([vel[:, 1], vel[:, 0], -vel[:, 2]])
        for event in self.collisions.check(self.t_s, enu, venu, touchdown_speed):
            if self.on_collision is not None:
                self.on_collision(event)

    def run(self, seconds: float) -> None:
        for _ in range(round(seconds / FRAME_S)):
            self.step_frame()


def autopilot_names(value: str, n: int) -> Sequence[str]:
    """Parse ``px4``, ``ardupilot`` or a comma list (one per vehicle, cycled)."""
    names = [v.strip().lower() for v in value.split(",") if v.strip()]
    if not names or any(v not in ("px4", "ardupilot") for v in names):
        raise ValueError(f"--autopilot {value!r}: expected px4, ardupilot or a comma list of them")
    return [names[i % len(names)] for i in range(n)] if len(names) > 1 else names
