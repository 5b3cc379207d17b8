"""The simulator and the ground station on separate CPUs, launch after launch, and the ground
station's CPUs given back when its simulator stops."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from groundstation.flight import sitl_launch
from groundstation.flight.sitl_launch import SitlLaunch, separate_cpus

pytestmark = pytest.mark.skipif(len(sitl_launch._CPUS) < 2, reason="needs two CPUs")


def test_every_launch_of_a_process_gets_the_simulator_its_own_cpus():
    """A study flies its trials from one process: its second simulator must not land on the CPU
    the first launch pinned the ground station to."""
    mine = sorted(os.sched_getaffinity(0))
    cpus = sitl_launch._CPUS  # what the process had before any launch pinned it
    try:
        for _ in range(2):
            child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(5)"])
            try:
                launch = SitlLaunch(child, 0, 0, Path("unused"), pinned=separate_cpus(child.pid))
                assert sorted(os.sched_getaffinity(child.pid)) == cpus[1:]
                assert sorted(os.sched_getaffinity(0)) == cpus[:1]
                launch.stop()
                # stopped: a process started now (the next trial's gs, a test's subprocess) gets every CPU
                assert sorted(os.sched_getaffinity(0)) == cpus
            finally:
                child.kill()
                child.wait()
    finally:
        os.sched_setaffinity(0, set(mine))
