"""The flight session's actions against a scripted fleet: one take-off at a time (a second
control loop would move the reference twice as fast), a stop during the take-off keeps the loop
off, a kill names each vehicle it could not confirm, and a control loop that dies says so."""

from __future__ import annotations

import asyncio
import time
from types import SimpleNamespace

import numpy as np

from groundstation.clock import WallClock
from groundstation.link.fleet import Outcome
from groundstation.tui.session import FlightSession, tracking_text


class ScriptedFleet:
    """Vehicles hovering where the test puts them; take-off takes ``climb_s``; kills of the
    sysids in ``unkillable`` fail."""

    def __init__(self, n: int = 3, climb_s: float = 0.5, unkillable: tuple[int, ...] = ()) -> None:
        self.pos = np.array([[3.0 * k, 0.0, 5.0] for k in range(n)])
        flying = {"flavour": "px4", "mode": "OFFBOARD", "armed": True, "local_t": 0.0}
        self.vehicles = {s: SimpleNamespace(state=SimpleNamespace(**flying)) for s in range(1, n + 1)}
        self.climb_s, self.unkillable = climb_s, unkillable
        self.intents = dict.fromkeys(self.vehicles, 0)
        self.alerts: list[str] = []
        self.alert_log: list[tuple[int, str]] = []
        self.clock = WallClock()

    def now(self) -> float:
        return time.monotonic()

    def reader_fds(self) -> list[int]:
        return []

    def kinematics(self, ids: list[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        for v in self.vehicles.values():
            v.state.local_t = time.monotonic()
        idx = [i - 1 for i in ids]
        return self.pos[idx].copy(), np.zeros((len(ids), 3)), np.zeros(len(ids), dtype=bool)

    def set_setpoint(self, sysid: int, sp: object) -> None:
        pass

    def send_setpoints(self) -> None:
        pass

    def alert(self, sysid: int, text: str) -> None:
        self.alert_log.append((sysid, text))

    def intent(self, sysid: int) -> int:
        return self.intents[sysid]

    async def enter_external_control(self, sysid: int, altitude_m: float) -> None:
        await asyncio.sleep(self.climb_s)

    async def land(self, sysid: int) -> None:
        self.intents[sysid] += 1

    async def kill_all(self) -> dict[int, Outcome]:
        for s in self.vehicles:
            self.intents[s] += 1
        return {s: Outcome(s not in self.unkillable, "still reports armed" if s in self.unkillable else "")
                for s in self.vehicles}  # fmt: skip

    async def each(self, op, ids):  # type: ignore[no-untyped-def]
        await asyncio.gather(*(op(s) for s in ids))
        return {s: Outcome(True) for s in ids}


def _session(fleet: ScriptedFleet) -> FlightSession:
    """A session whose alerts are also kept in ``said`` (its own queue empties into the view)."""
    s = FlightSession(fleet, sorted(fleet.vehicles))  # type: ignore[arg-type]
    said: list[str] = []
    shown = s.alert

    def alert(text: str) -> None:
        said.append(text)
        shown(text)

    s.alert = alert  # type: ignore[method-assign]
    s.said = said  # type: ignore[attr-defined]
    return s


def _texts(session: FlightSession) -> list[str]:
    return list(session.said)  # type: ignore[attr-defined]


def _loop_tasks() -> list[asyncio.Task[object]]:
    return [t for t in asyncio.all_tasks() if "SwarmLoop.run" in repr(t.get_coro())]


async def test_a_second_take_off_while_the_first_climbs_is_refused():
    fleet = ScriptedFleet()
    s = _session(fleet)
    first = asyncio.create_task(s.takeoff_all())
    await asyncio.sleep(0.1)
    await s.takeoff_all()  # pressed again while the first climbs
    await first
    assert len(_loop_tasks()) == 1 and s.flying
    await s.takeoff_all()  # and once flying
    assert len(_loop_tasks()) == 1
    assert sum("take-off refused" in t for t in _texts(s)) == 2
    await s.stop()
    assert not _loop_tasks()


async def test_a_land_during_the_take_off_keeps_the_control_loop_off():
    fleet = ScriptedFleet()
    s = _session(fleet)
    take = asyncio.create_task(s.takeoff_all())
    await asyncio.sleep(0.1)
    await s.land_all()
    await take
    assert not s.flying and not _loop_tasks()
    assert any("take-off dropped" in t for t in _texts(s))


async def test_a_kill_names_the_vehicles_it_could_not_confirm():
    fleet = ScriptedFleet(climb_s=0.0, unkillable=(2,))
    s = _session(fleet)
    await s.takeoff_all()
    assert s.flying
    assert not await s.kill_request()  # armed only
    assert not await s.kill_request()  # fired: vehicle 2 not confirmed
    texts = _texts(s)
    assert any("vehicle 2: KILL NOT CONFIRMED" in t for t in texts)
    assert any(t.endswith("KILL: vehicles 1, 3 force-disarmed") for t in texts)
    assert not any("every vehicle" in t for t in texts)
    assert not s.flying and not _loop_tasks()


async def test_a_control_loop_that_dies_is_reported():
    fleet = ScriptedFleet(climb_s=0.0)
    s = _session(fleet)
    await s.takeoff_all()

    async def broken(*a: object, **k: object) -> None:
        raise OSError("socket closed")

    s.loop._until = broken  # type: ignore[method-assign]  # the wait between ticks fails
    await asyncio.sleep(0.2)
    assert any("CONTROL LOOP STOPPED" in t and "socket closed" in t for t in _texts(s))
    await s.stop()


def test_the_hand_line_names_the_dofs_flying_on_one_hand():
    assert tracking_text(("right", "left"), 60.0, {}) == "right left  60 Hz"
    assert tracking_text(("left",), 59.6, {"y": "left", "x": "left"}) == "left  60 Hz · x y on one hand"
    assert tracking_text((), 0.0, {}) == "no hands   0 Hz"
