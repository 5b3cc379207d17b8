"""Recording v1: round trips, files gs did not write, and one clear error per malformed file."""

from __future__ import annotations

import gzip
import json
import math
from pathlib import Path

import numpy as np
import pytest

from groundstation.calibration.schedule import Schedule
from groundstation.hands.frame import Hand, HandFrame
from groundstation.hands.recording import (
    FileExistsRefused,
    Maneuver,
    RecordingError,
    RecordingWriter,
    read_recording,
    write_recording,
)  # fmt: skip
from groundstation.hands.sources.synthetic import preset, record_session

HEADER = {"format": "gs-recording", "version": 1, "source": "other-tool", "units": "mm", "hand_frame": "leap",
          "dofs": ["x", "y", "z", "s"], "maneuvers": [{"name": "up", "dof": "z", "start": 0.5, "end": 2.0}],
          "meta": {"subject": "bob", "unknown_key": [1, 2]}}  # fmt: skip
HAND = {"palm": [90.1, 210.3, 10.2], "quat": [1.0, 0.0, 0.0, 0.0],
        "tips": [[45, 205, -20], [68, 210, -78], [90, 210, -85], [110, 210, -78], [130, 207, -60]]}  # fmt: skip


def _write_lines(path: Path, lines: list[object]) -> Path:
    path.write_text("".join((x if isinstance(x, str) else json.dumps(x)) + "\n" for x in lines))
    return path


@pytest.mark.parametrize("name", ["r.jsonl", "r.jsonl.gz"])
def test_round_trip(tmp_path: Path, name: str):
    rec = record_session(preset("asymmetric", "hard", rate_hz=90.0), Schedule(), seed=3)
    path = write_recording(tmp_path / name, rec)
    back = read_recording(path)
    assert len(back) == len(rec) and back.maneuvers == rec.maneuvers and back.source == "synthetic"
    assert back.meta["subject"] == "asymmetric/hard"
    assert np.allclose(back.track.t_s, rec.track.t_s, atol=1e-6)
    assert np.allclose(back.target, rec.target, atol=1e-6)
    for h in ("right", "left"):
        assert (back.track.present[h] == rec.track.present[h]).all()
        ok = rec.track.present[h]
        assert np.allclose(back.track.palm_mm[h][ok], rec.track.palm_mm[h][ok], atol=1e-3)
        assert np.allclose(back.track.tips_mm[h][ok], rec.track.tips_mm[h][ok], atol=1e-3)
        assert np.allclose(back.track.quat_wxyz[h][ok], rec.track.quat_wxyz[h][ok], atol=1e-6)
    assert not list(tmp_path.glob("*.partial")) and not list(tmp_path.glob("*.tmp"))


def test_reads_a_file_gs_did_not_write(tmp_path: Path):
    # Another tool: its own schedule, 45 Hz with jitter, no left key at all, extra meta, a flight part.
    rng = np.random.default_rng(0)
    t = np.sort(np.arange(0, 3, 1 / 45) + rng.normal(scale=0.003, size=135)).clip(0)
    lines: list[object] = [HEADER]
    for k, tk in enumerate(t):
        frame = {
            "t": round(float(tk), 4),
            "target": None if k > 120 else [0, 0, 0.1 * k, 1.5],
            "hands": {"right": HAND},
        }
        if k % 10 == 0:
            frame["hands"] = {"right": None, "left": dict(HAND, confidence=0.5)}
        lines.append(frame)
    path = _write_lines(tmp_path / "other.jsonl", lines)
    rec = read_recording(path)
    assert len(rec) == 135 and rec.maneuvers == [Maneuver("up", "z", 0.5, 2.0)]
    assert rec.track.present["left"].sum() == 14 and rec.track.present["right"].sum() == 121
    assert np.isnan(rec.target[121:]).all() and rec.target[10, 2] == pytest.approx(1.0)
    assert rec.track.confidence["left"][0] == 0.5 and math.isnan(rec.track.confidence["right"][1])
    assert 40 < rec.rate_hz < 50


def test_gzip_detected_by_magic_bytes(tmp_path: Path):
    raw = _write_lines(tmp_path / "a.jsonl", [HEADER, {"t": 0.0, "target": None, "hands": {"right": HAND}}])
    disguised = tmp_path / "b.jsonl"
    disguised.write_bytes(gzip.compress(raw.read_bytes()))
    assert len(read_recording(disguised)) == 1


