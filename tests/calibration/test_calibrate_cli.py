"""``gs calibrate`` and ``gs profile`` end to end, as a user runs them."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from groundstation.calibration.profile import load_profile
from groundstation.hands.recording import read_recording

PY = sys.executable


def gs(*args: str, cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    # The user data directory points into the test's folder: nothing is ever written to the real one.
    env = {**os.environ, "XDG_DATA_HOME": str(cwd / "xdg")}
    return subprocess.run([PY, "-m", "groundstation.cli", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=timeout, env=env)  # fmt: skip


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, subprocess.CompletedProcess[str]]:
    work = tmp_path_factory.mktemp("cal")
    (work / "profiles").mkdir()
    out = gs("calibrate", "--profile", "alice", "--input", "synthetic:rotation-velocity", "--speed", "0",
             "--headless", cwd=work)  # fmt: skip
    return work, out


def test_calibrate_records_fits_and_saves(session):
    work, out = session
    assert out.returncode == 0, out.stderr
    assert "8/8 contract" in out.stdout and "profile: profiles/alice.yaml" in out.stdout
    profile = load_profile(work / "profiles" / "alice.yaml")
    assert {d: m.mode for d, m in profile.dofs.items()} == {"x": "velocity", "y": "velocity", "z": "position",
                                                             "s": "velocity"}  # fmt: skip
    recordings = list((work / "recordings").glob("alice-*.jsonl.gz"))
    assert len(recordings) == 1 and profile.recording == f"recordings/{recordings[0].name}"
    rec = read_recording(recordings[0])
    assert [m.name for m in rec.maneuvers] == ["right", "left", "up", "down", "forward", "back", "expand", "contract"]
    assert rec.duration_s <= 120 and 55 < rec.rate_hz < 65
    assert not list((work / "recordings").glob("*.partial"))


def test_calibrate_refuses_to_overwrite_and_refits_from_a_recording(session):
    work, _ = session
    again = gs("calibrate", "--profile", "alice", "--speed", "0", cwd=work)
    assert again.returncode == 2 and again.stderr.strip().endswith("exists (use --force to overwrite)")
    assert len(again.stderr.strip().splitlines()) == 1
    rec = next((work / "recordings").glob("alice-*.jsonl.gz"))
    refit = gs("calibrate", "--profile", "alice", "--from-recording", str(rec), "--method", "paper", "--force",
               cwd=work)  # fmt: skip
    assert refit.returncode == 0, refit.stderr
    assert load_profile(work / "profiles" / "alice.yaml").method == "paper"


def test_profile_list_show_evaluate_and_plot(session):
    work, _ = session
    rec = next((work / "recordings").glob("alice-*.jsonl.gz"))
    listed = gs("profile", "list", cwd=work)
    assert listed.returncode == 0 and "alice" in listed.stdout and "example" in listed.stdout
    shown = gs("profile", "show", "example", cwd=work)
    assert shown.returncode == 0 and "right.palm.x" in shown.stdout
    ev = gs("profile", "evaluate", "example", str(rec), "--json", cwd=work)
    assert ev.returncode == 0, ev.stderr
    doc = json.loads(ev.stdout)
    assert set(doc["dofs"]) == {"x", "y", "z", "s"}
    # The example operator used right-hand position control; this recording's operator tilted both
    # palms to fly x and y: the example profile must not explain it.
    assert doc["dofs"]["x"]["r2"] < 0.5
    png = work / "alice.png"
    plot = gs("profile", "show", "alice", "--plot", str(png), cwd=work)
    assert plot.returncode == 0, plot.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000


BAD = [
    (["calibrate", "--profile", "a b"], "profile name 'a b'"),
    (["calibrate", "--profile", "x", "--input", "leap"], "--input leap: not available here: Ultraleap"),
    (["calibrate", "--profile", "x", "--input", "kinect"], "--input 'kinect': unknown hand source"),
    (["calibrate", "--profile", "x", "--input", "synthetic:nobody"], "unknown subject"),
    (["calibrate", "--profile", "x", "--order", "right,sideways"], "unknown maneuver 'sideways'"),
    (["calibrate", "--profile", "x", "--speed", "-1"], "--speed"),
    (["calibrate", "--profile", "x", "--from-recording", "missing.jsonl"], "missing.jsonl: cannot open"),
    (["profile", "show", "nobody"], "profile 'nobody'"),
    (["profile", "evaluate", "example", "missing.jsonl"], "missing.jsonl: cannot open"),
]


@pytest.mark.parametrize(("args", "message"), BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_input_is_one_line_and_exit_2(tmp_path: Path, args, message):
    out = gs(*args, cwd=tmp_path)
    assert out.returncode == 2 and message in out.stderr, out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and "Traceback" not in out.stderr


def test_bad_recording_names_its_line(tmp_path: Path):
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"format": "gs-recording", "version": 1}\n{"t": 0, "hands": {"right": {"palm": [1]}}}\n')
    out = gs("calibrate", "--profile", "x", "--from-recording", str(bad), cwd=tmp_path)
    assert out.returncode == 2 and f"{bad}:2: " in out.stderr and "Traceback" not in out.stderr
    assert not (tmp_path / "profiles").exists() or not list((tmp_path / "profiles").iterdir())
