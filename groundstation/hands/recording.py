"""Hand-motion recordings, format version 1 (``shared/contracts/recording-v1.md``).

JSON Lines, optionally gzip-compressed: a header line, then one frame per line with ``t``
non-decreasing. The reader accepts any file in the format, whoever wrote it (any maneuver
schedule, order, duration or sample rate), and stops at the first problem with one message
naming the file, the line and what was wrong. Writers never leave a half-written file under
the final name: :func:`write_recording` writes a temporary file and renames it, and
:class:`RecordingWriter` streams to ``NAME.partial`` (flushed as it goes, so a crash leaves
every frame but the last few readable) and renames it when closed.
"""

from __future__ import annotations

import gzip
import io
import json
import math
import os
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

from groundstation.hands.frame import HANDS, HandFrame, HandTrack

FORMAT = "gs-recording"
VERSION = 1
DOFS = ("x", "y", "z", "s")
GZIP_MAGIC = b"\x1f\x8b"


class RecordingError(ValueError):
    """A recording that cannot be read; the message names the file and line."""


class FileExistsRefused(FileExistsError):
    """Writing would overwrite an existing file and ``force`` was not given."""


@dataclass(frozen=True)
class Maneuver:
    name: str
    dof: str
    start_s: float
    end_s: float


@dataclass
class Recording:
    track: HandTrack
    target: np.ndarray  # (n, 4) swarm reference [x, y, z, s]; NaN rows where null
    maneuvers: list[Maneuver] = field(default_factory=list)
    source: str = "unknown"
    meta: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.track)

    @property
    def duration_s(self) -> float:
        return float(self.track.t_s[-1] - self.track.t_s[0]) if len(self) else 0.0

    @property
    def rate_hz(self) -> float:
        return (len(self) - 1) / self.duration_s if self.duration_s > 0 else 0.0


def header_dict(source: str, maneuvers: list[Maneuver], meta: dict[str, Any]) -> dict[str, Any]:
    return {
        "format": FORMAT,
        "version": VERSION,
        "source": source,
        "units": "mm",
        "hand_frame": "leap",
        "dofs": list(DOFS),
        "maneuvers": [{"name": m.name, "dof": m.dof, "start": m.start_s, "end": m.end_s} for m in maneuvers],
        "meta": meta,
    }


# ---------------------------------------------------------------------------- reading


class _Bad(Exception):
    pass


def _finite_list(value: Any, shape: tuple[int, ...], key: str) -> list[Any]:
    arr = value
    if not isinstance(arr, list) or len(arr) != shape[0]:
        raise _Bad(f"{key}: expected a list of {shape[0]}" + (f" lists of {shape[1]}" if len(shape) > 1 else "")
                   + " numbers")  # fmt: skip
    for item in arr:
        if len(shape) > 1:
            _finite_list(item, shape[1:], key)
        elif isinstance(item, bool) or not isinstance(item, int | float) or not math.isfinite(item):
            raise _Bad(f"{key}: expected finite numbers, got {item!r}")
    return arr


