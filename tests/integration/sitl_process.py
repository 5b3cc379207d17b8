"""Start the SITL as a subprocess on free loopback ports, for integration tests."""

from __future__ import annotations

import contextlib
import subprocess
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from groundstation.flight.sitl_launch import launch_sitl


@dataclass
class SitlProcess:
    proc: subprocess.Popen[bytes]
    gcs_port: int
    api_base_port: int
    summary: Path | None
    connections: tuple[str, ...]  # one GCS connection per MAVLink network


@contextlib.contextmanager
def run_sitl(
    drones: int,
    autopilot: str = "px4",
    speed: float = 1.0,
    extra: list[str] | None = None,
    summary: Path | None = None,
    network_size: int | None = None,
) -> Iterator[SitlProcess]:
    # Unpinned: the tests run their own ground-station side in this process.
    launch = launch_sitl(drones, autopilot, speed, extra=extra, summary=summary, pin=False, network_size=network_size)
    try:
        yield SitlProcess(launch.proc, launch.gcs_port, launch.api_base_port, summary, launch.connections)
    finally:
        launch.stop()
        time.sleep(0.05)
