"""DoF command recordings: streamed to ``.partial``, readable after a crash up to the last
flush, renamed on close, never overwritten."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import pytest

from groundstation.flight.dof_recording import DofRecordingWriter, read_dof_recording
from groundstation.swarm.leader import DofCommand


def test_samples_round_trip_and_a_crash_keeps_what_was_flushed(tmp_path: Path):
    path = tmp_path / "input-dof.jsonl.gz"
    w = DofRecordingWriter(path, "keyboard", {"trial": "R1"}, flush_every=2)
    w.add(0.02, DofCommand(x=0.5, y=-1.0, t_s=0.02))
    w.add(0.04, None)  # held
    w.add(0.06, DofCommand(spread=0.25, t_s=0.06))  # written, not flushed yet
    assert not path.exists()
    # What a killed station leaves: the .partial file, readable up to the last flush.
    with open(w.partial, "rb") as fh, gzip.GzipFile(fileobj=fh) as gz:
        lines = []
        with pytest.raises(EOFError):  # the gzip trailer is missing, the data is not
            for line in gz:
                lines.append(json.loads(line))
    assert lines[0]["format"] == "gs-dof-recording" and [x.get("t") for x in lines[1:]] == [0.02, 0.04]
    assert w.close() == path and not w.partial.exists()
    header, samples = read_dof_recording(path)
    assert header["source"] == "keyboard" and header["meta"] == {"trial": "R1"}
    assert samples == [{"t": 0.02, "dof": [0.5, -1.0, 0.0, 0.0]}, {"t": 0.04, "held": True},
                       {"t": 0.06, "dof": [0.0, 0.0, 0.0, 0.25]}]  # fmt: skip


def test_an_existing_recording_is_refused(tmp_path: Path):
    path = tmp_path / "input-dof.jsonl.gz"
    DofRecordingWriter(path, "keyboard", {}).close()
    before = path.read_bytes()
    with pytest.raises(FileExistsError):
        DofRecordingWriter(path, "keyboard", {})
    assert path.read_bytes() == before
