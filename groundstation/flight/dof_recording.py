"""DoF command recordings (``gs-dof-recording`` version 1): what a keyboard or controller
operator commanded, one line per control tick, as gzip JSON lines.

The first line is the header (``format``, ``version``, ``source``, ``meta``); each further line
is ``{"t": seconds on the flight's clock, "dof": [x, y, z, spread]}`` with values in [-1, 1],
or ``{"t": ..., "held": true}`` while the operator holds the swarm. Like a hand recording, the
file is written to ``NAME.partial`` and renamed on :meth:`DofRecordingWriter.close`.
"""

from __future__ import annotations

import gzip
import json
from pathlib import Path
from typing import Any

from groundstation.hands.recording import LineWriter
from groundstation.swarm.leader import DofCommand

FORMAT = "gs-dof-recording"
VERSION = 1


class DofRecordingWriter(LineWriter):
    def __init__(self, path: Path, source: str, meta: dict[str, Any], flush_every: int = 50) -> None:
        super().__init__(path)  # an existing recording is refused, never overwritten
        self.flush_every = flush_every
        self.samples = 0
        self._write({"format": FORMAT, "version": VERSION, "source": source, "meta": meta})
        self.flush()

    def add(self, t_s: float, cmd: DofCommand | None) -> None:
        if cmd is None:
            self._write({"t": round(t_s, 4), "held": True})
        else:
            self._write({"t": round(t_s, 4), "dof": [round(float(v), 4) for v in cmd.vector()]})
        self.samples += 1
        if self.samples % self.flush_every == 0:
            self.flush()


def read_dof_recording(path: Path) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The header and the samples of a DoF recording (ValueError naming the file when it is not one)."""
    with gzip.open(path, "rt", encoding="utf-8") as fh:
        lines = [json.loads(line) for line in fh if line.strip()]
    if not lines or (lines[0].get("format"), lines[0].get("version")) != (FORMAT, VERSION):
        raise ValueError(f"{path}: not a {FORMAT} version {VERSION} file")
    return lines[0], lines[1:]
