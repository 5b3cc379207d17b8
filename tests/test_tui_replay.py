"""``gs replay`` in the flight screen: a tlog of known content played back on a test clock."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from groundstation.tui.replay_screen import ReplayApp, ReplaySession, Timeline, TlogError

T0 = 1_700_000_000.0
LAT, LON = 47.397742, 8.545594
PX4_HOLD = (4 << 16) | (3 << 24)
PX4_OFFBOARD = 6 << 16


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def _tlog(path: Path) -> Path:
    """Vehicle 1 flies north at 1 m/s from t = 3 s; vehicle 2 stands 2 m east of the same origin;
    the station arms them at 2.5 s, streams setpoints to both at 50 Hz from 3 s to 10 s."""
    v = {s: mavlink.MAVLink(None, srcSystem=s, srcComponent=1) for s in (1, 2)}
    gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    records: list[tuple[float, bytes]] = []
    for k in range(12):  # heartbeats at 1 Hz: HOLD disarmed, OFFBOARD armed from 3 s
        base, custom = (1 | 128, PX4_OFFBOARD) if k >= 3 else (1, PX4_HOLD)
        for s in (1, 2):
            records.append((k + 0.01 * s, v[s].heartbeat_encode(2, 12, base, custom, 4).pack(v[s])))
        records.append((k + 0.05, gcs.heartbeat_encode(6, 8, 0, 0, 4).pack(gcs)))
    for s in (1, 2):
        records.append((0.2, v[s].gps_global_origin_encode(int(LAT * 1e7), int(LON * 1e7), 488000).pack(v[s])))
        records.append((0.2, v[s].home_position_encode(int(LAT * 1e7), int(LON * 1e7), 488000, 0, 0, 0,
                                                       [1, 0, 0, 0], 0, 0, 0).pack(v[s])))  # fmt: skip
        records.append((0.3, v[s].sys_status_encode(0, 0, 0, 0, 16000, -1, 87, 0, 0, 0, 0, 0, 0).pack(v[s])))
    for k in range(110):  # local positions at 10 Hz (NED: x north, y east)
        t = k / 10
        north = max(0.0, t - 3.0)
        records.append((t, v[1].local_position_ned_encode(int(t * 1000), north, 0.0, -3.0,
                                                          1.0 if t >= 3 else 0.0, 0.0, 0.0).pack(v[1])))  # fmt: skip
        records.append((t, v[2].local_position_ned_encode(int(t * 1000), 0.0, 2.0, -3.0, 0, 0, 0).pack(v[2])))
    records.append((2.5, gcs.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(gcs)))
    records.append((4.0, v[1].statustext_encode(6, b"Takeoff detected").pack(v[1])))
    for k in range(350):
        t = 3.0 + k / 50
        for s in (1, 2):
            sp = gcs.set_position_target_local_ned_encode(int(t * 1000), s, 1, 1, 0b110111000111, 0, 0, 0, 1, 0, 0,
                                                          0, 0, 0, 0, 0)  # fmt: skip
            records.append((t, sp.pack(gcs)))
    records.sort(key=lambda r: r[0])
    with open(path, "wb") as f:
        for t, packet in records:
            f.write(struct.pack(">Q", int((T0 + t) * 1e6)))
            f.write(packet)
    return path


@pytest.fixture(scope="module")
def timeline(tmp_path_factory: pytest.TempPathFactory) -> Timeline:
    return Timeline(_tlog(tmp_path_factory.mktemp("replay") / "session.tlog"))


def test_the_view_at_a_time_is_what_the_log_said_by_then(timeline):
    clock = Clock()
    session = ReplaySession(timeline, clock=clock)
    assert timeline.duration_s == pytest.approx(11.05, abs=0.01) and timeline.bad == 0
    clock.t += 2.0
    early = session.view()
    assert [v.sysid for v in early.vehicles] == [1, 2]  # the station's own heartbeat is no vehicle
    assert [v.mode for v in early.vehicles] == ["HOLD", "HOLD"] and not any(v.armed for v in early.vehicles)
    assert early.vehicles[1].pos_enu_m == pytest.approx((2.0, 0.0, 3.0), abs=1e-6)  # east 2 m, 3 m up
    assert early.vehicles[0].battery_pct == pytest.approx(87.0)
    clock.t += 6.0  # t = 8 s
    view = session.view()
    lead = view.vehicles[0]
    assert lead.mode == "OFFBOARD" and lead.armed
    assert lead.pos_enu_m[1] == pytest.approx(4.9, abs=0.11)  # north 1 m/s since 3 s, at 10 Hz
    assert lead.setpoint_hz == pytest.approx(50, abs=1) and view.vehicles[1].setpoint_hz == pytest.approx(50, abs=1)
    text = "\n".join(view.alerts)
    assert "station -> vehicle 1: arm" in text and "vehicle 1: Takeoff detected" in text
    assert "vehicle 1: OFFBOARD, armed" in text
    assert "set message interval" not in text


def test_pause_seek_and_speed_move_the_log_clock(timeline):
    clock = Clock()
    session = ReplaySession(timeline, clock=clock)
    clock.t += 1.0
    assert session.log_time() == pytest.approx(1.0)
    session.toggle_hold()
    clock.t += 5.0
    assert session.log_time() == pytest.approx(1.0)  # paused
    session.toggle_hold()
    session.set_speed(4.0)
    clock.t += 1.0
    assert session.log_time() == pytest.approx(5.0)
    assert session.view().vehicles[0].pos_enu_m[1] == pytest.approx(2.0, abs=0.11)
    session.seek(+10.0)  # past the end: clamps
    assert session.log_time() == pytest.approx(timeline.duration_s)
    assert session.view().vehicles[0].pos_enu_m[1] == pytest.approx(7.9, abs=0.11)
    session.seek(-7.05)  # backwards: state rebuilt from the start
    view = session.view()
    assert session.log_time() == pytest.approx(4.0, abs=1e-6)
    assert view.vehicles[0].pos_enu_m[1] == pytest.approx(1.0, abs=0.11)


def test_a_file_without_mavlink_is_refused_in_one_line(tmp_path):
    junk = tmp_path / "junk.tlog"
    junk.write_bytes(b"not a tlog at all" * 10)
    with pytest.raises(TlogError, match="no MAVLink messages found"):
        Timeline(junk)


async def test_the_replay_screen_plays_pauses_seeks_and_quits(timeline):
    clock = Clock()
    session = ReplaySession(timeline, clock=clock)
    app = ReplayApp(session)
    async with app.run_test(size=(80, 24)) as pilot:
        clock.t += 3.5
        await pilot.pause(0.1)
        app.refresh_view()  # not waiting for the 10 Hz timer: a loaded machine may delay it
        assert app.last_view is not None and app.last_view.tracking.strip().startswith("3.5")
        await pilot.press("space")
        assert session.paused
        await pilot.press("right")
        assert session.log_time() == pytest.approx(timeline.duration_s)
        await pilot.press("left")
        assert session.log_time() == pytest.approx(timeline.duration_s - 10.0)
        await pilot.press("t")  # flight keys do nothing in a replay
        await pilot.press("ctrl+q")  # no question: nothing is flying
        await pilot.pause(0.1)
    assert not app.is_running
    assert np.isfinite(session.log_time())
