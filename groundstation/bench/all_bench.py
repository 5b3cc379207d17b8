"""``gs bench all``: every benchmark in one run, sized to finish in minutes on a 2-core machine.

Each benchmark warms up and repeats as it does alone (median and spread over repeats); here its
runs are shorter. The JSON holds every benchmark's figures, its settings and wall time.
"""

from __future__ import annotations

import time
from types import ModuleType
from typing import Any, TextIO

from groundstation.bench import (
    calibration_bench,
    control_bench,
    filter_bench,
    latency_bench,
    link_bench,
    memory_bench,
    sitl_bench,
)

MODULES: dict[str, ModuleType] = {
    "sitl": sitl_bench,
    "link": link_bench,
    "control": control_bench,
    "latency": latency_bench,
    "calibration": calibration_bench,
    "filter": filter_bench,
    "memory": memory_bench,
}

# (sizes, seconds per run, repeats): what ``all`` runs. Chosen so the whole run stays well under
# ten minutes on the project's 2-core reference machine (see docs/performance.md).
SETTINGS: dict[str, tuple[tuple[int, ...], float, int]] = {
    "sitl": ((1, 4, 16, 64, 256), 2.0, 3),
    "link": ((4, 64, 256), 2.0, 3),
    "control": ((4, 64, 256, 1024), 2.0, 3),
    "latency": ((4, 256), 3.0, 3),
    "calibration": ((30, 60, 120), 0.0, 3),
    "filter": ((60, 90, 120), 0.0, 3),
    "memory": ((256,), 3.0, 1),
}


def run_all(out: TextIO, seconds: float | None = None, repeat: int | None = None) -> dict[str, Any]:
    """Run every benchmark; ``seconds`` and ``repeat`` override the settings of all of them."""
    results: dict[str, Any] = {}
    t_all = time.perf_counter()
    for name, module in MODULES.items():
        sizes, secs, reps = SETTINGS[name]
        secs = secs if seconds is None else seconds
        reps = reps if repeat is None else repeat
        t0 = time.perf_counter()
        text, data = module.run(sizes, max(secs, 0.5), reps)
        wall = time.perf_counter() - t0
        out.write(f"== {name} ({wall:.0f} s)\n{text}\n\n")
        out.flush()
        results[name] = {"settings": {"sizes": list(sizes), "seconds": secs, "repeat": reps}, "wall_s": wall, **data}
    total = time.perf_counter() - t_all
    out.write(f"all benchmarks: {total:.0f} s wall\n")
    return {"benchmarks": results, "wall_s": total}
