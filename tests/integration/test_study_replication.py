"""The simulated replication (``tools/study_replication.py``) end to end, at the size of the
issue's done-when: 3 synthetic participants x 2 conditions x 5 runs, headless, on a short course
(one gate, two drones) with the SITL at the tool's default speed and gs on simulated time. Each
participant is calibrated by a synthetic session, flies H with hands through the fitted profile
(its frames recorded) and R with the remote model; the report has every table, the CSV, the
summary and the four plots."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from groundstation.hands.recording import read_recording
from tools.study_replication import DEFAULT_SITL_SPEED

from .courses import GATE1

ROOT = Path(__file__).resolve().parents[2]
pytestmark = [pytest.mark.integration, pytest.mark.timeout(330)]

COURSE = GATE1
PARTICIPANTS, RUNS = 3, 5


def test_replication_3_participants_2_conditions_5_runs(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    (tmp_path / "gate1.yaml").write_text(COURSE)
    path = os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])
    env = {**os.environ, "PYTHONPATH": path, "XDG_DATA_HOME": str(tmp_path / "data")}
    t0 = time.monotonic()
    out = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "study_replication.py"), "--participants", str(PARTICIPANTS),
         "--runs", str(RUNS), "--course", str(tmp_path / "gate1.yaml"), "--drones", "2", "--timeout", "60",
         "--out", str(tmp_path / "w")],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=310,
    )  # fmt: skip
    wall = time.monotonic() - t0
    assert out.returncode == 0, out.stderr[-3000:]
    root = tmp_path / "w" / "replication"
    report = root / "report"
    assert sorted(p.name for p in report.iterdir()) == ["collisions_per_run.png", "gate_times.png", "results.png",
                                                        "summary.json", "time_per_run.png", "trials.csv"]  # fmt: skip
    assert all((report / n).stat().st_size > 5_000 for n in ("results.png", "time_per_run.png", "gate_times.png",
                                                             "collisions_per_run.png"))  # fmt: skip
    # the tables: per condition and run (every trial completed), Kruskal-Wallis per run, learning, questionnaire
    text = out.stdout
    for cond in ("H", "R"):
        for run in range(1, RUNS + 1):
            assert f"| {cond} | {run} | {PARTICIPANTS} | {PARTICIPANTS} |" in text, text
    assert "Kruskal–Wallis p between H, R" in text and f"learning rate, run 1 to run {RUNS}" in text
    assert all(f"\n| {run} | 0." in text or f"\n| {run} | 1." in text for run in range(1, RUNS + 1)), text
    assert "condition H (hand) was flown by: hands" in text and "condition R (gamepad) was flown by: remote" in text
    assert "questionnaire" in text and f"SITL speed {DEFAULT_SITL_SPEED:g}" in text
    rows = [r.split(",") for r in (report / "trials.csv").read_text().splitlines()]
    head = rows[0]
    assert len(rows) == 1 + PARTICIPANTS * 2 * RUNS
    assert {r[head.index("flown_by")] for r in rows[1:] if r[head.index("condition")] == "H"} == {"hands"}
    assert {r[head.index("flown_by")] for r in rows[1:] if r[head.index("condition")] == "R"} == {"remote"}
    assert all(r[head.index("completed")] == "1" and float(r[head.index("time_s")]) > 0 for r in rows[1:])
    summary = json.loads((report / "summary.json").read_text())
    assert summary["participants"] == PARTICIPANTS and [c["completed"] for c in summary["cells"]] == [3] * 2 * RUNS
    # every trial flown on simulated time, the simulator following its speed
    reports = sorted(root.glob("participants/*/trials/*/report.json"))
    assert len(reports) == PARTICIPANTS * 2 * RUNS
    for rp in reports:
        r = json.loads(rp.read_text())
        assert r["clock"]["kind"] == "sitl" and r["clock"]["rate"] == DEFAULT_SITL_SPEED, rp
        assert r["collisions"]["total"] == r["sitl_collisions"]["total"], rp
        # the setpoints each vehicle received per simulated second, as the simulator counted them
        assert all(47 <= hz <= 54 for hz in r["sitl_run"]["setpoint_rate_hz"]), rp
    # a hand trial: calibrated first, flown through the profile, its frames recorded at 60 Hz of simulated time
    trials = root / "participants" / "S1" / "trials"
    hand = next(d for d in sorted(trials.iterdir()) if "-H-" in d.name)
    meta = json.loads((hand / "trial.json").read_text())
    assert meta["flown_by"] == "hands" and meta["operator"]["synthetic"] == "rotation-velocity"
    assert Path(meta["calibration"]["recording"]).exists() and Path(meta["profile_path"]).exists()
    rep = json.loads((hand / "report.json").read_text())
    assert rep["pilot"]["kind"] == "hands" and rep["pilot"]["clutch_engages"] >= 1
    rec = read_recording(hand / "input.jsonl.gz")
    # Stamped on simulated time: 60 Hz (on the wall clock it would read 360 Hz at 6 x). A busy
    # machine drops frames as a tracker would (the source skips after a stall), so the lower
    # bound leaves room for that; the figure is not a speed target.
    assert rec.meta["profile"] == "S1" and 40 < rec.rate_hz < 65 and rec.duration_s > 0.8 * rep["flight_s"]
    remote = json.loads((next(d for d in sorted(trials.iterdir()) if "-R-" in d.name) / "report.json").read_text())
    assert remote["pilot"]["kind"] == "remote" and remote["pilot"]["lag_s"] == pytest.approx(0.45)
    with capsys.disabled():
        print(f"\n  replication {PARTICIPANTS}x2x{RUNS} at {DEFAULT_SITL_SPEED:g} x: wall {wall:.0f} s; S1 run 1: "
              f"H {rep['course']['time_s']} s, R {remote['course']['time_s']} s (simulated)")  # fmt: skip
