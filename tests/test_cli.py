"""The command line: fast help, one-line errors with exit status 2, and the run summary."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

PY = sys.executable


def _run(*args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    return subprocess.run([PY, *args], capture_output=True, text=True, timeout=timeout)


def test_help_imports_nothing_heavy():
    code = (
        "import sys, contextlib, io\n"
        "from groundstation.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    main(['--help'])\n"
        "    for cmd in ('sitl', 'calibrate', 'profile'):\n"
        "        try:\n"
        "            main([cmd, '--help'])\n"
        "        except SystemExit:\n"
        "            pass\n"
        "print(sorted(m for m in ('numpy', 'scipy', 'pymavlink', 'textual', 'yaml') if m in sys.modules))\n"
    )
    out = _run("-c", code)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_gs_help_lists_commands():
    out = _run("-m", "groundstation.cli", "--help")
    assert out.returncode == 0 and "sitl" in out.stdout and "bench" in out.stdout
    out = _run("-m", "groundstation.cli", "fly-away")
    assert out.returncode == 2 and "unknown command" in out.stderr


@pytest.fixture
def bad_files(tmp_path: Path) -> dict[str, Path]:
    world = tmp_path / "world.yaml"
    world.write_text("obstacles:\n  - {type: box, center: [0, 0], size: [1, 1, 1]}\n")
    frame = tmp_path / "frame.yaml"
    frame.write_text("mass: {value: 1.0, unit: kg}\n")
    summary = tmp_path / "summary.json"
    summary.write_text("{}")
    return {"world": world, "frame": frame, "summary": summary}


BAD = [
    (["--drones", "0"], "--drones"),
    (["--drones", "many"], "--drones"),
    (["--drones", "5000"], "--drones"),
    (["--speed", "-1"], "--speed"),
    (["--speed", "fast"], "--speed"),
    (["--speed", "2", "--lockstep"], "not allowed with"),
    (["--gcs-port", "70000"], "--gcs-port"),
    (["--gcs-port", "0"], "--gcs-port"),
    (["--autopilot", "betaflight"], "--autopilot"),
    (["--origin", "47.3,8.5"], "--origin"),
    (["--origin", "147.3,8.5,400"], "--origin"),
    (["--wind", "1,2"], "--wind"),
    (["--gusts", "-2"], "--gusts"),
    (["--param", "MIS_TAKEOFF_ALT"], "--param"),
    (["--param", "NOT_A_PARAM=1"], "NOT_A_PARAM"),
    (["--param", "MIS_TAKEOFF_ALT=99999"], "outside"),
    (["--world", "{missing}"], "cannot read world file"),
    (["--world", "{world}"], "obstacles[0].center"),
    (["--airframe", "{frame}"], "needs a 'source'"),
    (["--summary", "{summary}"], "--force"),
    (["--api-base-port", "65530", "--drones", "10"], "--api-base-port"),
    (["--signing-key", ""], "--signing-key"),
    (["--signing-key", "clé"], "--signing-key"),
    (["--sysid-start", "0"], "--sysid-start"),
    (["--sysid-start", "255"], "--sysid-start"),
    (["--network-size", "0"], "--network-size"),
    (["--network-size", "255"], "--network-size"),
    (["--gcs-port", "65535", "--drones", "300", "--api-base-port", "20000"], "--gcs-port"),
]


@pytest.mark.parametrize("args, expected", BAD)
def test_bad_values_give_one_line_and_exit_2(args, expected, bad_files, tmp_path):
    files = {**{k: str(v) for k, v in bad_files.items()}, "missing": str(tmp_path / "nope.yaml")}
    argv = [a.format(**files) for a in args]
    out = _run("-m", "sitl", "--quiet", "--duration", "0.1", "--gcs-local-base", "0", "--api-local-base", "0", *argv)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert "Traceback" not in out.stderr
    assert expected in lines[0]


def test_lockstep_run_writes_summary_atomically(tmp_path: Path):
    summary = tmp_path / "out" / "summary.json"
    out = _run(
        "-m",
        "sitl",
        "--drones",
        "3",
        "--autopilot",
        "px4,ardupilot",
        "--lockstep",
        "--duration",
        "5",
        "--quiet",
        "--gcs-local-base",
        "0",
        "--api-local-base",
        "0",
        "--gcs-port",
        "9",
        "--api-base-port",
        "10",
        "--summary",
        str(summary),
    )
    assert out.returncode == 0, out.stderr
    data = json.loads(summary.read_text())
    assert data["drones"] == 3 and data["sim_time_s"] == pytest.approx(5.0, abs=0.03)
    assert [v["autopilot"] for v in data["vehicles"]] == ["px4", "ardupilot", "px4"]
    assert [v["mode"] for v in data["vehicles"]] == ["HOLD", "STABILIZE", "HOLD"]
    assert data["collisions"]["total"] == 0
    assert [p.name for p in summary.parent.iterdir()] == ["summary.json"]  # no temp files left
