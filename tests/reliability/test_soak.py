"""A short soak (tools/soak.py): four vehicles for two simulated minutes at four times real time.
Memory must not grow, nothing may stall, the tlog must read back whole. The long run (16 vehicles,
30 simulated minutes) is the tool's default."""

from __future__ import annotations

import pytest

from tools.soak import soak

pytestmark = [pytest.mark.integration, pytest.mark.timeout(180)]


async def test_a_short_soak_keeps_memory_flat_the_loop_fed_and_the_tlog_whole(tmp_path, capsys):
    r = await soak(drones=4, minutes=2.0, speed=4.0, sessions_dir=tmp_path, sample_every_s=2.0)
    assert r["ticks"] >= 0.95 * 50 * r["wall_s"] and r["setpoint_rate_hz_min"] >= 45
    assert r["oldest_position_s"] < 0.5  # no vehicle's position ever went stale
    assert r["gs_rss_mb"]["growth_pct"] < 10 and r["sitl_rss_mb"]["growth_pct"] < 10
    log = r["tlog"]
    assert log["bad"] == 0 and log["messages_read"] == log["records_written"] > 10_000
    assert log["span_s"] >= r["wall_s"]
    assert r["sitl_collisions"]["total"] == 0 and r["min_separation_m"] > 1.2
    with capsys.disabled():
        print(f"\n  soak: {r['wall_s']} s wall ({r['simulated_min']} simulated min), gs RSS "
              f"{r['gs_rss_mb']['at_20pct']} -> {r['gs_rss_mb']['end']} MB, SITL {r['sitl_rss_mb']['end']} MB, "
              f"jitter p99 {r['jitter_p99_ms']} ms (max {r['jitter_max_ms']}), tlog {log['messages_read']} "
              f"messages, 0 bad")  # fmt: skip
