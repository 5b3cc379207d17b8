"""``gs calibrate``: the imitation session, the fit, and the profile it saves."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

from groundstation.cliutil import OneLineParser

REPEAT_UNTRUSTED = 1  # times the maneuvers of an untrusted DoF are repeated by default

if TYPE_CHECKING:
    from groundstation.calibration.model import DofModel
    from groundstation.calibration.run import CalibrationRun
    from groundstation.calibration.session import SessionSource

SOURCES = "synthetic[:PRESET], replay:FILE, leap, camera"


def _speed(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (v == 0 or 0.1 <= v <= 1000):
        raise argparse.ArgumentTypeError(f"expected 0 (as fast as possible) or 0.1..1000, got {text!r}")
    return v


def parser() -> OneLineParser:
    p = OneLineParser(prog="gs calibrate", description=(
        "Learn an operator's personal hand-to-swarm mapping: the swarm shows eight maneuvers, the operator moves "
        "as if in control, gs records, fits one mapping per DoF and saves the profile and the recording."))  # fmt: skip
    p.add_argument("--profile", required=True, help="operator name: saves PROFILES_DIR/NAME.yaml")
    p.add_argument("--input", default="synthetic", help=f"hand source: {SOURCES} (default synthetic:common)")
    p.add_argument("--from-recording", type=Path, metavar="FILE", help="refit from a recording instead of a session")
    p.add_argument(
        "--method",
        choices=["default", "paper"],
        default="default",
        help="default (cross-validated, lag-aware) or paper (the reference paper's literal pipeline)",
    )
    p.add_argument(
        "--profiles-dir", help="where profiles live (default ./profiles if it exists, else the user data dir)"
    )
    p.add_argument("--recordings-dir", help="where session recordings go (default: beside the profiles dir)")
    p.add_argument(
        "--headless",
        action="store_true",
        help="text progress and prompts instead of the calibration screen (the default without a terminal)",
    )
    p.add_argument("--speed", type=_speed, default=1.0, help="session clock rate for synthetic input (0 = no waiting)")
    p.add_argument(
        "--nuisance", choices=["mild", "hard"], default="mild", help="synthetic operator's tracking nuisances"
    )
    p.add_argument("--seed", type=int, default=0, help="synthetic operator's seed")
    p.add_argument("--order", help="maneuver order, comma-separated (default right,left,up,down,forward,back,...)")
    p.add_argument(
        "--repeat-untrusted",
        type=int,
        default=REPEAT_UNTRUSTED,
        metavar="N",
        help=f"repeat the maneuvers of a DoF without a trustworthy mapping up to N times (default {REPEAT_UNTRUSTED})",
    )
    p.add_argument("--force", action="store_true", help="overwrite an existing profile")
    return p


def session_source(spec: str, nuisance: str = "mild", seed: int = 1) -> SessionSource:
    """The hand source of a calibration session for ``--input SPEC`` (ValueError: one line, why not)."""
    from groundstation.calibration.session import SyntheticSource
    from groundstation.hands.sources.synthetic import PRESETS, preset

    kind, _, arg = spec.partition(":")
    if kind == "synthetic":
        name = arg or "common"
        if name not in PRESETS:
            raise ValueError(f"--input synthetic:{name}: unknown subject (expected one of {', '.join(PRESETS)})")
        return SyntheticSource(preset(name, nuisance), seed)
    if kind == "replay":
        from groundstation.hands.recording import RecordingError
        from groundstation.hands.sources.replay import ReplaySource

        if not arg:
            raise ValueError("--input replay:FILE: expected a recording file after 'replay:'")
        try:
            return ReplaySource(arg)
        except RecordingError as e:
            raise ValueError(str(e)) from None
    if kind in ("leap", "camera"):
        from groundstation.calibration.session import LiveSessionSource
        from groundstation.hands.sources.registry import SOURCES as LIVE

        cls = LIVE[kind]
        avail = cls.availability()
        if not avail.ok:
            raise ValueError(f"--input {kind}: not available here: {avail.reason}")
        return LiveSessionSource(cls())  # type: ignore[arg-type]
    raise ValueError(f"--input {spec!r}: unknown hand source (expected one of: {SOURCES}; see 'gs inputs')")


def result_table(models: Mapping[str, DofModel]) -> str:
    rows = []
    for dof in ("x", "y", "z", "s"):
        m = models[dof]
        q = m.quality.get("r2_cv", m.quality.get("r2_fit", math.nan))
        feats = ", ".join(m.features) or "-"
        status = "ok" if m.trusted else "UNTRUSTED"
        rows.append(f"  {dof}  {m.mode:9s} {q:6.2f}  {m.lag_s:4.2f} s  {status:9s}  {feats}")
        for hand, f in sorted(m.fallback.items()):
            fq = f.quality.get("r2_cv", math.nan)
            rows.append(f"     {hand + ' only':10s}{fq:6.2f}  {'':6s}  {'fallback':9s}  {', '.join(f.features)}")
        rows += [f"       ! {w}" for w in m.warnings]
    legend = "\n  (fallback: the DoF from one hand, in frames that lose the other)"
    legend = legend if any(m.fallback for m in models.values()) else ""
    return "  DoF mode      R²(cv)  lag     status     features (ranked)\n" + "\n".join(rows) + legend


def main(argv: Sequence[str] | None = None) -> int:
    p = parser()
    args = p.parse_args(argv)
    from groundstation.calibration import profile as prof
    from groundstation.calibration.fit import fit
    from groundstation.calibration.schedule import DEFAULT_ORDER, MANEUVERS, Schedule
    from groundstation.hands.recording import FileExistsRefused, RecordingError, read_recording

    try:
        name = prof.check_name(args.profile)
    except prof.ProfileError as e:
        p.error(str(e))
    pdir = prof.profiles_dir(args.profiles_dir)
    target = pdir / f"{name}.yaml"
    if target.exists() and not args.force:
        p.error(f"{target}: exists (use --force to overwrite)")
    if args.repeat_untrusted < 0 or args.repeat_untrusted > 5:
        p.error(f"argument --repeat-untrusted: expected 0..5, got {args.repeat_untrusted}")
    out = sys.stdout
    if args.from_recording is not None:
        from groundstation.calibration.run import build_profile

        try:
            rec = read_recording(args.from_recording)
            models = fit(rec, args.method)
        except (RecordingError, ValueError) as e:
            p.error(str(e) if isinstance(e, RecordingError) else f"{args.from_recording}: {e}")
        out.write(f"fit ({args.method}):\n{result_table(models)}\n")
        try:
            path = prof.save_profile(build_profile(name, models, args.method, rec, args.from_recording, pdir), target,
                                     force=args.force)  # fmt: skip
        except OSError as e:
            p.error(str(e))
        _saved(path, models, out)
        return 0
    try:
        source = session_source(args.input, args.nuisance, args.seed)
    except ValueError as e:
        p.error(str(e))
    replayed = getattr(source, "recording", None)
    if args.order:
        order = tuple(args.order.split(","))
    elif replayed is not None:  # replay the recorded session's own schedule
        order = tuple(m.name for m in replayed.maneuvers[: len(DEFAULT_ORDER)])
    else:
        order = DEFAULT_ORDER
    bad = [m for m in order if m not in MANEUVERS]
    if bad:
        p.error(f"argument --order: unknown maneuver {bad[0]!r} (expected {', '.join(MANEUVERS)})")
    rdir = Path(args.recordings_dir) if args.recordings_dir else prof.recordings_dir(pdir)
    stamp = datetime.now(UTC).strftime("%Y-%m-%dT%H-%M-%S")
    rec_path = rdir / f"{name}-{stamp}.jsonl.gz"
    from groundstation.calibration.run import CalibrationRun

    try:
        run = CalibrationRun(name, source, Schedule(order), rec_path, target, args.method, args.speed, args.force,
                             pdir)  # fmt: skip
    except FileExistsRefused as e:
        p.error(str(e))
    if not args.headless and sys.stdout.isatty() and sys.stdin.isatty():
        from groundstation.tui.calibrate import run_screen

        return run_screen(run, args.input)
    try:
        models = _run_text(run, args, out)
        path = run.save()
    except (FileExistsRefused, FileExistsError, ValueError, RuntimeError, OSError) as e:
        p.error(str(e))
    except KeyboardInterrupt:
        run.cancel()
        out.write("\ncalibration cancelled; nothing saved but the partial recording\n")
        return 130
    final = run.recording
    assert final is not None
    out.write(f"recording: {rec_path} ({len(final)} frames, {final.duration_s:.0f} s, {final.rate_hz:.0f} Hz)\n")
    out.write(f"fit ({args.method}):\n{result_table(models)}\n")
    _saved(path, models, out)
    return 0


def _saved(path: Path, models: Mapping[str, DofModel], out: TextIO) -> None:
    untrusted = [d for d, m in models.items() if not m.trusted]
    out.write(f"profile: {path}\n")
    if untrusted:
        out.write(f"warning: no trustworthy mapping for {', '.join(untrusted)}: those DoFs hold in flight; "
                  f"recalibrate to fix them\n")  # fmt: skip


def _run_text(run: CalibrationRun, args: argparse.Namespace, out: TextIO) -> dict[str, DofModel]:
    from groundstation.calibration.session import Progress

    def show(pr: Progress) -> None:
        if pr.maneuver is None:
            return
        bar = "#" * (pr.index + 1) + "." * (pr.total - pr.index - 1)
        hands = " ".join(f"{h}:{'ok' if h in pr.tracked else '--'}" for h in ("right", "left"))
        out.write(f"  [{bar}] {pr.index + 1}/{pr.total} {pr.maneuver.name:9s} ({pr.maneuver.dof}) "
                  f"{pr.remaining_s:5.1f} s left  hands {hands}\n")  # fmt: skip
        out.flush()

    run.on_progress = show
    schedule = run.schedule
    out.write(f"calibration: {len(schedule.maneuvers)} maneuvers, {schedule.duration_s:.0f} s; "
              "move as if you control the swarm\n")  # fmt: skip
    models = run.record()
    for _ in range(args.repeat_untrusted):
        bad = run.untrusted()
        if not bad or not _agree(f"repeat the maneuvers of {', '.join(bad)}?", args):
            break
        again = run.repeat_schedule(bad)
        out.write(f"repeating {', '.join(again.order)}\n")
        models = run.record(again)
    return models


def _agree(question: str, args: argparse.Namespace) -> bool:
    """Ask on a terminal; without one, follow --repeat-untrusted (the caller's loop bound)."""
    if not sys.stdin.isatty():
        sys.stdout.write(f"{question} yes (--repeat-untrusted {args.repeat_untrusted})\n")
        return True
    answer = input(f"{question} [Y/n] ").strip().lower()
    return answer in ("", "y", "yes")
