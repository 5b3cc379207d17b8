"""A simulated replication of the reference paper's H vs R experiment, end to end.

Synthetic participants, each with their own hand strategy (a preset of
``groundstation.hands.sources.synthetic``) and skill (reaction lag, motor noise, a learning
curve over runs: run k's lag and noise are the first run's times ``(1 - learning) ** (k - 1)``),
fly a study of P participants x 2 conditions (H: their hands through the profile a synthetic
calibration fits for them; R: the remote-controller model) x N runs in the bundled SITL,
through ``gs study run --headless``; then ``gs study report`` reads the folder, and its table
is printed with the wall time.

This checks the whole pipeline — study file, order, synthetic calibration, hand and remote
flights, trial folders, report, statistics, plots. It is no claim about humans: the
participants are models whose differences come from their strategies, their profiles and the
parameters below, not from people.

The SITL runs at ``DEFAULT_SITL_SPEED`` (6) x real time by default, and gs flies it on
simulated time (``groundstation.clock.SitlClock``): the control loop ticks 50 times per simulated
second, the people's lag, their hand and stick rates and the gate times are simulated seconds,
so the table's seconds are the paper's kind of seconds at any speed. 6 is the largest factor
this 2-core machine kept for 4 drones with other work running beside it: gates4 flown by the
auto pilot took 46.28 s of simulated time at 1 x and 46.29-46.82 s at 6 x, with no collision
and the simulator on schedule; at 8 x it was too on an idle machine, but under load the
simulator fell up to 17 s of 64 behind and the swarm held meanwhile; at 12 x it kept only about
10 x even idle. The default study (3 x 2 x 5, gates4, 4 drones) took 412 s of wall time at 6 x
(about 39 min at 1 x): H 71-74 s and R 50-51 s per run, as at 1 x, every course completed, no
collision, no simulator overrun, gs's clock within 2 ms (median) of the vehicles' time_boot_ms.
A flight report's ``sitl_run`` says whether the simulator kept up (``overruns``) and its
``clock`` how closely gs followed it; PX4's offboard-loss timeout (1 simulated second) is a
sixth of a wall second at 6 x, so a machine busier than this one wants a lower ``--sitl-speed``.

Run: ``python tools/study_replication.py [--participants 3] [--runs 5] [--out DIR]``. The folder
is resumable: run it again to fly what is unfinished (``--fresh`` starts over).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

import yaml

# name, strategy, lag on run 1 (s), motor noise on run 1, learning per run. The first three control x and y by
# velocity; S4 and S5 by position, which is much slower here (each re-grip holds the swarm: a synthetic `common`
# operator passed 3 of the 4 gates in 184 s), so they only fly with --participants 4 or 5.
DEFAULT_SITL_SPEED = 6.0  # x real time (see above)

PARTICIPANTS = (
    ("S1", "rotation-velocity", 0.45, 1.5, 0.10),
    ("S2", "right-velocity", 0.35, 1.0, 0.08),
    ("S3", "asymmetric", 0.55, 2.0, 0.15),
    ("S4", "common", 0.40, 1.2, 0.10),
    ("S5", "two-hand-position", 0.50, 1.5, 0.12),
)


def study_text(participants: int, runs: int, course: str, drones: int, timeout_s: float, sitl_speed: float) -> str:
    doc = {
        "format": "gs-study",
        "version": 1,
        "name": "replication",
        "participants": [{"id": pid, "synthetic": preset, "skill": {"lag_s": lag, "noise": noise, "learning": learn}}
                         for pid, preset, lag, noise, learn in PARTICIPANTS[:participants]],
        "conditions": [{"id": "H", "input": "hand", "label": "hand interface"},
                       {"id": "R", "input": "gamepad", "label": "remote controller"}],
        "runs_per_condition": runs,
        "order": {"rule": "balanced-blocks", "seed": 7},
        "course": course,
        "drones": drones,
        "sitl_speed": sitl_speed,
        "timeout_s": timeout_s,
    }  # fmt: skip
    return "# written by tools/study_replication.py: synthetic participants, not people\n" + yaml.safe_dump(
        doc, sort_keys=False, default_flow_style=None, width=110
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--participants", type=int, default=3, help=f"1..{len(PARTICIPANTS)} (default 3)")
    ap.add_argument("--runs", type=int, default=5, help="runs per condition (default 5)")
    ap.add_argument("--course", default="gates4", help="built-in course or course file (default gates4)")
    ap.add_argument("--drones", type=int, default=4)
    ap.add_argument("--timeout", type=float, default=240.0, help="give up a trial's course after this long (s)")
    ap.add_argument("--sitl-speed", type=float, default=DEFAULT_SITL_SPEED,
                    help=f"simulation speed factor, x real time (default {DEFAULT_SITL_SPEED:g})")  # fmt: skip
    ap.add_argument("--out", type=Path, default=Path("replication"), help="work folder (default ./replication)")
    ap.add_argument("--fresh", action="store_true", help="delete the work folder first")
    ap.add_argument("--no-plots", action="store_true")
    args = ap.parse_args(argv)
    if not 1 <= args.participants <= len(PARTICIPANTS):
        ap.error(f"--participants: expected 1..{len(PARTICIPANTS)}")
    from groundstation.study import cli as study_cli

    if args.fresh and args.out.exists():
        shutil.rmtree(args.out)
    args.out.mkdir(parents=True, exist_ok=True)
    course = args.course
    if Path(course).suffix in (".yaml", ".yml") and Path(course).exists():
        course = str(Path(course).resolve())
    study = args.out / "study.yaml"
    study.write_text(study_text(args.participants, args.runs, course, args.drones, args.timeout, args.sitl_speed))
    t0 = time.monotonic()
    for pid, *_ in PARTICIPANTS[: args.participants]:
        t = time.monotonic()
        rc = study_cli.main(["run", str(study), "--participant", pid, "--headless",
                             "--profiles-dir", str(args.out / "profiles")])  # fmt: skip
        sys.stderr.write(f"replication: {pid} done in {time.monotonic() - t:.0f} s (rc {rc})\n")
        if rc != 0:
            return rc
    flown_s = time.monotonic() - t0
    sys.stdout.write("\n")
    rc = study_cli.main(["report", str(args.out / "replication"), *(["--no-plots"] if args.no_plots else [])])
    sys.stdout.write(f"\nwall time: {flown_s:.0f} s for {args.participants} participant(s) x 2 conditions x "
                     f"{args.runs} run(s), SITL speed {args.sitl_speed:g}\n")  # fmt: skip
    return rc


if __name__ == "__main__":
    raise SystemExit(main())
