"""The control loop: a fixed-rate tick on absolute deadlines, on the asyncio loop.

Each tick takes the newest operator sample, moves the leader's reference, computes the
followers' Reynolds velocities from what each could sense, passes every command through the
safety layer and hands the setpoints to the link, which sends them at once. It measures its
own rate, jitter, and the latency from an input sample's timestamp to its setpoints' send.

It ticks at ``rate_hz`` of the fleet's clock (simulated time, when gs flies a SITL faster than
real time: 50 Hz of simulated time is 50 x K Hz of wall time). Its tick, dead-man and staleness
times are clock seconds; its jitter, timer lateness and latency statistics are wall seconds
(clock seconds over the clock's rate), so they measure the ground station's own timeliness
and compare with a real-time flight's.
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import logging
import math
import select
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import TypeVar

import numpy as np
from scipy.spatial.distance import pdist

from groundstation.clock import Clock
from groundstation.course.course import Course
from groundstation.link import flavours
from groundstation.link.fleet import Fleet
from groundstation.link.streamer import Setpoint
from groundstation.swarm import reynolds, safety
from groundstation.swarm.leader import DofCommand, LeaderCommander, LeaderConfig
from groundstation.swarm.spread import SpreadController, mean_spacing_m

T = TypeVar("T")
log = logging.getLogger(__name__)
DRONE_RADIUS_M = 0.35
LEASH_M = 3.0  # furthest the leader's reference may run ahead of the leader
STATS_CAP = 30_000  # per-tick samples kept: 10 minutes at 50 Hz (up to twice that before a trim)
HOLD_BRAKE_GAIN = 2.0  # held vehicles are commanded -gain x their measured velocity on top of zero
SPIN_S = 0.004  # the last stretch before a deadline is waited out in select, not on a timer
# LOCAL_POSITION_NED is asked for at 50 Hz: 25 missing in a row is a cut link, not packet loss.
POSITION_STALE_S = 0.5


class Recent(list[T]):
    """A list that keeps only its newest ``cap`` to ``2 cap`` items (trimmed in one go, so an
    append costs O(1) amortised)."""

    def __init__(self, cap: int = STATS_CAP) -> None:
        super().__init__()
        self.cap = cap

    def append(self, item: T) -> None:
        super().append(item)
        if len(self) > 2 * self.cap:
            del self[: len(self) - self.cap]


@dataclass
class LoopStats:
    """Per-tick samples keep the newest 10-20 minutes (:class:`Recent`): an hours-long flight stays
    bounded in memory, and its report's percentiles are over that stretch."""

    ticks: int = 0
    jitter_s: Recent[float] = field(default_factory=lambda: Recent())
    latency_s: Recent[float] = field(default_factory=lambda: Recent())
    send_s: Recent[float] = field(default_factory=lambda: Recent())  # of the latency: handing setpoints to the link
    timer_late_s: Recent[float] = field(default_factory=lambda: Recent())  # the event loop's own timer
    holds: int = 0
    errors: int = 0  # ticks that raised (and sent nothing)
    min_separation_m: float = float("inf")
    spread_samples: Recent[tuple[float, float]] = field(default_factory=lambda: Recent())  # (commanded, achieved)


