"""The time base: the wall clock, a scaled clock, and a clock that follows a simulator's
``time_boot_ms``; a flight's clock by its arguments."""

from __future__ import annotations

import argparse
import time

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


def _simulate(wall: FakeWall, clock: SitlClock, sim_rate: float, seconds: float, delays_s: np.ndarray,
              start_sim_s: float = 0.0) -> tuple[list[float], list[float]]:  # fmt: skip
    """A simulator at ``sim_rate`` x real time sending its time every 20 wall ms (each message
    ``delays_s[k]`` wall seconds late, in order); returns (gs clock - simulator time, gs clock)
    at each arrival."""
    errors, reads = [], []
    w_start = wall.t
    for k in range(int(seconds / 0.02)):
        sent = w_start + k * 0.02
        wall.t = max(wall.t, sent + float(delays_s[k % len(delays_s)]))
        sim_at_send = start_sim_s + sim_rate * (sent - w_start)
        clock.observe(sim_at_send)
        now = clock.now()
        reads.append(now)
        errors.append(now - (start_sim_s + sim_rate * (wall.t - w_start)))
    return errors, reads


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
    errors, reads = _simulate(wall, c, 10.0, 20.0, np.zeros(1))
    assert np.all(np.diff(reads) > 0)  # never backwards, never stalled
    assert abs(errors[-1]) < 0.005 and max(abs(e) for e in errors[-250:]) < 0.01  # the last 5 s
    assert c.sim_rate == pytest.approx(10.0, rel=0.01)
    d = c.drift()
    assert d.samples > 150 and d.sitl_behind_ms == pytest.approx(2.0 * 20.0 * 1000, rel=0.02)


def test_late_messages_do_not_pull_the_clock_back(wall: FakeWall):
    """Messages held up by a busy moment (up to 30 wall ms here, one in five) leave the clock on
    the least delayed ones: the error stays near the simulator's 1 ms transport delay."""
    rng = np.random.default_rng(3)
    delays = np.where(rng.random(500) < 0.2, rng.uniform(0.0, 0.03, 500), 0.001)
    c = SitlClock(8.0)
    errors, reads = _simulate(wall, c, 8.0, 20.0, delays, start_sim_s=3.0)
    assert np.all(np.diff(reads) >= 0)  # messages queued behind a late one arrive together
    tail = np.abs(errors[-500:])
    assert np.median(tail) < 0.012 and tail.max() < 0.05  # clock s: 8 ms at 8 x is 1 wall ms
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
