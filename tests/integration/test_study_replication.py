"""The simulated replication (``tools/study_replication.py``), small: one synthetic participant,
H and R once each, one gate, one drone. The participant is calibrated by a synthetic session,
flies H with hands through the fitted profile (its frames recorded) and R with the remote
model; the report has every table, the CSV, the summary and the four plots."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from groundstation.hands.recording import read_recording

ROOT = Path(__file__).resolve().parents[2]
pytestmark = [pytest.mark.integration, pytest.mark.timeout(150)]

COURSE = """\
name: gate1
start_altitude_m: 3.0                                                          # m
obstacles:
  - {type: gate, name: gate1, center: [0, 8, 3.0], width: 6, height: 4, yaw: 0}   # m
"""


def test_small_replication_end_to_end(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    (tmp_path / "gate1.yaml").write_text(COURSE)
    path = os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])
    env = {**os.environ, "PYTHONPATH": path, "XDG_DATA_HOME": str(tmp_path / "data")}
    t0 = time.monotonic()
    out = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "study_replication.py"), "--participants", "1", "--runs", "1",
         "--course", str(tmp_path / "gate1.yaml"), "--drones", "1", "--timeout", "60", "--out", str(tmp_path / "w")],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=140,
    )  # fmt: skip
    wall = time.monotonic() - t0
    assert out.returncode == 0, out.stderr[-3000:]
    root = tmp_path / "w" / "replication"
    report = root / "report"
    assert sorted(p.name for p in report.iterdir()) == ["collisions_per_run.png", "gate_times.png", "results.png",
                                                        "summary.json", "time_per_run.png", "trials.csv"]  # fmt: skip
    assert all((report / n).stat().st_size > 5_000 for n in ("results.png", "time_per_run.png"))
    # the tables: per condition and run, Kruskal-Wallis, learning rate, questionnaire
    text = out.stdout
    assert "| H | 1 | 1 | 1 |" in text and "| R | 1 | 1 | 1 |" in text, text  # one trial each, completed
    assert "Kruskal–Wallis p between H, R" in text and "learning rate, run 1 to run 1" in text
    assert "condition H (hand) was flown by: hands" in text and "condition R (gamepad) was flown by: remote" in text
    assert "wall time:" in text
    rows = [r.split(",") for r in (report / "trials.csv").read_text().splitlines()]
    head = rows[0]
    by_cond = {r[head.index("condition")]: r for r in rows[1:]}
    assert by_cond["H"][head.index("flown_by")] == "hands" and by_cond["R"][head.index("flown_by")] == "remote"
    assert all(r[head.index("completed")] == "1" and float(r[head.index("time_s")]) > 0 for r in rows[1:])
    summary = json.loads((report / "summary.json").read_text())
    assert summary["participants"] == 1 and [c["completed"] for c in summary["cells"]] == [1, 1]
    # the hand trial: calibrated first, flown through the profile, its frames recorded
    trials = root / "participants" / "S1" / "trials"
    hand = next(d for d in trials.iterdir() if "-H-" in d.name)
    meta = json.loads((hand / "trial.json").read_text())
    assert meta["flown_by"] == "hands" and meta["operator"]["synthetic"] == "rotation-velocity"
    assert Path(meta["calibration"]["recording"]).exists() and Path(meta["profile_path"]).exists()
    rep = json.loads((hand / "report.json").read_text())
    assert rep["pilot"]["kind"] == "hands" and rep["pilot"]["clutch_engages"] >= 1
    rec = read_recording(hand / "input.jsonl.gz")
    assert rec.meta["profile"] == "S1" and rec.rate_hz > 40 and rec.duration_s > 0.8 * rep["flight_s"]
    remote = json.loads((next(d for d in trials.iterdir() if "-R-" in d.name) / "report.json").read_text())
    assert remote["pilot"]["kind"] == "remote" and remote["pilot"]["lag_s"] == pytest.approx(0.45)
    with capsys.disabled():
        print(f"\n  replication 1x2x1: H {rep['course']['time_s']} s, R {remote['course']['time_s']} s, "
              f"wall {wall:.0f} s")  # fmt: skip
