"""The fleet: connections, vehicle registry, telemetry, commands, parameters and streaming on
one asyncio loop.

Vehicles are keyed by vehicle id (see ``ids``: the system id from autopilot heartbeats,
component 1, not a GCS, plus 256 per network past the first); each is bound to the connection
and address it was first heard on, and the same system id heard on the same network from
another address raises an alert instead of being merged. Every operation on several vehicles
returns one outcome per vehicle.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import time
from collections.abc import Awaitable, Callable, Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from groundstation import clock as clocks
from groundstation.link import flavours
from groundstation.link.commands import (
    MAV_RESULT_ACCEPTED,
    CommandRejected,
    CommandTimeout,
    LinkCommandError,
    ModeNotConfirmed,
    PendingAck,
    RetryPolicy,
    Superseded,
    UnknownVehicle,
)
from groundstation.link.connection import Connection
from groundstation.link.frames import Geodetic, LocalFrame
from groundstation.link.ids import MAX_NETWORKS, label, sysid_of, vehicle_id
from groundstation.link.mav import Message, mavlink, pack_set_position_target_local_ned
from groundstation.link.streamer import Setpoint, StreamSlot
from groundstation.link.telemetry import VehicleSnapshot, VehicleState
from groundstation.link.tlog import TlogWriter
from groundstation.link.transport import Address

log = logging.getLogger(__name__)

MAV_TYPE_GCS = 6
FORCE_DISARM = 21196
SETUP_ROUNDS = 4  # times a vehicle's setup requests are asked before giving up on them
KILL_CONFIRM_S = 3.0  # a kill is sent again until the heartbeat (1 Hz) shows the vehicle disarmed
HOME_WAIT_S = 5.0  # PX4 take-off waits this long for the home position (asked for at discovery)

# Streams the control loop and the TUI need (Hz), requested with SET_MESSAGE_INTERVAL.
DEFAULT_RATES_HZ = {
    "LOCAL_POSITION_NED": 50.0,
    "ATTITUDE": 10.0,
    "GLOBAL_POSITION_INT": 5.0,
    "EXTENDED_SYS_STATE": 2.0,
    "SYS_STATUS": 2.0,
    "GPS_RAW_INT": 1.0,
    "BATTERY_STATUS": 1.0,
    "HOME_POSITION": 0.5,
}


TLOG_FLUSH_S = 0.5  # the session log reaches the file at least this often


@dataclass(frozen=True)
class FleetConfig:
    connections: tuple[str, ...] = ("udpin:0.0.0.0:14550",)
    sysid: int = 255
    compid: int = 190
    signing_key: bytes | None = None
    swarm_origin: Geodetic | None = None  # None: the first vehicle's origin
    stream_rate_hz: float = 50.0
    lost_after_s: float = 2.5
    rates_hz: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_RATES_HZ))
    tlog: bool = True
    sessions_dir: Path | None = None
    policy: RetryPolicy = field(default_factory=RetryPolicy)
    # The MAVLink network of each connection (empty: all on network 0). Connections of one
    # network reach the same vehicles (one system id is one vehicle); each further network has
    # system ids of its own, its vehicles keyed 256 * network + sysid.
    networks: tuple[int, ...] = ()

    def network_of(self, i: int) -> int:
        return self.networks[i] if self.networks else 0

    def __post_init__(self) -> None:
        if self.networks and len(self.networks) != len(self.connections):
            raise ValueError(f"networks: {len(self.networks)} given for {len(self.connections)} connections")
        if any(not 0 <= n < MAX_NETWORKS for n in self.networks):
            raise ValueError(f"networks: expected numbers in 0..{MAX_NETWORKS - 1}, got {self.networks}")


@dataclass(frozen=True)
class Outcome:
    """The result of one vehicle's part in a fleet operation."""

    ok: bool
    error: str = ""


@dataclass(frozen=True)
class Alert:
    t_s: float
    sysid: int
    text: str


@dataclass
class VehicleEntry:
    state: VehicleState
    conn: Connection
    addr: Address
    stream: StreamSlot = field(default_factory=StreamSlot)
    streaming: bool = False
    last_sent_s: float = -1e9
    last_pushed_s: float = -1e9  # last sent at once by send_setpoints (a control loop's tick)


@dataclass
class FleetStats:
    rx_messages: int = 0
    rx_cpu_s: float = 0.0
    tx_setpoints: int = 0
    tx_cpu_s: float = 0.0
    stream_ticks: int = 0
    stream_late_s: float = 0.0