FRAME = {"t": 0.0, "target": [0, 0, 0, 1.5], "hands": {"right": HAND, "left": None}}
BAD = [
    ("not json", [HEADER, FRAME, "{oops"], 3, "bad JSON"),
    ("missing t", [HEADER, {k: v for k, v in FRAME.items() if k != "t"}], 2, "missing key 't'"),
    ("missing hands", [HEADER, {"t": 0.0, "target": None}], 2, "missing key 'hands'"),
    ("short palm", [HEADER, dict(FRAME, hands={"right": dict(HAND, palm=[1, 2])})], 2, "hands.right.palm"),
    ("four tips", [HEADER, dict(FRAME, hands={"right": dict(HAND, tips=HAND["tips"][:4])})], 2, "hands.right.tips"),
    ("nan", [HEADER, '{"t": NaN, "target": null, "hands": {}}'], 2, "finite"),
    ("infinite target", [HEADER, dict(FRAME, target=[0, 0, 1e400, 1])], 2, "target"),
    ("backwards", [HEADER, FRAME, dict(FRAME, t=2.0), dict(FRAME, t=1.0)], 4, "t goes backwards"),
    ("format", [dict(HEADER, format="other")], 1, "format"),
    ("version", [dict(HEADER, version=2)], 1, "unknown version"),
    ("units", [dict(HEADER, units="m")], 1, "units"),
    ("dof", [dict(HEADER, maneuvers=[{"name": "r", "dof": "w", "start": 0, "end": 1}])], 1, "maneuvers[0].dof"),
    ("end<start", [dict(HEADER, maneuvers=[{"name": "r", "dof": "x", "start": 2, "end": 1}])], 1, "not after start"),
    ("quat", [HEADER, dict(FRAME, hands={"right": dict(HAND, quat=[2, 0, 0, 0])})], 2, "unit quaternion"),
    ("confidence", [HEADER, dict(FRAME, hands={"right": dict(HAND, confidence=3)})], 2, "confidence"),
    ("empty", [], 1, "empty file"),
]


@pytest.mark.parametrize(("case", "lines", "line", "what"), BAD, ids=[b[0] for b in BAD])
def test_malformed_file_gives_one_error_with_file_and_line(tmp_path: Path, case, lines, line, what):
    path = _write_lines(tmp_path / "bad.jsonl", lines)
    with pytest.raises(RecordingError) as err:
        read_recording(path)
    msg = str(err.value)
    assert msg.startswith(f"{path}:{line}: ") and what in msg and "\n" not in msg


def test_never_overwrites_without_force(tmp_path: Path):
    rec = record_session(preset("common"), Schedule(("up",)), seed=0)
    path = write_recording(tmp_path / "r.jsonl.gz", rec)
    before = path.read_bytes()
    with pytest.raises(FileExistsRefused):
        write_recording(path, rec)
    with pytest.raises(FileExistsRefused):
        RecordingWriter(path, "x", [], {})
    assert path.read_bytes() == before
    write_recording(path, rec, force=True)


def test_a_crashed_session_leaves_a_recoverable_partial_file(tmp_path: Path):
    path = tmp_path / "s.jsonl.gz"
    writer = RecordingWriter(path, "synthetic", [Maneuver("up", "z", 0.0, 1.0)], {}, flush_every=10)
    hand = Hand((0.0, 200.0, 0.0), (1.0, 0.0, 0.0, 0.0), tuple((0.0, 200.0, -80.0) for _ in range(5)))
    for k in range(25):
        writer.add(HandFrame(k / 30, hand, None, (0.0, 0.0, k / 30, 1.5)))
    writer.flush()
    # No close(): the process died. The final name does not exist; the partial stream is readable.
    assert not path.exists()
    with pytest.raises(RecordingError):
        read_recording(writer.partial)
    rec = read_recording(writer.partial, partial=True)
    assert len(rec) == 25 and rec.target[-1, 2] == pytest.approx(24 / 30)


def test_a_partial_file_left_by_a_crash_is_not_truncated_by_the_next_session(tmp_path: Path):
    path = tmp_path / "s.jsonl.gz"
    crashed = RecordingWriter(path, "synthetic", [], {})
    crashed.flush()  # the process dies here: its .partial stays for recovery
    left = crashed.partial.read_bytes()
    with pytest.raises(FileExistsRefused, match="partial recording from an earlier run"):
        RecordingWriter(path, "synthetic", [], {})
    assert crashed.partial.read_bytes() == left
    RecordingWriter(path, "synthetic", [], {}, force=True).close()  # --force: overwritten knowingly
    assert path.exists() and not crashed.partial.exists()


def test_a_file_that_appears_under_the_final_name_meanwhile_is_not_replaced(tmp_path: Path):
    path = tmp_path / "s.jsonl.gz"
    writer = RecordingWriter(path, "synthetic", [], {})
    path.write_bytes(b"someone else's")
    with pytest.raises(FileExistsRefused, match="appeared while recording"):
        writer.close()
    assert path.read_bytes() == b"someone else's" and writer.partial.exists()
