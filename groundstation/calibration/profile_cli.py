"""``gs profile``: list, show, evaluate and plot operator profiles."""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from groundstation.cliutil import OneLineParser


def parser() -> OneLineParser:
    common = OneLineParser(add_help=False)
    common.add_argument("--profiles-dir", default=argparse.SUPPRESS,
                        help="profiles folder (default ./profiles if it exists, else the user data dir)")  # fmt: skip
    p = OneLineParser(prog="gs profile", description="Operator profiles: list, show, evaluate against a recording.",
                      parents=[common])  # fmt: skip
    sub = p.add_subparsers(dest="action", required=True, parser_class=OneLineParser)
    sub.add_parser("list", help="every profile with its per-DoF modes", parents=[common])
    show = sub.add_parser("show", help="a profile's per-DoF mapping and fit quality", parents=[common])
    show.add_argument("name")
    show.add_argument("--plot", type=Path, metavar="FILE.png", help="plot target vs prediction per maneuver and DoF")
    show.add_argument("--recording", type=Path, help="recording for --plot (default: the one it was fitted from)")
    show.add_argument("--force", action="store_true", help="overwrite an existing plot file")
    ev = sub.add_parser("evaluate", help="R² per DoF of the profile's output against a recording's target",
                        parents=[common])  # fmt: skip
    ev.add_argument("name")
    ev.add_argument("recording", type=Path)
    ev.add_argument("--json", action="store_true", help="print JSON instead of a table")
    return p


def _fmt(v: float) -> str:
    return "  n/a" if not math.isfinite(v) else f"{v:5.2f}"


def main(argv: Sequence[str] | None = None) -> int:
    p = parser()
    args = p.parse_args(argv)
    from groundstation.calibration import profile as prof
    from groundstation.hands.recording import RecordingError, read_recording

    pdir = prof.profiles_dir(getattr(args, "profiles_dir", None))
    out = sys.stdout
    try:
        if args.action == "list":
            found = prof.list_profiles(pdir)
            if not found:
                out.write(f"no profiles in {pdir}\n")
            for name, path in found:
                pr = prof.load_profile(path)
                modes = " ".join(f"{d}:{m.mode[0].upper()}{'' if m.trusted else '!'}" for d, m in pr.dofs.items())
                out.write(f"{name:20s} {pr.created:21s} {pr.method:8s} {modes}  {path}\n")
            return 0
        path = prof.find_profile(args.name, pdir)
        pr = prof.load_profile(path)
        if args.action == "show":
            from groundstation.calibration.cli import result_table

            out.write(f"profile {pr.name} ({path})\n  created {pr.created}, method {pr.method}, "
                      f"fitted from {pr.recording or 'unknown'}\n{result_table(pr.dofs)}\n")  # fmt: skip
            if args.plot is not None:
                rec_path = args.recording or _recording_of(pr, path, pdir)
                if rec_path is None:
                    p.error(f"{path}: no recording to plot against (use --recording FILE)")
                if args.plot.exists() and not args.force:
                    p.error(f"{args.plot}: exists (use --force to overwrite)")
                from groundstation.calibration.plot import plot_profile

                plot_profile(pr, read_recording(rec_path), args.plot)
                out.write(f"plot: {args.plot}\n")
            return 0
        from groundstation.calibration.mapping import evaluate

        result = evaluate(pr, read_recording(args.recording))
        if args.json:
            clean = {d: {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in e.items()}
                     for d, e in result.items()}  # fmt: skip
            out.write(
                json.dumps({"profile": pr.name, "recording": str(args.recording), "dofs": clean}, indent=2) + "\n"
            )
        else:
            out.write("  DoF mode      R²     R²(no lag)  scale\n")
            for d, e in result.items():
                flag = "" if e["trusted"] else "  (untrusted: holds in flight)"
                scale = float(e["scale"])
                scale_s = f"{scale:5.2f}x" if math.isfinite(scale) else "    - "
                out.write(
                    f"  {d}  {e['mode']:9s} {_fmt(float(e['r2']))}  {_fmt(float(e['r2_raw']))}      {scale_s}{flag}\n"
                )
        return 0
    except (prof.ProfileError, RecordingError, ValueError) as e:
        p.error(str(e))
    except ImportError as e:
        p.error(f"--plot needs matplotlib (pip install 'gs[plot]'): {e}")


def _recording_of(pr: object, path: Path, pdir: Path) -> Path | None:
    rec = getattr(pr, "recording", None)
    if not rec:
        return None
    for base in (pdir.parent, path.parent.parent, Path.cwd()):
        candidate = Path(rec) if Path(rec).is_absolute() else base / rec
        if candidate.exists():
            return candidate
    return None
