"""The simulated person of a headless flight (``gs fly --headless --pilot hands|remote``): their
model built from the flight's arguments, wired into the control loop, recorded, summarised.

``--pilot hands`` needs ``--profile NAME`` and ``--input synthetic[:PRESET]`` (the default) or
``replay:FILE``; the synthetic operator flies the course pilot's wish through the profile (see
:mod:`groundstation.flight.operators`), a replay plays its recorded hands (it does not fly the
course; it checks the pipeline with real frames). ``--pilot remote`` is the remote-controller
model. ``--lag S``, ``--noise F`` and ``--seed N`` set the person (defaults: 0.35 s, 1, 1);
``--record-input FILE`` writes a hands flight's frames as a recording v1 file.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from groundstation.flight.operators import (
    RemoteControllerModel,
    RemoteParams,
    course_wish,
    fresh_commands,
    person_subject,
    replay_hands,
    synthetic_hands,
)
from groundstation.swarm.leader import LeaderConfig

PILOTS = ("auto", "hands", "remote")
DEFAULT_LAG_S = 0.35


class PilotError(ValueError):
    """A pilot that cannot fly with these arguments; one line naming the option."""


def _get(args: argparse.Namespace, name: str, default: Any = None) -> Any:
    v = getattr(args, name, default)
    return default if v is None else v


def check_operator(args: argparse.Namespace) -> None:
    """Refuse (PilotError, one line) what a hands or remote pilot cannot fly, before anything starts."""
    pilot = _get(args, "pilot", "auto")
    if pilot not in PILOTS:
        raise PilotError(f"argument --pilot: expected one of {', '.join(PILOTS)}, got {pilot!r}")
    lag, noise = _get(args, "lag", DEFAULT_LAG_S), _get(args, "noise", 1.0)
    if pilot == "auto":
        for name in ("lag", "noise", "record_input"):
            if getattr(args, name, None) is not None:
                raise PilotError(f"argument --{name.replace('_', '-')}: only for --pilot hands or remote")
        return
    if not 0.0 <= lag <= 2.0:
        raise PilotError(f"argument --lag: expected 0..2 s, got {lag:g}")
    if not 0.0 <= noise <= 10.0:
        raise PilotError(f"argument --noise: expected 0..10, got {noise:g}")
    if pilot == "remote":
        for name in ("profile", "input", "record_input"):
            if getattr(args, name, None) is not None:
                raise PilotError(f"argument --{name.replace('_', '-')}: the remote model needs none "
                                 "(it is the input); it is for --pilot hands")  # fmt: skip
        return
    if getattr(args, "profile", None) is None:
        raise PilotError("argument --pilot hands: needs an operator profile (--profile NAME)")
    spec = _get(args, "input", "synthetic")
    kind = spec.partition(":")[0]
    if kind not in ("synthetic", "replay"):
        raise PilotError(f"argument --input: --pilot hands flies synthetic[:PRESET] or replay:FILE, got {spec!r}")
    from groundstation.tui.flyscreen import check_input

    problem = check_input(spec, True)
    if problem is not None:
        raise PilotError(problem)
    _mapper(args)  # a missing or broken profile
    rec = getattr(args, "record_input", None)
    if rec is not None and Path(rec).exists() and not getattr(args, "force", False):
        raise PilotError(f"argument --record-input: {rec} exists (use --force to overwrite)")


def _mapper(args: argparse.Namespace) -> Any:
    from groundstation.calibration.mapping import ProfileMapper
    from groundstation.calibration.profile import ProfileError, find_profile, load_profile, profiles_dir

    try:
        path = find_profile(args.profile, profiles_dir(getattr(args, "profiles_dir", None)))
        return ProfileMapper(load_profile(path)), path
    except ProfileError as e:
        raise PilotError(str(e)) from None


@dataclass
class OperatorFlight:
    """What the flight needs from the person: the loop's command source, its leader axes, and
    start/stop/summary around the flight."""

    kind: str
    command: Any  # (now) -> DofCommand | None
    leader_config: LeaderConfig
    source: Any
    info: dict[str, Any] = field(default_factory=dict)
    hand_pilot: Any = None
    operator: Any = None
    writer: Any = None
    record_path: Path | None = None

    def attach(self, loop: Any) -> None:
        if self.hand_pilot is not None:
            self.hand_pilot.commander = loop.commander  # re-referenced at each engage

    async def start(self) -> None:
        await self.source.start()

    async def stop(self) -> None:
        await self.source.stop()
        if self.writer is not None:
            self.writer.close()
            self.writer = None

    def summary(self) -> dict[str, Any]:
        out = dict(self.info)
        if self.hand_pilot is not None:
            out["clutch_engages"] = self.hand_pilot.engages
        if self.operator is not None:
            out["regrips"] = self.operator.regrips
        if self.record_path is not None:
            out["input_recording"] = str(self.record_path)
        return out


def operator_flight(args: argparse.Namespace, fleet: Any, ids: Sequence[int], course: Any,
                    loop_holder: list[Any]) -> OperatorFlight:  # fmt: skip
    """The person flying this headless flight (``args.pilot`` hands or remote)."""
    from groundstation.flight.pilots import CoursePilot

    pilot = args.pilot
    lag, noise, seed = _get(args, "lag", DEFAULT_LAG_S), _get(args, "noise", 1.0), int(_get(args, "seed", 1))
    ids = list(ids)

    def seen() -> tuple[np.ndarray, float] | None:
        """Where the person sees the swarm and the spread they commanded. The swarm is steered
        by its leader and the followers flock around it, so the person watches the leader (aiming
        the centroid, which trails and swings around the leader, makes them circle a waypoint)."""
        if not loop_holder:
            return None
        pos = fleet.kinematics(ids[:1])[0][0]
        if np.isnan(pos).any():
            return None
        return pos, float(loop_holder[0].commander.spread)

    wish = course_wish(CoursePilot(course) if course is not None else None, seen)

    def trailing() -> float | None:
        """How far the leader trails its reference (what a person sees as the swarm lagging the hand)."""
        if not loop_holder:
            return None
        pos = fleet.kinematics(ids[:1])[0][0]
        return None if np.isnan(pos).any() else float(np.linalg.norm(loop_holder[0].commander.target - pos))

    if pilot == "remote":
        params = RemoteParams(lag_s=lag, noise=noise)
        model = RemoteControllerModel(wish, params, seed=seed, clock=fleet.clock)
        about = {"model": "remote-controller", **params.to_dict(model.mapping), "seed": seed}
        return OperatorFlight("remote", fresh_commands(model), model.leader_config(), model, about)
    from groundstation.flight.hand_pilot import HandPilot

    mapper, profile_path = _mapper(args)
    spec = _get(args, "input", "synthetic")
    kind, _, arg = spec.partition(":")
    info: dict[str, Any] = {"input": spec, "profile": args.profile, "profile_path": str(profile_path),
                            "modes": {d: m.mode for d, m in mapper.profile.dofs.items()}}  # fmt: skip
    operator = None
    if kind == "replay":
        source, clutch = replay_hands(arg, fleet.clock)
    else:
        from groundstation.hands.sources.synthetic import preset

        subject = person_subject(preset(arg or "common", rate_hz=60.0), lag, noise)
        modes = [m.mode for m in mapper.profile.dofs.values()]
        source, clutch, operator = synthetic_hands(subject, wish, fleet.clock, seed, modes, noise, trailing)
        info.update({"subject": subject.name, "lag_s": round(lag, 4), "noise": round(noise, 4), "seed": seed})
    hands = HandPilot(source, mapper, clutch)
    flight = OperatorFlight("hands", hands, mapper.leader_config(), source, info, hands, operator)
    rec = getattr(args, "record_input", None)
    if rec is not None:
        from groundstation.hands.recording import RecordingWriter

        meta = {"flight": "gs fly --headless --pilot hands", **info}
        writer = RecordingWriter(rec, source.name, [], meta, force=bool(getattr(args, "force", False)))

        def record(sample: object) -> None:
            from groundstation.hands.frame import HandFrame

            if isinstance(sample, HandFrame) and flight.writer is not None:
                flight.writer.add(sample)

        source.listeners.append(record)
        flight.writer, flight.record_path = writer, Path(rec)
    return flight
