"""Study files and flight reports for the study tests (no simulator)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

STUDY_YAML = """\
format: gs-study
version: 1
name: tiny
participants: [P01, P02]
conditions:
  - {id: H, input: hand, label: hand interface}
  - {id: R, input: gamepad, label: remote controller}
runs_per_condition: 2
order: {rule: balanced-blocks, seed: 3}
course: gates4
drones: 4
"""

# The hand-computed fixture: participant -> (condition, run) -> (gate crossing times s, collisions).
# Segments are the differences of the crossing times (the first from the course start).
TINY: dict[str, dict[tuple[str, int], tuple[list[float], int]]] = {
    "P01": {("H", 1): ([10.0, 30.0], 3), ("H", 2): ([8.0, 24.0], 1),
            ("R", 1): ([5.0, 20.0], 1), ("R", 2): ([5.0, 18.0], 0)},
    "P02": {("H", 1): ([14.0, 40.0], 5), ("H", 2): ([10.0, 30.0], 2),
            ("R", 1): ([7.0, 24.0], 2), ("R", 2): ([6.0, 21.0], 1)},
}  # fmt: skip


def write_study(tmp: Path, text: str = STUDY_YAML, name: str = "study.yaml") -> Path:
    path = tmp / name
    path.write_text(text)
    return path


def flight_report(gate_times: list[float | None], collisions: int = 0, gates: int | None = None) -> dict[str, Any]:
    """A ``gs-flight-report`` v1 as ``gs fly`` writes it (the keys the study reads, and more)."""
    n = gates if gates is not None else len(gate_times)
    passed = [t for t in gate_times if t is not None]
    completed = len(passed) == n
    return {
        "format": "gs-flight-report", "version": 1, "duration_s": 30.0,
        "flight_s": (passed[-1] + 3.0) if passed else 60.0,
        "vehicles": [],
        "course": {"name": "gates4", "completed": completed, "time_s": passed[-1] if completed else None,
                   "gates": [{"index": k, "passed": k < len(passed),
                              "time_s": passed[k] if k < len(passed) else None} for k in range(n)]},
        "collisions": {"total": collisions, "drone_drone": 0, "drone_obstacle": collisions, "hard_landing": 0},
        "min_separation_m": 1.8,
    }  # fmt: skip