def _number(obj: dict[str, Any], key: str) -> float:
    if key not in obj:
        raise _Bad(f"missing key {key!r}")
    v = obj[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise _Bad(f"{key}: expected a finite number, got {v!r}")
    return float(v)


def _parse_header(obj: Any) -> tuple[str, list[Maneuver], dict[str, Any]]:
    if not isinstance(obj, dict):
        raise _Bad("header: expected a JSON object")
    if obj.get("format") != FORMAT:
        raise _Bad(f"format: expected {FORMAT!r}, got {obj.get('format')!r}")
    if obj.get("version") != VERSION:
        raise _Bad(f"version: expected {VERSION}, got {obj.get('version')!r} (unknown version)")
    if obj.get("units", "mm") != "mm":
        raise _Bad(f"units: expected 'mm', got {obj.get('units')!r}")
    if obj.get("hand_frame", "leap") != "leap":
        raise _Bad(f"hand_frame: expected 'leap', got {obj.get('hand_frame')!r}")
    if "dofs" in obj and (not isinstance(obj["dofs"], list) or obj["dofs"] != list(DOFS)):
        raise _Bad(f"dofs: expected {list(DOFS)}, got {obj['dofs']!r}")
    raw = obj.get("maneuvers", [])
    if not isinstance(raw, list):
        raise _Bad("maneuvers: expected a list")
    maneuvers = []
    for k, m in enumerate(raw):
        if not isinstance(m, dict):
            raise _Bad(f"maneuvers[{k}]: expected an object")
        if m.get("dof") not in DOFS:
            raise _Bad(f"maneuvers[{k}].dof: expected one of {', '.join(DOFS)}, got {m.get('dof')!r}")
        try:
            start, end = _number(m, "start"), _number(m, "end")
        except _Bad as e:
            raise _Bad(f"maneuvers[{k}].{e}") from None
        if end <= start:
            raise _Bad(f"maneuvers[{k}]: end {end} is not after start {start}")
        maneuvers.append(Maneuver(str(m.get("name", m["dof"])), m["dof"], start, end))
    meta = obj.get("meta", {})
    if not isinstance(meta, dict):
        raise _Bad("meta: expected an object")
    return str(obj.get("source", "unknown")), maneuvers, meta


def _parse_hand(h: Any, name: str) -> tuple[list[float], list[float], list[list[float]], float]:
    if not isinstance(h, dict):
        raise _Bad(f"hands.{name}: expected an object or null")
    for key in ("palm", "quat", "tips"):
        if key not in h:
            raise _Bad(f"hands.{name}: missing key {key!r}")
    palm = _finite_list(h["palm"], (3,), f"hands.{name}.palm")
    quat = _finite_list(h["quat"], (4,), f"hands.{name}.quat")
    norm = math.sqrt(sum(q * q for q in quat))
    if abs(norm - 1.0) > 0.05:
        raise _Bad(f"hands.{name}.quat: expected a unit quaternion, norm is {norm:.3f}")
    tips = _finite_list(h["tips"], (5, 3), f"hands.{name}.tips")
    conf = h.get("confidence")
    if conf is None:
        c = math.nan
    else:
        if isinstance(conf, bool) or not isinstance(conf, int | float) or not 0.0 <= conf <= 1.0:
            raise _Bad(f"hands.{name}.confidence: expected a number in 0..1, got {conf!r}")
        c = float(conf)
    return palm, [q / norm for q in quat], tips, c


def _open_text(path: Path) -> IO[str]:
    with open(path, "rb") as f:
        magic = f.read(2)
    if magic == GZIP_MAGIC or path.name.endswith(".gz"):
        return io.TextIOWrapper(gzip.open(path, "rb"), encoding="utf-8")
    return open(path, encoding="utf-8")


def read_recording(path: str | Path, partial: bool = False) -> Recording:
    """Read a whole recording; :class:`RecordingError` names the file and line of any problem.

    With ``partial`` (recovering a ``.partial`` file of a session that crashed), a file that
    ends early — a truncated last line, a gzip stream without its end — yields every complete
    frame before that point instead of an error.
    """
    path = Path(path)
    try:
        stream = _open_text(path)
    except OSError as e:
        raise RecordingError(f"{path}: cannot open: {e.strerror or e}") from None
    lineno = 0
    t: list[float] = []
    targets: list[list[float] | None] = []
    hands: dict[str, list[Any]] = {h: [] for h in HANDS}
    header: tuple[str, list[Maneuver], dict[str, Any]] | None = None
    try:
        with stream:
            for lineno, line in enumerate(stream, start=1):  # noqa: B007 - lineno is used after the loop
                if not line.strip():
                    continue
                try:
                    obj = json.loads(line)
                except json.JSONDecodeError as e:
                    if partial and not line.endswith("\n"):
                        break  # the line being written when the session stopped
                    raise _Bad(f"bad JSON: {e.msg} at column {e.colno}") from None
                if header is None:
                    header = _parse_header(obj)
                    continue
                if not isinstance(obj, dict):
                    raise _Bad("frame: expected a JSON object")
                ts = _number(obj, "t")
                if t and ts < t[-1]:
                    raise _Bad(f"t goes backwards: {ts} after {t[-1]}")
                tgt = obj.get("target")
                targets.append(None if tgt is None else _finite_list(tgt, (4,), "target"))
                if "hands" not in obj:
                    raise _Bad("missing key 'hands'")
                hs = obj["hands"]
                if not isinstance(hs, dict):
                    raise _Bad("hands: expected an object")
                for h in HANDS:
                    v = hs.get(h)
                    hands[h].append(None if v is None else _parse_hand(v, h))
                t.append(ts)
            if header is None:
                lineno = max(lineno, 1)
                raise _Bad("empty file: expected a header line")
    except _Bad as e:
        raise RecordingError(f"{path}:{lineno}: {e}") from None
    except (OSError, EOFError, UnicodeDecodeError) as e:
        if not (partial and isinstance(e, EOFError) and header is not None):
            raise RecordingError(f"{path}:{lineno + 1}: unreadable ({e})") from None
    if header is None:
        raise RecordingError(f"{path}:1: empty file: expected a header line")
    source, maneuvers, meta = header
    n = len(t)
    track = HandTrack.empty(n)
    track.t_s[:] = t
    for h in HANDS:
        rows = [i for i, v in enumerate(hands[h]) if v is not None]
        if not rows:
            continue
        track.present[h][rows] = True
        track.palm_mm[h][rows] = [hands[h][i][0] for i in rows]
        track.quat_wxyz[h][rows] = [hands[h][i][1] for i in rows]
        track.tips_mm[h][rows] = [hands[h][i][2] for i in rows]
        track.confidence[h][rows] = [hands[h][i][3] for i in rows]
    target = np.full((n, 4), np.nan)
    rows = [i for i, v in enumerate(targets) if v is not None]
    if rows:
        target[rows] = [targets[i] for i in rows]
    return Recording(track, target, maneuvers, source, meta)


# ---------------------------------------------------------------------------- writing


def _r(v: float, nd: int) -> float:
    return round(float(v), nd)


def frame_dict(frame: HandFrame) -> dict[str, Any]:
    hands: dict[str, Any] = {}
    for h in HANDS:
        hand = frame.hand(h)
        if hand is None:
            hands[h] = None
            continue
        d: dict[str, Any] = {
            "palm": [_r(v, 3) for v in hand.palm_mm],
            "quat": [_r(v, 7) for v in hand.quat_wxyz],
            "tips": [[_r(v, 3) for v in tip] for tip in hand.tips_mm],
        }
        if hand.confidence is not None:
            d["confidence"] = _r(hand.confidence, 4)
        hands[h] = d
    target = None if frame.target is None else [_r(v, 6) for v in frame.target]
    return {"t": _r(frame.t_s, 6), "target": target, "hands": hands}


def _refuse_existing(path: Path, force: bool) -> None:
    if path.exists() and not force:
        raise FileExistsRefused(f"{path}: exists (use --force to overwrite)")


def write_recording(path: str | Path, rec: Recording, force: bool = False) -> Path:
    """Write ``rec`` atomically (``NAME.partial``, fsync, rename); refuse to overwrite without ``force``."""
    writer = RecordingWriter(path, rec.source, rec.maneuvers, rec.meta, force=force, flush_every=1 << 30, suffix=".tmp",
                             scratch=True)  # fmt: skip
    try:
        for i in range(len(rec)):
            tgt = rec.target[i]
            target = None if np.isnan(tgt).any() else tuple(float(v) for v in tgt)
            writer.add(rec.track.frame(i, target))  # type: ignore[arg-type]
    except BaseException:
        writer.abort().unlink(missing_ok=True)
        raise
    return writer.close()


class LineWriter:
    """JSON lines streamed to ``NAME.partial`` (gzip when NAME ends in ``.gz``), renamed to
    ``NAME`` on :meth:`close`; an existing ``NAME`` is refused unless ``force``.

    :meth:`flush` makes every line written so far durable in the ``.partial`` file (gzip output
    is flushed with a sync point, so a truncated ``.gz`` still decompresses up to it).
    """

    def __init__(self, path: str | Path, force: bool = False, suffix: str = ".partial", scratch: bool = False) -> None:
        """``scratch``: the partial file is only a step of an atomic write from memory (an old one
        holds nothing to recover); otherwise an old one is what a crashed run left for recovery
        and is refused like the file itself."""
        self.path = Path(path)
        self.force = force
        _refuse_existing(self.path, force)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.partial = self.path.with_name(self.path.name + suffix)
        try:
            self._raw = open(self.partial, "wb" if force or scratch else "xb")  # noqa: SIM115 - closed by close() or abort()
        except FileExistsError:
            raise FileExistsRefused(f"{self.partial}: a partial recording from an earlier run is there "
                                    "(move it away to keep it, or use --force to overwrite)") from None  # fmt: skip
        self._gz = gzip.GzipFile(fileobj=self._raw, mode="wb", mtime=0) if self.path.name.endswith(".gz") else None
        self._out: IO[bytes] = self._gz if self._gz is not None else self._raw  # type: ignore[assignment]

    def _write(self, obj: dict[str, Any]) -> None:
        self._out.write((json.dumps(obj) + "\n").encode())

    def flush(self) -> None:
        if self._gz is not None:
            self._gz.flush(zlib.Z_SYNC_FLUSH)
        self._raw.flush()

    def close(self) -> Path:
        """Finish the file and move it under its final name."""
        if self._gz is not None:
            self._gz.close()
        self._raw.flush()
        os.fsync(self._raw.fileno())
        self._raw.close()
        if self.force:
            os.replace(self.partial, self.path)
        else:  # a file made under the final name meanwhile is not replaced either
            try:
                os.link(self.partial, self.path)
            except FileExistsError:
                raise FileExistsRefused(f"{self.path}: appeared while recording; this recording stays in "
                                        f"{self.partial} (use --force to overwrite)") from None  # fmt: skip
            os.unlink(self.partial)
        return self.path

    def abort(self) -> Path:
        """Stop without renaming: the ``.partial`` file stays for recovery."""
        if self._gz is not None:
            self._gz.close()
        self._raw.close()
        return self.partial


class RecordingWriter(LineWriter):
    """Streams frames to ``NAME.partial`` and renames it to ``NAME`` on :meth:`close`.

    Lines are flushed every ``flush_every`` frames, so after a crash the ``.partial`` file holds
    every completed frame up to the last flush.
    """

    def __init__(self, path: str | Path, source: str, maneuvers: list[Maneuver], meta: dict[str, Any],
                 force: bool = False, flush_every: int = 30, suffix: str = ".partial",
                 scratch: bool = False) -> None:  # fmt: skip
        super().__init__(path, force, suffix, scratch)
        self.flush_every = flush_every
        self.frames = 0
        self._write(header_dict(source, maneuvers, meta))
        self.flush()

    def add(self, frame: HandFrame) -> None:
        self._write(frame_dict(frame))
        self.frames += 1
        if self.frames % self.flush_every == 0:
            self.flush()
