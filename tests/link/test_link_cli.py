"""gs status and gs replay, and fleet configuration errors."""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import pytest

from groundstation.link.config import ConfigError, add_link_arguments, fleet_config
from groundstation.link.tlog import TlogWriter

from ..integration.sitl_process import run_sitl

PY = sys.executable


def _args(*argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    add_link_arguments(p)
    return p.parse_args(list(argv))


@pytest.mark.parametrize(
    "text, expected",
    [
        ("- just a list", "expected a mapping"),
        ("connections: []", "'connections' must be a non-empty list"),
        ("connections: [udpin:0.0.0.0:14550]\nbogus: 1", "unknown key 'bogus'"),
        ("gcs: {sysid: 300}", "'gcs.sysid'"),
        ("gcs: {name: x}", "'gcs' must be a mapping"),
        ("swarm_origin: [1, 2]", "'swarm_origin' must be"),
        ("swarm_origin: [95, 2, 3]", "'swarm_origin[0]'"),
        ("stream_rate_hz: 0", "'stream_rate_hz'"),
        ("connections: [unclosed", "not valid YAML"),
    ],
)
def test_bad_fleet_files_name_file_and_key(tmp_path: Path, text: str, expected: str):
    path = tmp_path / "fleet.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        fleet_config(_args("--fleet", str(path)))
    assert str(err.value).startswith(str(path)) and expected in str(err.value)


def test_fleet_file_and_options_combine(tmp_path: Path):
    path = tmp_path / "fleet.yaml"
    path.write_text("connections: [udpin:0.0.0.0:14550, 'tcp:10.0.0.2:5760']\ngcs: {sysid: 250}\n"
                    "swarm_origin: [47.0, 8.0, 400.0]\nstream_rate_hz: 40\n")  # fmt: skip
    cfg = fleet_config(_args("--fleet", str(path), "--gcs-compid", "191", "--signing-key", "k", "--no-tlog"))
    assert cfg.connections == ("udpin:0.0.0.0:14550", "tcp:10.0.0.2:5760")
    assert (cfg.sysid, cfg.compid, cfg.stream_rate_hz, cfg.tlog) == (250, 191, 40.0, False)
    assert cfg.swarm_origin is not None and cfg.swarm_origin.lat_deg == 47.0
    assert cfg.signing_key is not None and len(cfg.signing_key) == 32
    with pytest.raises(ConfigError, match="--gcs-sysid"):
        fleet_config(_args("--gcs-sysid", "0"))


@pytest.mark.integration
def test_status_lists_vehicles_and_replay_summarises_the_tlog(tmp_path: Path):
    with run_sitl(2, "px4,ardupilot") as sitl:
        out = subprocess.run([PY, "-m", "groundstation.cli", "status", "--connect", f"udpin:127.0.0.1:{sitl.gcs_port}",
                              "--seconds", "2", "--sessions-dir", str(tmp_path)],
                             capture_output=True, text=True, timeout=60)  # fmt: skip
    assert out.returncode == 0, out.stderr
    rows = [ln.split() for ln in out.stdout.splitlines() if ln.strip()[:1].isdigit()]
    assert [(r[0], r[1], r[2]) for r in rows] == [("1", "px4", "HOLD"), ("2", "ardupilot", "STABILIZE")]
    (link,) = [ln for ln in out.stdout.splitlines() if ln.startswith("link: ")]
    assert int(link.split()[1]) > 20 and " 0 refused " in link  # a clean loopback link refuses nothing
    (tlog,) = tmp_path.glob("*.tlog")
    out = subprocess.run([PY, "-m", "groundstation.cli", "replay", str(tlog)], capture_output=True, text=True,
                         timeout=60)  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "1:1 px4" in out.stdout and "2:1 ardupilot" in out.stdout and "255:190 gcs" in out.stdout


def test_status_and_replay_bad_input(tmp_path: Path):
    for argv, expected in [
        (["status", "--connect", "bogus", "--seconds", "1"], "bogus: expected udpin"),
        (["status", "--seconds", "0"], "--seconds"),
        (["replay", str(tmp_path / "none.tlog")], "no such file"),
    ]:
        out = subprocess.run([PY, "-m", "groundstation.cli", *argv], capture_output=True, text=True, timeout=30)
        assert out.returncode == 2 and expected in out.stderr and len(out.stderr.strip().splitlines()) == 1
    junk = tmp_path / "junk.tlog"
    junk.write_bytes(b"not mavlink at all" * 10)
    out = subprocess.run([PY, "-m", "groundstation.cli", "replay", str(junk)], capture_output=True, text=True)
    assert out.returncode == 2 and "no MAVLink messages" in out.stderr


def test_tlog_never_overwrites(tmp_path: Path):
    a = TlogWriter.new_session(tmp_path)
    b = TlogWriter.new_session(tmp_path)
    assert a.path != b.path
    a.close()
    b.close()
    with pytest.raises(FileExistsError):
        TlogWriter(a.path)
