"""Run the synthetic battery through both calibration methods and print how each did.

Per method: the share of DoFs with the right mode and the right feature family, and the
held-out R^2 (a second recording of each subject with another seed and maneuver order).
Run: ``python tools/calibration_study.py [--seed 1] [--detail] [--explain] [--json FILE]``.

``--explain`` takes each default-method DoF below R^2 0.85 apart: the same operator calibrated
with every maneuver repeated exactly at their typical amplitude (all other nuisances and random
draws the same) is scored on the same held-out session. When that reaches 0.85, the shortfall
came from the calibration session's repetitions differing from the operator's typical motion;
when it does not, from the held-out session (for example a lost hand, which holds the DoF).
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import asdict, fields, replace

import numpy as np

from groundstation.calibration.fit import Options
from groundstation.calibration.study import explain, run, summary
from groundstation.hands.sources.synthetic import Subject, battery


def _r2(v: float) -> str:
    return f"{v:6.2f}" if v > -10 else "  <-10"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--detail", action="store_true", help="one line per subject and DoF")
    ap.add_argument("--json", help="write every score as JSON here")
    ap.add_argument("--ablations", action="store_true", help="the default method with each deviation switched off")
    ap.add_argument(
        "--explain", action="store_true", help="each default-method DoF below R² 0.85, against an exact calibration"
    )
    args = ap.parse_args()
    subjects = battery()
    if args.ablations:
        ablations(subjects, args.seed)
        return
    scores, times = run(subjects, seed=args.seed)
    if args.detail:
        print(
            f"{'subject':26s} {'dof':3s} {'method':8s} {'truth':28s} {'fitted':28s} {'mode':4s} {'fam':4s} R² held-out"
        )
        for s in scores:
            marks = f"{'ok' if s.mode_ok else 'NO':4s} {'ok' if s.family_ok else 'NO':4s}"
            line = f"{s.subject:26s} {s.dof:3s} {s.method:8s} {s.truth:28s} {s.predicted:28s}"
            print(f"{line} {marks} {_r2(s.r2_heldout)}")
        print()
    print(f"{len(subjects)} synthetic subjects x 4 DoFs, held-out recording per subject (seed {args.seed})")
    print(f"{'method':8s} {'mode ok':>8s} {'family ok':>10s} {'both ok':>8s} {'R² median':>10s} {'R² min':>7s} "
          f"{'R²>=0.85':>9s} {'fit s (median)':>15s}")  # fmt: skip
    for method in ("default", "paper"):
        s = summary(scores, method)
        print(f"{method:8s} {s['mode_ok']:8.0%} {s['family_ok']:10.0%} {s['both_ok']:8.0%} {_r2(s['r2_median']):>10s} "
              f"{_r2(s['r2_min']):>7s} {s['r2_ge_085']:9.0%} {float(np.median(times[method])):15.2f}")  # fmt: skip
    if args.explain:
        by_name = {sub.name: sub for sub in subjects}
        low = [s for s in scores if s.method == "default" and not s.r2_heldout >= 0.85]
        print(f"\ndefault-method DoFs below R² 0.85: {len(low)}")
        for s in low:
            e = explain(by_name[s.subject], s.dof, args.seed)
            print(
                f"  {e.subject:24s} {e.dof}  R² {_r2(e.r2_heldout)}  exact-repetition calibration "
                f"{_r2(e.r2_exact_calibration)}  output x{e.scale:.2f} of the target  "
                f"no value in {e.untracked:4.0%} of its maneuvers' frames"
            )
    if args.json:
        rows = [{k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in asdict(s).items()}
                for s in scores]  # fmt: skip
        with open(args.json, "w") as f:
            json.dump({"seed": args.seed, "scores": rows}, f, indent=1)


def ablations(subjects: list[Subject], seed: int) -> None:
    print(
        f"default method, one deviation from the paper switched off at a time ({len(subjects)} subjects, seed {seed})"
    )
    print(f"{'variant':34s} {'mode+family ok':>15s} {'R² median':>10s} {'R² min':>7s} {'R²>=0.85':>9s}")
    variants = [("all deviations (default)", Options())] + [
        (f"without {name}", replace(Options(), **{name: False})) for name in (f.name for f in fields(Options))
    ]
    for label, opt in variants:
        scores, _ = run(subjects, ("default",), seed, opt)
        s = summary(scores, "default")
        print(
            f"{label:34s} {s['both_ok']:15.0%} {_r2(s['r2_median']):>10s} {_r2(s['r2_min']):>7s} {s['r2_ge_085']:9.0%}"
        )


if __name__ == "__main__":
    main()
