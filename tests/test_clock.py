"""The time base: the wall clock, a scaled clock, and a clock that follows a simulator's
``time_boot_ms``; a flight's clock by its arguments."""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np
import pytest

from groundstation import clock as clocks
from groundstation.clock import CallableClock, ScaledClock, SitlClock, WallClock, as_clock, describe
from groundstation.flight.fly import flight_clock


class FakeWall:
    def __init__(self, t: float = 1000.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


@pytest.fixture
def wall(monkeypatch: pytest.MonkeyPatch) -> FakeWall:
    fake = FakeWall()
    monkeypatch.setattr(clocks.time, "monotonic", fake)
    return fake


def test_wall_clock_is_monotonic_time():
    c = WallClock()
    before = time.monotonic()
    now = c.now()
    assert before <= now <= time.monotonic()
    assert c.rate == 1.0 and c.wall_at(123.456) == 123.456
    assert isinstance(as_clock(time.monotonic), WallClock)
    assert describe(c) == {"kind": "wall", "rate": 1.0}


def test_callable_clock_runs_at_wall_rate(wall: FakeWall):
    stepped = {"t": 5.0}
    c = as_clock(lambda: stepped["t"])
    assert isinstance(c, CallableClock) and c.now() == 5.0
    assert c.wall_at(7.5) == pytest.approx(wall.t + 2.5)
    assert as_clock(c) is c


def test_scaled_clock_reads_rate_times_wall(wall: FakeWall):
    c = ScaledClock(8.0, start_s=2.0)
    assert c.now() == 2.0
    wall.t += 0.25
    assert c.now() == pytest.approx(2.0 + 8.0 * 0.25)
    # A deadline of the clock is that many clock seconds over the rate away on the wall.
    assert c.wall_at(c.now() + 4.0) == pytest.approx(wall.t + 0.5)
    assert c.at_wall(c.wall_at(17.0)) == pytest.approx(17.0)
    with pytest.raises(ValueError):
        ScaledClock(0.0)


def test_scaled_clock_at_rate_one_reads_like_the_wall_clock():
    c = ScaledClock(1.0, start_s=time.monotonic())
    time.sleep(0.05)
    assert c.now() == pytest.approx(time.monotonic(), abs=2e-3)


async def test_sleeping_on_a_scaled_clock_takes_clock_seconds_over_the_rate():
    c = ScaledClock(10.0)
    w0, t0 = time.monotonic(), c.now()
    await clocks.sleep(c, 1.0)
    waited = time.monotonic() - w0
    assert c.now() - t0 >= 1.0
    assert 0.099 <= waited < 0.2  # 1 clock second at 10 x is 0.1 wall seconds
    w0 = time.monotonic()
    await clocks.sleep_until(c, c.now() - 5.0)  # already past: at once
    assert time.monotonic() - w0 < 0.01


async def test_ticks_on_clock_deadlines_run_rate_times_faster():
    c = ScaledClock(5.0)
    t0, w0 = c.now(), time.monotonic()
    for k in range(1, 26):  # 25 ticks of 0.02 clock s: 0.5 clock s, 0.1 wall s
        await clocks.sleep_until(c, t0 + k * 0.02)
    assert c.now() - t0 == pytest.approx(0.5, abs=0.05)
    assert time.monotonic() - w0 == pytest.approx(0.1, abs=0.03)


def _simulate(wall: FakeWall, clock: SitlClock, sim_of: Callable[[float], float], seconds: float,
              delays_s: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """A simulator whose time is ``sim_of(wall seconds since the start)``, sending it every 20
    wall ms, each message ``delays_s[k]`` wall seconds late (default 0.5 ms), in order; returns
    the arrival times (wall s since the start), gs's clock and the simulator's time at each."""
    w_start, arrive = wall.t, wall.t
    at, reads, sims = [], [], []
    for k in range(int(seconds / 0.02)):
        sent = k * 0.02
        delay = 0.0005 if delays_s is None else float(delays_s[k % len(delays_s)])
        arrive = wall.t = max(arrive, w_start + sent + delay)
        clock.observe(sim_of(sent))
        at.append(arrive - w_start)
        reads.append(clock.now())
        sims.append(sim_of(arrive - w_start))
    return np.array(at), np.array(reads), np.array(sims)


def test_sitl_clock_is_set_by_the_first_time_boot_ms(wall: FakeWall):
    c = SitlClock(4.0)
    wall.t += 1.5  # the simulator process takes a while to start: gs's clock ran ahead meanwhile
    assert c.now() == pytest.approx(6.0)
    c.observe(0.012)
    assert c.synced and c.now() == pytest.approx(0.012)
    wall.t += 0.5
    assert c.now() == pytest.approx(0.012 + 2.0)


def test_sitl_clock_follows_a_simulator_slower_than_its_speed_factor(wall: FakeWall):
    """At 12 x nominal, the simulator keeps only 10 x (too many vehicles for the CPU): the clock
    learns the rate, and its error goes to a few milliseconds with no standing offset."""
    c = SitlClock(12.0)
    _, reads, sims = _simulate(wall, c, lambda w: 10.0 * w, 20.0)
    assert np.all(np.diff(reads) > 0)  # never backwards, never stalled
    assert np.abs(reads - sims)[-250:].max() < 0.01  # the last 5 s
    assert c.sim_rate == pytest.approx(10.0, rel=0.01)
    d = c.drift()
    assert d.samples > 150 and d.sitl_behind_ms == pytest.approx(2.0 * 20.0 * 1000, rel=0.02)


def _lag(w: float) -> float:
    """Behind by up to 1.2 simulated s (0.2 wall s at 6 x) for a second, caught up in 0.2 s, every 3 s."""
    phase = w % 3.0
    if 1.0 <= phase < 2.0:
        return 1.2 * (phase - 1.0)
    if 2.0 <= phase < 2.2:
        return 1.2 * (1.0 - (phase - 2.0) / 0.2)
    return 0.0


def test_a_lag_the_simulator_catches_up_on_does_not_move_the_clock(wall: FakeWall):
    """The simulator falls behind its schedule and steps back to it: gs's clock keeps the
    schedule (within 0.1 s, against lags of 1.2 s), while the drift it reports shows the lags."""
    c = SitlClock(6.0)
    at, reads, _ = _simulate(wall, c, lambda w: 6.0 * w - _lag(w), 30.0)
    assert np.abs(reads - 6.0 * at)[250:].max() < 0.1
    assert c.sim_rate == pytest.approx(6.0, rel=0.01)
    assert c.drift().max_ms == pytest.approx(1200, abs=150)


def test_an_overrun_moves_the_clock_after_the_simulator(wall: FakeWall):
    """The simulator falls 1.5 s behind and drops its backlog there (its schedule moves back):
    gs's clock follows it within 6 wall s, never running backwards."""
    c = SitlClock(6.0)
    at, reads, sims = _simulate(wall, c, lambda w: 6.0 * w - min(1.5, max(0.0, 1.5 * (w - 5.0))), 20.0)
    assert np.all(np.diff(reads) > 0)
    err = np.abs(reads - sims)
    assert err[at > 12.0].max() < 0.05 and err[at < 5.0][50:].max() < 0.02
    assert c.sim_rate == pytest.approx(6.0, rel=0.02)


def test_late_messages_do_not_pull_the_clock_back(wall: FakeWall):
    """Messages held up by a busy moment (up to 30 wall ms here, one in five) leave the clock on
    the least delayed ones: the error stays near the simulator's 1 ms transport delay."""
    rng = np.random.default_rng(3)
    delays = np.where(rng.random(500) < 0.2, rng.uniform(0.0, 0.03, 500), 0.001)
    c = SitlClock(8.0)
    _, reads, sims = _simulate(wall, c, lambda w: 3.0 + 8.0 * w, 20.0, delays)
    assert np.all(np.diff(reads) >= 0)  # messages queued behind a late one arrive together
    tail = np.abs(reads - sims)[-500:]
    assert np.median(tail) < 0.012 and tail.max() < 0.03  # clock s: 8 ms at 8 x is 1 wall ms
    assert c.sim_rate == pytest.approx(8.0, rel=0.01)


def test_a_flight_keeps_simulated_time_only_for_a_sitl_off_real_time():
    def args(**kw: object) -> argparse.Namespace:
        return argparse.Namespace(**{"sitl": 4, "sitl_speed": 1.0, **kw})

    assert isinstance(flight_clock(args()), WallClock)  # K = 1: exactly the wall clock
    assert isinstance(flight_clock(args(sitl=None, sitl_speed=6.0)), WallClock)  # real vehicles
    c = flight_clock(args(sitl_speed=6.0))
    assert isinstance(c, SitlClock) and c.rate == 6.0
    assert describe(c)["kind"] == "sitl" and describe(c)["rate"] == 6.0


def test_clock_protocol():
    for c in (WallClock(), ScaledClock(2.0), SitlClock(3.0), CallableClock(time.monotonic)):
        assert isinstance(c, clocks.Clock)
    assert not isinstance(time.monotonic, clocks.Clock)
