"""A headless course flight on simulated time: the SITL at K x real time, gs on its clock. The
course time in simulated seconds agrees with the real-time flight's, with no collision, the
setpoints at 50 Hz of simulated time, and the flight K times shorter on the wall clock."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from tools.study_replication import DEFAULT_SITL_SPEED

pytestmark = [pytest.mark.integration, pytest.mark.timeout(200)]

# gates4's first two gates, with the sphere in gate 2 that the swarm splits around
COURSE = """\
name: gates2
start_altitude_m: 3.0                                                                 # m
obstacles:
  - {type: gate, name: gate1, center: [3, 16, 3.5], width: 7, height: 4.5, yaw: 0}    # m
  - {type: gate, name: gate2, center: [3, 32, 5.0], width: 9, height: 5.5, yaw: 0}    # m
  - {type: sphere, name: ball, center: [3, 32, 5.0], radius: 0.6}                     # m
"""


def _fly(tmp_path: Path, speed: float) -> dict[str, Any]:
    report = tmp_path / f"report-{speed:g}.json"
    out = subprocess.run(
        [sys.executable, "-m", "groundstation.cli", "fly", "--headless", "--sitl", "4", "--course",
         str(tmp_path / "gates2.yaml"), "--pilot", "auto", "--report", str(report), "--no-tlog", "--timeout", "120",
         "--sitl-speed", f"{speed:g}"],
        capture_output=True, text=True, timeout=150,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(report.read_text())


def test_course_on_simulated_time_agrees_with_real_time(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    (tmp_path / "gates2.yaml").write_text(COURSE)
    k = DEFAULT_SITL_SPEED
    fast = _fly(tmp_path, k)
    real = _fly(tmp_path, 1.0)
    assert real["clock"] == {"kind": "wall", "rate": 1.0}
    assert fast["clock"]["kind"] == "sitl" and fast["clock"]["rate"] == k
    for r in (real, fast):
        assert r["course"]["completed"], r["course"]
        assert r["collisions"]["total"] == 0 and r["sitl_collisions"]["total"] == 0
        assert r["loop"]["rate_hz"] == pytest.approx(50.0, abs=0.5)  # per second of the report's clock
        assert all(48 <= v["setpoint_rate_hz"] <= 56 for v in r["vehicles"])  # sent, per second of the clock
        assert all(48 <= hz <= 53 for hz in r["sitl_run"]["setpoint_rate_hz"])  # received, per simulated second
        assert all(not v["armed_at_end"] and v["landed"] for v in r["vehicles"])
    t_real, t_fast = real["course"]["time_s"], fast["course"]["time_s"]
    assert t_fast == pytest.approx(t_real, rel=0.10)
    for g_real, g_fast in zip(real["course"]["gates"], fast["course"]["gates"], strict=True):
        assert g_fast["time_s"] == pytest.approx(g_real["time_s"], rel=0.10)
    # the flight took its simulated seconds over (most of) K on the wall clock
    assert fast["duration_s"] == pytest.approx(real["duration_s"], rel=0.15)
    assert fast["wall_s"] < real["wall_s"] / (0.5 * k)
    drift = fast["clock"]["drift"]
    assert drift["samples"] > 20 and drift["p50_ms"] < 50  # gs's clock against the vehicles' time_boot_ms
    with capsys.disabled():
        print(f"\n  gates2 x 4: course {t_real} s at 1 x ({real['wall_s']} s wall), {t_fast} s at {k:g} x "
              f"({fast['wall_s']} s wall); clock drift p50 {drift['p50_ms']} ms, p99 {drift['p99_ms']} ms, "
              f"simulator behind its speed by {drift['sitl_behind_ms']} ms "
              f"({fast['sitl_run']['overruns']} overruns)")  # fmt: skip
