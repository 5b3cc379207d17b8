"""``gs bench``: run benchmarks, print a table, optionally write JSON."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from groundstation.cliutil import OneLineParser


def _sizes(text: str) -> tuple[int, ...]:
    try:
        values = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated whole numbers, got {text!r}") from None
    if not values or any(not 1 <= v <= 1024 for v in values):
        raise argparse.ArgumentTypeError(f"sizes must be in 1..1024, got {text!r}")
    return values


def main(argv: Sequence[str] | None = None) -> int:
    p = OneLineParser(prog="gs bench", description="Benchmarks with figures (median and spread over repeats).")
    p.add_argument("which", choices=["sitl", "link", "control", "latency", "calibration", "filter", "memory", "all"],
                   help="what to benchmark (all: every one, sized to finish in minutes)")  # fmt: skip
    p.add_argument("--sizes", type=_sizes, default=None,
                   help="fleet sizes, e.g. 1,4,16,64,256 (calibration: sample rates, e.g. 30,60,120)")  # fmt: skip
    p.add_argument("--seconds", type=float, default=None, help="simulated seconds per run (default 10)")
    p.add_argument("--repeat", type=int, default=None, help="runs per figure (default 3)")
    p.add_argument("--json", type=Path, help="also write the figures as JSON here")
    p.add_argument("--force", action="store_true", help="overwrite an existing --json file")
    args = p.parse_args(argv)
    if args.seconds is not None and not 0.5 <= args.seconds <= 600:
        p.error(f"argument --seconds: expected 0.5..600, got {args.seconds}")
    if args.repeat is not None and not 1 <= args.repeat <= 20:
        p.error(f"argument --repeat: expected 1..20, got {args.repeat}")
    if args.json is not None and args.json.exists() and not args.force:
        p.error(f"argument --json: {args.json} exists (use --force to overwrite)")

    from groundstation.bench import all_bench
    from groundstation.bench.stats import machine
    from sitl.runner import write_json_atomic

    if args.which == "all":
        if args.sizes is not None:
            p.error("argument --sizes: 'all' runs each benchmark at its own sizes")
        data = all_bench.run_all(sys.stdout, seconds=args.seconds, repeat=args.repeat)
    else:
        module = all_bench.MODULES[args.which]
        seconds = 10.0 if args.seconds is None else args.seconds
        text, data = module.run(args.sizes or module.DEFAULT_SIZES, seconds, args.repeat or 3)
        sys.stdout.write(text + "\n")
    if args.json is not None:
        write_json_atomic(args.json, {"benchmark": args.which, "machine": machine(), **data})
    return 0
