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
import os
import zlib
from pathlib import Path
from typing import Any

from groundstation.swarm.leader import DofCommand

FORMAT = "gs-dof-recording"
VERSION = 1


class DofRecordingWriter:
    def __init__(self, path: Path, source: str, meta: dict[str, Any], flush_every: int = 50) -> None:
        self.path = path
        if path.exists():
            raise FileExistsError(f"{path}: exists; a recording is never overwritten")
        path.parent.mkdir(parents=True, exist_ok=True)
        self.partial = path.with_name(path.name + ".partial")
        self._raw = open(self.partial, "wb")  # noqa: SIM115 - closed by close()
        self._gz = gzip.GzipFile(fileobj=self._raw, mode="wb", mtime=0)
        self.flush_every = flush_every
        self.samples = 0
        self._line({"format": FORMAT, "version": VERSION, "source": source, "meta": meta})

    def _line(self, obj: dict[str, Any]) -> None:
        self._gz.write((json.dumps(obj) + "\n").encode())

    def add(self, t_s: float, cmd: DofCommand | None) -> None:
        if cmd is None:
            self._line({"t": round(t_s, 4), "held": True})
        else:
            self._line({"t": round(t_s, 4), "dof": [round(float(v), 4) for v in cmd.vector()]})
        self.samples += 1
        if self.samples % self.flush_every == 0:
            self._gz.flush(zlib.Z_SYNC_FLUSH)
            self._raw.flush()

    def close(self) -> Path:
        self._gz.close()
        self._raw.flush()
        os.fsync(self._raw.fileno())
        self._raw.close()
        os.replace(self.partial, self.path)
        return self.path


def read_dof_recording(path: Path) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The header and the samples of a DoF recording (ValueError naming the file when it is not one)."""
    with gzip.open(path, "rt", encoding="utf-8") as fh:
        lines = [json.loads(line) for line in fh if line.strip()]
    if not lines or (lines[0].get("format"), lines[0].get("version")) != (FORMAT, VERSION):
        raise ValueError(f"{path}: not a {FORMAT} version {VERSION} file")
    return lines[0], lines[1:]