class SwarmLoop:
    def __init__(
        self,
        fleet: Fleet,
        sysids: list[int],
        source: Callable[[float], DofCommand | None],
        course: Course | None = None,
        rate_hz: float = 50.0,
        rules: reynolds.ReynoldsParams | None = None,
        limits: safety.SafetyLimits | None = None,
        leader_config: LeaderConfig | None = None,
    ) -> None:
        self.fleet = fleet
        self.sysids = list(sysids)
        self.leader = self.sysids[0]
        self.source = source
        self.course = course
        self.dt = 1.0 / rate_hz
        # Planar rules: followers spread out horizontally and hold the leader's altitude, so the
        # swarm never stacks vehicles above one another (downwash, and landing on each other).
        self.rules = rules or reynolds.ReynoldsParams(k_coh=0.4, k_sep=1.2, k_ali=0.6, k_mig=0.25,
                                                      max_speed_mps=3.0, max_accel_mps2=2.5, planar=True)  # fmt: skip
        self.limits = limits or safety.SafetyLimits()
        self.spread_ctl = SpreadController(self.rules.k_coh)
        pos = self._positions()[0]
        self.commander = LeaderCommander(leader_config or LeaderConfig(), pos[0])
        self.prev_cmd = np.zeros((len(self.sysids), 3))
        self.stats = LoopStats()
        self.running = False
        self._failing: Exception | None = None
        self.last_report: safety.SafetyReport | None = None
        boxes = course.world.all_boxes() if course else []
        self._box_c = np.array([b.center_enu_m for b in boxes]).reshape(-1, 3)
        self._box_h = np.array([b.size_m for b in boxes]).reshape(-1, 3) / 2
        spheres = course.world.spheres if course else ()
        self._sph_c = np.array([s.center_enu_m for s in spheres]).reshape(-1, 3)
        self._sph_r = np.array([s.radius_m for s in spheres])

    def _positions(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities, and which vehicles are out of the swarm.

        Out means lost (no heartbeat), or a position older than ``POSITION_STALE_S`` (the link
        is cut: the heartbeat timeout takes seconds, and meanwhile the vehicle would count as a
        neighbour that takes its share of every separation correction it never receives), or not
        flying on our setpoints (disarmed, or its own failsafe put it in another mode). A vehicle
        out of the swarm gets no command and is an obstacle at its last known position; the
        leader out holds the swarm. A vehicle comes back only once it is in the external-control
        mode again, which gs never switches it to by itself.

        A position or velocity that is not finite (unknown yet, or a NaN or infinity on the wire,
        which float fields can carry) puts the vehicle out too: one such value would otherwise
        spread through its neighbours' rules into every command.
        """
        pos, vel, lost = self.fleet.kinematics(self.sysids)
        now = self.fleet.now()
        for k, sysid in enumerate(self.sysids):
            s = self.fleet.vehicles[sysid].state
            external = flavours.INTENT.get(s.flavour, {}).get("external", s.mode)
            if not lost[k] and (now - s.local_t > POSITION_STALE_S or not s.armed or s.mode != external):
                lost[k] = True
        lost |= ~(np.isfinite(pos).all(axis=1) & np.isfinite(vel).all(axis=1))
        return pos, vel, lost

    def _static_obstacles(self, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nearest points of gate frames and boxes (axis-aligned here) and sphere surfaces."""
        pts, keep = [], []
        if len(self._box_c):
            closest = np.clip(pos[:, None, :], self._box_c - self._box_h, self._box_c + self._box_h)
            d = np.linalg.norm(closest - pos[:, None, :], axis=2)
            near = d < 6.0
            pts.append(closest[near])
            keep.append(np.full(int(near.sum()), DRONE_RADIUS_M + 0.3))
        if len(self._sph_c):
            rel = pos[:, None, :] - self._sph_c
            dist = np.maximum(np.linalg.norm(rel, axis=2), 1e-6)
            surface = self._sph_c + rel / dist[..., None] * self._sph_r[None, :, None]
            near = dist - self._sph_r < 6.0
            pts.append(surface[near])
            keep.append(np.full(int(near.sum()), DRONE_RADIUS_M + 0.3))
        if not pts:
            return np.zeros((0, 3)), np.zeros(0)
        return np.vstack(pts), np.concatenate(keep)

    def tick(self) -> None:
        """One control step on the newest telemetry and operator input, its setpoints sent."""
        pos, vel, lost = self._positions()
        if lost.all():  # no vehicle to command (their own link-loss failsafes act); wait for one back
            self.stats.holds += 1
            return
        # What telemetry alone decides comes first: the followers' neighbour sums, the obstacles
        # (the course, and lost vehicles' last positions) and the safety layer's pair geometry.
        # The operator's input is read after them, so its way to the wire is only what it
        # changes: the leader, the separation gain, the safety passes and the send.
        alive = ~lost
        terms = reynolds.rule_terms(pos[alive], vel[alive], self.rules, leader=0)
        obs, keep = self._static_obstacles(pos[alive])
        last_known = lost & np.isfinite(pos).all(axis=1)
        if last_known.any():
            obs = np.vstack([obs, pos[last_known]])
            keep = np.concatenate([keep, np.full(int(last_known.sum()), self.limits.min_separation_m)])
        scene = safety.prepare(pos[alive], vel[alive], self.limits, obs, keep)
        now = self.fleet.now()
        sample = self.source(now)
        age = now - sample.t_s if sample is not None else float("inf")
        leader_ok = not lost[0]
        fresh = sample if sample is not None and age <= self.limits.deadman_s else None
        if fresh is not None and leader_ok:
            ref = self.commander.reference() if fresh.hold else self.commander.update(fresh, self.dt)
        else:
            if leader_ok:  # a lost leader's position may be unknown: the reference then stays put
                self.commander.hold_at(pos[0])
            ref = self.commander.reference()  # hold: not a zero command (position DoFs would go home)
            self.stats.holds += 1
        # Leash: a velocity-mode reference must not run away while the safety layer (a fence, an
        # obstacle) holds the leader back, or the swarm would lurch when released.
        gap = self.commander.target - pos[0]
        dist = math.hypot(*gap.tolist())
        if dist > LEASH_M:
            self.commander.target = pos[0] + gap * (LEASH_M / dist)
            ref = type(ref)(self.commander.target.copy(), ref.vel_enu_mps, ref.spread_m)
        cmd = np.zeros_like(pos)
        # Leader: P on the reference plus its velocity feed-forward.
        lead = ref.vel_enu_mps + 1.0 * (ref.pos_enu_m - pos[0])
        cmd[0] = lead
        # Followers: Reynolds from what they sense; the leader counts as a neighbour.
        k_sep = self.spread_ctl.k_sep(ref.spread_m, int(alive.sum()))
        acc = terms.accelerations(k_sep)
        follower_cmd = reynolds.velocity_commands(self.prev_cmd[alive], acc, self.dt, self.rules)
        idx = np.nonzero(alive)[0]
        cmd[idx[1:]] = follower_cmd[1:]
        if self.rules.planar:
            cmd[idx[1:], 2] = 1.0 * (ref.pos_enu_m[2] - pos[idx[1:], 2]) + ref.vel_enu_mps[2]
        safe, self.last_report = safety.apply(
            scene.pos, scene.vel, cmd[alive], self.prev_cmd[alive], self.dt, self.limits,
            input_age_s=age, leader_ok=leader_ok, scene=scene,
        )  # fmt: skip
        self.prev_cmd[alive] = safe
        self.prev_cmd[lost] = 0.0
        sent = self.prev_cmd
        if self.last_report.held:
            # A hold is a zero-velocity command; sent as such, the autopilot's velocity loop
            # brakes only exponentially (PX4: MPC_XY_VEL_P_ACC 1.8/s, so 1.6 m/s takes over a
            # second to fall under 0.2 m/s). Commanding against the measured velocity raises
            # its braking acceleration; the autopilot's own acceleration limit (ArduPilot
            # WPNAV_ACCEL) still caps it, and the command fades to zero as the vehicle stops.
            # The push against the motion is clipped to the speed limit, like any command.
            brake = HOLD_BRAKE_GAIN * vel[alive]
            norm = np.sqrt(np.einsum("nd,nd->n", brake, brake))
            brake *= np.minimum(1.0, self.limits.max_speed_mps / np.maximum(norm, 1e-12))[:, None]
            sent = self.prev_cmd.copy()
            sent[alive] -= brake
        made = self.fleet.now()
        rows = sent.tolist()  # plain floats for the whole fleet at once
        for sysid, ok, v in zip(self.sysids, alive.tolist(), rows, strict=True):
            if ok:
                self.fleet.set_setpoint(sysid, Setpoint("velocity", vel_enu_mps=tuple(v), made_s=made))  # type: ignore[arg-type]
        t_send = time.monotonic()
        self.fleet.send_setpoints()
        if fresh is not None:
            done = time.monotonic()
            # The sample is stamped on the fleet's clock: its age at the send, in wall seconds.
            self.stats.latency_s.append((self.fleet.now() - fresh.t_s) / self.fleet.clock.rate)
            self.stats.send_s.append(done - t_send)
        # Book-keeping once the setpoints are on the wire: the spacing feeds the spread trim,
        # which sets the separation gain from the next tick on.
        # A held swarm, or a leader alone, has no spacing to trim toward: the trim would wind up
        # and spread the followers far apart once they fly again.
        if int(alive.sum()) > 1:
            achieved = mean_spacing_m(pos[alive])
            if not self.last_report.held:
                self.spread_ctl.update(ref.spread_m, achieved, self.dt)
            self.stats.spread_samples.append((ref.spread_m, achieved))
            self.stats.min_separation_m = min(self.stats.min_separation_m, float(pdist(pos[alive]).min()))

    async def _until(self, deadline: float) -> None:
        """Wait until the fleet's clock reads ``deadline``."""
        clock = self.fleet.clock
        while True:
            await _wait_precisely(asyncio.get_running_loop(), clock.wall_at(deadline), self.fleet.reader_fds())
            if clock.now() >= deadline:  # a following clock's rate may have been trimmed meanwhile
                return

    async def run(self, until: Callable[[], bool], timeout_s: float) -> None:
        """Tick on absolute deadlines of the fleet's clock until ``until()`` or ``timeout_s``
        (clock seconds).

        The event loop's timers wake up to a millisecond late (epoll waits in whole
        milliseconds), so the loop sleeps on a timer until ``SPIN_S`` (wall) before a deadline and
        waits out the rest in ``select``, which keeps serving telemetry. The garbage
        collector runs in the idle time after a tick, not inside one.
        """
        loop = asyncio.get_running_loop()
        clock = self.fleet.clock
        t0 = clock.now()
        self.running = True
        try:
            with collector_between_ticks():
                await self._ticks(loop, clock, t0, until, timeout_s)
        finally:
            self.running = False

    async def _ticks(self, loop: asyncio.AbstractEventLoop, clock: Clock, t0: float, until: Callable[[], bool],
                     timeout_s: float) -> None:  # fmt: skip
        k = 0
        while not until() and clock.now() - t0 < timeout_s:
            k += 1
            deadline = t0 + k * self.dt
            wall_deadline = clock.wall_at(deadline)
            delay = wall_deadline - loop.time()
            if delay > SPIN_S:
                await asyncio.sleep(delay - SPIN_S)
                self.stats.timer_late_s.append(loop.time() - (wall_deadline - SPIN_S))
            elif delay <= 0:
                # Behind (the ticks catch up, so the reference keeps its clock-time pace): let
                # telemetry and the other tasks in between, or a busy moment starves them.
                await asyncio.sleep(0)
            await self._until(deadline)
            self.stats.jitter_s.append((clock.now() - deadline) / clock.rate)
            self.stats.ticks += 1
            try:
                self.tick()
                self._failing = None
            except Exception as exc:
                self._tick_failed(exc)
            collect_garbage()

    def _tick_failed(self, exc: Exception) -> None:
        """A tick that raised sent nothing: each vehicle's stream holds it where it is once its
        last setpoint goes stale. The loop goes on (the next tick may see good telemetry), and
        the operator is told, once per run of failures."""
        self.stats.errors += 1
        self.stats.holds += 1
        if self._failing is None:
            log.exception("control tick failed; the swarm holds")
            self.fleet.alert(self.leader, f"control tick failed ({type(exc).__name__}: {exc}); the swarm holds")
        self._failing = exc


async def _wait_precisely(loop: asyncio.AbstractEventLoop, deadline: float, fds: list[int]) -> None:
    """Wait for ``deadline`` (monotonic) to the timer slack of the kernel, not to the event loop's
    millisecond, while still serving the fleet's sockets: ``select`` sleeps with microsecond
    timeouts and returns early when telemetry arrives, and the event loop then dispatches it.
    The process sleeps rather than spins, so a vehicle process woken by our setpoints does not
    preempt it as a CPU hog."""
    while True:
        left = deadline - loop.time()
        if left <= 0:
            return
        if not fds:
            time.sleep(left)
            return
        readable, _, _ = select.select(fds, [], [], left)
        if readable:
            await asyncio.sleep(0)


@contextlib.contextmanager
def collector_between_ticks() -> Iterator[None]:
    """The garbage collector as a flight runs it: what exists now lives for the flight (frozen,
    out of the collections), and automatic collection is off, so that no collection lands inside
    a tick; the loop calls :func:`collect_garbage` after each one."""
    was_enabled = gc.isenabled()
    gc.freeze()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()
        gc.unfreeze()


def collect_garbage() -> None:
    """What the collector would have done by itself, by its own thresholds, but now."""
    counts, limits = gc.get_count(), gc.get_threshold()
    for generation in (2, 1, 0):
        if limits[generation] and counts[generation] >= limits[generation]:
            gc.collect(generation)
            return
