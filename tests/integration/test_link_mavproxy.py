"""gs through MAVProxy: the router sits between the SITL and the fleet link."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from groundstation.flight.sitl_launch import free_udp_block
from groundstation.link.fleet import Fleet, FleetConfig

from .sitl_process import run_sitl

pytestmark = [pytest.mark.integration, pytest.mark.timeout(90)]


def _mavproxy() -> str | None:
    local = Path(sys.executable).parent / "mavproxy.py"
    return str(local) if local.exists() else shutil.which("mavproxy.py")


@pytest.mark.skipif(_mavproxy() is None, reason="MAVProxy is not installed (pip install --no-deps mavproxy pyserial)")
async def test_fly_through_mavproxy(tmp_path: Path):
    with run_sitl(1, "px4", speed=2.0) as sitl:
        out_port = free_udp_block(1)
        router = subprocess.Popen(
            [sys.executable, str(_mavproxy()), f"--master=udpin:127.0.0.1:{sitl.gcs_port}",
             f"--out=udpout:127.0.0.1:{out_port}", "--daemon", "--non-interactive",
             f"--state-basedir={tmp_path}", "--nowait"],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, cwd=tmp_path,
        )  # fmt: skip
        try:
            cfg = FleetConfig(connections=(f"udpin:127.0.0.1:{out_port}",), tlog=False)
            async with Fleet(cfg) as fleet:
                await fleet.wait_for_vehicles(1, 20)
                await fleet.takeoff(1, 3.0)
                await fleet.wait_until(lambda: fleet.snapshot(1).relative_alt_m > 2.7, 20, "climbed via MAVProxy")
                await fleet.land(1)
                await fleet.wait_until(lambda: fleet.snapshot(1).landed_state == "on_ground", 30, "landed")
                assert fleet.snapshot(1).autopilot == "px4"
        finally:
            router.terminate()
            try:
                router.wait(10)
            except subprocess.TimeoutExpired:
                router.kill()
