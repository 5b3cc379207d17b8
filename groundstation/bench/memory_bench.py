"""``gs bench memory``: peak resident memory (peak RSS) of the big workloads, each in a fresh process.

- the SITL with N vehicles (default 256) armed, hovering and sending full telemetry, lockstep;
- gs with N vehicles (past 254 on two MAVLink networks) and its tlog on: a Fleet, the control
  loop ticking at 50 Hz and streaming setpoints, telemetry fed to it (``gs bench latency``'s
  set-up);
- the calibration fit (default method) of a 2-minute, 120 Hz two-hand recording.

Each figure is the peak RSS (``VmHWM``) of a child process that imports what it needs and runs the
workload once; beside it, the same process's peak before the workload (interpreter, numpy,
scipy and the modules imported), so the workload's own share shows.
"""

from __future__ import annotations

import json
import subprocess
import sys
from typing import Any

from groundstation.bench.stats import Figure, table

DEFAULT_SIZES = (256,)
GOALS_MB = {"sitl": 250.0, "gs": 300.0, "calibration": 500.0}

# VmHWM, not ru_maxrss: Linux carries ru_maxrss over fork and exec, so a child of a big parent
# would report the parent's size.
_PRELUDE = """
import json, resource, sys
def peak_mb():
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
"""

_SITL = (
    _PRELUDE
    + """
from contextlib import ExitStack
from groundstation.bench.sitl_bench import _hovering_fleet
before = peak_mb()
with ExitStack() as stack:
    sim, fleet = _hovering_fleet({n}, stack)
    for _ in range(round({seconds} / 0.02)):
        fleet.receive_all()
        sim.step_frame()
        fleet.send_frame()
print(json.dumps({{"before_mb": before, "peak_mb": peak_mb()}}))
"""
)

_GS = (
    _PRELUDE
    + """
import asyncio, tempfile
from pathlib import Path
import groundstation.flight.loop, groundstation.link.fleet
from groundstation.bench.latency_bench import _run_size
before = peak_mb()
with tempfile.TemporaryDirectory() as tmp:
    asyncio.run(_run_size({n}, {seconds}, Path(tmp)))
print(json.dumps({{"before_mb": before, "peak_mb": peak_mb()}}))
"""
)

_CALIBRATION = (
    _PRELUDE
    + """
from groundstation.bench.calibration_bench import schedule_of_length
from groundstation.calibration.fit import fit
from groundstation.hands.sources.synthetic import preset, record_session
before = peak_mb()
rec = record_session(preset("rotation-velocity", "hard").with_(rate_hz=120.0), schedule_of_length(120.0), seed=1)
recorded = peak_mb()
fit(rec, "default")
print(json.dumps({{"before_mb": before, "recorded_mb": recorded, "peak_mb": peak_mb(), "frames": len(rec)}}))
"""
)


def measure(code: str) -> dict[str, float]:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False, timeout=600)
    if out.returncode != 0:
        raise RuntimeError(f"memory workload failed: {out.stderr.strip().splitlines()[-1:]}")
    result: dict[str, float] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def run(sizes: tuple[int, ...], seconds: float, repeat: int) -> tuple[str, dict[str, Any]]:
    n = sizes[0]
    secs = min(seconds, 5.0)
    workloads = {
        "sitl": (f"SITL, {n} vehicles hovering, full telemetry, {secs:g} s", _SITL.format(n=n, seconds=secs)),
        "gs": (
            f"gs, {n} vehicles, control loop + tlog, {secs:g} s",
            _GS.format(n=n, seconds=secs),
        ),
        "calibration": ("calibration fit, 2 min 120 Hz two-hand recording", _CALIBRATION.format()),
    }
    rows, data = [], {}
    for key, (label, code) in workloads.items():
        runs = [measure(code) for _ in range(repeat)]
        peak = Figure.of([r["peak_mb"] for r in runs])
        before = Figure.of([r["before_mb"] for r in runs])
        goal = GOALS_MB[key]
        rows.append([label, peak.text(".0f"), before.text(".0f"), f"{goal:.0f}",
                     "yes" if peak.high < goal else "no"])  # fmt: skip
        data[key] = {"label": label, "peak_mb": peak.as_dict(), "before_workload_mb": before.as_dict(),
                     "goal_mb": goal, **({"frames": runs[0]["frames"]} if "frames" in runs[0] else {})}  # fmt: skip
    text = "Peak RSS (MB, median [min-max] over fresh processes)\n"
    text += table(["workload", "peak RSS", "before the workload", "goal", "under goal"], rows)
    return text, {"workloads": data, "repeat": repeat}
