"""Operator profiles: ``profiles/NAME.yaml`` (``shared/contracts/features-and-profiles.md``).

A profile holds one fitted :class:`DofModel` per swarm DoF and the settings of the runtime
mapping. It is validated on load (any problem is one :class:`ProfileError` naming the file, the
key and what was expected), written atomically, and never overwritten without ``force``.

Per DoF, beyond the contract's ``mode`` and ``features``: ``weights`` (on z-scored variables),
``mean`` and ``std`` (the normalisation; for velocity DoFs, of the integrals), ``intercept``,
``neutral`` and ``deadband`` (velocity DoFs: the pose of zero rate, and the dead band around it,
in the variables' units), ``ridge`` (the BIC-chosen ridge parameter), ``lag_s`` (the operator's
reaction lag found at calibration), ``rest``/``range``/``rate`` (the DoF's rest value, largest
displacement and largest rate shown during calibration, which scale flight commands),
``trusted``, ``warnings``, ``quality`` (fit and held-out R^2, degrees of freedom, sample
sizes), ``ranking`` (the best-scoring candidates, for display) and, for a DoF mapped from both
hands, ``fallback``: per hand (``right``, ``left``) a mapping with the same keys from that hand's
own variables, which runs the DoF in frames that lose the other hand.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import tempfile
from dataclasses import dataclass, field
from datetime import UTC, datetime
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from groundstation.calibration.model import DofModel
from groundstation.hands.features import FEATURE_NAMES, family

FORMAT = "gs-profile"
VERSION = 1
DOFS = ("x", "y", "z", "s")
NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
BUILTIN = ("example",)
_KNOWN = set(FEATURE_NAMES)


class ProfileError(ValueError):
    """A profile that cannot be used; the message names the file and the key."""


@dataclass(frozen=True)
class FilterSettings:
    """One-Euro filter on the live hand variables (Casiez, Roussel & Vogel, CHI 2012)."""

    min_cutoff_hz: float = 1.0
    beta: float = 0.02
    d_cutoff_hz: float = 1.0
    neutral_tau_s: float = 5.0  # velocity DoFs: how fast the neutral follows a resting hand (0: never)
    # Position DoFs: a value that stays within this fraction of the DoF's range from its rest is
    # taken for the drift of a resting hand and followed back to rest with neutral_tau_s (0: never).
    rest_zone: float = 0.15

    @classmethod
    def for_method(cls, method: str) -> FilterSettings:
        """The paper's method runs its mappings as fitted: no rest tracking of position DoFs."""
        return cls(rest_zone=0.0) if method == "paper" else cls()


@dataclass
class Profile:
    name: str
    dofs: dict[str, DofModel]
    method: str = "default"
    created: str = field(default_factory=lambda: datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"))
    recording: str | None = None
    filter: FilterSettings = field(default_factory=FilterSettings)
    meta: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "version": VERSION,
            "name": self.name,
            "created": self.created,
            "recording": self.recording,
            "method": self.method,
            "filter": dataclasses.asdict(self.filter),
            "meta": self.meta,
            "dofs": {d: _model_dict(self.dofs[d]) for d in DOFS},
        }


def _floats(a: np.ndarray | None, nd: int = 6) -> list[float] | None:
    return None if a is None else [round(float(v), nd) for v in a]


def _model_dict(m: DofModel) -> dict[str, Any]:
    d: dict[str, Any] = {
        "mode": m.mode,
        "features": list(m.features),
        "weights": _floats(m.weights, 9),
        "mean": _floats(m.mean, 9),
        "std": _floats(m.std, 9),
        "intercept": round(float(m.intercept), 9),
        "ridge": round(float(m.ridge), 6),
        "lag_s": round(float(m.lag_s), 4),
        "rest": round(float(m.rest), 6),
        "range": round(float(m.range), 6),
        "rate": round(float(m.rate), 6),
        "hands": list(m.hands),
        "trusted": bool(m.trusted),
        "warnings": list(m.warnings),
        "quality": {k: (None if not math.isfinite(v) else round(float(v), 4)) for k, v in m.quality.items()},
        "ranking": [[n, round(float(s), 4)] for n, s in m.ranking],
    }
    if m.mode == "velocity":
        d["neutral"] = _floats(m.neutral, 6)
        d["deadband"] = _floats(m.deadband, 6) if m.deadband is not None else None
    if m.fallback:
        d["fallback"] = {h: _model_dict(f) for h, f in sorted(m.fallback.items())}
    return d


# ------------------------------------------------------------------------- validation


class _Bad(Exception):
    pass


def _get(obj: dict[str, Any], key: str, where: str) -> Any:
    if key not in obj:
        raise _Bad(f"{where}{key}: missing")
    return obj[key]


