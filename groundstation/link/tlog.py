"""Session telemetry logs in MAVProxy's .tlog format.

Each record is the receive or send time as a big-endian uint64 of microseconds since the Unix
epoch, followed by the raw MAVLink packet; pymavlink's ``mavutil`` and ``mavlogdump.py`` read
it back. A log is created exclusively (never overwriting) and flushed in the background of
the write buffer.
"""

from __future__ import annotations

import os
import struct
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

_STAMP = struct.Struct(">Q")


def default_sessions_dir() -> Path:
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "gs" / "sessions"


class TlogWriter:
    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._fh = open(path, "xb", buffering=1 << 16)  # noqa: SIM115 - lives as long as the session
        self.records = 0

    @classmethod
    def new_session(cls, directory: Path | None = None, stem: str = "session") -> TlogWriter:
        directory = directory or default_sessions_dir()
        name = time.strftime("%Y%m%d-%H%M%S")
        for k in range(1000):
            path = directory / f"{name}-{stem}{'' if k == 0 else f'-{k}'}.tlog"
            try:
                return cls(path)
            except FileExistsError:
                continue
        raise FileExistsError(f"{directory}: no free session file name for {name}")

    def write(self, packet: bytes, t_s: float | None = None) -> None:
        self._fh.write(_STAMP.pack(int((time.time() if t_s is None else t_s) * 1e6)))
        self._fh.write(packet)
        self.records += 1

    def flush(self) -> None:
        self._fh.flush()

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.close()


def read_messages(path: Path | str) -> Iterator[Any]:
    """Every record of a tlog as pymavlink parses it, in order, with its ``_timestamp`` (Unix s);
    a record it cannot parse comes as a ``BAD_DATA`` message."""
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(path), robust_parsing=True)
    try:
        while (msg := log.recv_msg()) is not None:
            yield msg
    finally:
        log.close()
