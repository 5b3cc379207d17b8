"""Headless course flights: the whole chain (pilot, leader, Reynolds, safety, link) against the SITL."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.integration, pytest.mark.timeout(300)]


@pytest.mark.parametrize("drones, autopilot", [(4, "px4"), (4, "ardupilot"), (8, "px4"), (8, "ardupilot")])
def test_course_flight(tmp_path: Path, drones: int, autopilot: str, capsys: pytest.CaptureFixture[str]):
    report_path = tmp_path / "report.json"
    out = subprocess.run(
        [sys.executable, "-m", "groundstation.cli", "fly", "--headless", "--sitl", str(drones), "--autopilot",
         autopilot, "--course", "gates4", "--pilot", "auto", "--report", str(report_path), "--no-tlog",
         "--timeout", "150"],
        capture_output=True, text=True, timeout=280,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    r = json.loads(report_path.read_text())
    assert r["format"] == "gs-flight-report" and r["version"] == 1
    assert r["course"]["completed"], r["course"]
    assert [g["passed"] for g in r["course"]["gates"]] == [True] * 4
    assert r["collisions"]["drone_drone"] == 0 and r["sitl_collisions"]["drone_drone"] == 0
    assert r["collisions"]["total"] == r["sitl_collisions"]["total"]  # gs agrees with the simulator
    assert r["min_separation_m"] >= 1.5
    spread = r["spread"]
    assert spread["achieved_m"] == pytest.approx(spread["commanded_m"], rel=0.15)
    assert all(v["setpoint_rate_hz"] >= 48 for v in r["vehicles"])
    assert all(not v["armed_at_end"] and v["landed"] for v in r["vehicles"])
    with capsys.disabled():
        print(f"\n  {drones} x {autopilot}: course {r['course']['time_s']} s, "
              f"min separation {r['min_separation_m']} m, "
              f"spread {spread['achieved_m']}/{spread['commanded_m']} m, jitter p99 {r['loop']['jitter_p99_ms']} ms, "
              f"latency p99 {r['latency_ms']['p99']} ms")  # fmt: skip
