"""``gs bench calibration``: fit time against recording length and sample rate.

Each recording is a synthetic operator using both hands (every variable of both hands is a
candidate) over the eight maneuvers stretched to the length asked for. The fit figure is what
``gs calibrate`` spends after the session: features, integrals, selection and ridge, from the
recording in memory; reading the gzip file is shown beside it.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

from groundstation.bench.stats import Figure, table
from groundstation.calibration.fit import fit
from groundstation.calibration.schedule import Schedule, ScheduleConfig
from groundstation.hands.recording import read_recording, write_recording
from groundstation.hands.sources.synthetic import preset, record_session

DEFAULT_SIZES = (30, 60, 120)  # sample rates, Hz
LENGTHS_S = (30.0, 60.0, 120.0)


def schedule_of_length(length_s: float) -> Schedule:
    base = ScheduleConfig()
    per = (length_s - base.lead_in_s - base.rest_s) / 8
    k = per / base.maneuver_s
    return Schedule(config=ScheduleConfig(rest_s=base.rest_s * k, move_s=base.move_s * k, hold_s=base.hold_s * k))


def run(sizes: tuple[int, ...], seconds: float, repeat: int) -> tuple[str, dict[str, Any]]:
    del seconds  # the recording lengths are the benchmark's own axis
    rows, data = [], []
    subject = preset("rotation-velocity", "hard")  # both hands move; dropouts and noise
    for length in LENGTHS_S:
        for rate in sizes:
            rec = record_session(subject.with_(rate_hz=float(rate)), schedule_of_length(length), seed=1)
            fits: dict[str, Figure] = {}
            for method in ("default", "paper"):
                fit(rec, method)  # warm-up
                times = []
                for _ in range(repeat):
                    t0 = time.perf_counter()
                    fit(rec, method)
                    times.append(time.perf_counter() - t0)
                fits[method] = Figure.of(times)
            with tempfile.TemporaryDirectory() as tmp:
                path = write_recording(Path(tmp) / "r.jsonl.gz", rec)
                reads = []
                for _ in range(repeat):
                    t0 = time.perf_counter()
                    read_recording(path)
                    reads.append(time.perf_counter() - t0)
            read = Figure.of(reads)
            rows.append([f"{length:.0f}", str(rate), str(len(rec)), fits["default"].text(".3f"),
                         fits["paper"].text(".3f"), read.text(".3f")])  # fmt: skip
            data.append({"length_s": length, "rate_hz": rate, "frames": len(rec),
                         "fit_default_s": fits["default"].as_dict(), "fit_paper_s": fits["paper"].as_dict(),
                         "read_gz_s": read.as_dict()})  # fmt: skip
    text = "Calibration fit time, two-hand recordings (seconds, median [min-max]), one core\n"
    text += table(["length s", "rate Hz", "frames", "fit default", "fit paper", "read .jsonl.gz"], rows)
    return text, {"runs": data, "repeat": repeat}
