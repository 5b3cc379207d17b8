"""The soak (tools/soak.py): sixteen vehicles for fifteen simulated minutes at eight times real time
(under two minutes of wall time; ``python tools/soak.py --minutes 30 --speed 8`` is the longer run).
Memory must not grow, nothing may stall, the tlog must read back whole, nobody may collide."""

from __future__ import annotations

import pytest

from tools.soak import soak

pytestmark = [pytest.mark.integration, pytest.mark.timeout(300)]


async def test_fifteen_simulated_minutes_of_sixteen_vehicles(tmp_path, capsys):
    r = await soak(drones=16, minutes=15.0, speed=8.0, sessions_dir=tmp_path, sample_every_s=5.0)
    assert r["ticks"] >= 0.95 * 50 * r["wall_s"] and r["setpoint_rate_hz_min"] >= 45
    # No stall: no tick later than the dead-man's 0.5 s, no vehicle's position ever that old.
    assert r["jitter_max_ms"] < 500 and r["oldest_position_s"] < 0.5
    assert r["gs_rss_mb"]["growth_pct"] < 10 and r["sitl_rss_mb"]["growth_pct"] < 10
    log = r["tlog"]
    assert log["bad"] == 0 and log["messages_read"] == log["records_written"] > 500_000
    assert log["span_s"] >= r["wall_s"]
    assert r["sitl_collisions"]["total"] == 0 and r["min_separation_m"] > 1.2
    with capsys.disabled():
        print(f"\n  soak: {r['drones']} vehicles, {r['simulated_min']} simulated min in {r['wall_s']} s; gs RSS "
              f"{r['gs_rss_mb']['at_20pct']} -> {r['gs_rss_mb']['end']} MB ({r['gs_rss_mb']['growth_pct']}%), SITL "
              f"{r['sitl_rss_mb']['at_20pct']} -> {r['sitl_rss_mb']['end']} MB; jitter p99 {r['jitter_p99_ms']} ms, "
              f"max {r['jitter_max_ms']} ms; oldest position {r['oldest_position_s']} s; tlog "
              f"{log['messages_read']} of {log['records_written']} records, 0 bad; 0 collisions")  # fmt: skip