def _num(v: Any, key: str, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise _Bad(f"{key}: expected a finite number, got {v!r}")
    if positive and not v > 0:
        raise _Bad(f"{key}: expected a positive number, got {v!r}")
    return float(v)


def _vec(v: Any, n: int, key: str, positive: bool = False) -> np.ndarray:
    if not isinstance(v, list) or len(v) != n:
        raise _Bad(f"{key}: expected a list of {n} numbers (one per feature), got {v!r}")
    return np.array([_num(x, key, positive) for x in v])


def _parse_model(dof: str, d: Any, where: str | None = None) -> DofModel:
    w = f"{where or f'dofs.{dof}'}."
    if not isinstance(d, dict):
        raise _Bad(f"{w[:-1]}: expected a mapping")
    mode = _get(d, "mode", w)
    if mode not in ("position", "velocity"):
        raise _Bad(f"{w}mode: expected position or velocity, got {mode!r}")
    feats = _get(d, "features", w)
    if not isinstance(feats, list) or not all(isinstance(f, str) for f in feats):
        raise _Bad(f"{w}features: expected a list of feature names")
    for f in feats:
        integral = f.startswith("int:")
        if f.removeprefix("int:") not in _KNOWN:
            raise _Bad(f"{w}features: unknown feature {f!r}")
        if integral != (mode == "velocity"):
            expected = "int: features" if mode == "velocity" else "features without int:"
            raise _Bad(f"{w}features: {f!r} in a {mode} DoF (expected {expected})")
    k = len(feats)
    trusted = d.get("trusted", True)
    if not isinstance(trusted, bool):
        raise _Bad(f"{w}trusted: expected true or false")
    if k == 0 and trusted:
        raise _Bad(f"{w}features: a trusted DoF needs at least one feature")
    neutral = np.zeros(k)
    deadband = None
    if mode == "velocity":
        neutral = _vec(_get(d, "neutral", w), k, f"{w}neutral")
        if d.get("deadband") is not None:
            deadband = _vec(d["deadband"], k, f"{w}deadband")
            if (deadband < 0).any():
                raise _Bad(f"{w}deadband: expected numbers >= 0")
    quality = d.get("quality", {}) or {}
    if not isinstance(quality, dict):
        raise _Bad(f"{w}quality: expected a mapping")
    ranking = d.get("ranking", []) or []
    fallback = {}
    if d.get("fallback") is not None:
        if where is not None:
            raise _Bad(f"{w}fallback: a fallback mapping has no fallback of its own")
        fallback = _parse_fallback(dof, mode, d["fallback"], f"{w}fallback")
    return DofModel(
        dof=dof, mode=mode, features=feats,
        weights=_vec(_get(d, "weights", w), k, f"{w}weights"),
        mean=_vec(_get(d, "mean", w), k, f"{w}mean"),
        std=_vec(_get(d, "std", w), k, f"{w}std", positive=True),
        intercept=_num(_get(d, "intercept", w), f"{w}intercept"),
        neutral=neutral, deadband=deadband,
        ridge=_num(d.get("ridge", 0.0), f"{w}ridge"),
        lag_s=_num(d.get("lag_s", 0.0), f"{w}lag_s"),
        rest=_num(d.get("rest", 0.0), f"{w}rest"),
        range=_num(d.get("range", 1.0), f"{w}range", positive=True),
        rate=_num(d.get("rate", 1.0), f"{w}rate", positive=True),
        quality={str(q): (float(v) if isinstance(v, int | float) else float("nan")) for q, v in quality.items()},
        hands=_hands(d.get("hands"), f"{w}hands"),
        trusted=trusted, warnings=[str(x) for x in d.get("warnings", []) or []],
        ranking=[(str(r[0]), float(r[1])) for r in ranking if isinstance(r, list) and len(r) == 2],
        fallback=fallback,
    )  # fmt: skip


def _parse_fallback(dof: str, mode: str, v: Any, key: str) -> dict[str, DofModel]:
    """A DoF's one-hand fallbacks: per hand, a trusted mapping of the DoF's mode from that hand's
    own variables."""
    if not isinstance(v, dict) or not set(v) <= {"right", "left"}:
        raise _Bad(f"{key}: expected a mapping of right and/or left to a DoF mapping")
    out = {}
    for hand, d in v.items():
        m = _parse_model(dof, d, f"{key}.{hand}")
        if m.mode != mode:
            raise _Bad(f"{key}.{hand}.mode: expected {mode} (the DoF's mode), got {m.mode}")
        if not m.trusted or not m.features:
            raise _Bad(f"{key}.{hand}: expected a trusted mapping with features")
        other = [f for f in m.features if family(f)[0] != hand]
        if other:
            raise _Bad(f"{key}.{hand}.features: {other[0]!r} is not a {hand}-hand variable")
        out[str(hand)] = m
    return out


def _hands(v: Any, key: str) -> list[str]:
    if v is None:
        return []
    if not isinstance(v, list) or not set(v) <= {"right", "left"}:
        raise _Bad(f"{key}: expected a list of right/left, got {v!r}")
    return [str(h) for h in v]


def profile_from_dict(obj: Any) -> Profile:
    if not isinstance(obj, dict):
        raise _Bad("expected a YAML mapping")
    if obj.get("format") != FORMAT:
        raise _Bad(f"format: expected {FORMAT!r}, got {obj.get('format')!r}")
    if obj.get("version") != VERSION:
        raise _Bad(f"version: expected {VERSION}, got {obj.get('version')!r}")
    name = _get(obj, "name", "")
    if not isinstance(name, str) or not NAME_RE.match(name):
        raise _Bad(f"name: expected letters, digits, '-', '_' or '.', got {name!r}")
    dofs = _get(obj, "dofs", "")
    if not isinstance(dofs, dict):
        raise _Bad("dofs: expected a mapping of x, y, z, s")
    models = {}
    for dof in DOFS:
        if dof not in dofs:
            raise _Bad(f"dofs.{dof}: missing")
        models[dof] = _parse_model(dof, dofs[dof])
    extra = set(dofs) - set(DOFS)
    if extra:
        raise _Bad(f"dofs.{sorted(extra)[0]}: unknown DoF (expected x, y, z, s)")
    f = obj.get("filter") or {}
    if not isinstance(f, dict):
        raise _Bad("filter: expected a mapping")
    filt = FilterSettings(
        _num(f.get("min_cutoff_hz", 1.0), "filter.min_cutoff_hz", True),
        _num(f.get("beta", 0.02), "filter.beta"),
        _num(f.get("d_cutoff_hz", 1.0), "filter.d_cutoff_hz", True),
        _num(f.get("neutral_tau_s", 5.0), "filter.neutral_tau_s"),
        _num(f.get("rest_zone", 0.0), "filter.rest_zone"),
    )
    if filt.neutral_tau_s < 0:
        raise _Bad(f"filter.neutral_tau_s: expected 0 (off) or a positive number, got {filt.neutral_tau_s}")
    if not 0 <= filt.rest_zone <= 0.5:
        raise _Bad(f"filter.rest_zone: expected 0 (off) to 0.5 (a fraction of the DoF's range), got {filt.rest_zone}")
    rec = obj.get("recording")
    return Profile(name, models, str(obj.get("method", "default")), str(obj.get("created", "")),
                   None if rec is None else str(rec), filt, dict(obj.get("meta") or {}))  # fmt: skip


def load_profile(path: str | Path) -> Profile:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as e:
        raise ProfileError(f"{path}: cannot read: {e.strerror or e}") from None
    except UnicodeDecodeError as e:
        raise ProfileError(f"{path}: not UTF-8 text (byte {e.start})") from None
    try:
        obj = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ProfileError(f"{path}: not valid YAML{where}") from None
    try:
        return profile_from_dict(obj)
    except _Bad as e:
        raise ProfileError(f"{path}: {e}") from None


def save_profile(profile: Profile, path: str | Path, force: bool = False) -> Path:
    """Write atomically (temporary file in the same folder, fsync, rename)."""
    path = Path(path)
    if path.exists() and not force:
        raise FileExistsError(f"{path}: exists (use --force to overwrite)")
    path.parent.mkdir(parents=True, exist_ok=True)
    text = yaml.safe_dump(profile.to_dict(), sort_keys=False, default_flow_style=None, width=100)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        os.chmod(tmp, 0o644)
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(f"# gs operator profile: {profile.name} (see the profile contract for the keys)\n")
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


# ----------------------------------------------------------------------------- finding


def default_profiles_dir() -> Path:
    """``./profiles`` when it exists, else the user's data directory."""
    local = Path("profiles")
    if local.is_dir():
        return local
    from platformdirs import user_data_path

    return user_data_path("gs") / "profiles"


def profiles_dir(arg: str | None) -> Path:
    return Path(arg) if arg else default_profiles_dir()


def recordings_dir(profiles: Path) -> Path:
    """Recordings live beside the profiles folder: ``profiles/`` -> ``recordings/``."""
    return profiles.parent / "recordings"


def check_name(name: str) -> str:
    if not NAME_RE.match(name):
        raise ProfileError(f"profile name {name!r}: expected letters, digits, '-', '_' or '.'")
    return name


def builtin_path(name: str) -> Path | None:
    if name not in BUILTIN:
        return None
    return Path(str(resources.files("groundstation.calibration") / "profiles" / f"{name}.yaml"))


def find_profile(name: str, directory: Path) -> Path:
    check_name(name)
    path = directory / f"{name}.yaml"
    if path.exists():
        return path
    builtin = builtin_path(name)
    if builtin is not None and builtin.exists():
        return builtin
    raise ProfileError(f"profile {name!r}: no {path} (see 'gs profile list')")


def list_profiles(directory: Path) -> list[tuple[str, Path]]:
    found = {p.stem: p for p in sorted(directory.glob("*.yaml"))} if directory.is_dir() else {}
    for name in BUILTIN:
        b = builtin_path(name)
        if name not in found and b is not None and b.exists():
            found[name] = b
    return sorted(found.items())
