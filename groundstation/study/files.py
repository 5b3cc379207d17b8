"""Whole-or-nothing writes for the study folder (the pattern of ``sitl.runner.write_json_atomic``:
a temporary file beside the target, then a rename), readable by the other tools that use it."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

MODE = 0o644  # a study folder is shared with analysis tools (mkstemp alone gives 0600)


def write_atomic(path: Path, data: str | bytes, exclusive: bool = False) -> None:
    """Write ``data`` so that readers see the old file or the whole new one. With ``exclusive``,
    the temporary file is hard-linked into place instead of renamed, which fails with
    FileExistsError rather than replace an existing file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        os.fchmod(fd, MODE)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data.encode("utf-8") if isinstance(data, str) else data)
            fh.flush()
            os.fsync(fh.fileno())
        if exclusive:
            os.link(tmp, path)
        else:
            os.replace(tmp, path)
    finally:
        Path(tmp).unlink(missing_ok=True)


def json_text(data: dict[str, Any]) -> str:
    return json.dumps(data, indent=2) + "\n"


def write_json(path: Path, data: dict[str, Any], exclusive: bool = False) -> None:
    write_atomic(path, json_text(data), exclusive)
