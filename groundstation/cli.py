"""The ``gs`` command. Subcommands import their modules only when run, so help is instant."""

from __future__ import annotations

import sys
from collections.abc import Sequence

USAGE = """usage: gs <command> [options]

commands:
  demo       fly the gate course in the TUI with a synthetic operator's hands (no hardware)
  calibrate  learn an operator's hand-to-swarm mapping (a profile) from an imitation session
  profile    list, show and evaluate operator profiles
  inputs     list the input sources (hand trackers, gamepad, replay, synthetic) and which can run
  fly        fly the swarm in the flight screen (hands or keyboard), or --headless with a report
  study      experiment sessions: run a study's trials in order, store answers, report the statistics
  sitl       run the bundled multi-vehicle MAVLink simulator
  status     connect, discover the fleet and print every vehicle's state
  replay     play back a session tlog in the flight screen (or a summary, --headless)
  bench      run benchmarks and print figures (gs bench sitl|link|control|calibration)

Run 'gs <command> --help' for a command's options.
"""


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help"):
        sys.stdout.write(USAGE)
        return 0
    if args[0] == "--version":
        from groundstation import __version__

        sys.stdout.write(f"gs {__version__}\n")
        return 0
    command, rest = args[0], args[1:]
    if command == "sitl":
        from sitl.cli import main as sitl_main

        return sitl_main(rest, prog="gs sitl")
    if command == "demo":
        from groundstation.tui.demo import main as demo_main

        return demo_main(rest)
    if command == "calibrate":
        from groundstation.calibration.cli import main as calibrate_main

        return calibrate_main(rest)
    if command == "profile":
        from groundstation.calibration.profile_cli import main as profile_main

        return profile_main(rest)
    if command == "inputs":
        from groundstation.hands.sources.registry import main as inputs_main

        return inputs_main(rest)
    if command == "fly":
        from groundstation.flight.fly import main as fly_main

        return fly_main(rest)
    if command == "study":
        from groundstation.study.cli import main as study_main

        return study_main(rest)
    if command == "status":
        from groundstation.status import main as status_main

        return status_main(rest)
    if command == "replay":
        from groundstation.replay import main as replay_main

        return replay_main(rest)
    if command == "bench":
        from groundstation.bench.cli import main as bench_main

        return bench_main(rest)
    sys.stderr.write(f"gs: error: unknown command {command!r} (try 'gs --help')\n")
    return 2


if __name__ == "__main__":
    sys.exit(main())
