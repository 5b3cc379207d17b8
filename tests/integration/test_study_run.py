"""``gs study run`` against the real SITL: trials flown through gs fly's headless flight into the
study folder; interrupted mid-trial (SIGINT, as Ctrl-C) and restarted, it resumes at that trial
with the earlier one intact; ``gs study report`` then reads the folder. The SITL runs at 6 x real
time (the study's ``sitl_speed``), gs on simulated time."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from .courses import GATE1

ROOT = Path(__file__).resolve().parents[2]
pytestmark = [pytest.mark.integration, pytest.mark.timeout(240)]

COURSE = GATE1

STUDY = """\
format: gs-study
version: 1
name: e2e
participants: [P01]
conditions:
  - {id: H, input: hand, label: hand interface}
  - {id: R, input: gamepad, label: remote controller}
runs_per_condition: 1
course: gate1.yaml
drones: 1
sitl_speed: 6
timeout_s: 60
"""


def _gs(*args: str) -> list[str]:
    return [sys.executable, "-m", "groundstation.cli", "study", *args]


def test_study_run_interrupted_and_resumed(tmp_path: Path):
    (tmp_path / "gate1.yaml").write_text(COURSE)
    (tmp_path / "study.yaml").write_text(STUDY)
    # The commands run in the temporary folder; this checkout stays first on the path.
    path = os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])
    env = {**os.environ, "XDG_DATA_HOME": str(tmp_path / "data"), "PYTHONPATH": path}
    run = _gs("run", "study.yaml", "--participant", "P01", "--headless")
    first = subprocess.run([*run, "--trials", "1"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=90)
    assert first.returncode == 0, first.stderr[-2000:]
    trials = tmp_path / "e2e" / "participants" / "P01" / "trials"
    done = trials / "01-H-1" / "report.json"
    kept = done.read_bytes()
    report = json.loads(kept)
    assert report["format"] == "gs-flight-report" and report["version"] == 1 and report["course"]["completed"]
    meta = json.loads((trials / "01-H-1" / "trial.json").read_text())
    assert meta["flown_by"] == "auto" and meta["input"] == "hand" and meta["tlog"].endswith(".tlog")
    assert report["clock"]["kind"] == "sitl" and report["clock"]["rate"] == 6.0
    assert (tmp_path / "e2e" / meta["tlog"]).stat().st_size > 10_000

    # interrupt the second trial while it flies
    proc = subprocess.Popen(run, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 30
    while not list((trials / "02-R-1").glob("*.tlog")) and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(0.5)  # the fleet is up: the vehicles are being found or taking off (the flight takes ~3 s here)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=40)
    assert proc.returncode == 130, err[-2000:]
    assert "interrupted" in err
    assert not (trials / "02-R-1" / "report.json").exists()
    assert done.read_bytes() == kept

    again = subprocess.run(run, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=90)
    assert again.returncode == 0, again.stderr[-2000:]
    assert "1 of 2 trials finished already" in again.stderr and "unfinished: none" in again.stdout
    assert done.read_bytes() == kept
    assert json.loads((trials / "02-R-1" / "report.json").read_text())["course"]["completed"]
    assert sorted(p.name for p in trials.iterdir()) == ["01-H-1", "02-R-1", "02-R-1.aborted-1"]

    rep = subprocess.run(_gs("report", "e2e"), cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60)
    assert rep.returncode == 0, rep.stderr
    rows = (tmp_path / "e2e" / "report" / "trials.csv").read_text().splitlines()
    assert len(rows) == 3 and rows[0].startswith("study,participant,slot,condition,input,run,completed,time_s")
    assert "stand-in: condition H (hand) was flown by: auto" in rep.stdout