class Fleet:
    """``clock`` (default: the wall clock) is the time base of everything the fleet times in the
    vehicles' world: ``now()``, the setpoint stream's period, heartbeats, link-loss and mode
    confirmation timeouts, and setpoint validity. A command's ACK and a parameter's echo are
    waited for in wall seconds: they are round trips on the socket, answered within a frame of
    the simulator at any speed (see :meth:`command`)."""

    def __init__(self, config: FleetConfig | None = None, clock: clocks.Clock | None = None) -> None:
        self.config = config or FleetConfig()
        self.clock: clocks.Clock = clock if clock is not None else clocks.WallClock()
        self._follow = getattr(self.clock, "observe", None) if getattr(self.clock, "follows_vehicles", False) else None
        self.connections: list[Connection] = []
        self.vehicles: dict[int, VehicleEntry] = {}
        self.alerts: list[Alert] = []
        self.stats = FleetStats()
        self.swarm_origin: Geodetic | None = self.config.swarm_origin
        self.tlog: TlogWriter | None = None  # network 0's session log
        self.tlogs: dict[int, TlogWriter] = {}  # one log per network: each replays on its own
        self._pending: dict[tuple[int, int], PendingAck] = {}
        self._intent: dict[int, int] = {}  # stops sent per vehicle (see intent())
        # Vehicles this station flies: leaving the ``async with`` by an exception lands them.
        self.land_on_error: list[int] = []
        self._locks: dict[tuple[int, int], asyncio.Lock] = {}
        self._param_waiters: dict[tuple[int, str], asyncio.Future[Message]] = {}
        self._duplicates: set[tuple[int, str, Address]] = set()
        self._timesync: dict[tuple[int, int], float] = {}
        self._tasks: list[asyncio.Task[None]] = []
        self._loop: asyncio.AbstractEventLoop | None = None
        self._readers: dict[int, int] = {}  # connection -> file descriptor being watched
        self._kin_key: tuple[tuple[int, ...], tuple[int, ...]] | None = None  # kinematics' stacked frames
        self._kin_frames: list[LocalFrame | None] = []
        self._kin_ab: tuple[np.ndarray, np.ndarray] = (np.zeros((0, 3, 3)), np.zeros((0, 3)))
        self._t0 = self.clock.now()
        self.on_discovered: Callable[[int], None] | None = None

    # ---- life cycle ---------------------------------------------------------------------
    async def start(self) -> None:
        self._loop = asyncio.get_running_loop()
        if self.config.tlog:
            self.tlog = TlogWriter.new_session(self.config.sessions_dir)
            self.tlogs[0] = self.tlog
        try:
            for i, url in enumerate(self.config.connections):
                network = self.config.network_of(i)
                conn = Connection(url, self.config.sysid, self.config.compid, self.config.signing_key,
                                  self._network_tlog(network))  # fmt: skip
                conn.network = network
                conn.on_message = self._on_message
                self.connections.append(conn)
                self._readers[id(conn)] = conn.fileno()
                self._loop.add_reader(conn.fileno(), self._poll, conn)
        except Exception:
            await self.close()
            raise
        self._tasks = [
            asyncio.create_task(self._periodic(1.0, self._send_heartbeats)),
            asyncio.create_task(self._periodic(1.0, self._send_timesync)),
            asyncio.create_task(self._periodic(0.2, self._check_lost)),
            asyncio.create_task(self._periodic(TLOG_FLUSH_S, self._flush_tlog, wall=True)),
            asyncio.create_task(self._periodic(1.0 / self.config.stream_rate_hz, self._stream, measure=True)),
        ]
        self._send_heartbeats()  # say hello at once: udpout peers learn our address

    async def close(self) -> None:
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task
        self._tasks = []
        for conn in self.connections:
            fd = self._readers.pop(id(conn), None)
            if self._loop is not None and fd is not None:
                self._loop.remove_reader(fd)
            conn.close()
        self.connections = []
        for tlog in self.tlogs.values():
            tlog.close()

    def _network_tlog(self, network: int) -> TlogWriter | None:
        """Network n > 0 logs beside network 0's session log, as ``<session>-net<n>.tlog``."""
        if self.tlog is None:
            return None
        if network not in self.tlogs:
            path = self.tlog.path
            self.tlogs[network] = TlogWriter(path.with_name(f"{path.stem}-net{network}{path.suffix}"))
        return self.tlogs[network]

    async def __aenter__(self) -> Fleet:
        await self.start()
        return self

    async def __aexit__(self, exc_type: type[BaseException] | None, *exc: object) -> None:
        try:
            if exc_type is not None and self.land_on_error:
                await self._land_after_error(exc_type)
        finally:
            await self.close()

    async def _land_after_error(self, exc_type: type[BaseException]) -> None:
        """The station is leaving by an error (or an interrupt) while it flies vehicles: no
        setpoints will come any more, so each airborne vehicle it flew is told to land, rather
        than left to its setpoint-loss failsafe."""
        ids = [s for s in self.land_on_error if s in self.vehicles and self.vehicles[s].state.armed]
        log.warning("leaving on %s: landing vehicles %s", exc_type.__name__, ids)
        for s in ids:
            self.vehicles[s].streaming = False
        with contextlib.suppress(Exception, asyncio.CancelledError):
            await asyncio.wait_for(self.each(self.land, ids), 10.0)

    def now(self) -> float:
        return self.clock.now()

    async def _periodic(self, period_s: float, fn: Callable[[], None], measure: bool = False,
                        wall: bool = False) -> None:  # fmt: skip
        """Run fn on absolute deadlines t0 + k * period of the fleet's clock (``wall``: of the wall
        clock), no drift, measuring lateness (wall seconds)."""
        clock: clocks.Clock = clocks.WallClock() if wall else self.clock
        t0 = clock.now()
        k = 0
        while True:
            k += 1
            deadline = t0 + k * period_s
            delay = deadline - clock.now()
            if delay > period_s:  # the clock was set back (a simulator clock's first sync): start afresh
                t0, k = clock.now(), 1
                deadline = t0 + period_s
                delay = period_s
            if delay > 0:
                await clocks.sleep_until(clock, deadline)
            elif delay < -period_s:  # fell behind by more than a period: skip, do not burst
                skipped = int(-delay // period_s)
                k += skipped
            if measure:
                self.stats.stream_ticks += 1
                self.stats.stream_late_s += max(0.0, clock.now() - deadline) / clock.rate
            try:
                fn()
            except Exception:
                log.exception("periodic task %s failed", getattr(fn, "__name__", fn))

    # ---- inbound ------------------------------------------------------------------------
    def _poll(self, conn: Connection) -> None:
        t0 = time.process_time()
        n = conn.poll()
        self.stats.rx_messages += n
        self.stats.rx_cpu_s += time.process_time() - t0
        fd = conn.fileno()
        if fd != self._readers.get(id(conn)) and self._loop is not None:
            # TCP servers accept a client, TCP clients reconnect: watch the new descriptor.
            self._loop.remove_reader(self._readers[id(conn)])
            self._readers[id(conn)] = fd
            self._loop.add_reader(fd, self._poll, conn)

    def alert(self, sysid: int, text: str) -> None:
        """An alert about ``sysid`` from outside the link (the control loop, the operator's side)."""
        self._alert(sysid, text)

    def _alert(self, sysid: int, text: str) -> None:
        self.alerts.append(Alert(self.now(), sysid, text))
        log.warning("vehicle %s: %s", label(sysid), text)

    def _on_message(self, conn: Connection, addr: Address, msg: Message) -> None:
        sysid, compid = vehicle_id(conn.network, msg.get_srcSystem()), msg.get_srcComponent()
        mtype = msg.get_type()
        if self._follow is not None and mtype == "LOCAL_POSITION_NED":
            self._follow(msg.time_boot_ms / 1000.0)
        now = self.now()
        entry = self.vehicles.get(sysid)
        if mtype == "HEARTBEAT":
            if compid != 1 or msg.type == MAV_TYPE_GCS or msg.autopilot == flavours.MAV_AUTOPILOT_INVALID:
                return  # ground stations, cameras, companions...
            if entry is None:
                entry = VehicleEntry(VehicleState(sysid, msg.autopilot, conn.url, now), conn, addr)
                self.vehicles[sysid] = entry
                entry.state.on_heartbeat(msg, now)
                entry.state.count(msg, now)
                asyncio.get_running_loop().create_task(self._setup_vehicle(sysid))
                if self.on_discovered is not None:
                    self.on_discovered(sysid)
                return
        if entry is None or compid != 1:
            return
        if entry.conn is not conn or entry.addr != addr:
            if now - entry.state.last_heartbeat > self.config.lost_after_s and mtype == "HEARTBEAT":
                self._alert(sysid, f"moved from {entry.conn.url} {entry.addr} to {conn.url} {addr}")
                entry.conn, entry.addr = conn, addr
            else:
                key = (sysid, conn.url, addr)
                if key not in self._duplicates:
                    self._duplicates.add(key)
                    self._alert(sysid, f"duplicate system id: also heard on {conn.url} from {addr}; ignored")
                return
        state = entry.state
        state.count(msg, now)
        handler = VehicleState.HANDLERS.get(mtype)
        if handler is not None:
            was_lost = state.lost
            handler(state, msg, now)
            if mtype == "HEARTBEAT" and was_lost:
                self._alert(sysid, "link regained")
            elif mtype in ("HOME_POSITION", "GPS_GLOBAL_ORIGIN"):
                self._update_frame(state)
            elif mtype == "STATUSTEXT" and msg.severity <= 4:
                self._alert(sysid, f"STATUSTEXT: {msg.text}")
        elif mtype == "COMMAND_ACK":
            if msg.target_system in (0, self.config.sysid) and msg.target_component in (0, self.config.compid):
                pending = self._pending.get((sysid, msg.command))
                if pending is not None:
                    pending.ack(msg.result)
        elif mtype == "PARAM_VALUE":
            name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode(errors="replace")
            fut = self._param_waiters.get((sysid, name.rstrip("\x00")))
            if fut is not None and not fut.done():
                fut.set_result(msg)
        elif mtype == "TIMESYNC" and msg.tc1 != 0:
            sent = self._timesync.pop((sysid, msg.ts1), None)
            if sent is not None:
                state.rtt_s = time.monotonic() - sent  # a round trip on the socket: wall seconds

    def _update_frame(self, state: VehicleState) -> None:
        origin = state.local_origin()
        if origin is None:
            return
        if self.swarm_origin is None:
            self.swarm_origin = state.home or origin
            for other in self.vehicles.values():
                other.state.frame = None
            states = [entry.state for entry in self.vehicles.values()]
        else:
            # Only this vehicle's origin can have changed (the others' frames are up to date):
            # going over the whole fleet made every HOME_POSITION and GPS_GLOBAL_ORIGIN O(N).
            states = [state]
        for s in states:
            o = s.local_origin()
            if o is not None and (s.frame is None or s.frame.origin != o):
                s.frame = LocalFrame.between(o, self.swarm_origin)

    async def _setup_vehicle(self, sysid: int, rounds: int = SETUP_ROUNDS) -> None:
        """Ask for the origin and home, and the telemetry rates the control loop needs.

        A request that timed out is asked again, for up to ``rounds`` rounds: just after discovery
        the link's loss is not measured yet, so a command gets the lossless number of tries (at
        30% loss each way one in 15 fails them all), and a vehicle left at its default stream
        rates (LOCAL_POSITION_NED at 1 Hz on PX4's GCS link) cannot be flown.
        """
        requests: list[tuple[float, ...]] = [(512, mavlink.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN),
                                             (512, mavlink.MAVLINK_MSG_ID_HOME_POSITION)]  # fmt: skip
        for name, hz in self.config.rates_hz.items():
            msg_id = getattr(mavlink, f"MAVLINK_MSG_ID_{name}")
            requests.append((511, msg_id, 1e6 / hz if hz > 0 else -1))
        for _ in range(rounds):
            outcomes = await asyncio.gather(*(self.command(sysid, int(r[0]), *r[1:]) for r in requests),
                                            return_exceptions=True)  # fmt: skip
            for outcome in outcomes:
                if isinstance(outcome, Exception) and not isinstance(outcome, LinkCommandError):
                    log.warning("vehicle %s setup: %s", label(sysid), outcome)
            requests = [r for r, o in zip(requests, outcomes, strict=True) if isinstance(o, CommandTimeout)]
            if not requests or sysid not in self.vehicles:
                return
        log.warning("vehicle %s setup: no answer to %d requests", label(sysid), len(requests))

    # ---- periodic tasks -----------------------------------------------------------------
    def _flush_tlog(self) -> None:
        """A killed station loses at most this period of its log (not a 64 KiB buffer's worth)."""
        for tlog in self.tlogs.values():
            tlog.flush()

    def _send_heartbeats(self) -> None:
        for conn in self.connections:
            hb = conn.mav.heartbeat_encode(MAV_TYPE_GCS, flavours.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3)
            for peer in conn.peers():
                conn.send(hb, peer)

    def _send_timesync(self) -> None:
        now = time.monotonic()
        self._timesync = {k: t for k, t in self._timesync.items() if now - t < 5.0}
        for sysid, entry in self.vehicles.items():
            ts1 = time.monotonic_ns()
            self._timesync[(sysid, ts1)] = now
            entry.conn.send(entry.conn.mav.timesync_encode(0, ts1), entry.addr)

    def _check_lost(self) -> None:
        now = self.now()
        for sysid, entry in self.vehicles.items():
            s = entry.state
            if not s.lost and now - s.last_heartbeat > self.config.lost_after_s:
                s.lost = True
                self._alert(sysid, f"link lost: no heartbeat for {now - s.last_heartbeat:.1f} s")

    def _stream(self, force: bool = False) -> None:
        t0 = time.process_time()
        now = self.now()
        period = 1.0 / self.config.stream_rate_hz
        # The periodic stream leaves alone a vehicle whose setpoint a control loop pushed within
        # the last period (and a bit, for the loop's jitter): the push stands for this period's
        # message. It takes over again once the pushes stop.
        fresh, pushed = 0.5 * period, 1.25 * period
        t_ms = int((now - self._t0) * 1000) & 0xFFFFFFFF
        sent = 0
        for sysid, entry in self.vehicles.items():
            if not entry.streaming or (
                not force and (now - entry.last_sent_s < fresh or now - entry.last_pushed_s < pushed)
            ):
                continue
            state = entry.state
            frame = state.frame
            if frame is None:
                continue
            out = entry.stream.next_message(now, state.local_ned, state.attitude[2], frame.enu_to_ned_floats)
            if out is None:
                continue
            mask, pos, vel, yaw = out
            conn = entry.conn
            packet = pack_set_position_target_local_ned(conn.mav, t_ms, sysid_of(sysid), 1, mavlink.MAV_FRAME_LOCAL_NED,
                                                        mask, pos, vel, yaw)  # fmt: skip
            conn.send_packed(packet, entry.addr)
            entry.last_sent_s = now
            if force:
                entry.last_pushed_s = now
            entry.stream.sent += 1
            sent += 1
        self.stats.tx_setpoints += sent
        self.stats.tx_cpu_s += time.process_time() - t0

    # ---- queries ------------------------------------------------------------------------
    def snapshot(self, sysid: int) -> VehicleSnapshot:
        return self._entry(sysid).state.snapshot(self.now())

    def snapshots(self) -> list[VehicleSnapshot]:
        now = self.now()
        return [e.state.snapshot(now) for _, e in sorted(self.vehicles.items())]

    def kinematics(self, sysids: list[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Shared-ENU positions and velocities (NaN where unknown) and lost flags, as arrays.

        What a control tick needs, without building a full snapshot per vehicle.
        """
        states = [self._entry(sysid).state for sysid in sysids]
        lost = np.array([s.lost for s in states], dtype=bool).reshape(-1)
        known = [s.frame is not None and s.local_ned is not None and s.local_vel is not None for s in states]
        pos = np.full((len(states), 3), np.nan)
        vel = np.zeros((len(states), 3))
        if not any(known):
            return pos, vel, lost
        # One batched product for the fleet instead of two small ones per vehicle; the stacked
        # frame matrices are kept while the vehicles' frames stay the same objects.
        idx = [k for k, ok in enumerate(known) if ok]
        frames = [states[k].frame for k in idx]
        key = (tuple(idx), tuple(id(f) for f in frames))
        if self._kin_key != key:
            self._kin_key = key
            self._kin_frames = frames  # held, so no id in the key is reused while it is cached
            self._kin_ab = (
                np.array([f.a for f in frames if f is not None]),
                np.array([f.b for f in frames if f is not None]),
            )
        a, b = self._kin_ab
        ned = np.array([states[k].local_ned for k in idx], dtype=float)
        ned_vel = np.array([states[k].local_vel for k in idx], dtype=float)
        pos[idx] = np.matmul(a, ned[:, :, None])[:, :, 0] + b
        vel[idx] = np.matmul(a, ned_vel[:, :, None])[:, :, 0]
        return pos, vel, lost

    def link_counters(self) -> dict[str, int]:
        """Every connection's packet counters summed, with ``rx_dropped`` (all refused packets)."""
        total: dict[str, int] = {}
        for conn in self.connections:
            c = conn.counters
            for key, value in [*asdict(c).items(), ("rx_dropped", c.rx_dropped)]:
                total[key] = total.get(key, 0) + value
        return total

    def reader_fds(self) -> list[int]:
        """The descriptors the fleet reads from (for a caller that waits on them itself)."""
        return list(self._readers.values())

    def sysids(self) -> list[int]:
        return sorted(self.vehicles)

    def _entry(self, sysid: int) -> VehicleEntry:
        entry = self.vehicles.get(sysid)
        if entry is None:
            raise UnknownVehicle(sysid, "lookup", "not discovered")
        return entry

    async def wait_for_vehicles(self, count: int, timeout_s: float = 10.0, with_frame: bool = True) -> list[int]:
        """Wait until ``count`` vehicles are known (and placed in the shared frame). The timeout is
        in wall seconds: it waits for processes to start and for the network, not for the vehicles'
        world."""
        deadline = time.monotonic() + timeout_s
        while True:
            ready = [s for s, e in self.vehicles.items() if not with_frame or e.state.frame is not None]
            if len(ready) >= count:
                return sorted(ready)
            if time.monotonic() > deadline:
                raise TimeoutError(f"{len(ready)} of {count} vehicles ready after {timeout_s:.0f} s")
            await asyncio.sleep(0.05)

    async def wait_until(self, predicate: Callable[[], bool], timeout_s: float, what: str = "condition") -> None:
        """Poll ``predicate`` every 20 ms until true, for up to ``timeout_s`` (both of the fleet's clock)."""
        deadline = self.now() + timeout_s
        while not predicate():
            if self.now() > deadline:
                raise TimeoutError(f"{what} not met within {timeout_s:.1f} s")
            await clocks.sleep(self.clock, 0.02)

    # ---- commands -----------------------------------------------------------------------
    async def command(self, sysid: int, command: int, *params: float, frame: int | None = None,
                      policy: RetryPolicy | None = None, since: int | None = None,
                      preempt: bool = False) -> int:  # fmt: skip
        """COMMAND_LONG (or COMMAND_INT when ``frame`` is given); returns ACCEPTED or raises.

        ``since``: the vehicle's :meth:`intent` when the operation this command belongs to began;
        each try first checks that no stop came since (else :class:`Superseded`). ``preempt``:
        do not queue behind the same command still being tried (a force disarm behind an arm):
        that one is dropped and this one goes at once.

        An ACK is waited for ``policy.timeout_s`` wall seconds before a retry: it is a round trip
        on the socket (a simulator at any speed answers within its next frame). After an
        IN_PROGRESS the vehicle is working on the command in its own time, so that wait is
        ``policy.in_progress_timeout_s`` of the fleet's clock.
        """
        if preempt:
            old = self._pending.get((sysid, command))
            if old is not None and not old.future.done():
                old.future.set_exception(Superseded(sysid, f"command {command}", "pre-empted by a later one"))
            return await self._command(sysid, command, params, frame, policy, since)
        lock = self._locks.setdefault((sysid, command), asyncio.Lock())
        async with lock:
            return await self._command(sysid, command, params, frame, policy, since)

    def intent(self, sysid: int) -> int:
        """How many stops (kill, land, RTL, hold) the operator has sent this vehicle."""
        return self._intent.get(sysid, 0)

    def _stop_requested(self, sysid: int) -> None:
        self._intent[sysid] = self.intent(sysid) + 1

    def _check_intent(self, sysid: int, since: int | None, what: str) -> None:
        if since is not None and self.intent(sysid) != since:
            raise Superseded(sysid, what, "dropped: the operator stopped the vehicle since")

    async def _command(self, sysid: int, command: int, params: tuple[float, ...], frame: int | None,
                       policy: RetryPolicy | None, since: int | None) -> int:  # fmt: skip
        entry = self._entry(sysid)
        policy = policy or self.config.policy
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        key = (sysid, command)
        pending = PendingAck()
        self._pending[key] = pending
        tries = policy.tries(entry.state.seq.loss())
        try:
            for attempt in range(tries):
                self._check_intent(sysid, since, f"command {command}")
                conn = entry.conn
                if frame is None:
                    msg = conn.mav.command_long_encode(sysid_of(sysid), 1, command, attempt, *p)
                else:
                    x = 2**31 - 1 if math.isnan(p[4]) else round(p[4] * 1e7)
                    y = 2**31 - 1 if math.isnan(p[5]) else round(p[5] * 1e7)
                    msg = conn.mav.command_int_encode(sysid_of(sysid), 1, frame, command, 0, 0, *p[:4], x, y, p[6])
                conn.send(msg, entry.addr)
                timeout = policy.timeout_s
                while True:
                    progress: asyncio.Future[object] = asyncio.ensure_future(pending.in_progress.wait())
                    waiting: list[asyncio.Future[object]] = [pending.future, progress]  # type: ignore[list-item]
                    await asyncio.wait(waiting, timeout=timeout, return_when=asyncio.FIRST_COMPLETED)
                    progress.cancel()
                    if pending.future.done():
                        result = pending.future.result()
                        if result != MAV_RESULT_ACCEPTED:
                            raise CommandRejected(sysid, f"command {command}", result)
                        return result
                    if pending.in_progress.is_set():
                        pending.in_progress.clear()
                        timeout = policy.in_progress_timeout_s / self.clock.rate
                        continue
                    break
            raise CommandTimeout(sysid, f"command {command}", f"no COMMAND_ACK after {tries} tries")
        finally:
            if self._pending.get(key) is pending:  # a pre-empting command may have taken the slot
                del self._pending[key]

    async def set_mode(self, sysid: int, mode: str, confirm_s: float = 3.0, since: int | None = None) -> None:
        """Change mode through the flavour's numbering; confirmed by the heartbeat."""
        entry = self._entry(sysid)
        flavour = entry.state.flavour
        try:
            params = flavours.mode_params(flavour, mode)
        except ValueError as exc:
            raise LinkCommandError(sysid, "set mode", str(exc)) from None
        base = params[0] + (128 if entry.state.armed else 0)
        await self.command(sysid, 176, base, params[1], params[2], since=since)
        want = flavours.resolve_mode(flavour, mode)
        try:
            await self.wait_until(lambda: entry.state.mode == want, confirm_s, f"mode {want}")
        except TimeoutError:
            raise ModeNotConfirmed(sysid, "set mode", f"heartbeat still shows {entry.state.mode}, not {want}") from None

    async def arm(self, sysid: int, since: int | None = None) -> None:
        await self.command(sysid, 400, 1, since=self.intent(sysid) if since is None else since)

    async def disarm(self, sysid: int, force: bool = False) -> None:
        await self.command(sysid, 400, 0, FORCE_DISARM if force else 0)

    async def takeoff(self, sysid: int, altitude_m: float, since: int | None = None) -> None:
        """Arm and climb to ``altitude_m`` above home, the way each flavour wants it.

        Like every operation that makes a vehicle move, it is dropped at its next step once the
        operator stops the vehicle (kill, land, RTL, hold) after it began (:class:`Superseded`).
        """
        entry = self._entry(sysid)
        since = self.intent(sysid) if since is None else since
        if entry.state.flavour == "ardupilot":
            await self.set_mode(sysid, "GUIDED", since=since)
            await self.arm(sysid, since)
            await self.command(sysid, 22, 0, 0, 0, 0, 0, 0, altitude_m, since=since)
            return
        if entry.state.home is None:  # asked for at discovery; on a lossy link it may still be coming
            with contextlib.suppress(TimeoutError):
                await self.wait_until(lambda: entry.state.home is not None or self.intent(sysid) != since,
                                      HOME_WAIT_S, "home position")  # fmt: skip
        self._check_intent(sysid, since, "takeoff")
        home = entry.state.home
        if home is None:
            raise LinkCommandError(sysid, "takeoff", "home position not known yet")
        await self.arm(sysid, since)
        nan = math.nan
        await self.command(sysid, 22, nan, 0, 0, nan, nan, nan, home.alt_m + altitude_m, since=since)

    async def land(self, sysid: int) -> None:
        self._stop_requested(sysid)
        await self.command(sysid, 21, 0, 0, 0, math.nan, math.nan, math.nan, math.nan)

    async def rtl(self, sysid: int) -> None:
        self._stop_requested(sysid)
        await self.command(sysid, 20)

    async def hold(self, sysid: int) -> None:
        self._stop_requested(sysid)
        self._entry(sysid).streaming = False
        await self.set_mode(sysid, "hold")

    async def kill(self, sysid: int, confirm_s: float = KILL_CONFIRM_S) -> None:
        """Force disarm: motors stop wherever the vehicle is.

        It drops whatever was begun before it (a take-off still arming stays stopped), does not
        queue behind an arm still being tried, and is confirmed by telemetry, not by the
        COMMAND_ACK alone (a late ACK of that arm carries the same command id): it is sent again
        until the heartbeat shows the vehicle disarmed, for up to ``confirm_s``.
        """
        entry = self._entry(sysid)
        self._stop_requested(sysid)
        entry.streaming = False
        deadline = self.now() + confirm_s
        while True:
            with contextlib.suppress(CommandTimeout, Superseded):  # Superseded: a later kill took over the send
                await self.command(sysid, 400, 0, FORCE_DISARM, preempt=True)
            with contextlib.suppress(TimeoutError):
                await self.wait_until(lambda: not entry.state.armed, min(1.2, max(deadline - self.now(), 0.0)),
                                      "disarmed")  # fmt: skip
            if not entry.state.armed:
                return
            if self.now() >= deadline:
                raise LinkCommandError(sysid, "kill", f"the vehicle still reports armed after {confirm_s:.0f} s")

    async def kill_all(self, sysids: Iterable[int] | None = None) -> dict[int, Outcome]:
        """Force disarm every vehicle (or those given) at once: MAV_CMD_COMPONENT_ARM_DISARM with
        param2 21196, which PX4 and ArduPilot honour in the air. Motors stop; they fall."""
        return await self.each(self.kill, sysids)

    # ---- external control ---------------------------------------------------------------
    def set_setpoint(self, sysid: int, setpoint: Setpoint) -> None:
        self._entry(sysid).stream.setpoint = setpoint

    def send_setpoints(self) -> None:
        """Send every streaming vehicle's setpoint now; the periodic stream then skips them."""
        self._stream(force=True)

    def stream(self, sysid: int, on: bool = True) -> None:
        self._entry(sysid).streaming = on

    async def enter_external_control(self, sysid: int, altitude_m: float, climb_timeout_s: float = 30.0) -> None:
        """Airborne at ``altitude_m`` and following setpoints (PX4 OFFBOARD, ArduPilot GUIDED);
        dropped at its next step if the operator stops the vehicle meanwhile."""
        entry = self._entry(sysid)
        since = self.intent(sysid)
        if not entry.state.armed or entry.state.landed_state != 2:
            await self.takeoff(sysid, altitude_m, since)
            await self.wait_until(
                lambda: (entry.state.global_pos or (0, 0, 0, 0))[3] > altitude_m - 0.3 or self.intent(sysid) != since,
                climb_timeout_s,
                f"vehicle {label(sysid)} at {altitude_m} m",
            )
            self._check_intent(sysid, since, "external control")
        entry.stream.setpoint = None  # stream a hold where it is until the caller sets a target
        entry.stream.hold_ned = None
        entry.streaming = True
        if entry.state.flavour == "px4":
            await clocks.sleep(self.clock, 1.2)  # PX4: setpoints for >= 1 s (its time) before OFFBOARD
        try:
            await self.set_mode(sysid, "external", since=since)
        except Superseded:
            entry.streaming = False  # a stop came: gs is not flying this vehicle
            raise

    # ---- parameters ---------------------------------------------------------------------
    async def _param_request(self, sysid: int, name: str, send: Callable[[Connection], Message]) -> Message:
        entry = self._entry(sysid)
        policy = self.config.policy
        key = (sysid, name)
        for _ in range(policy.tries(entry.state.seq.loss())):
            fut: asyncio.Future[Message] = asyncio.get_running_loop().create_future()
            self._param_waiters[key] = fut
            entry.conn.send(send(entry.conn), entry.addr)
            try:
                return await asyncio.wait_for(fut, policy.timeout_s)
            except TimeoutError:
                continue
            finally:
                self._param_waiters.pop(key, None)
        raise CommandTimeout(sysid, f"parameter {name}", "no PARAM_VALUE")

    async def get_param(self, sysid: int, name: str) -> tuple[float, int]:
        """(value, MAV_PARAM_TYPE), decoded with the flavour's encoding."""
        msg = await self._param_request(
            sysid, name, lambda c: c.mav.param_request_read_encode(sysid_of(sysid), 1, name.encode(), -1)
        )
        flavour = self._entry(sysid).state.flavour
        return flavours.decode_param(flavour, msg.param_type, msg.param_value), msg.param_type

    async def set_param(self, sysid: int, name: str, value: float) -> float:
        """Set and confirm by the echo; raises when the vehicle keeps another value."""
        _, ptype = await self.get_param(sysid, name)
        flavour = self._entry(sysid).state.flavour
        wire = flavours.encode_param(flavour, ptype, value)
        msg = await self._param_request(
            sysid, name, lambda c: c.mav.param_set_encode(sysid_of(sysid), 1, name.encode(), wire, ptype)
        )
        got = flavours.decode_param(flavour, msg.param_type, msg.param_value)
        if not math.isclose(got, value, rel_tol=1e-6, abs_tol=1e-6):
            raise LinkCommandError(sysid, f"parameter {name}", f"vehicle kept {got:g}, not {value:g}")
        return got

    # ---- fleet operations ---------------------------------------------------------------
    async def each(
        self, operation: Callable[[int], Awaitable[object]], sysids: Iterable[int] | None = None
    ) -> dict[int, Outcome]:
        """Run an operation on several vehicles at once; one outcome per vehicle."""
        ids = sorted(self.vehicles) if sysids is None else list(sysids)
        results = await asyncio.gather(*(operation(s) for s in ids), return_exceptions=True)
        out: dict[int, Outcome] = {}
        for sysid, result in zip(ids, results, strict=True):
            if isinstance(result, BaseException):
                if not isinstance(result, LinkCommandError | TimeoutError):
                    log.exception("vehicle %s: operation failed", label(sysid), exc_info=result)
                out[sysid] = Outcome(False, str(result))
            else:
                out[sysid] = Outcome(True)
        return out
