"""Start the SITL as a subprocess on free loopback ports, for integration tests."""

from __future__ import annotations

import contextlib
import random
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path


def _free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def free_port_block(count: int) -> int:
    """A base port such that base..base+count-1 are all free UDP ports on 127.0.0.1."""
    rng = random.Random()
    for _ in range(200):
        base = rng.randrange(20000, 60000 - count)
        if all(_free(base + k) for k in range(count)):
            return base
    raise RuntimeError("no free block of UDP ports")


@dataclass
class SitlProcess:
    proc: subprocess.Popen[bytes]
    gcs_port: int
    api_base_port: int
    summary: Path | None


@contextlib.contextmanager
def run_sitl(
    drones: int, autopilot: str = "px4", speed: float = 1.0, extra: list[str] | None = None, summary: Path | None = None
) -> Iterator[SitlProcess]:
    base = free_port_block(drones + 1)
    gcs_port, api_base = base + drones, base
    cmd = [
        sys.executable,
        "-m",
        "sitl",
        "--drones",
        str(drones),
        "--autopilot",
        autopilot,
        "--speed",
        str(speed),
        "--gcs-port",
        str(gcs_port),
        "--api-base-port",
        str(api_base),
        "--gcs-local-base",
        "0",
        "--api-local-base",
        "0",
        "--quiet",
        *(extra or []),
    ]
    if summary is not None:
        cmd += ["--summary", str(summary), "--force"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        yield SitlProcess(proc, gcs_port, api_base, summary)
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        time.sleep(0.05)
