"""Start the bundled simulator in its own process on free loopback ports (gs fly, gs demo)."""

from __future__ import annotations

import contextlib
import os
import random
import socket
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from groundstation.link.frames import Geodetic
from sitl.networks import balanced_network_size, network_count

SITL_ORIGIN = Geodetic(47.397742, 8.545594, 488.0)  # the simulator's default origin
# The CPUs this process may use before it pins itself to one (see separate_cpus): read once, so a
# second launch from the same process (a study's next trial) still splits them.
_CPUS = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []


def free_udp_block(count: int) -> int:
    for _ in range(200):
        base = random.randrange(20000, 60000 - count)
        socks = []
        try:
            for k in range(count):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind(("127.0.0.1", base + k))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise OSError("no free block of UDP ports")


def separate_cpus(sim_pid: int) -> bool:
    """Keep the simulator off the ground station's CPU, as if the vehicles were elsewhere.

    Each setpoint burst wakes the simulator; the kernel wakes a socket reader on the writer's
    CPU, so a simulator sharing it preempts the control tick in the middle of its sends. With
    two or more CPUs, gs keeps the first and the simulator gets the others. The CPUs are those
    the process had before its first launch pinned it: read afresh, a later launch found only
    gs's own CPU and left the simulator on it. True if this process was pinned (see
    :func:`release_cpus`).
    """
    if not hasattr(os, "sched_setaffinity"):
        return False
    cpus = _CPUS
    if len(cpus) < 2:
        return False
    try:
        os.sched_setaffinity(sim_pid, set(cpus[1:]))
        os.sched_setaffinity(0, {cpus[0]})
    except OSError:
        return False
    return True


def release_cpus() -> None:
    """Give this process back every CPU it had before :func:`separate_cpus` (its simulator has
    stopped): children it starts later inherit its CPUs, and pinned they would share one."""
    if len(_CPUS) > 1:
        with contextlib.suppress(OSError):
            os.sched_setaffinity(0, set(_CPUS))


@dataclass
class SitlLaunch:
    proc: subprocess.Popen[bytes]
    gcs_port: int
    api_base_port: int
    summary_path: Path
    pinned: bool = field(default=False, kw_only=True)  # this process was pinned to its own CPU for this simulator
    networks: int = field(default=1, kw_only=True)  # MAVLink networks, on GCS ports gcs_port, gcs_port + 1, ...

    @property
    def connections(self) -> tuple[str, ...]:
        return tuple(f"udpin:127.0.0.1:{self.gcs_port + n}" for n in range(self.networks))

    @property
    def connection_networks(self) -> tuple[int, ...]:
        """Each of :attr:`connections`' network (a FleetConfig's ``networks``)."""
        return tuple(range(self.networks))

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(15)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        if self.pinned:
            release_cpus()
            self.pinned = False


def launch_sitl(drones: int, autopilot: str = "px4", speed: float = 1.0, world: Path | None = None,
                extra: list[str] | None = None, summary: Path | None = None,
                pin: bool = True, api_streams: bool = True, network_size: int | None = None) -> SitlLaunch:  # fmt: skip
    """Start ``python -m sitl`` on a free block of loopback ports. ``summary`` (default: a new
    temporary file) receives its ground-truth summary; with ``pin`` the simulator and this
    process get separate CPUs (see :func:`separate_cpus`). Without ``api_streams`` the
    vehicles' API links stay quiet until asked: nobody listens on them when gs alone flies, and
    their default streams (about 157 messages/s per vehicle) were two thirds of what the
    simulator encoded and sent. ``network_size`` (default: up to 254 vehicles a network, split
    evenly past that) groups the vehicles into MAVLink networks, each on a GCS port of its own
    (:attr:`SitlLaunch.connections`)."""
    # One free block for everything: the API ports (base..), the GCS port, and the vehicles' own
    # GCS and API sockets. Left to the kernel's ephemeral ports, a vehicle's socket could land on
    # an API port nobody has bound (with hundreds of vehicles, a few did in most runs): another
    # vehicle's API link then talked to it, and it answered that link as a peer.
    network_size = network_size or balanced_network_size(drones)
    networks = network_count(drones, network_size)
    base = free_udp_block(3 * drones + networks)
    gcs_port = base + drones
    local_base = gcs_port + networks
    summary = summary or Path(tempfile.mkdtemp(prefix="gs-sitl-")) / "sitl-summary.json"
    cmd = [sys.executable, "-m", "sitl", "--drones", str(drones), "--autopilot", autopilot, "--speed", str(speed),
           "--gcs-port", str(gcs_port), "--api-base-port", str(base),
           "--gcs-local-base", str(local_base), "--api-local-base", str(local_base + drones), "--quiet",
           "--network-size", str(network_size), "--summary", str(summary), "--force",
           *([] if api_streams else ["--no-api-streams"]), *(extra or [])]  # fmt: skip
    if world is not None:
        cmd += ["--world", str(world)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    pinned = separate_cpus(proc.pid) if pin else False
    return SitlLaunch(proc, gcs_port, base, summary, pinned=pinned, networks=networks)
